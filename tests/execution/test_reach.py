"""ReachChecker: kinematics agree with SAPIEN's Pinocchio model, poses made by forward kinematics are
found reachable, far poses are not, the paper's TapePulling setup (only the umbrella reaches the roll),
a smooth violation, and the speed the planner needs."""
from __future__ import annotations

import time

import numpy as np
import pytest

from maniskill_tooluse.geometry import registry
from maniskill_tooluse.geometry.transforms import make_pose
from maniskill_tooluse.robots.kinematics import arm_kinematics, rotation_angle
from maniskill_tooluse.tasks.reach import ReachChecker
from maniskill_tooluse.tasks.spec import load_task

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.mark.parametrize("uid", ["panda", "xarm7_suction"])
def test_numpy_chain_matches_pinocchio(uid):
    kin = arm_kinematics(uid)
    q = np.random.default_rng(0).uniform(kin.lower, kin.upper, size=(25, kin.n))
    t, jac = kin.fk_batch(q, jacobian=True)
    for i in range(len(q)):
        np.testing.assert_allclose(t[i], kin.fk(q[i]), atol=1e-5)  # Pinocchio works in float32
    # the Jacobian's linear rows against finite differences of the position
    eps = 1e-6
    for j in range(kin.n):
        dq = np.zeros(kin.n)
        dq[j] = eps
        num = (kin.fk_batch(q[:1] + dq)[0, :3, 3] - t[0, :3, 3]) / eps
        np.testing.assert_allclose(jac[0, :3, j], num, atol=1e-5)


@pytest.mark.parametrize("task, tool", [("TapePulling", "umbrella"), ("ScissorsHanging", "treble_hook")])
def test_poses_made_by_forward_kinematics_are_reachable(task, tool):
    rc = ReachChecker(task, tool)
    kin = rc.kin
    # joint samples away from the limits (a pose at a limit is reachable too, but only exactly there)
    rng = np.random.default_rng(1)
    lo, hi = kin.lower + 0.15 * (kin.upper - kin.lower), kin.upper - 0.15 * (kin.upper - kin.lower)
    q_true = rng.uniform(lo, hi, size=(40, kin.n))
    poses = np.stack([rc.world_fk(q) for q in q_true])
    ok, viol, q = rc.check_poses(poses)
    assert ok.mean() >= 0.95, np.sort(viol)[-5:]
    assert np.all(viol[ok] == 0.0) and np.all(viol[~ok] > 0.0)
    for i in np.flatnonzero(ok):
        # the returned joints put the commanded frame on the pose (for one of the two equivalent grasps)
        got = [rc.world_fk(q[i], g) for g in range(len(rc.grasps))]
        err = min(np.linalg.norm(t[:3, 3] - poses[i][:3, 3]) + 0.1 * rotation_angle(t[:3, :3], poses[i][:3, :3])
                  for t in got)
        assert err < 0.01
        assert np.all(q[i] >= kin.lower - 1e-9) and np.all(q[i] <= kin.upper + 1e-9)


def test_far_poses_are_unreachable_with_a_graded_violation():
    rc = ReachChecker("TapePulling", "umbrella")
    base = rc.root_pose[:3, 3]
    # tool poses whose grasp is 2, 2.5, 3 m in front of the robot: the Panda reaches ≈ 0.86 m
    grasp_x = rc.grasps[0][0, 3]
    poses = np.stack([make_pose((base[0] + d - grasp_x, 0.0, 0.004)) for d in (2.0, 2.5, 3.0)])
    ok, viol, _ = rc.check_poses(poses)
    assert not ok.any()
    assert np.all(viol > 0.9) and np.all(np.diff(viol) > 0.4)  # grows with the distance


def _hooking_the_roll(tool: str, yaws) -> np.ndarray:
    """Tool (x, y, yaw) values placing the tool's work frame at the roll's start position."""
    spec = load_task("TapePulling")
    start = spec.scene.object_start
    roll = np.array([start.x, start.y])
    work = registry.load_tool(tool).info["frames"]["work"][:2, 3]
    out = []
    for yaw in yaws:
        c, s = np.cos(yaw), np.sin(yaw)
        out.append([*(roll - np.array([[c, -s], [s, c]]) @ work), yaw])
    return np.array(out)


def test_paper_setup_only_the_umbrella_reaches_the_roll():
    yaws = np.radians(np.linspace(-60, 60, 13))  # the whole yaw range of the tool space
    ok_u, viol_u, _ = ReachChecker("TapePulling", "umbrella").check_values(_hooking_the_roll("umbrella", [0.0]))
    assert ok_u[0], viol_u
    for tool in ("cloth_hanger", "mug_tree"):
        ok, viol, _ = ReachChecker("TapePulling", tool).check_values(_hooking_the_roll(tool, yaws))
        assert not ok.any(), (tool, viol)
        assert viol.min() > 0.1  # clearly out of reach, not a near miss


def test_violation_is_smooth_along_a_sweep():
    rc = ReachChecker("TapePulling", "mug_tree")
    x = np.linspace(0.25, 0.95, 36)
    _, viol, _ = rc.check_values(np.c_[x, np.zeros_like(x), np.zeros_like(x)])
    # the mug tree's grasp moves away from the robot with x: the miss grows, in small steps (a penalty
    # CMA-ES can follow), with at most a few local dips where the solver's branch changes
    steps = np.diff(viol)
    assert viol[0] > 0 and viol[-1] > 10 * viol[0]
    assert np.all(np.abs(steps) < 0.06) and np.mean(steps > 0) >= 0.9


def test_a_population_of_100_is_checked_fast():
    spec = load_task("TapePulling")
    lo = np.array([v.low for v in spec.tool_space.variables])
    hi = np.array([v.high for v in spec.tool_space.variables])
    values = np.random.default_rng(2).uniform(lo, hi, size=(100, 3))
    for tool in spec.tools:
        rc = ReachChecker(spec, tool)
        rc.check_values(values[:3])  # warm up (kernel load)
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            ok, viol, q = rc.check_values(values)
            best = min(best, time.perf_counter() - t0)
        assert ok.shape == (100,) and viol.shape == (100,) and q.shape == (100, 7)
        assert best < 0.1, (tool, best)


def test_fixed_hooks_take_tcp_poses_only():
    rc = ReachChecker("ScissorsHanging", "coat_hook")
    assert rc.frame == "tcp"
    with pytest.raises(ValueError, match="fixed"):
        rc.check_values(np.zeros((1, 0)))
    # the TCP pointing down 10 cm above the scissors' start (x = 0, y = -0.22): reachable
    ok, _, _ = rc.check_poses(make_pose((0.0, -0.22, 0.10), (0.0, 1.0, 0.0, 0.0)))
    assert ok[0]
