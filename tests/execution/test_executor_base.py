"""The Executor interface: abstract methods are enforced, the context manager connects and closes, and
trajectories a backend cannot take are refused (no simulator involved)."""
from __future__ import annotations

import numpy as np
import pytest

from maniskill_tooluse.execution import ExecutionResult, Executor, NotConnectedError, TimedTrajectory
from maniskill_tooluse.geometry.transforms import make_pose


class Recorder(Executor):
    """A complete, trivial backend: the commanded frame teleports to every sample."""

    frame = "tcp"
    dt = 0.1
    has_suction = True

    def __init__(self):
        self.connected = False
        self.pose = np.eye(4)
        self.suction = False
        self.calls = []

    @property
    def is_connected(self):
        return self.connected

    def connect(self):
        self.calls.append("connect")
        self.connected = True

    def execute(self, traj, on_step=None):
        self._require_connected()
        traj = self.check_trajectory(traj)
        for p in traj.poses:
            self.pose = p
        return ExecutionResult(traj.times, traj.poses, traj.poses.copy(), self.frame)

    def set_suction(self, on):
        self.suction = bool(on)

    def read_state(self):
        return dict(time=0.0, frame=self.frame, pose=self.pose, joints=None, suction=self.suction)

    def stop(self, reason="stop requested"):
        self.calls.append(("stop", reason))

    def close(self):
        self.calls.append("close")
        self.connected = False


def test_a_backend_missing_a_method_cannot_be_instantiated():
    class Incomplete(Executor):  # everything but set_suction
        is_connected = property(lambda self: False)

        def connect(self): ...
        def execute(self, traj, on_step=None): ...
        def read_state(self): ...
        def stop(self, reason=""): ...
        def close(self): ...

    with pytest.raises(TypeError, match="set_suction"):
        Incomplete()
    with pytest.raises(TypeError, match="abstract"):
        Executor()
    Recorder()  # the complete one is fine


def test_context_manager_connects_and_closes():
    ex = Recorder()
    with pytest.raises(NotConnectedError, match="connect"):
        ex.execute(TimedTrajectory([0.0], [np.eye(4)], "tcp"))
    with ex as e:
        assert e is ex and ex.is_connected
        res = ex.execute(TimedTrajectory([0.0, 0.25], [np.eye(4), make_pose((0.1, 0, 0))], "tcp"))
    assert ex.calls == ["connect", "close"] and not ex.is_connected
    # resampled to the backend's dt: 0, 0.1, 0.2, 0.3 (held end)
    np.testing.assert_allclose(res.times, [0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(res.commanded[:, 0, 3], [0, 0.04, 0.08, 0.1], atol=1e-12)


def test_trajectories_the_backend_cannot_take_are_refused():
    ex = Recorder()
    with pytest.raises(ValueError, match="follows the 'tcp' frame"):
        ex.check_trajectory(TimedTrajectory([0.0], [np.eye(4)], "tool"))
    ex.has_suction = False
    with pytest.raises(ValueError, match="no suction"):
        ex.check_trajectory(TimedTrajectory([0.0, 0.1], [np.eye(4)] * 2, "tcp", events=[(0.1, "suction_on")]))
    with pytest.raises(TypeError, match="TimedTrajectory"):
        ex.check_trajectory(np.zeros((3, 4, 4)))


def test_tracking_error_of_a_result():
    cmd = np.stack([np.eye(4), make_pose((1.0, 0, 0))])
    got = np.stack([make_pose((0.0, 0.003, 0.004)), make_pose((1.0, 0, 0), (np.cos(0.1), np.sin(0.1), 0, 0))])
    res = ExecutionResult(np.array([0.0, 0.1]), cmd, got, "tool")
    dp, dr = res.tracking_error()
    np.testing.assert_allclose(dp, [0.005, 0.0], atol=1e-12)
    np.testing.assert_allclose(dr, [0.0, 0.2], atol=1e-7)
    assert res.steps == 2 and res.completed
