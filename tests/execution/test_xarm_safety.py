"""The xArm backend's safety against the controller fake (acceptance 3): trajectories that leave the box,
a joint range, a speed cap or the step limit are refused before any motion command (the fake records
none); every injected fault stops motion with no motion command after it, within one control period,
and names the fault; Ctrl-C stops; a controller whose envelope differs from the rig file refuses to start.
Expected values come from the test's own forward kinematics and the rig file, not from the backend."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from maniskill_tooluse.execution.rig import load_rig
from maniskill_tooluse.execution.xarm import MOTION_METHODS, RigError, XArmExecutor
from maniskill_tooluse.execution.xarm_fake import Fault, FakeXArmAPI
from maniskill_tooluse.motion import TimedTrajectory
from maniskill_tooluse.robots.description import load_robot
from maniskill_tooluse.robots.kinematics import arm_kinematics

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
RIG = load_rig("sim_rig")
HOME = load_robot("xarm7_suction").home_qpos()
DT = RIG.period


def world_tcp(rig, q):
    """The TCP by the URDF chain (the simulator's model), at the rig's base: the test's own answer."""
    kin = arm_kinematics("xarm7_suction")
    return np.stack([rig.base_in_world @ kin.fk(qi) for qi in np.atleast_2d(q)])


def joint_move(q0, q1, seconds, rig=RIG, events=()):
    """A rest-to-rest smoothstep joint move sampled every control period, poses by forward kinematics."""
    n = int(round(seconds / DT)) + 1
    u = np.linspace(0.0, 1.0, n)
    s = u * u * (3 - 2 * u)
    q = np.asarray(q0)[None] + s[:, None] * (np.asarray(q1) - np.asarray(q0))[None]
    return TimedTrajectory(np.arange(n) * DT, world_tcp(rig, q), "tcp", q, list(events))


def connected(rig=RIG, faults=(), joints=HOME):
    fake = FakeXArmAPI("fake", is_radian=True, faults=faults, joints=joints, period=rig.period)
    ex = XArmExecutor(rig, api=fake)
    ex.connect()
    return ex, fake


def motion(fake):
    return [c for c in fake.calls if c.name in MOTION_METHODS]


SAFE = joint_move(HOME, HOME + np.radians([30, 5, 0, 5, 0, -5, 20]), 2.0)


def test_a_trajectory_inside_the_envelope_is_streamed_sample_by_sample():
    ex, fake = connected()
    res = ex.execute(SAFE)
    assert res.completed, res.reason
    sent = motion(fake)
    assert [c.name for c in sent] == ["set_servo_angle_j"] * (len(SAFE) - 1)
    np.testing.assert_allclose([c.args[0] for c in sent], SAFE.joints[1:], atol=1e-12)
    assert all(c.kwargs == {"is_radian": True} for c in sent)
    # one command per control period: the k-th command is sent at (k - 1) periods
    np.testing.assert_allclose([c.time for c in sent], np.arange(len(sent)) * DT, atol=1e-9)
    assert ex.last_report.ok


def test_bring_up_follows_the_sdks_order_and_checks_the_envelope_it_set():
    ex, fake = connected()
    names = [c.name for c in fake.calls if not c.name.startswith(("register", "get_"))]
    assert names == [
        "clean_error", "clean_warn", "motion_enable", "set_mode", "set_state", "set_tcp_offset", "set_tcp_load",
        "set_collision_sensitivity", "set_self_collision_detection", "set_reduced_tcp_boundary", "set_fence_mode",
        "set_reduced_max_tcp_speed", "set_reduced_max_joint_speed", "set_reduced_joint_range", "set_reduced_mode",
        "set_vacuum_gripper", "set_mode", "set_state"]
    modes = [c.args[0] for c in fake.calls if c.name == "set_mode"]
    assert modes == [0, 1]                                # mode 0 first, servo mode last
    read = [c.name for c in fake.calls].index("get_reduced_states")
    assert [c.name for c in fake.calls].index("set_reduced_mode") < read < len(fake.calls)
    assert fake.settings["collision_sensitivity"] == RIG.collision_sensitivity != 0
    assert fake._reduced["boundary"] == [630, -50, 400, -400, 650, 0]      # mm, the base frame
    assert fake._reduced["tcp_speed"] == pytest.approx(150.0)
    assert fake._reduced["joint_speed"] == pytest.approx(math.radians(60), rel=1e-6)
    assert fake._reduced["fence"] and fake._reduced["reduced_mode"]


@pytest.mark.parametrize("values,words", [
    ({"tcp_speed": 250.0}, "reduced TCP speed 250 mm/s read back, 150 mm/s in the rig file (limits.tcp_speed)"),
    ({"fence": False}, "the TCP boundary fence is off"),
    ({"boundary": [700, -50, 400, -400, 650, 0]}, "TCP boundary x_max 700 mm read back, 630 mm from the rig file"),
    ({"joint_ranges": [-3.0] + [0.0] * 13}, "joint1 min -171.89 deg read back, -170.00 deg in the rig file"),
])
def test_a_controller_envelope_that_differs_from_the_rig_file_refuses_to_start(values, words):
    fake = FakeXArmAPI("fake", is_radian=True, faults=[Fault("envelope", values=values)])
    ex = XArmExecutor(RIG, api=fake)
    with pytest.raises(RigError, match="the controller's envelope differs from the rig file") as e:
        ex.connect()
    assert words in str(e.value)
    assert not motion(fake) and not ex.is_connected
    assert [c.args[0] for c in fake.calls if c.name == "set_mode"] == [0]   # never put into servo mode


# --- the software envelope: refused before any motion -------------------------------------------
def _refused(rig, traj):
    ex, fake = connected(rig)
    res = ex.execute(traj)
    assert res.stopped and res.steps == 1 and res.info.get("refused")
    assert motion(fake) == [], "nothing may be sent"
    return res.reason


def test_leaving_the_workspace_box_is_refused_naming_the_sample():
    # a box whose top is 5 cm above the start; the move lifts the TCP by ~15 cm
    z0 = world_tcp(RIG, HOME)[0, 2, 3]
    box = RIG.workspace.copy()
    box[2, 1] = z0 + 0.05
    rig = dataclasses.replace(RIG, workspace=box)
    traj = joint_move(HOME, HOME + np.radians([0, -25, 0, -10, 0, 0, 0]), 2.0, rig)
    z = world_tcp(rig, traj.joints)[:, 2, 3]
    first = int(np.flatnonzero(z > box[2, 1] - rig.workspace_margin)[0])       # the test's own answer
    reason = _refused(rig, traj)
    assert reason.startswith(f"envelope: sample {first} (t = {traj.times[first]:.2f} s): the TCP")
    assert "above the workspace's z bound" in reason and "workspace.z" in reason


def test_leaving_a_joint_range_is_refused():
    ranges = RIG.joint_ranges.copy()
    ranges[0] = np.radians([-10.0, 10.0])
    rig = dataclasses.replace(RIG, joint_ranges=ranges)
    traj = joint_move(HOME, HOME + np.radians([25, 0, 0, 0, 0, 0, 0]), 2.0, rig)
    first = int(np.flatnonzero(traj.joints[:, 0] > math.radians(10))[0])
    reason = _refused(rig, traj)
    assert reason.startswith(f"envelope: sample {first} ")
    assert "joint1 at" in reason and "outside its range [-10.0, 10.0] deg" in reason and "joint_ranges.joint1" in reason


def test_a_joint_speed_above_the_cap_is_refused():
    traj = joint_move(HOME, HOME + np.radians([60, 0, 0, 0, 0, 0, 0]), 0.8)   # peak 1.5 × 75 deg/s
    speed = np.degrees(np.abs(np.diff(traj.joints[:, 0])) / DT)
    first = int(np.flatnonzero(speed > 60.0)[0])
    reason = _refused(RIG, traj)
    assert reason.startswith(f"envelope: sample {first} ")
    assert "joint1 speed" in reason and "above the cap 60 deg/s (" in reason and "limits.joint_speed" in reason


def test_a_tcp_speed_above_the_cap_is_refused():
    traj = joint_move(HOME, HOME + np.radians([0, 20, 0, 20, 0, 0, 0]), 1.0)
    p = world_tcp(RIG, traj.joints)[:, :3, 3]
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / DT
    assert v.max() > 0.150 and np.degrees(np.abs(np.diff(traj.joints, axis=0)).max() / DT) < 60
    first = int(np.flatnonzero(v > 0.150)[0])
    reason = _refused(RIG, traj)
    assert reason.startswith(f"envelope: sample {first} ") and "TCP speed" in reason and "limits.tcp_speed" in reason


def test_a_step_above_the_per_period_limit_is_refused():
    # speed and acceleration caps out of the way: only the jump of 1.5 deg in one period is too much
    rig = dataclasses.replace(RIG, limits=dataclasses.replace(RIG.limits, joint_speed=3.0, joint_acc=1e6,
                                                              tcp_speed=1.0, tcp_acc=1e6, tcp_step=1.0))
    q = np.repeat(HOME[None], 50, axis=0)
    q[25:, 0] += math.radians(1.5)
    traj = TimedTrajectory(np.arange(50) * DT, world_tcp(rig, q), "tcp", q)
    reason = _refused(rig, traj)
    assert reason == (f"envelope: sample 24 (t = 0.24 s): joint1 step 1.5 deg above the cap 0.8 deg "
                      f"({rig.file}: limits.joint_step)")


def test_a_start_away_from_the_measured_joints_is_refused():
    traj = joint_move(HOME + np.radians([2, 0, 0, 0, 0, 0, 0]), HOME, 1.0)
    reason = _refused(RIG, traj)
    assert "sample 0 (t = 0.00 s): joint1 starts 2.00 deg from where the robot stands" in reason


# --- faults during execution ---------------------------------------------------------------------
def _stopped(faults, traj=SAFE):
    ex, fake = connected(faults=faults)
    res = ex.execute(traj)
    assert res.stopped
    return res, fake


def _no_motion_after(fake, t):
    return [c for c in motion(fake) if c.time > t + 1e-9]


@pytest.mark.parametrize("code,title", [(22, "Self-Collision Error"), (31, "Collision Caused Abnormal Current"),
                                        (35, "Safety Boundary Limit")])
def test_a_controller_error_mid_trajectory_stops_within_one_period(code, title):
    fault = Fault("error", at=50, code=code)
    res, fake = _stopped([fault])
    assert res.reason.startswith(f"controller error {code}: {title}")
    assert len(motion(fake)) == 50 and not _no_motion_after(fake, fault.fired_at)
    stop = [c for c in fake.calls if c.name == "set_state" and c.args == () and c.kwargs == {"state": 4}]
    assert stop and 0 <= stop[0].time - fault.fired_at <= DT + 1e-9
    assert res.info["stop"]["set_state_4"] == 0 and res.info["stop"]["suction"] == "off"


def test_a_warning_stops_too():
    fault = Fault("warning", at=80, code=11)
    res, fake = _stopped([fault])
    assert res.reason.startswith("controller warning 11: Current controller cache is full")
    assert len(motion(fake)) == 80 and not _no_motion_after(fake, fault.fired_at)


def test_a_dropped_connection_stops_and_says_the_suction_state_is_unknown():
    fault = Fault("disconnect", at=30)
    res, fake = _stopped([fault])
    assert res.reason.startswith("connection to the controller lost")
    assert len(motion(fake)) == 30 and not _no_motion_after(fake, fault.fired_at)
    assert res.info["stop"]["set_state_4"] == -1           # tried, and the link was gone
    assert res.info["stop"]["suction"].startswith("unknown: the controller did not answer (-1")


@pytest.mark.parametrize("kind,code,words", [("not_ready", 9, "9 (not ready to move)"), ("refuse", -7, "-7 (joint limit)"),
                                             ("refuse", -8, "-8 (out of range)")])
def test_a_refused_command_stops_with_nothing_sent_after_it(kind, code, words):
    res, fake = _stopped([Fault(kind, at=30, code=code)])
    assert res.reason == f"command refused: set_servo_angle_j at sample 30 returned {words}"
    assert len(motion(fake)) == 30 and fake.calls[-1].name != "set_servo_angle_j"


def test_ctrl_c_stops_before_the_next_command():
    fault = Fault("sigint", at=40)
    res, fake = _stopped([fault])
    assert res.reason == "interrupted (Ctrl-C)" and res.info["interrupted"]
    assert len(motion(fake)) == 40 and not _no_motion_after(fake, fault.fired_at)


def test_an_arm_that_stops_following_is_stopped_on_its_tracking_error():
    res, fake = _stopped([Fault("stall", at=20)])
    assert res.reason.startswith("tracking: at sample")
    n = len(res.joints)
    err_j = np.abs(res.joints - SAFE.joints[:n]).max(axis=1)        # measured vs commanded, the test's own
    err_p = np.linalg.norm(world_tcp(RIG, res.joints)[:, :3, 3] - world_tcp(RIG, SAFE.joints[:n])[:, :3, 3], axis=1)
    first = int(np.flatnonzero((err_j > RIG.tracking_joint) | (err_p > RIG.tracking_position))[0])
    assert res.steps - 1 == first and len(motion(fake)) == first


def test_a_pick_not_confirmed_stops_and_switches_the_suction_off():
    traj = TimedTrajectory(SAFE.times, SAFE.poses, "tcp", SAFE.joints, [(0.5, "suction_on")])
    res, fake = _stopped([Fault("suction_timeout")], traj)
    assert res.reason == f"suction: set_vacuum_gripper(on) returned 41 (suction timeout (no pick confirmed)) within 3 s; switched off again"
    bringup_off, *vac = [c for c in fake.calls if c.name == "set_vacuum_gripper"]
    assert bringup_off.args == (False,) and bringup_off.time == 0.0
    assert vac[0].args == (True,) and vac[0].kwargs == {"wait": True, "timeout": 3.0, "hardware_version": 1}
    assert vac[1].args == (False,)
    assert vac[0].ret == 41 and not _no_motion_after(fake, vac[0].time)
    assert res.info["stop"]["suction"] == "off"


def test_a_confirmed_pick_goes_on_and_the_suction_state_is_reported():
    traj = TimedTrajectory(SAFE.times, SAFE.poses, "tcp", SAFE.joints, [(0.5, "suction_on")])
    ex, fake = connected()
    res = ex.execute(traj)
    assert res.completed and res.info["suction_after"] == "on, holding the object"
    reads = [c for c in fake.calls if c.name == "get_vacuum_gripper"]
    assert reads and reads[0].kwargs == {"hardware_version": 1}
    assert res.suction[49] == False and res.suction[50] == True     # noqa: E712  (switched at t = 0.5 s)


def test_an_exception_while_streaming_stops_the_arm_and_is_raised():
    ex, fake = connected()

    def boom(k, state):
        if k == 10:
            raise ZeroDivisionError("a bug in a callback")

    with pytest.raises(ZeroDivisionError):
        ex.execute(SAFE, on_step=boom)
    assert len(motion(fake)) == 10
    assert fake.calls[-1].name in ("set_state", "get_vacuum_gripper") and fake.state == 4


def test_bring_up_refuses_a_cup_that_still_holds_something():
    fake = FakeXArmAPI("fake", is_radian=True)
    fake._vacuum_on = fake._holding = True          # left on, holding, by an earlier run
    ex = XArmExecutor(RIG, api=fake)
    with pytest.raises(RigError, match="the suction cup holds an object; take it off"):
        ex.connect()
    assert not motion(fake) and not [c for c in fake.calls if c.name == "set_vacuum_gripper"]


def test_stop_outside_execution_stops_the_arm_now():
    ex, fake = connected()
    ex.stop("operator")
    assert fake.calls[-1].name in ("set_state", "get_vacuum_gripper")
    assert [c for c in fake.calls if c.name == "set_state"][-1].kwargs == {"state": 4} and fake.state == 4
