"""Rollouts spread over worker processes give the answers of one process playing the whole population:
the chunks are split, played and put back in the candidates' order (chunk i always to worker i, so that
a worker's scene history is the same in every run). The candidates push the tool into the roll, so the
comparison runs through contact."""
import numpy as np
import pytest

from maniskill_tooluse.planning.rollout import Rollouts, play
from maniskill_tooluse.tasks.direct import make_direct_env

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_two_workers_give_the_single_process_answers():
    env = make_direct_env("TapePulling", "umbrella", 0)
    start = env.get_state_dict()
    q0 = env.tool_config()
    env.close()
    rng = np.random.default_rng(0)
    # 8 candidates of 10 steps: the tool pushed 30 cm along +x into the roll, with random wiggles
    pops = []
    for _ in range(3):
        p = q0 + np.cumsum(rng.normal(0, 0.004, (8, 10, len(q0))), axis=1)
        p[:, :, 0] += np.linspace(0.03, 0.3, 10)
        pops.append(p)
    with Rollouts("TapePulling", "umbrella", 0, workers=2) as ro:
        got = [ro.run(start, p, 0.03).obj_roots for p in pops]
    bare = make_direct_env("TapePulling", "umbrella", 0, robot=False)
    want = [play(bare, start, p, np.full(len(p), 0.03)).obj_roots for p in pops]
    bare.close()
    moved = np.linalg.norm(want[0][:, -1, :3, 3] - want[0][:, 0, :3, 3], axis=1)
    assert (moved > 0.05).all()                       # every candidate pushed the roll
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)
