"""The planner's rollout scene is built without the robot (in direct control the parked robot collides
with nothing) and queues each candidate's whole path at once. Both shortcuts must leave the physics
unchanged: checked against the full scene (robot included) stepped one control period at a time with
``set_driven_target``, the way ``env.step`` drives the tool. ``play`` runs its own substep loop (the same
PhysX calls as ``step_physics``, less Python): the comparison is bit for bit."""
import numpy as np
import pytest

from maniskill_tooluse.planning.rollout import _bare_substeps, play
from maniskill_tooluse.tasks.direct import make_direct_env

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def start_position(env, start):
    env.set_state_dict(start)
    return env.object_state()[0][:3, 3]


def _stepwise(env, start, values, n):
    env.set_state_dict(start)
    roots = []
    for v in values:
        env.set_driven_target(v, n)
        env.step_physics(n)
        roots.append(env.object_state()[0])
    return np.stack(roots)


@pytest.mark.parametrize("task,tool", [("TapePulling", "umbrella"), ("FishScooping", "shovel")])
def test_robotless_batched_rollout_equals_the_full_scene_stepped_by_hand(task, tool):
    full = make_direct_env(task, tool, 0, sim_freq=250)
    assert full.agent is not None
    start = full.get_state_dict()
    q0 = full.tool_config()
    bare = make_direct_env(task, tool, 0, sim_freq=250, robot=False)
    assert bare.agent is None and "panda" not in bare.get_state_dict().get("articulations", {})
    assert "panda" in start["articulations"]
    assert _bare_substeps(bare)   # play takes its direct substep loop here, checked against step_physics
    rng = np.random.default_rng(1)
    # a 12 cm push along +x into the object (the roll / the fish lies ahead of the tool at reset), with
    # small random wiggles, 40 steps of 8 substeps: the comparison runs through contact
    values = q0 + np.cumsum(rng.normal(0, 0.001, (40, len(q0))), axis=0)
    values[:, 0] += np.linspace(0.0, 0.12, 40)
    want = _stepwise(full, start, values, 8)
    got = play(bare, start, values[None], np.array([8 / 250]))
    np.testing.assert_array_equal(got.obj_roots[0, 1:], want)
    assert np.linalg.norm(want[-1, :3, 3] - start_position(full, start)) > 5e-3   # the tool did push it
    full.close()
    bare.close()
