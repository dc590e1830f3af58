"""Execution (SPEC §5): one interface for the simulator and the real rig.

:class:`~maniskill_tooluse.motion.TimedTrajectory` (what the planner hands over),
:class:`~.base.Executor` and :class:`~.base.ExecutionResult` (the interface), :class:`~.sim.SimExecutor`
(ManiSkill backend), :class:`~.xarm.XArmExecutor` (the xArm7 suction rig through xarm-python-sdk, with
its rig files :mod:`.rig`, the safety envelope :mod:`.envelope` and the controller fake :mod:`.xarm_fake`).
The robot reach constraint the planner uses lives with the tasks
(:class:`maniskill_tooluse.tasks.reach.ReachChecker`), joint paths and retiming with the planner
(:mod:`maniskill_tooluse.planning.arm_path`). ``base`` imports no simulator; ``sim`` and ``xarm`` import
ManiSkill/SAPIEN, so they are loaded on first use.
"""
from .base import ExecutionResult, Executor, NotConnectedError, StepCallback
from ..motion import EVENTS, FRAMES, TimedTrajectory


def __getattr__(name):
    if name == "SimExecutor":
        from .sim import SimExecutor

        return SimExecutor
    if name == "XArmExecutor":
        from .xarm import XArmExecutor

        return XArmExecutor
    if name == "ReachChecker":
        from ..tasks.reach import ReachChecker

        return ReachChecker
    if name == "arm_kinematics":
        from ..robots.kinematics import arm_kinematics

        return arm_kinematics
    raise AttributeError(name)


__all__ = ["EVENTS", "FRAMES", "ExecutionResult", "Executor", "NotConnectedError", "ReachChecker",
           "SimExecutor", "StepCallback", "TimedTrajectory", "XArmExecutor", "arm_kinematics"]
