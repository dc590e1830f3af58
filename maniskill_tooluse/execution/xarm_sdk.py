"""The xArm SDK's conventions that the backend and its controller fake share: the controller's return
codes, the commands that move the arm, the states, and the SDK's pose format (mm and roll-pitch-yaw).
A module of its own so that the fake imports them without importing the backend that imports it."""
from __future__ import annotations

import numpy as np

from ..geometry.transforms import matrix_to_rpy

CODES = {
    0: "ok", 1: "the controller has an uncleared error", 2: "the controller has an uncleared warning",
    3: "reply timeout", 8: "network error", 9: "not ready to move", 10: "invalid result",
    -1: "not connected", -2: "not ready (not enabled, or an error not cleared)", -3: "API exception",
    -6: "Cartesian limit", -7: "joint limit", -8: "out of range", -9: "emergency stop",
    41: "suction timeout (no pick confirmed)", 100: "wait timeout",
}
MOTION_METHODS = ("set_servo_angle_j", "set_servo_cartesian", "set_servo_angle", "set_position",
                  "set_position_aa", "move_circle", "move_gohome", "vc_set_joint_velocity",
                  "vc_set_cartesian_velocity", "set_joint_torque")
"""The SDK's commands that move the arm (the fake checks that none follows a fault)."""
STOP_STATE = 4
READY_STATES = (1, 2)
"""``get_state``: 1 in motion, 2 sleeping (ready, idle), 3 paused, 4 stopped."""


def pose_to_sdk(t: np.ndarray) -> list[float]:
    """A base-frame 4x4 pose as the SDK's ``[x, y, z (mm), roll, pitch, yaw (rad)]``."""
    return [*(t[:3, 3] * 1e3).tolist(), *matrix_to_rpy(t).tolist()]
