"""Robots: one description per robot (``configs/robots/<uid>.yaml``, :mod:`.description`) and its
kinematics and IK (:mod:`.kinematics`), read by the simulator's agents, the reach checks, the planner's
arm paths and the hardware backend alike. ``description`` imports no simulator; ``kinematics`` imports
SAPIEN and numba."""
from .description import RobotDescription, load_robot, robot_names


def __getattr__(name):
    if name in ("ArmKinematics", "arm_kinematics"):
        from . import kinematics

        return getattr(kinematics, name)
    raise AttributeError(name)


__all__ = ["ArmKinematics", "RobotDescription", "arm_kinematics", "load_robot", "robot_names"]
