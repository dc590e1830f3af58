"""Rigid transforms in numpy, batched over leading axes.

Conventions (shared with SAPIEN/ManiSkill): quaternions are ``wxyz``; poses are 4x4 homogeneous
matrices ``T`` mapping child-frame points to parent-frame points (``p_parent = T @ p_child``).
"""
from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in wxyz order."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def matrix_to_rpy(r: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) rad of a rotation matrix (3, 3), or of a pose's (4, 4): the inverse of
    Rz(yaw)·Ry(pitch)·Rx(roll), as :func:`euler_to_quat` composes them (and the xArm SDK reads them)."""
    r = np.asarray(r, dtype=float)[:3, :3]
    return np.array([np.arctan2(r[2, 1], r[2, 2]), -np.arcsin(np.clip(r[2, 0], -1, 1)), np.arctan2(r[1, 0], r[0, 0])])


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) wxyz with w >= 0 from rotation matrices (..., 3, 3) (vectorized;
    each row uses the numerically safest of the four standard formulas)."""
    r = np.asarray(r, dtype=float)
    if r.shape == (3, 3):
        return _matrix_to_quat_one(r)
    m = r.reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    cand = np.stack([
        np.stack([1 + m00 + m11 + m22, m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], 1),
        np.stack([m[:, 2, 1] - m[:, 1, 2], 1 + m00 - m11 - m22, m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0]], 1),
        np.stack([m[:, 0, 2] - m[:, 2, 0], m[:, 0, 1] + m[:, 1, 0], 1 - m00 + m11 - m22, m[:, 1, 2] + m[:, 2, 1]], 1),
        np.stack([m[:, 1, 0] - m[:, 0, 1], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1], 1 - m00 - m11 + m22], 1),
    ], 1)
    # The largest diagonal term (4 w², 4 x², 4 y² or 4 z²) picks the formula; that row is 4·q·q_k.
    pick = np.argmax(np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], 1), 1)
    out = cand[np.arange(len(m)), pick]
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    out *= np.where(out[:, :1] < 0, -1.0, 1.0)
    return out.reshape(r.shape[:-2] + (4,))


def _matrix_to_quat_one(a: np.ndarray) -> np.ndarray:
    """The single-matrix case of :func:`matrix_to_quat` in scalar code (≈20× faster than the batch path
    for one matrix, which the simulator's per-step pose updates need)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a.tolist()
    t = a00 + a11 + a22
    if t > 0:
        s = (t + 1.0) ** 0.5 * 2
        q = [0.25 * s, (a21 - a12) / s, (a02 - a20) / s, (a10 - a01) / s]
    elif a00 > a11 and a00 > a22:
        s = (1.0 + a00 - a11 - a22) ** 0.5 * 2
        q = [(a21 - a12) / s, 0.25 * s, (a01 + a10) / s, (a02 + a20) / s]
    elif a11 > a22:
        s = (1.0 + a11 - a00 - a22) ** 0.5 * 2
        q = [(a02 - a20) / s, (a01 + a10) / s, 0.25 * s, (a12 + a21) / s]
    else:
        s = (1.0 + a22 - a00 - a11) ** 0.5 * 2
        q = [(a10 - a01) / s, (a02 + a20) / s, (a12 + a21) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """wxyz quaternion(s) (..., 4) of the extrinsic x-y-z rotation ``Rz(yaw) Ry(pitch) Rx(roll)``
    (angles may be arrays of one shape)."""
    roll, pitch, yaw = (np.asarray(a, dtype=float) for a in (roll, pitch, yaw))
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ], axis=-1)


def make_pose(p=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 pose from a position (metres) and a wxyz quaternion; both may be batched."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    batch = np.broadcast_shapes(p.shape[:-1], q.shape[:-1])
    t = np.zeros(batch + (4, 4))
    t[..., :3, :3] = quat_to_matrix(q)
    t[..., :3, 3] = p
    t[..., 3, 3] = 1.0
    return t


def rot_x(angle) -> np.ndarray:
    """4x4 rotations about the local x axis by ``angle`` (radians, may be an array)."""
    a = np.asarray(angle, dtype=float)
    t = np.zeros(a.shape + (4, 4))
    c, s = np.cos(a), np.sin(a)
    t[..., 0, 0] = 1.0
    t[..., 1, 1] = c
    t[..., 1, 2] = -s
    t[..., 2, 1] = s
    t[..., 2, 2] = c
    t[..., 3, 3] = 1.0
    return t


def invert(t: np.ndarray) -> np.ndarray:
    """Inverse of rigid 4x4 poses (batched)."""
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_points(t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply poses (..., 4, 4) to points (..., N, 3)."""
    return np.einsum("...ij,...nj->...ni", t[..., :3, :3], pts) + t[..., None, :3, 3]


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Row-wise slerp between unit quaternions q0 (n, 4) and q1 (n, 4) (wxyz; either may be one (4,)
    broadcast to every row) at fractions s (n,), taking the short way round."""
    s = np.asarray(s, dtype=float).reshape(-1)
    q0 = np.broadcast_to(np.asarray(q0, dtype=float), (len(s), 4))
    q1 = np.broadcast_to(np.asarray(q1, dtype=float), (len(s), 4)).copy()
    d = np.einsum("ij,ij->i", q0, q1)
    q1[d < 0] *= -1.0
    d = np.abs(d)
    th = np.arccos(np.clip(d, -1.0, 1.0))
    sin = np.sin(th)
    near = sin < 1e-6
    # nearly parallel: normalized lerp (the slerp weights are 0/0 there)
    w0 = np.where(near, 1.0 - s, np.sin((1.0 - s) * th) / np.where(near, 1.0, sin))
    w1 = np.where(near, s, np.sin(s * th) / np.where(near, 1.0, sin))
    q = w0[:, None] * q0 + w1[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)
