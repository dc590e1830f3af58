"""The feature map of :class:`~.features.FeatureMap` as one compiled pass (numba), for the planner's
batches and for single queries, where numpy's per-call overhead was most of the time (≈ 0.25 ms for
one configuration, ≈ 16 ms per 10^4 fish configurations).

The kernel evaluates the same formulas in the same order as the numpy reference (the tool pose from
its Euler angles through a quaternion, the root pose from its quaternion, link positions through the
C-space's compiled forward kinematics), in float64, and writes float32: its features equal the
reference's bit for bit except where a float64 difference in the last place (numpy's small matrix
products may fuse multiply-adds) straddles a float32 rounding boundary; ``tests/metric/test_fast.py``
checks both the features and the answers.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..robustness import cspace as _cspace
from ..robustness.cspace import _BASE_CODE, _fk_one

_VAR_CODE = {"x": 0, "y": 1, "z": 2, "roll": 3, "pitch": 4, "yaw": 5}


@njit(cache=True, inline="always")
def _quat_matrix(w, x, y, z, m):
    """m[:3, :3] from a quaternion normalized first (``transforms.quat_to_matrix``)."""
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    m[0, 0] = 1 - 2 * (y * y + z * z)
    m[0, 1] = 2 * (x * y - w * z)
    m[0, 2] = 2 * (x * z + w * y)
    m[1, 0] = 2 * (x * y + w * z)
    m[1, 1] = 1 - 2 * (x * x + z * z)
    m[1, 2] = 2 * (y * z - w * x)
    m[2, 0] = 2 * (x * z - w * y)
    m[2, 1] = 2 * (y * z + w * x)
    m[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True)
def features_kernel(t, o, comp0, var_code, work, base, z_fixed, n_root, dof, link_pos, world_pos,
                    parents, origins, coms, masses, out):
    """Features of rows ``o`` (B, d) with tool values ``t`` (B or 1, k) into ``out`` (B, F) float32.

    ``comp0``: the nominal (x, y, z, roll, pitch, yaw) of the tool; ``var_code[i]``: which of them tool
    variable i replaces; ``work``: the work frame in the tool frame (4x4)."""
    n = o.shape[0]
    k = t.shape[1]
    nl = parents.shape[0]
    pose = np.zeros((4, 4))
    tw = np.zeros((4, 4))
    inv = np.zeros((4, 4))
    root = np.zeros((4, 4))
    rel = np.zeros((4, 4))
    comp = np.empty(6)
    links = np.empty((1, nl, 4, 4))
    com = np.empty((1, 3))
    for b in range(n):
        tb = 0 if t.shape[0] == 1 else b
        if b == 0 or t.shape[0] != 1:
            for c in range(6):
                comp[c] = comp0[c]
            for i in range(k):
                comp[var_code[i]] = t[tb, i]
            cr, sr = np.cos(comp[3] / 2), np.sin(comp[3] / 2)
            cp, sp = np.cos(comp[4] / 2), np.sin(comp[4] / 2)
            cy, sy = np.cos(comp[5] / 2), np.sin(comp[5] / 2)
            _quat_matrix(cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                         cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, pose)
            pose[0, 3], pose[1, 3], pose[2, 3], pose[3, 3] = comp[0], comp[1], comp[2], 1.0
            for i in range(4):
                for j in range(4):
                    tw[i, j] = pose[i, 0] * work[0, j] + pose[i, 1] * work[1, j] + pose[i, 2] * work[2, j] + pose[i, 3] * work[3, j]
            for i in range(3):
                for j in range(3):
                    inv[i, j] = tw[j, i]
            for i in range(3):
                inv[i, 3] = -(inv[i, 0] * tw[0, 3] + inv[i, 1] * tw[1, 3] + inv[i, 2] * tw[2, 3])
            inv[3, 3] = 1.0
        s = o[b]
        # the root pose as ObjectCSpace.root_poses builds it
        if base == 0:
            _quat_matrix(1.0, 0.0, 0.0, 0.0, root)
            root[0, 3], root[1, 3], root[2, 3] = s[0], s[1], s[2]
        elif base == 1:
            _quat_matrix(np.cos(s[2] / 2), 0.0, 0.0, np.sin(s[2] / 2), root)
            root[0, 3], root[1, 3], root[2, 3] = s[0], s[1], z_fixed
        else:
            _quat_matrix(s[3], s[4], s[5], s[6], root)
            root[0, 3], root[1, 3], root[2, 3] = s[0], s[1], s[2]
        root[3, 3] = 1.0
        for i in range(3):
            for j in range(4):
                rel[i, j] = inv[i, 0] * root[0, j] + inv[i, 1] * root[1, j] + inv[i, 2] * root[2, j] + inv[i, 3] * root[3, j]
        for i in range(k):
            out[b, i] = t[tb, i]
        c = k
        if base == 1:
            out[b, c], out[b, c + 1], out[b, c + 2], out[b, c + 3] = rel[0, 3], rel[1, 3], rel[0, 0], rel[1, 0]
            c += 4
        else:
            for i in range(3):
                out[b, c + i] = rel[i, 3]
                out[b, c + 3 + i] = rel[i, 0]
                out[b, c + 6 + i] = rel[i, 1]
            c += 9
        for j in range(dof):
            out[b, c + j] = s[n_root + j]
        c += dof
        if link_pos or world_pos:
            _fk_one(0, o[b:b + 1], base, z_fixed, n_root, parents, origins, coms, masses, links, com)
        if link_pos:
            for l in range(1, nl):
                p = links[0, l]
                for i in range(3):
                    out[b, c] = (inv[i, 0] * p[0, 3] + inv[i, 1] * p[1, 3] + inv[i, 2] * p[2, 3]) + inv[i, 3]
                    c += 1
        if world_pos:
            for l in range(nl):
                for i in range(3):
                    out[b, c] = links[0, l, i, 3]
                    c += 1


class FastFeatures:
    """``ff(tool_values, obj_states) -> (B, F) float32``: :class:`~.features.FeatureMap`'s features
    (same checks, same columns) from :func:`features_kernel`."""

    def __init__(self, fm):
        self.fm = fm
        ts = fm.spec.tool_space
        r = ts.nominal[:3, :3]
        self.comp0 = np.array([*ts.nominal[:3, 3], np.arctan2(r[2, 1], r[2, 2]), -np.arcsin(np.clip(r[2, 0], -1, 1)),
                               np.arctan2(r[1, 0], r[0, 0])], float)
        self.var_code = np.array([_VAR_CODE[v.name] for v in ts.variables], np.int64)
        self.work = np.ascontiguousarray(fm.work_local, float)
        sp = fm.space
        self.args = (_BASE_CODE[sp.base], float(sp.z_fixed or 0.0), sp.n_root, sp.dof, fm.link_positions,
                     fm.world_positions, sp._parents, np.ascontiguousarray(sp._origins, float), sp._coms, sp._masses)
        self.width = fm.width

    def __call__(self, tool_values: np.ndarray, obj_states: np.ndarray) -> np.ndarray:
        t, o = self.fm.check(tool_values, obj_states)
        if not t.shape[1]:
            t = np.zeros((1, 0))
        out = np.empty((len(o), self.width), np.float32)
        features_kernel(np.ascontiguousarray(t), np.ascontiguousarray(o), self.comp0, self.var_code, self.work,
                        *self.args, out)
        return out


assert _cspace  # the C-space module sets numba's cache directory before anything here compiles
