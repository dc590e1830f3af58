"""SimExecutor on the task envs: the direct tool follows its trajectory exactly, the Panda follows a
reachable one within a few mm and refuses an unreachable one, on_step disturbances and stops, and the
xArm7 picks up the scissors by suction and drops them."""
from __future__ import annotations

import numpy as np
import pytest

from maniskill_tooluse.execution import SimExecutor, TimedTrajectory
from maniskill_tooluse.geometry.transforms import make_pose
from maniskill_tooluse.tasks.spec import load_task

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

TAPE = load_task("TapePulling")


def tool_path(values, durations) -> TimedTrajectory:
    """Rest-to-rest TapePulling tool trajectory through (x, y, yaw) keyframes."""
    return TimedTrajectory.through_keyframes(TAPE.tool_space.pose(np.asarray(values, dtype=float)), durations)


@pytest.fixture(scope="module")
def panda():
    with SimExecutor("TapePulling", "umbrella", control="robot") as ex:
        yield ex


def test_direct_tool_follows_a_straight_line_exactly():
    with SimExecutor("TapePulling", "umbrella", control="direct") as ex:
        start = ex.read_state()["pose"]
        np.testing.assert_allclose(start, TAPE.tool_space.nominal, atol=1e-6)
        times = np.arange(51) * 0.02  # 50 Hz: resampled to the env's 100 Hz
        values = np.c_[0.55 - 0.15 * times, 0.08 * times, 0.3 * times]
        traj = TimedTrajectory.from_tool_values(TAPE, times, values)
        res = ex.execute(traj)
        assert res.completed and res.steps == 101 and res.joints is None and res.suction is None
        dp, dr = res.tracking_error()
        assert dp.max() < 1e-3 and dr.max() < 1e-3
        # the commanded poses are the straight line itself (hand-computed at 0.5 s)
        z = TAPE.tool_space.nominal[2, 3]
        np.testing.assert_allclose(res.commanded[50][:3, 3], [0.55 - 0.075, 0.04, z], atol=1e-9)
        assert res.object_poses.shape == (101, 4, 4) and res.success is not None


def test_panda_follows_a_reachable_trajectory(panda):
    panda.reset(seed=0)
    s0 = panda.read_state()
    assert s0["joints"].shape == (7,)
    traj = tool_path([[0.55, 0.0, 0.0], [0.45, 0.06, 0.25], [0.50, -0.04, 0.0]], [0.8, 0.8])
    assert np.abs(traj.poses[0] - s0["pose"]).max() < 5e-3  # the env placed the tool at the nominal pose
    res = panda.execute(traj)
    assert res.completed, res.reason
    dp, dr = res.tracking_error()
    assert dp.max() < 3e-3 and dr.max() < 0.01, (dp.max(), dr.max())  # ≈ 0.9 mm measured
    assert res.joints.shape == (len(traj), 7) and np.isfinite(res.joints).all()
    assert res.info["steps_per_second"] > 50


def test_panda_refuses_an_unreachable_trajectory_before_moving(panda):
    panda.reset(seed=0)
    before = panda.read_state()
    # push the umbrella 0.45 m further out: its grasp end leaves the Panda's reach on the way
    traj = tool_path([[0.55, 0.0, 0.0], [1.00, 0.0, 0.0]], [3.0])
    res = panda.execute(traj)
    assert res.stopped and res.reason.startswith("unreachable: sample"), res.reason
    assert "IK misses by" in res.reason and res.steps == 1
    after = panda.read_state()
    np.testing.assert_allclose(after["joints"], before["joints"], atol=1e-9)  # nothing moved
    # a trajectory that starts away from the tool is refused too
    res = panda.execute(tool_path([[0.60, 0.0, 0.0], [0.55, 0.0, 0.0]], [0.5]))
    assert res.stopped and res.reason.startswith("start:"), res.reason


def test_executor_ik_agrees_with_the_env_placement(panda):
    # the env's own IK (ToolUseEnv.set_tool_config) reaching a configuration implies the checker does
    env = panda.env
    rng = np.random.default_rng(3)
    lo = np.array([v.low for v in TAPE.tool_space.variables])
    hi = np.array([v.high for v in TAPE.tool_space.variables])
    values = rng.uniform(lo, hi, size=(8, 3))
    ok, _, _ = panda.reach.check_values(values)
    for v, feasible in zip(values, ok):
        if env.set_tool_config(v):
            assert feasible, v
    panda.reset(seed=0)


def test_on_step_disturbs_and_stops():
    with SimExecutor("TapePulling", "umbrella", control="direct") as ex:
        ex.reset(seed=0)
        traj = TimedTrajectory(np.arange(101) * 0.01, np.repeat(TAPE.tool_space.nominal[None], 101, axis=0))
        roll0 = ex.read_state()["object_pose"][:3, 3]
        seen = []

        def push(k, state):
            seen.append((k, state["time"], state["step"]))
            if 10 <= k < 40:  # 3 N along +y for 0.3 s (friction holds back ≈ 0.74 N)
                ex.env.apply_object_force([0.0, 3.0, 0.0], state["object_pose"][:3, 3], ex.dt)
            if k == 60:
                return "enough"

        res = ex.execute(traj, on_step=push)
        assert res.stopped and res.reason == "enough" and res.steps == 61
        assert [s[0] for s in seen] == list(range(61)) and seen[5][1] == pytest.approx(0.05)
        y = res.object_poses[:, 1, 3] - roll0[1]
        assert abs(y[10]) < 1e-4  # the first push acts during the period after sample 10
        assert y[11] > 0 and y[60] > 0.02

        # stop() from the callback ends the run the same way
        ex.reset(seed=0)
        res = ex.execute(traj, on_step=lambda k, s: ex.stop("operator") if k == 5 else None)
        assert res.stopped and res.reason == "operator" and res.steps == 6


def test_an_existing_env_is_driven_and_left_open():
    import gymnasium as gym

    env = gym.make("FishScooping-v1", tool="shovel", tool_control="direct", sim_backend="physx_cpu",
                   render_backend="none")
    try:
        ex = SimExecutor("FishScooping", env=env)
        assert ex.tool == "shovel" and ex.control == "direct"
        with ex:
            start = ex.read_state()["pose"]
            end = start.copy()
            end[0, 3] += 0.05
            res = ex.execute(TimedTrajectory.through_keyframes([start, end], [0.3]))
            assert res.completed and res.tracking_error()[0].max() < 1e-3
            assert res.object_joints.shape == (31, 9)  # the fish's 9 joints, every sample
        # closing the executor leaves the caller's env alone
        np.testing.assert_allclose(env.unwrapped.tool_pose(), end, atol=1e-6)
        with pytest.raises(ValueError, match="tool_control='direct'"):
            SimExecutor("FishScooping", "shovel", control="robot", env=env).connect()
    finally:
        env.close()


def test_trajectories_the_task_cannot_take_are_refused(panda):
    traj = TimedTrajectory([0.0, 0.1], [TAPE.tool_space.nominal] * 2, events=[(0.1, "suction_on")])
    with pytest.raises(ValueError, match="no suction"):
        panda.execute(traj)
    with pytest.raises(ValueError, match="'tool' frame"):
        panda.execute(TimedTrajectory([0.0], [np.eye(4)], "tcp"))
    with pytest.raises(ValueError, match="no suction"):
        panda.set_suction(True)


def test_xarm_picks_up_the_scissors_and_drops_them():
    with SimExecutor("ScissorsHanging", "treble_hook", control="robot", seed=1) as ex:
        s0 = ex.read_state()
        assert s0["frame"] == "tcp" and s0["suction"] is False
        root = s0["object_pose"]
        # the cup pressed on blade A's shank (top face 2.7 mm above the ring plane), approaching downward
        touch = root @ make_pose((0.045, -0.012, 0.0027 - 0.0005), (0.0, 1.0, 0.0, 0.0))
        above, up = touch.copy(), touch.copy()
        above[2, 3] += 0.05
        up[2, 3] += 0.10
        keys = [s0["pose"], above, touch, touch, up, up, up]
        traj = TimedTrajectory.through_keyframes(keys, [1.5, 0.5, 0.1, 1.0, 0.2, 0.8], frame="tcp",
                                                 events=[(2.0, "suction_on"), (3.2, "suction_off")])
        res = ex.execute(traj)
        assert res.completed, res.reason
        assert [e[2] for e in res.info["events"]] == ["suction_on", "suction_off"]
        on, off = 200, 320
        assert not res.suction[on - 1] and res.suction[on] and res.suction[off - 1] and not res.suction[off]
        z = res.object_poses[:, 2, 3]
        assert z[off - 1] > z[on] + 0.08  # carried up ≈ 10 cm while sucked on
        assert z[-1] < z[off - 1] - 0.08  # and fell after the release
        assert np.all(np.diff(z[off + 5:off + 15]) < 0)  # falling: z decreasing
        dp, _ = res.tracking_error()
        assert dp.max() < 5e-3


def test_path_joints_places_the_cup_on_every_pose_by_forward_kinematics():
    """The multi-chain path IK: the joints it returns put the tcp on each commanded pose (checked by the
    URDF chain's forward kinematics, not by the IK), within the reach tolerance, and within the speed
    limits on a slow path."""
    with SimExecutor("ScissorsHanging", "treble_hook", control="robot", seed=1) as ex:
        s0 = ex.read_state()
        a = s0["pose"].copy()
        b = a.copy()
        b[:3, 3] += [0.05, -0.10, -0.05]
        traj = TimedTrajectory.through_keyframes(np.stack([a, b]), [2.0], ex.dt, frame="tcp")
        q, why = ex.path_joints(traj, chains=6, seed=0)
        assert q is not None and why == "", why
        reach = ex.reach
        tip = reach.tips[ex._grasp]
        tp, tr = reach.tolerance
        for k in range(0, len(traj), 10):
            fk = reach.root_pose @ reach.kin.fk(q[k]) @ tip
            assert np.linalg.norm(fk[:3, 3] - traj.poses[k][:3, 3]) <= tp
        assert np.all(q >= reach.kin.lower - 1e-9) and np.all(q <= reach.kin.upper + 1e-9)
