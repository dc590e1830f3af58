"""The executor interface: one small abstract base for the simulator and the real rig (SPEC §5).

In the spirit of LeRobot's robot abstraction: a backend connects, follows a time-parameterized
trajectory of one commanded frame (:class:`~.trajectory.TimedTrajectory`), switches the suction, reports
its state and stops; the planner never knows which backend it drives. Names are hardware-agnostic:
"commanded frame" (the held tool's frame or the suction TCP), "joints" (arm joint angles, radians, the
robot's arm joint order), "suction".

Step protocol of :meth:`Executor.execute`, for a trajectory sampled at the backend's control period
``dt`` (``t_k = k · dt``, k = 0 … N−1; other trajectories are resampled, see ``TimedTrajectory.resample``):

1. at k = 0 the backend checks that it can follow the whole trajectory (frame, events, reach, start
   pose) and otherwise stops before moving;
2. at every sample k it applies the events due at ``t_k`` (``suction_on``/``suction_off``), records the
   state, calls ``on_step(k, state)``, then (for k < N−1) moves toward pose k+1 over one period;
3. it stops early when :meth:`Executor.stop` is called (e.g. from ``on_step``), when ``on_step`` returns
   a string (the reason), or on a backend fault (unreachable pose, controller error, …).

``state`` (and :meth:`Executor.read_state`) is a dict with at least ``"time"`` (s; in ``on_step``: t_k),
``"frame"``, ``"pose"`` (4x4 world pose of the commanded frame as measured), ``"joints"`` ((n,) rad, or
None where no arm is driven), ``"suction"`` (bool, None without suction) and, in ``on_step``, ``"step"``
and ``"commanded"`` (4x4). A simulator adds the object's state (``"object_pose"``, ``"object_joints"``).
Whatever ``on_step`` does (log, apply a disturbance force for ``dt``) acts during the period after t_k.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..motion import TimedTrajectory

StepCallback = Callable[[int, dict], "str | None"]
"""``on_step(step, state)``; returning a non-empty string stops execution with it as the reason."""


class NotConnectedError(RuntimeError):
    """An executor method that needs the backend was called before ``connect()`` or after ``close()``."""


@dataclass
class ExecutionResult:
    """What happened during :meth:`Executor.execute`, one entry per visited sample (N ≤ len(traj)).

    ``times`` (N,) s from the trajectory's start; ``commanded``/``achieved`` (N, 4, 4) world poses of the
    commanded frame (``frame``) sent / measured at each sample; ``joints`` (N, n) measured arm joint
    angles (rad) or None; ``suction`` (N,) bool suction state or None; ``object_poses`` (N, 4, 4) and
    ``object_joints`` (N, dof) of the manipulated object where the backend knows them (simulation), else
    None; ``success`` the task's verdict at the end if known; ``info`` backend extras (events applied,
    the task's evaluation, timings); ``stopped`` True when execution ended before the last sample, with
    ``reason``.
    """

    times: np.ndarray
    commanded: np.ndarray
    achieved: np.ndarray
    frame: str
    joints: np.ndarray | None = None
    suction: np.ndarray | None = None
    object_poses: np.ndarray | None = None
    object_joints: np.ndarray | None = None
    success: bool | None = None
    info: dict = field(default_factory=dict)
    stopped: bool = False
    reason: str = ""

    @property
    def steps(self) -> int:
        """Number of samples visited."""
        return len(self.times)

    @property
    def completed(self) -> bool:
        return not self.stopped

    def tracking_error(self) -> tuple[np.ndarray, np.ndarray]:
        """(position error (N,) m, orientation error (N,) rad) of achieved vs commanded poses."""
        dp = np.linalg.norm(self.achieved[:, :3, 3] - self.commanded[:, :3, 3], axis=1)
        c = (np.einsum("nji,nji->n", self.achieved[:, :3, :3], self.commanded[:, :3, :3]) - 1.0) / 2.0
        return dp, np.arccos(np.clip(c, -1.0, 1.0))


class Executor(ABC):
    """A backend that moves the robot (see the module docstring for the step protocol).

    Subclasses set ``frame`` (the commanded frame they follow: ``"tool"`` or ``"tcp"``), ``dt`` (control
    period, s) and ``has_suction``, and implement the abstract methods. Use as a context manager::

        with SimExecutor("TapePulling", "umbrella") as ex:
            result = ex.execute(traj)
    """

    frame: str = "tool"
    dt: float = 0.01
    has_suction: bool = False

    @property
    @abstractmethod
    def is_connected(self) -> bool:
        """Whether :meth:`connect` succeeded and :meth:`close` has not been called."""

    @abstractmethod
    def connect(self) -> None:
        """Bring the backend up (simulator: build and reset the env; rig: open the controller link)."""

    @abstractmethod
    def execute(self, traj: TimedTrajectory, on_step: StepCallback | None = None) -> ExecutionResult:
        """Follow ``traj`` open loop (module docstring); never raises for a fault of the motion itself
        (it stops and says why in the result), but raises ``ValueError`` for a trajectory this backend
        cannot take at all (wrong frame, suction events without suction)."""

    @abstractmethod
    def set_suction(self, on: bool) -> None:
        """Switch the suction on or off now (``ValueError`` if the robot has none)."""

    @abstractmethod
    def read_state(self) -> dict:
        """The current state (module docstring)."""

    @abstractmethod
    def stop(self, reason: str = "stop requested") -> None:
        """Stop moving as soon as possible; a running :meth:`execute` ends with ``reason``. The robot
        holds its pose and the suction keeps its state."""

    @abstractmethod
    def close(self) -> None:
        """Release the backend (idempotent)."""

    # ------------------------------------------------------------------------------------------ #
    def __enter__(self):
        if not self.is_connected:
            self.connect()
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    def check_trajectory(self, traj: TimedTrajectory) -> TimedTrajectory:
        """Validate ``traj`` for this backend and return it on the control grid (resampled if needed)."""
        if not isinstance(traj, TimedTrajectory):
            raise TypeError(f"execute needs a TimedTrajectory, got {type(traj).__name__}")
        if traj.frame != self.frame:
            raise ValueError(f"{type(self).__name__} follows the {self.frame!r} frame, the trajectory gives "
                             f"{traj.frame!r} poses")
        if traj.events and not self.has_suction:
            names = sorted({n for _, n in traj.events})
            raise ValueError(f"{type(self).__name__}: the trajectory has suction events {names} but this "
                             "robot has no suction")
        return traj if traj.on_grid(self.dt) else traj.resample(self.dt)

    def _require_connected(self) -> None:
        if not self.is_connected:
            raise NotConnectedError(f"{type(self).__name__} is not connected: call connect() first")
