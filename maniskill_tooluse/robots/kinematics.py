"""A robot's kinematics for inverse kinematics of one link, built from its description
(:mod:`.description`): SAPIEN's Pinocchio model (``create_pinocchio_model``) of the URDF loaded into a bare
PhysX scene (no render device, no ManiSkill env), and the same joint chain read from the articulation as
constant transforms (checked against Pinocchio's forward kinematics in the tests).

Inverse kinematics comes in two forms:

* :meth:`ArmKinematics.ik_batch`: a damped least-squares (Levenberg–Marquardt) solver, compiled with
  numba, over a whole batch of targets × seeds in one call, respecting the joint limits inside every
  iteration (joints at a limit that the step would push further are frozen). Its residual is the local
  least-squares miss ``‖Δp‖² + (0.1 m/rad · ‖Δθ‖)²``, so the violation it gives varies smoothly with
  the target — what CMA-ES needs from a penalty. The reach checker (``tasks/reach.py``) uses it.
* :meth:`ArmKinematics.ik_one`: Pinocchio's CLIK (``compute_inverse_kinematics``) for one target from one
  seed, clipped to the limits. Fast when warm-started from a nearby solution.

Every solution is judged by forward kinematics of the clipped joints, never by a solver's own flag.
The simulator's agent, the reach checks, the planner's arm paths and the xArm backend all use this one
model, so they agree on where a joint vector puts the TCP.

Frames and units: poses 4x4 (metres) relative to the robot's root (its base link); joint angles are the
robot's *arm* joints (radians, the description's ``arm_joints`` order).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numba
import numpy as np
import sapien
from numba import njit

from ..geometry.transforms import invert
from .description import load_robot

# numba's on-disk kernel cache: ours unless the user chose one (as in robustness/collision/numba_checker.py). The first
# process on a machine compiles the IK kernel (≈ 5–15 s); later ones load it in well under a second.
if not numba.config.CACHE_DIR:
    numba.config.CACHE_DIR = os.environ.get(
        "NUMBA_CACHE_DIR", str(Path.home() / ".cache" / "maniskill_tooluse" / "numba"))

ORIENTATION_WEIGHT = 0.1
"""Metres per radian, in the IK cost and in the reach violation max(0, dp − tol_p) + 0.1 · max(0, dr − tol_r)
(the ratio of the two tolerances, so a miss at either tolerance weighs the same)."""


def violation(dp, dr, tolerance):
    """Continuous reach violation (m): max(0, dp − tol_p) + 0.1 · max(0, dr − tol_r); 0 iff reached."""
    tp, tr = tolerance
    return np.maximum(0.0, np.asarray(dp) - tp) + ORIENTATION_WEIGHT * np.maximum(0.0, np.asarray(dr) - tr)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) between rotation matrices a and b (..., 3, 3)."""
    c = (np.einsum("...ji,...ji->...", a, b) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    # one pair, without einsum's overhead (the executor calls this every step)
    c = (float(np.dot(a.reshape(-1), b.reshape(-1))) - 1.0) / 2.0
    return float(np.arccos(min(1.0, max(-1.0, c))))


def _pose(p) -> np.ndarray:
    return np.asarray(p.to_transformation_matrix(), dtype=float)


@dataclass
class ArmKinematics:
    """A robot's kinematics for IK of one link (see the module docstring). Build with
    :func:`arm_kinematics`, which caches one per robot uid. All poses are in the robot's root frame."""

    uid: str
    link_name: str
    joint_names: list[str]
    """Active joints of the model (its qpos order)."""
    arm_names: list[str]
    """The arm joints, in the agent's order: the order of every ``q`` here."""
    arm_index: np.ndarray
    """Position of each arm joint in the model's qpos."""
    lower: np.ndarray
    upper: np.ndarray
    """Arm joint limits (rad)."""
    max_velocity: np.ndarray
    """Arm joint speed limits (rad/s, from the URDF)."""
    rest_qpos: np.ndarray
    """Full model qpos of the rest keyframe (fingers included)."""
    seeds: np.ndarray
    """(S, n) extra IK seeds (the description's ``ik_seeds``)."""
    model: object = field(repr=False)
    link_index: int = 0
    mask: np.ndarray = field(default=None, repr=False)
    chain_first: np.ndarray = field(default=None, repr=False)
    """Root → joint frame of arm joint 1 (4x4)."""
    chain_steps: np.ndarray = field(default=None, repr=False)
    """(n, 4, 4): from arm joint k's rotated frame to joint k+1's frame (the last: to the IK link)."""
    center: np.ndarray = field(default=None)
    radius: float = np.inf
    """A sphere (root frame, metres) holding every reachable position of the IK link."""
    _keep: object = field(default=None, repr=False)

    @property
    def n(self) -> int:
        return len(self.arm_names)

    @property
    def rest(self) -> np.ndarray:
        return self.rest_qpos[self.arm_index].copy()

    def full_qpos(self, q: np.ndarray) -> np.ndarray:
        out = self.rest_qpos.copy()
        out[self.arm_index] = q
        return out

    # --- forward kinematics -------------------------------------------------------------------
    def fk(self, q: np.ndarray) -> np.ndarray:
        """Pose (4x4) of the IK link for arm joints ``q`` (rad), by Pinocchio."""
        self.model.compute_forward_kinematics(self.full_qpos(np.asarray(q, dtype=float)))
        return _pose(self.model.get_link_pose(self.link_index))

    def fk_batch(self, q: np.ndarray, jacobian: bool = False):
        """Poses (N, 4, 4) of the IK link for arm joints ``q`` (N, n), from the numpy joint chain;
        with ``jacobian`` also the geometric Jacobian (N, 6, n) (rows: linear, angular; root frame)."""
        q = np.asarray(q, dtype=float)
        nb = len(q)
        t = np.broadcast_to(self.chain_first, (nb, 4, 4))
        axes, origins = [], []
        rx = np.zeros((nb, 4, 4))
        rx[:, 0, 0] = rx[:, 3, 3] = 1.0
        for k in range(self.n):
            # SAPIEN revolute joints turn about the joint frame's local x axis
            if jacobian:
                axes.append(t[:, :3, 0])
                origins.append(t[:, :3, 3])
            c, s = np.cos(q[:, k]), np.sin(q[:, k])
            rx[:, 1, 1] = c
            rx[:, 1, 2] = -s
            rx[:, 2, 1] = s
            rx[:, 2, 2] = c
            t = t @ rx @ self.chain_steps[k]
        if not jacobian:
            return t
        a = np.stack(axes, axis=2)  # (N, 3, n)
        o = np.stack(origins, axis=2)
        jp = np.cross(a, t[:, :3, 3][:, :, None] - o, axis=1)
        return t, np.concatenate([jp, a], axis=1)

    # --- inverse kinematics -------------------------------------------------------------------
    def ik_one(self, target: np.ndarray, seed: np.ndarray, tip: np.ndarray | None = None,
               max_iterations: int = 50) -> tuple[np.ndarray, float, float]:
        """Pinocchio CLIK placing the frame ``link · tip`` (``tip`` 4x4 in the IK link's frame, default
        identity) at ``target`` (4x4) from arm joints ``seed``: (q clipped to the limits, position error
        m, orientation error rad of that frame for the clipped q, by forward kinematics)."""
        link_target = target if tip is None else target @ invert(tip)
        q, _, _ = self.model.compute_inverse_kinematics(
            self.link_index, sapien.Pose(np.asarray(link_target, dtype=np.float32)),
            initial_qpos=self.full_qpos(seed), active_qmask=self.mask, max_iterations=int(max_iterations),
            dt=1.0, damp=1e-3)
        q = np.clip(np.asarray(q, dtype=float)[self.arm_index], self.lower, self.upper)
        got = self.fk(q) if tip is None else self.fk(q) @ tip
        return q, float(np.linalg.norm(got[:3, 3] - target[:3, 3])), _angle(got[:3, :3], target[:3, :3])

    def ik_batch(self, targets: np.ndarray, seeds: np.ndarray, tips: np.ndarray | None = None,
                 iterations: int = 40, prox: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Limit-respecting Levenberg–Marquardt IK placing the frames ``link · tips[i]`` (``tips`` (N, 4,
        4) in the IK link's frame, default identity) at targets (N, 4, 4), from seeds (N, n): returns
        (q (N, n), position error (N,) m, orientation error (N,) rad) of those frames, by forward
        kinematics.

        Cost ``‖Δp‖² + (0.1 m/rad · ‖Δθ‖)²``; joints at a limit that a step would push further are
        frozen for that step. A problem stops once its error is below 0.1 mm (and 1 mrad) or once its
        cost has stopped falling (three steps gaining < 0.1 %): a miss's residual is then the local
        least-squares distance, which is what the violation measures.

        ``prox`` (m²/rad²) adds ``prox · ‖q − seed‖²`` to the cost: along a path, warm-started from the
        previous sample, it keeps a redundant arm (the xArm7) from drifting through its null space, where
        the pose error is flat and an unregularized solver wanders (joint speeds far above the limits)."""
        # fresh writeable C arrays: numba compiles (and caches) one kernel per array type, and a
        # read-only broadcast view would be another type
        targets = np.array(targets, dtype=float, order="C")
        seeds = np.array(seeds, dtype=float, order="C")
        tips = np.array(np.broadcast_to(np.eye(4), targets.shape) if tips is None else tips, dtype=float, order="C")
        if (targets.ndim != 3 or targets.shape[1:] != (4, 4) or seeds.shape != (len(targets), self.n)
                or tips.shape != targets.shape):
            raise ValueError(f"ik_batch: targets and tips (N, 4, 4), seeds (N, {self.n}); got {targets.shape}, "
                             f"{tips.shape} and {seeds.shape}")
        return _lm_batch(self.chain_first, self.chain_steps, tips, self.lower, self.upper, targets, seeds,
                         int(iterations), ORIENTATION_WEIGHT, float(prox))

    def seeds_for(self, targets: np.ndarray) -> np.ndarray:
        """IK seeds (N, S, n) for targets (N, 4, 4): the rest pose and the extra seeds, each with joint 1
        turned toward the target (clipped to its limits), then the plain rest pose."""
        az = np.arctan2(targets[:, 1, 3], targets[:, 0, 3])
        base = np.vstack([self.rest[None], self.seeds])
        out = np.repeat(base[None], len(targets), axis=0)
        out[:, :, 0] = np.clip(az, self.lower[0], self.upper[0])[:, None]
        return np.concatenate([out, np.repeat(self.rest[None, None], len(targets), axis=0)], axis=1)

    def out_of_reach(self, positions: np.ndarray) -> np.ndarray:
        """True where a position (N, 3) is beyond every reachable position (a sure miss)."""
        return np.linalg.norm(np.asarray(positions) - self.center, axis=-1) > self.radius

    def solve(self, targets: np.ndarray, grasps: np.ndarray, tips: np.ndarray, tolerance, iterations: int,
              seeds: np.ndarray | None = None):
        """Best IK over seeds and grasps for root-frame poses (B, 4, 4) of a commanded frame held by the IK
        link with ``grasps`` (G, 4, 4; IK link = commanded frame · grasp) and ``tips`` = grasps⁻¹; a pose
        counts as reached within ``tolerance`` (m, rad). Returns ``(q (B, n), violation (B,), position
        error (B,) m, orientation error (B,) rad, grasp index (B,) into grasps, how often Pinocchio's CLIK
        improved on the batched solver)``.

        Round 1 solves every pose for every grasp from the rest pose turned toward it (and ``seeds`` (B, n),
        if given, tried first) in one :meth:`ik_batch`; round 2 retries the poses still missed from the
        other seeds; poses missed after that get Pinocchio's CLIK (:meth:`ik_one`) from their best solution
        as a second opinion. Poses beyond the arm's reach sphere skip rounds 2 and 3 (nothing can reach
        them; the round-1 residual grades the miss)."""
        b, g = len(targets), len(grasps)
        links = np.einsum("bij,gjk->bgik", targets, grasps)  # IK link targets (B, G, 4, 4)
        helped = 0
        seed_sets = self.seeds_for(links[:, 0])  # (B, S, n); [0] = rest turned toward the target
        first = seed_sets[:, :1]
        if seeds is not None:
            first = np.concatenate([np.asarray(seeds, dtype=float).reshape(b, 1, -1), first], axis=1)
        q = np.zeros((b, self.n))
        v = np.full(b, np.inf)
        dp = np.full(b, np.inf)
        dr = np.full(b, np.inf)
        best_g = np.zeros(b, dtype=int)  # index into grasps

        def run(idx, sset):
            # every (pose, grasp, seed) problem of the poses idx at once; keep each pose's best
            s = sset.shape[1]
            n_p = len(idx) * g * s
            t_all = np.broadcast_to(targets[idx][:, None, None], (len(idx), g, s, 4, 4)).reshape(n_p, 4, 4)
            tip_all = np.broadcast_to(tips[None, :, None], (len(idx), g, s, 4, 4)).reshape(n_p, 4, 4)
            s_all = np.broadcast_to(sset[:, None], (len(idx), g, s, self.n)).reshape(n_p, self.n)
            qq, pp, rr = self.ik_batch(t_all, s_all, tip_all, iterations)
            vv = violation(pp, rr, tolerance)
            key = (vv + 1e-6 * (pp + ORIENTATION_WEIGHT * rr)).reshape(len(idx), g * s)
            pick = np.argmin(key, axis=1)
            flat = np.arange(len(idx)) * g * s + pick
            better = vv[flat] < v[idx]
            i = idx[better]
            q[i], v[i], dp[i], dr[i], best_g[i] = (qq[flat][better], vv[flat][better], pp[flat][better],
                                                   rr[flat][better], (pick // s)[better])

        run(np.arange(b), first)
        far = self.out_of_reach(links[:, :, :3, 3]).all(axis=1)
        retry = np.flatnonzero((v > 0) & ~far)
        if len(retry):
            run(retry, seed_sets[retry, 1:])
        for i in np.flatnonzero((v > 0) & ~far):
            qi, dpi, dri = self.ik_one(targets[i], q[i], tips[best_g[i]])
            vi = float(violation(dpi, dri, tolerance))
            if vi < v[i]:
                q[i], v[i], dp[i], dr[i] = qi, vi, dpi, dri
                helped += 1
        return q, v, dp, dr, best_g, helped


# ------------------------------------------------------------------------------------------------
# Batched LM kernel (numba): one problem at a time, chain = first · Π_k Rx(q_k) · steps[k]
# ------------------------------------------------------------------------------------------------
@njit(cache=True)
def _fk_jac(first, steps, tip, q, t, jac):
    """Pose t (4, 4) of the frame link · tip and its geometric Jacobian jac (6, n) (rows: linear,
    angular) at joints q."""
    n = len(q)
    t[:, :] = first
    tmp = np.empty((4, 4))
    for k in range(n):
        jac[3, k] = t[0, 0]
        jac[4, k] = t[1, 0]
        jac[5, k] = t[2, 0]
        jac[0, k] = t[0, 3]  # joint origin for now; turned into the linear part below
        jac[1, k] = t[1, 3]
        jac[2, k] = t[2, 3]
        c = np.cos(q[k])
        s = np.sin(q[k])
        for i in range(4):
            y = t[i, 1]
            z = t[i, 2]
            t[i, 1] = c * y + s * z
            t[i, 2] = -s * y + c * z
        for i in range(4):
            for j in range(4):
                tmp[i, j] = (t[i, 0] * steps[k, 0, j] + t[i, 1] * steps[k, 1, j] + t[i, 2] * steps[k, 2, j]
                             + t[i, 3] * steps[k, 3, j])
        t[:, :] = tmp
    for i in range(4):
        for j in range(4):
            tmp[i, j] = t[i, 0] * tip[0, j] + t[i, 1] * tip[1, j] + t[i, 2] * tip[2, j] + t[i, 3] * tip[3, j]
    t[:, :] = tmp
    for k in range(n):
        rx = t[0, 3] - jac[0, k]
        ry = t[1, 3] - jac[1, k]
        rz = t[2, 3] - jac[2, k]
        ax, ay, az = jac[3, k], jac[4, k], jac[5, k]
        jac[0, k] = ay * rz - az * ry
        jac[1, k] = az * rx - ax * rz
        jac[2, k] = ax * ry - ay * rx


@njit(cache=True)
def _residual(target, t, w, e):
    """Weighted error e (6,) = [p_target − p, w · rotvec(R_target Rᵀ)]; returns its squared norm."""
    r = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            r[i, j] = target[i, 0] * t[j, 0] + target[i, 1] * t[j, 1] + target[i, 2] * t[j, 2]
    vx = 0.5 * (r[2, 1] - r[1, 2])
    vy = 0.5 * (r[0, 2] - r[2, 0])
    vz = 0.5 * (r[1, 0] - r[0, 1])
    sn = np.sqrt(vx * vx + vy * vy + vz * vz)
    cs = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    th = np.arctan2(sn, cs)
    if th > np.pi - 1e-3:
        # near 180°: the axis from the largest column of R + I
        best = -1.0
        for j in range(3):
            a0, a1, a2 = r[0, j], r[1, j], r[2, j]
            if j == 0:
                a0 += 1.0
            elif j == 1:
                a1 += 1.0
            else:
                a2 += 1.0
            nn = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            if nn > best:
                best = nn
                vx, vy, vz = a0 / nn * th, a1 / nn * th, a2 / nn * th
    elif sn > 1e-12:
        vx, vy, vz = vx * th / sn, vy * th / sn, vz * th / sn
    e[0] = target[0, 3] - t[0, 3]
    e[1] = target[1, 3] - t[1, 3]
    e[2] = target[2, 3] - t[2, 3]
    e[3] = w * vx
    e[4] = w * vy
    e[5] = w * vz
    return e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + e[3] * e[3] + e[4] * e[4] + e[5] * e[5]


@njit(cache=True)
def _solve_spd(h, g, out):
    """out = h⁻¹ g for a symmetric positive definite h (n, n) by Cholesky (h is overwritten)."""
    n = len(g)
    for j in range(n):
        d = h[j, j]
        for k in range(j):
            d -= h[j, k] * h[j, k]
        d = np.sqrt(max(d, 1e-300))
        h[j, j] = d
        for i in range(j + 1, n):
            x = h[i, j]
            for k in range(j):
                x -= h[i, k] * h[j, k]
            h[i, j] = x / d
    for i in range(n):
        x = g[i]
        for k in range(i):
            x -= h[i, k] * out[k]
        out[i] = x / h[i, i]
    for i in range(n - 1, -1, -1):
        x = out[i]
        for k in range(i + 1, n):
            x -= h[k, i] * out[k]
        out[i] = x / h[i, i]


@njit(cache=True)
def _lm_batch(first, steps, tips, lower, upper, targets, seeds, iterations, w, prox):
    nb, n = seeds.shape
    q_out = np.empty((nb, n))
    dp_out = np.empty(nb)
    dr_out = np.empty(nb)
    t = np.empty((4, 4))
    jac = np.empty((6, n))
    t2 = np.empty((4, 4))
    jac2 = np.empty((6, n))
    e = np.empty(6)
    e2 = np.empty(6)
    h = np.empty((n, n))
    g = np.empty(n)
    dq = np.empty(n)
    q = np.empty(n)
    q2 = np.empty(n)
    frozen = np.zeros(n, dtype=np.bool_)
    done = 1e-8  # ‖Δp‖² + (w ‖Δθ‖)²: 0.1 mm and (w = 0.1) 1 mrad
    for b in range(nb):
        for k in range(n):
            q[k] = min(max(seeds[b, k], lower[k]), upper[k])
        tg = targets[b]
        _fk_jac(first, steps, tips[b], q, t, jac)
        cost = _residual(tg, t, w, e)
        for k in range(n):
            cost += prox * (q[k] - seeds[b, k]) ** 2
        lam = 1e-3
        stall = 0
        for it in range(iterations):
            if cost <= done or stall >= 3:
                break
            for k in range(n):
                frozen[k] = False
            for attempt in range(2):
                # weighted normal equations (Jacobian rows 3..5 carry the orientation weight)
                for i in range(n):
                    if frozen[i]:
                        g[i] = 0.0
                    else:
                        g[i] = (jac[0, i] * e[0] + jac[1, i] * e[1] + jac[2, i] * e[2]
                                + w * (jac[3, i] * e[3] + jac[4, i] * e[4] + jac[5, i] * e[5])
                                + prox * (seeds[b, i] - q[i]))
                    for j in range(n):
                        if frozen[i] or frozen[j]:
                            h[i, j] = 0.0
                        else:
                            h[i, j] = (jac[0, i] * jac[0, j] + jac[1, i] * jac[1, j] + jac[2, i] * jac[2, j]
                                       + w * w * (jac[3, i] * jac[3, j] + jac[4, i] * jac[4, j]
                                                  + jac[5, i] * jac[5, j]))
                    h[i, i] += (lam + prox) if not frozen[i] else 1.0
                _solve_spd(h, g, dq)
                # joints at a limit that the step pushes further out: freeze them and solve again
                again = False
                for k in range(n):
                    at_low = q[k] <= lower[k] + 1e-9 and dq[k] < 0.0
                    at_high = q[k] >= upper[k] - 1e-9 and dq[k] > 0.0
                    if not frozen[k] and (at_low or at_high):
                        frozen[k] = True
                        again = True
                if not again:
                    break
            for k in range(n):
                step = 0.0 if frozen[k] else dq[k]
                q2[k] = min(max(q[k] + step, lower[k]), upper[k])
            _fk_jac(first, steps, tips[b], q2, t2, jac2)
            c2 = _residual(tg, t2, w, e2)
            for k in range(n):
                c2 += prox * (q2[k] - seeds[b, k]) ** 2
            if c2 < cost:
                if cost - c2 < 1e-3 * cost + 1e-12:
                    stall += 1
                else:
                    stall = 0
                q[:] = q2
                t[:, :] = t2
                jac[:, :] = jac2
                e[:] = e2
                cost = c2
                lam = max(lam / 3.0, 1e-6)
            else:
                stall += 1
                lam = min(lam * 4.0, 1e3)
        q_out[b] = q
        dp_out[b] = np.sqrt((tg[0, 3] - t[0, 3]) ** 2 + (tg[1, 3] - t[1, 3]) ** 2 + (tg[2, 3] - t[2, 3]) ** 2)
        c = 0.0
        for i in range(3):
            for j in range(3):
                c += tg[i, j] * t[i, j]
        dr_out[b] = np.arccos(min(1.0, max(-1.0, 0.5 * (c - 1.0))))
    return q_out, dp_out, dr_out



def _bare_articulation(urdf: str):
    """The robot as a PhysX articulation in a scene of its own, without visuals or collisions (visuals
    would need a render device; kinematics need neither)."""
    import sapien.physx as physx

    scene = sapien.Scene([physx.PhysxCpuSystem()])
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    builder = loader.load_file_as_articulation_builder(urdf)
    for lb in builder.link_builders:
        lb.visual_records = []
        lb.collision_records = []
    return scene, builder.build(fix_root_link=True)


def _chain(robot, link_name: str, arm_names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The joint chain root → ``link_name`` as constant transforms between the arm joints' frames
    (a link's pose = parent link · pose_in_parent · Rx(q) · pose_in_child⁻¹; fixed joints: q = 0)."""
    by_child = {j.get_child_link().name: j for j in robot.get_joints()}
    path = []
    name = link_name
    while name in by_child and by_child[name].get_parent_link() is not None:
        j = by_child[name]
        path.append(j)
        name = j.get_parent_link().name
    path.reverse()
    moving = [j.name for j in path if j.type not in ("fixed",)]
    if moving != arm_names:
        raise RuntimeError(f"the chain to {link_name} moves joints {moving}, expected the arm joints {arm_names}")
    first = None
    steps = []
    t = np.eye(4)  # pending transform since the last arm joint's rotation
    for j in path:
        t = t @ _pose(j.get_pose_in_parent())
        if j.type != "fixed":
            if first is None:
                first = t
            else:
                steps.append(t)
            t = np.eye(4)
        t = t @ invert(_pose(j.get_pose_in_child()))
    steps.append(t)
    return first, np.stack(steps)



@lru_cache(maxsize=None)
def arm_kinematics(uid: str) -> ArmKinematics:
    """The cached :class:`ArmKinematics` of robot ``uid`` (a description in ``configs/robots/``)."""
    desc = load_robot(uid)
    urdf = desc.urdf_path()
    scene, robot = _bare_articulation(urdf)
    names = [j.name for j in robot.get_active_joints()]
    arm_names = list(desc.arm_joints)
    missing = [a for a in arm_names if a not in names]
    if missing:
        raise RuntimeError(f"{uid}: arm joints {missing} not among the URDF's active joints {names}")
    arm_index = np.array([names.index(a) for a in arm_names])
    lim = np.asarray(robot.get_qlimit(), dtype=float)
    rest_qpos = desc.home_qpos()
    if rest_qpos.shape != (robot.dof,):
        raise RuntimeError(f"{uid}: the home pose has {rest_qpos.shape} joints, the robot {robot.dof}")
    links = [lk.name for lk in robot.get_links()]
    link = desc.ik_link
    mask = np.zeros(robot.dof, dtype=np.int32)
    mask[arm_index] = 1
    first, steps = _chain(robot, link, arm_names)
    kin = ArmKinematics(
        uid=uid, link_name=link, joint_names=names, arm_names=arm_names, arm_index=arm_index,
        lower=lim[arm_index, 0], upper=lim[arm_index, 1], max_velocity=desc.velocity_limits(),
        rest_qpos=rest_qpos, seeds=desc.ik_seeds.copy(),
        model=robot.create_pinocchio_model(), link_index=links.index(link), mask=mask,
        chain_first=first, chain_steps=steps, _keep=(scene, robot))
    # A sphere holding every reachable link position: centred on joint 2's frame origin (on joint 1's
    # axis, fixed), radius = the farthest link position over random joint samples plus 5 %.
    rng = np.random.default_rng(0)
    qs = rng.uniform(kin.lower, kin.upper, size=(20000, kin.n))
    kin.center = _joint2_origin(kin)
    tips = kin.fk_batch(qs)[:, :3, 3]
    kin.radius = 1.05 * float(np.linalg.norm(tips - kin.center, axis=1).max())
    return kin


def _joint2_origin(kin: ArmKinematics) -> np.ndarray:
    t = kin.chain_first @ kin.chain_steps[0]  # joint 2's frame at q1 = 0
    return t[:3, 3].copy()


