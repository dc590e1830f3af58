"""Object states from offsets in a tool's work frame — the one mapping used to sample label starts and
to decode the planner's keyframe variables, so both live in the same frame.

For se3/r3 objects the root frame is ``work · offset · nominal`` (offset: translation x, y, z along the
work frame's axes and rotation Rz(yaw)·Ry(pitch)·Rx(roll) about them). For se2 objects only the work
frame's position and heading matter; z stays at the object's fixed world height.
"""
from __future__ import annotations

import numpy as np

from ..geometry.transforms import euler_to_quat, invert, make_pose, matrix_to_quat

OFFSET_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")


def states_from_offsets(space, nominal: np.ndarray, work_poses: np.ndarray, offsets: dict[str, np.ndarray],
                        joints: np.ndarray | None = None) -> np.ndarray:
    """State vectors (B, dim) of ``space`` (an ObjectCSpace) from per-sample work-frame poses (B, 4, 4),
    offsets {name: (B,)} (missing names are 0) and joint angles (B, dof)."""
    work_poses = np.asarray(work_poses, float)
    n = len(work_poses)
    off = {k: np.broadcast_to(np.asarray(offsets.get(k, 0.0), float), (n,)) for k in OFFSET_NAMES}
    if space.base == "se2":
        yaw_w = np.arctan2(work_poses[:, 1, 0], work_poses[:, 0, 0])
        c, s = np.cos(yaw_w), np.sin(yaw_w)
        x = work_poses[:, 0, 3] + c * off["x"] - s * off["y"]
        y = work_poses[:, 1, 3] + s * off["x"] + c * off["y"]
        root = np.stack([x, y, (off["yaw"] + yaw_w + np.pi) % (2 * np.pi) - np.pi], 1)
    else:
        offset = make_pose(np.stack([off["x"], off["y"], off["z"]], 1), euler_to_quat(off["roll"], off["pitch"], off["yaw"]))
        poses = work_poses @ offset @ nominal
        root = poses[:, :3, 3] if space.base == "r3" else np.concatenate([poses[:, :3, 3], matrix_to_quat(poses[:, :3, :3])], 1)
    if space.dof:
        j = np.zeros((n, space.dof)) if joints is None else np.asarray(joints, float).reshape(n, space.dof)
        return np.concatenate([root, j], 1)
    return root


def offsets_from_states(space, nominal: np.ndarray, work_poses: np.ndarray, states: np.ndarray) -> dict[str, np.ndarray]:
    """The inverse: offsets {name: (B,)} of states (B, dim) from their work frames (B, 4, 4)."""
    states = np.atleast_2d(states)
    work_poses = np.broadcast_to(work_poses, (len(states), 4, 4))
    if space.base == "se2":
        rel = invert(work_poses) @ space.root_poses(states)
        yaw = np.arctan2(rel[:, 1, 0], rel[:, 0, 0])
        return {"x": rel[:, 0, 3], "y": rel[:, 1, 3], "yaw": yaw}
    rel = invert(work_poses) @ space.root_poses(states) @ invert(nominal)
    r = rel[:, :3, :3]
    pitch = -np.arcsin(np.clip(r[:, 2, 0], -1, 1))
    roll = np.arctan2(r[:, 2, 1], r[:, 2, 2])
    yaw = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    return {"x": rel[:, 0, 3], "y": rel[:, 1, 3], "z": rel[:, 2, 3], "roll": roll, "pitch": pitch, "yaw": yaw}
