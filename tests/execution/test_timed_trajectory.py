"""TimedTrajectory: validation errors, interpolation against hand-computed values, tool-space mapping."""
from __future__ import annotations

import numpy as np
import pytest

from maniskill_tooluse.geometry.transforms import make_pose, slerp
from maniskill_tooluse.motion import TimedTrajectory
from maniskill_tooluse.tasks.spec import load_task


def rz(angle: float, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    return make_pose(p, (np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)))


def line(n: int = 3) -> TimedTrajectory:
    return TimedTrajectory(np.arange(n) * 0.5, np.stack([make_pose((0.1 * i, 0, 0)) for i in range(n)]))


@pytest.mark.parametrize("change, message", [
    (dict(times=[0.1, 0.5, 1.0]), "start at 0"),
    (dict(times=[0.0, 0.5, 0.5]), "strictly increasing"),
    (dict(times=[0.0, 0.7, 0.5]), "strictly increasing"),
    (dict(times=[0.0, np.nan, 1.0]), "non-finite"),
    (dict(times=[0.0, 0.5]), r"shape \(2, 4, 4\)"),
    (dict(frame="hand"), "frame 'hand' unknown; allowed: tool, tcp"),
    (dict(joints=np.zeros((2, 7))), r"joints must have shape \(3, n\)"),
    (dict(events=[(0.2, "grip")]), "unknown event 'grip'"),
    (dict(events=[(1.5, "suction_on")]), "outside"),
])
def test_validation_names_the_bad_field(change, message):
    kw = dict(times=[0.0, 0.5, 1.0], poses=np.stack([np.eye(4)] * 3))
    kw.update(change)
    with pytest.raises(ValueError, match=message):
        TimedTrajectory(**kw)


def test_validation_rejects_bad_poses():
    poses = np.stack([np.eye(4)] * 3)
    bad = poses.copy()
    bad[1, 0, 0] = 2.0  # not a rotation
    with pytest.raises(ValueError, match=r"poses\[1\] rotation"):
        TimedTrajectory([0, 1, 2], bad)
    bad = poses.copy()
    bad[2, :3, :3] = np.diag([1.0, 1.0, -1.0])  # a reflection
    with pytest.raises(ValueError, match=r"poses\[2\] rotation"):
        TimedTrajectory([0, 1, 2], bad)
    bad = poses.copy()
    bad[0, 3, 0] = 1.0
    with pytest.raises(ValueError, match=r"poses\[0\] bottom row"):
        TimedTrajectory([0, 1, 2], bad)
    bad = poses.copy()
    bad[2, 0, 3] = np.inf
    with pytest.raises(ValueError, match=r"poses\[2\] has non-finite"):
        TimedTrajectory([0, 1, 2], bad)


def test_resample_is_linear_in_position_and_slerp_in_rotation():
    # 0 -> 1 s: x 0 -> 0.2 m, yaw 0 -> 90°; 1 -> 1.5 s: y 0 -> 0.1 m, yaw stays
    poses = np.stack([rz(0.0), rz(np.pi / 2, (0.2, 0.0, 0.0)), rz(np.pi / 2, (0.2, 0.1, 0.0))])
    traj = TimedTrajectory([0.0, 1.0, 1.5], poses, events=[(0.33, "suction_on")], joints=[[0.0], [1.0], [3.0]])
    r = traj.resample(0.25)
    np.testing.assert_allclose(r.times, [0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5])
    np.testing.assert_allclose(r.positions[:, 0], [0, 0.05, 0.1, 0.15, 0.2, 0.2, 0.2], atol=1e-12)
    np.testing.assert_allclose(r.positions[:, 1], [0, 0, 0, 0, 0, 0.05, 0.1], atol=1e-12)
    # rotation about one axis by slerp: the angle is linear in time
    yaw = np.arctan2(r.poses[:, 1, 0], r.poses[:, 0, 0])
    np.testing.assert_allclose(yaw, np.radians([0, 22.5, 45, 67.5, 90, 90, 90]), atol=1e-9)
    np.testing.assert_allclose(r.joints[:, 0], [0, 0.25, 0.5, 0.75, 1.0, 2.0, 3.0], atol=1e-12)
    assert r.events == [(0.33, "suction_on")]
    assert r.on_grid(0.25) and not traj.on_grid(0.25)


def test_resample_rounds_the_duration_up_and_holds_the_end():
    r = line(3).resample(0.3)  # duration 1.0 s -> samples up to 1.2 s
    np.testing.assert_allclose(r.times, [0, 0.3, 0.6, 0.9, 1.2])
    np.testing.assert_allclose(r.positions[:, 0], [0, 0.06, 0.12, 0.18, 0.2], atol=1e-12)
    with pytest.raises(ValueError, match="dt must be a positive"):
        line().resample(0.0)


def test_slerp_takes_the_short_way():
    q0 = np.array([[1.0, 0, 0, 0]])
    q1 = -np.array([[np.cos(0.5), 0, 0, np.sin(0.5)]])  # 1 rad about z, as the negated quaternion
    q = slerp(q0, q1, np.array([0.5]))
    np.testing.assert_allclose(np.abs(q), [[np.cos(0.25), 0, 0, np.sin(0.25)]], atol=1e-12)


def test_through_keyframes_is_rest_to_rest():
    keys = np.stack([make_pose((0, 0, 0)), make_pose((0.1, 0, 0)), make_pose((0.1, 0, 0.2))])
    traj = TimedTrajectory.through_keyframes(keys, [0.5, 1.0], dt=0.01)
    assert len(traj) == 151 and traj.on_grid(0.01)
    x, z = traj.positions[:, 0], traj.positions[:, 2]
    assert x[25] == pytest.approx(0.05) and z[100] == pytest.approx(0.1)  # half-way at half time
    np.testing.assert_allclose(traj.positions[[50, 150]], keys[1:, :3, 3], atol=1e-12)
    # smoothstep: the first step is 3u² of the distance (u = 1/50), far below the mean speed
    assert x[1] == pytest.approx(0.1 * (3 / 50**2 - 2 / 50**3))


def test_from_tool_values_uses_the_task_tool_space():
    spec = load_task("TapePulling")
    values = np.array([[0.55, 0.0, 0.0], [0.60, 0.05, 0.3]])
    traj = TimedTrajectory.from_tool_values(spec, [0.0, 1.0], values)
    assert traj.frame == "tool"
    z = spec.tool_space.nominal[2, 3]
    np.testing.assert_allclose(traj.poses[1], rz(0.3, (0.60, 0.05, z)), atol=1e-12)
    with pytest.raises(ValueError, match=r"shape \(T, 3\)"):
        TimedTrajectory.from_tool_values(spec, [0.0, 1.0], values[:, :2])
    with pytest.raises(ValueError, match="no configuration variables"):
        TimedTrajectory.from_tool_values(load_task("ScissorsHanging"), [0.0], np.zeros((1, 0)))
