"""Execution (SPEC §5): one interface for the simulator and the real rig.

:class:`~.trajectory.TimedTrajectory` (what the planner hands over), :class:`~.base.Executor` and
:class:`~.base.ExecutionResult` (the interface), :class:`~.sim.SimExecutor` (ManiSkill backend) and
:class:`~.reach.ReachChecker` (the robot reach constraint the planner uses). ``base`` and ``trajectory``
import no simulator; ``sim`` and ``reach`` import ManiSkill/SAPIEN, so they are loaded on first use.
"""
from .base import ExecutionResult, Executor, NotConnectedError, StepCallback
from ..planning.timed_trajectory import EVENTS, FRAMES, TimedTrajectory


def __getattr__(name):
    if name == "SimExecutor":
        from .sim import SimExecutor

        return SimExecutor
    if name in ("ReachChecker", "arm_kinematics"):
        from ..tasks import reach

        return getattr(reach, name)
    raise AttributeError(name)


__all__ = ["EVENTS", "FRAMES", "ExecutionResult", "Executor", "NotConnectedError", "ReachChecker",
           "SimExecutor", "StepCallback", "TimedTrajectory", "arm_kinematics"]
