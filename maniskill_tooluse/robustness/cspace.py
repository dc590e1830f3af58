"""The object's configuration space: state vectors, their poses, metric, interpolation and sampling.

State layouts (one row per configuration, world frame, metres and radians):

=======  ====================================  =========================================
base     root part                              rotation
=======  ====================================  =========================================
``r3``   x, y, z                                fixed (identity)
``se2``  x, y, yaw                              yaw about z; z fixed to ``z_fixed``
``se3``  x, y, z, qw, qx, qy, qz                unit quaternion (wxyz)
=======  ====================================  =========================================

followed by the object's joint angles. The metric embeds a state into Euclidean coordinates whose
distances approximate how far the object's points move (metres): rotations are scaled by the
object's radius, each joint by the reach of the links it moves. Edge resolutions are therefore
physical displacements.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..geometry.pieces import Body
from ..geometry.transforms import make_pose, matrix_to_quat, quat_to_matrix, slerp
from .collision import numba_checker as _collision  # noqa: F401  (sets numba's on-disk cache directory first)

BASES = ("r3", "se2", "se3")
_BASE_CODE = {"r3": 0, "se2": 1, "se3": 2}
#: Batches smaller than this run FK on the calling thread only (the thread pool's wake-up costs more).
_FK_SERIAL_BELOW = 1 << 62  # parallel FK measured slower than serial (2 shared cores)


@njit(cache=True, inline="always")
def _fk_one(b, states, base, z_fixed, n_root, parents, origins, coms, masses, poses, com):
    """Link poses and centre of mass of sample b (see :meth:`ObjectCSpace.link_poses_com`)."""
    s = states[b]
    t = poses[b, 0]
    for i in range(4):
        for j in range(4):
            t[i, j] = 0.0
    t[3, 3] = 1.0
    if base == 0:
        t[0, 0] = 1.0
        t[1, 1] = 1.0
        t[2, 2] = 1.0
        t[0, 3], t[1, 3], t[2, 3] = s[0], s[1], s[2]
    elif base == 1:
        c, sn = np.cos(s[2]), np.sin(s[2])
        t[0, 0], t[0, 1], t[1, 0], t[1, 1], t[2, 2] = c, -sn, sn, c, 1.0
        t[0, 3], t[1, 3], t[2, 3] = s[0], s[1], z_fixed
    else:
        w, x, y, z = s[3], s[4], s[5], s[6]
        nq = np.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / nq, x / nq, y / nq, z / nq
        t[0, 0] = 1 - 2 * (y * y + z * z)
        t[0, 1] = 2 * (x * y - w * z)
        t[0, 2] = 2 * (x * z + w * y)
        t[1, 0] = 2 * (x * y + w * z)
        t[1, 1] = 1 - 2 * (x * x + z * z)
        t[1, 2] = 2 * (y * z - w * x)
        t[2, 0] = 2 * (x * z - w * y)
        t[2, 1] = 2 * (y * z + w * x)
        t[2, 2] = 1 - 2 * (x * x + y * y)
        t[0, 3], t[1, 3], t[2, 3] = s[0], s[1], s[2]
    nl = parents.shape[0]
    for l in range(1, nl):
        p = poses[b, parents[l]]
        o = origins[l]
        # m = parent @ origin, then m @ rot_x(q): columns 1, 2 mix by the joint angle.
        m = poses[b, l]
        for i in range(3):
            for j in range(4):
                m[i, j] = p[i, 0] * o[0, j] + p[i, 1] * o[1, j] + p[i, 2] * o[2, j] + (p[i, 3] if j == 3 else 0.0)
        m[3, 0], m[3, 1], m[3, 2], m[3, 3] = 0.0, 0.0, 0.0, 1.0
        q = s[n_root + l - 1]
        c, sn = np.cos(q), np.sin(q)
        for i in range(3):
            a1, a2 = m[i, 1], m[i, 2]
            m[i, 1] = a1 * c + a2 * sn
            m[i, 2] = -a1 * sn + a2 * c
    mt = 0.0
    cx = cy = cz = 0.0
    for l in range(nl):
        m = poses[b, l]
        lc = coms[l]
        wl = masses[l]
        cx += wl * (m[0, 0] * lc[0] + m[0, 1] * lc[1] + m[0, 2] * lc[2] + m[0, 3])
        cy += wl * (m[1, 0] * lc[0] + m[1, 1] * lc[1] + m[1, 2] * lc[2] + m[1, 3])
        cz += wl * (m[2, 0] * lc[0] + m[2, 1] * lc[1] + m[2, 2] * lc[2] + m[2, 3])
        mt += wl
    com[b, 0], com[b, 1], com[b, 2] = cx / mt, cy / mt, cz / mt


@njit(cache=True)
def _interp_kernel(a, b, t, base, n_root, out):
    """out[i] = the state at fraction t[i] from a[i] to b[i] (see ObjectCSpace.interpolate)."""
    dim = a.shape[1]
    for i in range(a.shape[0]):
        ti = t[i]
        for k in range(dim):
            out[i, k] = a[i, k] + (b[i, k] - a[i, k]) * ti
        if base == 1:
            d = (b[i, 2] - a[i, 2] + np.pi) % (2 * np.pi) - np.pi
            out[i, 2] = a[i, 2] + d * ti
        elif base == 2:
            dot = a[i, 3] * b[i, 3] + a[i, 4] * b[i, 4] + a[i, 5] * b[i, 5] + a[i, 6] * b[i, 6]
            sign = 1.0
            if dot < 0.0:
                sign = -1.0
                dot = -dot
            if dot > 1.0:
                dot = 1.0
            theta = np.arccos(dot)
            sn = np.sin(theta)
            if sn < 1e-6:
                w0, w1 = 1.0 - ti, ti
            else:
                w0, w1 = np.sin((1.0 - ti) * theta) / sn, np.sin(ti * theta) / sn
            w1 *= sign
            nq = 0.0
            for k in range(3, 7):
                q = w0 * a[i, k] + w1 * b[i, k]
                out[i, k] = q
                nq += q * q
            nq = np.sqrt(nq)
            for k in range(3, 7):
                out[i, k] /= nq


@njit(cache=True, parallel=True)
def _fk_parallel(states, base, z_fixed, n_root, parents, origins, coms, masses, poses, com):
    for b in prange(states.shape[0]):
        _fk_one(b, states, base, z_fixed, n_root, parents, origins, coms, masses, poses, com)


@njit(cache=True)
def _fk_serial(states, base, z_fixed, n_root, parents, origins, coms, masses, poses, com):
    for b in range(states.shape[0]):
        _fk_one(b, states, base, z_fixed, n_root, parents, origins, coms, masses, poses, com)


def random_quaternions(n: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotations (n, 4) wxyz (Shoemake's method)."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    q = np.stack([b * np.cos(2 * np.pi * u3), a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2), b * np.sin(2 * np.pi * u3)], 1)
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


@dataclass
class Box:
    """Axis-aligned sampling bounds for the root position (metres): low (3,), high (3,)."""

    low: np.ndarray
    high: np.ndarray


class ObjectCSpace:
    """C-space of one object (a :class:`Body`) with a given root parameterization."""

    def __init__(self, body: Body, base: str, z_fixed: float | None = None, joint_bounds=None):
        if base not in BASES:
            raise ValueError(f"C-space base {base!r} unknown; allowed: {', '.join(BASES)}")
        if base == "se2" and z_fixed is None:
            raise ValueError("an se2 C-space needs z_fixed (the object's world height)")
        self.body, self.base, self.z_fixed = body, base, z_fixed
        self.n_root = {"r3": 3, "se2": 3, "se3": 7}[base]
        self.dof = body.dof
        self.dim = self.n_root + self.dof
        self.joint_bounds = np.asarray(joint_bounds if joint_bounds is not None else body.joint_limits, float).reshape(-1, 2)
        # Object radius: how far any point is from the root origin at rest (rotation lever arm).
        rest = body.fk(np.eye(4))[0]
        world_pts, world_r = [], []
        for li, piece in body.pieces:
            world_pts.append(rest[li, :3, :3] @ piece.core_points.T + rest[li, :3, 3:4])
            world_r.append(np.full(len(piece.core_points), piece.core_radius))
        world_pts = np.concatenate(world_pts, axis=1).T
        world_r = np.concatenate(world_r)
        self.radius = float((np.linalg.norm(world_pts, axis=1) + world_r).max())
        # Joint lever: the farthest point moved by each joint (its subtree), from the joint axis origin.
        levers = []
        for j in range(1, len(body.links)):
            sub = self._subtree(j)
            mask = np.concatenate([np.full(len(p.core_points), li in sub) for li, p in body.pieces])
            origin = rest[j, :3, 3]
            levers.append(float((np.linalg.norm(world_pts[mask] - origin, axis=1) + world_r[mask]).max()))
        self.joint_lever = np.asarray(levers, float)
        # Bounds that hold in every joint configuration (the triangle inequality along the chain):
        # how far a point can be from the root origin, and from each joint's origin in its subtree.
        ext = np.zeros(len(body.links))
        for li, piece in body.pieces:
            ext[li] = max(ext[li], float(np.linalg.norm(piece.core_points, axis=1).max()) + piece.core_radius)
        chain = np.zeros(len(body.links))
        for j in range(1, len(body.links)):
            chain[j] = chain[body.links[j].parent] + float(np.linalg.norm(body.links[j].joint.origin[:3, 3]))
        self.reach = float((chain + ext).max())
        self.joint_reach = np.array([max(chain[l] - chain[j] + ext[l] for l in self._subtree(j))
                                     for j in range(1, len(body.links))], float)
        # Packed kinematics for the compiled FK (link_poses_com).
        self._parents = np.array([-1] + [link.parent for link in body.links[1:]], dtype=np.int64)
        self._origins = np.stack([np.eye(4)] + [link.joint.origin for link in body.links[1:]])
        self._coms = np.ascontiguousarray(body.link_coms, dtype=float)
        self._masses = np.ascontiguousarray(body.link_masses, dtype=float)

    def _subtree(self, j: int) -> set[int]:
        out = {j}
        for i, link in enumerate(self.body.links):
            if link.parent is not None and link.parent in out:
                out.add(i)
        return out

    # --- states <-> poses -------------------------------------------------------------------
    def root_poses(self, states: np.ndarray) -> np.ndarray:
        s = np.atleast_2d(states)
        if self.base == "r3":
            return make_pose(s[:, :3])
        if self.base == "se2":
            yaw = s[:, 2]
            q = np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], 1)
            p = np.stack([s[:, 0], s[:, 1], np.full(len(s), self.z_fixed)], 1)
            return make_pose(p, q)
        return make_pose(s[:, :3], s[:, 3:7])

    def joints(self, states: np.ndarray) -> np.ndarray:
        return np.atleast_2d(states)[:, self.n_root:]

    def link_poses(self, states: np.ndarray) -> np.ndarray:
        """World poses (B, L, 4, 4) of the object's links (same as ``body.fk`` of the root poses and
        joints, compiled)."""
        return self.link_poses_com(states)[0]

    def link_poses_com(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World poses (B, L, 4, 4) of the links and the whole object's centre of mass (B, 3), in one
        compiled pass (the cost field needs both for every configuration it evaluates)."""
        s = np.ascontiguousarray(np.atleast_2d(states), dtype=float)
        n, nl = len(s), len(self.body.links)
        poses = np.empty((n, nl, 4, 4))
        com = np.empty((n, 3))
        kernel = _fk_serial if n < _FK_SERIAL_BELOW else _fk_parallel
        kernel(s, _BASE_CODE[self.base], float(self.z_fixed or 0.0), self.n_root, self._parents, self._origins,
               self._coms, self._masses, poses, com)
        return poses, com

    def from_pose(self, root_pose: np.ndarray, joints=None) -> np.ndarray:
        """State vector from a root pose (4, 4) and joint angles."""
        t = np.asarray(root_pose, float)
        if self.base == "r3":
            root = t[:3, 3]
        elif self.base == "se2":
            root = np.array([t[0, 3], t[1, 3], np.arctan2(t[1, 0], t[0, 0])])
        else:
            root = np.concatenate([t[:3, 3], matrix_to_quat(t[:3, :3])])
        j = np.zeros(self.dof) if joints is None else np.asarray(joints, float).reshape(self.dof)
        return np.concatenate([root, j])

    # --- metric -----------------------------------------------------------------------------
    def embed(self, states: np.ndarray) -> np.ndarray:
        """Euclidean features whose distances approximate point displacements (metres)."""
        s = np.atleast_2d(states)
        parts = [s[:, :3] if self.base != "se2" else s[:, :2]]
        if self.base == "se2":
            parts.append(self.radius * np.stack([np.cos(s[:, 2]), np.sin(s[:, 2])], 1))
        elif self.base == "se3":
            # A rotation matrix scaled by r/sqrt(2): Frobenius distance ~ r * angle for small angles.
            parts.append(quat_to_matrix(s[:, 3:7]).reshape(len(s), 9) * (self.radius / np.sqrt(2)))
        if self.dof:
            parts.append(s[:, self.n_root:] * self.joint_lever)
        return np.concatenate(parts, axis=1)

    def displacement_bound(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(B,) upper bound (metres) on how far any point of the object moves along the interpolated
        edge a -> b: |Δp| + reach·(rotation angle) + Σ_j joint_reach_j·|Δα_j|, where ``reach`` and
        ``joint_reach`` bound a point's distance from the root and from each joint in every joint
        configuration (chain lengths plus piece extents). Interpolation is at
        constant rate in every part (linear, slerp), so the displacement between fractions t and t'
        is at most this bound times |t - t'| — the basis of certifying a stretch of an edge free from
        one configuration's clearance. It is never below :meth:`distance`."""
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        if self.base == "se2":
            dyaw = np.abs((b[:, 2] - a[:, 2] + np.pi) % (2 * np.pi) - np.pi)
            d = np.linalg.norm(b[:, :2] - a[:, :2], axis=1) + self.reach * dyaw
        else:
            d = np.linalg.norm(b[:, :3] - a[:, :3], axis=1)
            if self.base == "se3":
                dot = np.abs(np.einsum("ij,ij->i", a[:, 3:7], b[:, 3:7])).clip(0.0, 1.0)
                d = d + self.reach * 2 * np.arccos(dot)
        if self.dof:
            d = d + np.abs(b[:, self.n_root:] - a[:, self.n_root:]) @ self.joint_reach
        return d

    def distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.linalg.norm(self.embed(a) - self.embed(b), axis=1)

    def interpolate(self, a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
        """States at fractions t (B,) along the geodesic from a (B, dim) to b (B, dim): linear in
        positions and joints, the shorter way round in yaw (se2), slerp of the quaternion (se3)."""
        a = np.ascontiguousarray(np.atleast_2d(a), dtype=float)
        b = np.ascontiguousarray(np.atleast_2d(b), dtype=float)
        t = np.ascontiguousarray(np.broadcast_to(np.asarray(t, float).reshape(-1), (len(a),)))
        out = np.empty_like(a)
        _interp_kernel(a, b, t, _BASE_CODE[self.base], self.n_root, out)
        return out

    def _interpolate_numpy(self, a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Reference implementation of :meth:`interpolate` (tests)."""
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        t = np.asarray(t, float).reshape(-1)
        out = a + (b - a) * t[:, None]
        if self.base == "se2":
            d = (b[:, 2] - a[:, 2] + np.pi) % (2 * np.pi) - np.pi
            out[:, 2] = a[:, 2] + d * t
        elif self.base == "se3":
            out[:, 3:7] = slerp(a[:, 3:7], b[:, 3:7], t)
        return out

    # --- sampling ---------------------------------------------------------------------------
    def sample_uniform(self, n: int, box: Box, rng: np.random.Generator) -> np.ndarray:
        """Uniform states: root position in ``box``, uniform rotation, joints within bounds."""
        s = np.empty((n, self.dim))
        if self.base == "se2":
            s[:, :2] = rng.uniform(box.low[:2], box.high[:2], (n, 2))
            s[:, 2] = rng.uniform(-np.pi, np.pi, n)
        else:
            s[:, :3] = rng.uniform(box.low, box.high, (n, 3))
            if self.base == "se3":
                s[:, 3:7] = random_quaternions(n, rng)
        if self.dof:
            lo, hi = self.joint_bounds[:, 0], self.joint_bounds[:, 1]
            s[:, self.n_root:] = rng.uniform(lo, hi, (n, self.dof))
        return s

    def sample_near(self, centres: np.ndarray, scale: float | np.ndarray, rng: np.random.Generator,
                    angular_boost: float = 1.0) -> np.ndarray:
        """One Gaussian perturbation of each centre (B, dim) with displacement scale(s) in metres.

        Rotations and joints move by ``angular_boost`` times the angle that displaces the object's
        farthest point by the scale: the metric's lever arms are worst cases, and the parts that meet
        the tool are often much nearer the root (e.g. a finger ring on a hook), so unboosted steps
        explore orientations far more slowly than positions."""
        c = np.atleast_2d(centres)
        n = len(c)
        sc = np.broadcast_to(np.asarray(scale, float), (n,))
        s = c.copy()
        if self.base == "se2":
            s[:, :2] += rng.normal(size=(n, 2)) * sc[:, None]
            s[:, 2] = (s[:, 2] + rng.normal(size=n) * angular_boost * sc / self.radius + np.pi) % (2 * np.pi) - np.pi
        else:
            s[:, :3] += rng.normal(size=(n, 3)) * sc[:, None]
            if self.base == "se3":
                # Small random rotation vector of angle ~ scale / radius, composed on the left.
                rv = rng.normal(size=(n, 3)) * (angular_boost * sc / self.radius)[:, None]
                ang = np.linalg.norm(rv, axis=1)
                axis = rv / np.maximum(ang, 1e-12)[:, None]
                dq = np.concatenate([np.cos(ang / 2)[:, None], axis * np.sin(ang / 2)[:, None]], 1)
                s[:, 3:7] = _quat_mul(dq, c[:, 3:7])
        if self.dof:
            s[:, self.n_root:] += rng.normal(size=(n, self.dof)) * (angular_boost * sc[:, None] / np.maximum(self.joint_lever, 1e-3))
            s[:, self.n_root:] = np.clip(s[:, self.n_root:], self.joint_bounds[:, 0], self.joint_bounds[:, 1])
        return s

    def in_box(self, states: np.ndarray, box: Box) -> np.ndarray:
        s = np.atleast_2d(states)
        k = 2 if self.base == "se2" else 3
        return np.all((s[:, :k] >= box.low[:k]) & (s[:, :k] <= box.high[:k]), axis=1)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    q = np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], 1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def states_from_poses(space, roots: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """C-space state vectors (..., dim) from root poses (..., 4, 4) and joints (..., dof)."""
    shape = roots.shape[:-2]
    r = roots.reshape(-1, 4, 4)
    if space.base == "se2":
        root = np.stack([r[:, 0, 3], r[:, 1, 3], np.arctan2(r[:, 1, 0], r[:, 0, 0])], 1)
    elif space.base == "r3":
        root = r[:, :3, 3]
    else:
        root = np.concatenate([r[:, :3, 3], matrix_to_quat(r[:, :3, :3])], 1)
    if space.dof:
        root = np.concatenate([root, joints.reshape(-1, space.dof)], 1)
    return root.reshape(shape + (root.shape[-1],))
