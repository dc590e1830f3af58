"""Rollouts spread over worker processes give the same answers in every run: chunk i always goes to
worker i, so a worker's scene history (PhysX contact caches) is the same from run to run, and the
population's results do not depend on which process was idle first."""
import numpy as np
import pytest

from maniskill_tooluse.planning.rollout import Rollouts, make_direct_env

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_two_runs_with_two_workers_agree_exactly():
    env = make_direct_env("TapePulling", "umbrella", 0)
    start = env.get_state_dict()
    q0 = env.tool_config()
    env.close()
    rng = np.random.default_rng(0)
    # 8 candidates of 10 steps: small pulls of the tool's (x, y, yaw) from its start
    pops = [q0 + np.cumsum(rng.normal(0, 0.004, (8, 10, len(q0))), axis=1) for _ in range(3)]
    out = []
    for _ in range(2):
        with Rollouts("TapePulling", "umbrella", 0, workers=2) as ro:
            out.append([ro.run(start, p, 0.03).obj_roots for p in pops])
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)
