"""Settled keyframes (FishScooping): the keyframe's fish is one that has come to rest on the tool.

Checked against the simulator and a second collision checker, not against the settler's own output:
simulated on for another half second from the keyframe, the fish moves by under 2 mm (it was at rest),
and FCL finds it clear of the tool but within 3 mm of it (resting on the blade, not hovering over it).
"""
import numpy as np
import pytest

from maniskill_tooluse.config import ConfigError
from maniskill_tooluse.metric.train import model_path
from maniskill_tooluse.planning.planner import Planner, load_planner_config
from maniskill_tooluse.tasks.spec import load_task

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_fish_keyframe_rests_on_the_chosen_tool():
    spec = load_task("FishScooping")
    if not all(model_path(spec.name, t, "mee").exists() for t in spec.tools):
        pytest.skip("no shipped FishScooping MEE models")
    from maniskill_tooluse.robustness.collision.fcl_checker import FclCollisionChecker
    from maniskill_tooluse.tasks.direct import make_direct_env

    p = Planner("FishScooping", "mee", seed=0)      # the paper's keyframe budget: ~3 s with settling
    env = p.scene(p.tools[0])
    key = p.keyframe(env)
    env.close()
    assert key.feasible
    assert all(best.settled is not None for best in key.per_tool.values())
    chosen = key.per_tool[key.tool]
    assert chosen.settled >= 1 and chosen.unsettled_value is not None

    lp = p.space.link_poses(key.obj_state[None])
    tool_pose = spec.tool_space.pose(np.asarray(key.tool_values, float)[None])[0]
    fcl = FclCollisionChecker(p.obj_body, p.tool_bodies[key.tool])
    assert not fcl.collides(lp, tool_pose)[0]
    assert fcl.collides(lp, tool_pose, margin=3e-3)[0]

    sim = make_direct_env("FishScooping", key.tool, 0, robot=False)
    sim.set_tool_config(key.tool_values)
    sim.set_object_state(p.space.root_poses(key.obj_state[None])[0], p.space.joints(key.obj_state[None])[0])
    sim.step_physics(int(0.5 * sim.sim_freq))
    root, _ = sim.object_state()
    sim.close()
    moved = np.linalg.norm(root[:3, 3] - p.space.root_poses(key.obj_state[None])[0, :3, 3])
    assert moved < 2e-3, moved


def test_settled_keyframes_need_a_free_object():
    import copy
    import dataclasses

    from maniskill_tooluse.config import ConfigNode

    spec = load_task("TapePulling")      # its roll is pinned where it lies (object: fixed)
    node = spec.sections["planner"]
    data = copy.deepcopy(node.data)
    data["keyframe"]["settle"] = {"candidates": 4, "drop": 0.01, "duration": 1.0}
    spec = dataclasses.replace(spec, sections=dict(spec.sections, planner=ConfigNode(data, node.file, node.path)))
    with pytest.raises(ConfigError, match="settle.*object: free"):
        load_planner_config(spec)
