"""VP-STO: via-point-based stochastic trajectory optimization (Jankowski et al., 2023), written here
from its description (SPEC Appendix A).

A trajectory of ``d`` degrees of freedom over phase s ∈ [0, 1] (time t = s·T) is the C²-continuous
piecewise cubic through N equal segments — the clamped cubic spline through q_0, the N − 1 interior
via-points and q_T, with end derivatives T·q̇_0 and T·q̇_T. That spline minimizes ∫‖q''(s)‖² ds for
these constraints, and it is linear in its parameters, so positions, velocities and accelerations at
``n_eval`` phases are fixed matrices times ``w = [q_0, p_1..p_{N-1}, q_T, q'_0, q'_T]``.

Each candidate's duration is the smallest T for which |q̇| ≤ v_max and |q̈| ≤ a_max hold at every
evaluated point (closed form; with non-zero end velocities the bounds are linear/quadratic in 1/T).

CMA-ES (pycma, active CMA) samples the via-points as ``p = μ + L·x``: μ is the minimum-acceleration
solution for the boundary conditions and L the Cholesky factor of (Φ''ᵀΦ''/n_eval)⁻¹ on the via-point
block, so unit steps in x change the acceleration comparably in every direction. The optimizer has an
ask/tell interface: ``ask()`` returns the whole population as arrays, the caller scores it in one batch,
``tell(costs)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import cma
import numpy as np

from .seeds import cma_seed


def spline_basis(n_segments: int, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Basis matrices (len(s), N + 3) of position, first and second phase derivative of the clamped
    cubic spline with N uniform segments, for parameters [y_0 .. y_N, m_0, m_N] (knot values, then the
    two end derivatives)."""
    n = n_segments
    h = 1.0 / n
    n_par = n + 3
    # Knot derivatives m_k are linear in the parameters: m = M @ params.
    M = np.zeros((n + 1, n_par))
    M[0, n + 1] = 1.0
    M[n, n + 2] = 1.0
    if n > 1:
        # C² at interior knots: m_{k-1} + 4 m_k + m_{k+1} = 3 (y_{k+1} - y_{k-1}) / h, k = 1..n-1.
        A = np.zeros((n - 1, n - 1))
        rhs = np.zeros((n - 1, n_par))
        for k in range(1, n):
            i = k - 1
            A[i, i] = 4.0
            if i > 0:
                A[i, i - 1] = 1.0
            if i < n - 2:
                A[i, i + 1] = 1.0
            rhs[i, k + 1] += 3.0 / h
            rhs[i, k - 1] -= 3.0 / h
            if k == 1:
                rhs[i] -= M[0]
            if k == n - 1:
                rhs[i] -= M[n]
        M[1:n] = np.linalg.solve(A, rhs)
    s = np.clip(np.asarray(s, float), 0.0, 1.0)
    seg = np.minimum((s * n).astype(int), n - 1)
    u = s * n - seg  # local parameter in [0, 1]
    # Cubic Hermite basis on each segment (derivatives scaled by h).
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    d00, d10, d01, d11 = (6 * u**2 - 6 * u) / h, (3 * u**2 - 4 * u + 1), (-6 * u**2 + 6 * u) / h, (3 * u**2 - 2 * u)
    e00, e10, e01, e11 = (12 * u - 6) / h**2, (6 * u - 4) / h, (-12 * u + 6) / h**2, (6 * u - 2) / h
    Y0 = np.eye(n_par)[seg]          # picks y_k
    Y1 = np.eye(n_par)[seg + 1]      # picks y_{k+1}
    Ms, Me = M[seg], M[seg + 1]
    pos = h00[:, None] * Y0 + h10[:, None] * h * Ms + h01[:, None] * Y1 + h11[:, None] * h * Me
    vel = d00[:, None] * Y0 + d10[:, None] * Ms + d01[:, None] * Y1 + d11[:, None] * Me
    acc = e00[:, None] * Y0 + e10[:, None] * Ms + e01[:, None] * Y1 + e11[:, None] * Me
    return pos, vel, acc


def acceleration_gram(n_segments: int) -> np.ndarray:
    """G with ``wᵀ G w = ∫₀¹ q''(s)² ds`` exactly: q'' is linear on each segment, so Simpson's rule on
    each segment is exact (this is the continuous version of Φ''ᵀΦ''/n_eval)."""
    h = 1.0 / n_segments
    k = np.arange(n_segments)
    s = np.stack([k * h, (k + 0.5) * h, (k + 1) * h - 1e-12], 1).reshape(-1)
    w = np.tile(np.array([1.0, 4.0, 1.0]) * h / 6.0, n_segments)
    _, _, acc = spline_basis(n_segments, s)
    return acc.T @ (w[:, None] * acc)


@dataclass
class Trajectories:
    """A population of trajectories sampled at ``phase`` (n_eval,): positions/velocities/accelerations
    (P, n_eval, d) in the time domain, durations T (P,) in seconds, and via-points (P, N-1, d)."""

    phase: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    T: np.ndarray
    via: np.ndarray

    @property
    def times(self) -> np.ndarray:
        """(P, n_eval) times in seconds."""
        return self.phase[None] * self.T[:, None]


class VPSTO:
    """Ask/tell VP-STO for one boundary-value problem.

    q0, qT: start/end positions (d,); qd0, qdT: start/end velocities (d,), default rest;
    v_max, a_max: per-dof limits (scalars or (d,)); n_via: N (segments = interior via-points + 1);
    n_eval: phases where limits are enforced and trajectories returned; pop_size, sigma0: CMA-ES.
    ``free_end=True`` makes q_T a via-point too (optimized, CMA-ES mean at ``qT``), as in VP-STO when
    the goal is a cost rather than a fixed configuration.
    """

    def __init__(self, q0, qT, *, v_max, a_max, n_via: int = 5, qd0=None, qdT=None, n_eval: int = 100,
                 pop_size: int = 100, sigma0: float = 1.0, seed: int = 0, via_mean=None, active: bool = True,
                 free_end: bool = False):
        self.q0, self.qT = np.atleast_1d(np.asarray(q0, float)), np.atleast_1d(np.asarray(qT, float))
        self.d = len(self.q0)
        if self.qT.shape != self.q0.shape:
            raise ValueError(f"q0 and qT must have the same shape, got {self.q0.shape} and {self.qT.shape}")
        if n_via < 1:
            raise ValueError(f"n_via must be at least 1, got {n_via}")
        self.qd0 = np.zeros(self.d) if qd0 is None else np.asarray(qd0, float)
        self.qdT = np.zeros(self.d) if qdT is None else np.asarray(qdT, float)
        self.v_max = np.broadcast_to(np.asarray(v_max, float), (self.d,)).copy()
        self.a_max = np.broadcast_to(np.asarray(a_max, float), (self.d,)).copy()
        if (self.v_max <= 0).any() or (self.a_max <= 0).any():
            raise ValueError("v_max and a_max must be positive")
        self.n = n_via
        self.phase = np.linspace(0.0, 1.0, n_eval)
        self.P, self.dP, self.ddP = spline_basis(self.n, self.phase)
        self.free_end = bool(free_end)
        self.n_inner = self.n - 1 + int(self.free_end)   # optimized rows: interior via-points (+ q_T)
        # Minimum-acceleration via-points for the boundary conditions (with a unit duration for the
        # end-derivative terms; exact for rest-to-rest), and the whitening of the via-point block.
        inner = slice(1, 1 + self.n_inner)
        G = acceleration_gram(self.n)
        self._G = G
        if self.n_inner:
            fixed = self._fixed_params(1.0)
            Gi = G[inner, inner]
            if self.free_end:
                # The end is a variable: the mean keeps it at qT and puts the interior points on the
                # minimum-acceleration spline to it.
                gi = G[1:self.n, 1:self.n]
                mu_in = np.linalg.solve(gi, -(G[1:self.n, :] @ fixed)) if self.n > 1 else np.zeros((0, self.d))
                mu = np.concatenate([mu_in, self.qT[None]])
            else:
                mu = np.linalg.solve(Gi, -(G[inner, :] @ fixed))  # (n_inner, d)
            self.mu = mu if via_mean is None else np.asarray(via_mean, float).reshape(self.n_inner, self.d)
            self.L = np.linalg.cholesky(np.linalg.inv(Gi))
            x0 = np.zeros(self.n_inner * self.d)
            opts = {"popsize": pop_size, "seed": cma_seed(seed, 1), "verbose": -9, "CMA_active": active}
            self.es = cma.CMAEvolutionStrategy(x0, sigma0, opts)
        else:
            self.mu = np.zeros((0, self.d))
            self.L = np.zeros((0, 0))
            self.es = None
        self.pop_size = pop_size
        self._x = None
        self.best_cost, self.best = np.inf, None

    def _fixed_params(self, T) -> np.ndarray:
        """Parameter rows (N+3, d) with the via-point rows zero: q_0, q_T and the end derivatives."""
        w = np.zeros((self.n + 3, self.d))
        w[0], w[self.n] = self.q0, self.qT
        w[self.n + 1], w[self.n + 2] = T * self.qd0, T * self.qdT
        return w

    def via_from_x(self, x: np.ndarray) -> np.ndarray:
        """Via-points (P, N-1, d) from whitened CMA-ES samples (P, (N-1)·d)."""
        x = np.asarray(x, float).reshape(len(x), self.d, self.n_inner)   # per dof, whitened block
        return self.mu[None] + np.einsum("ij,pdj->pid", self.L, x)

    def build(self, via: np.ndarray) -> Trajectories:
        """Time-optimal trajectories through given via-points (P, N-1, d)."""
        via = np.asarray(via, float)
        via = via.reshape(len(via), self.n_inner, self.d)
        p = len(via)
        w = np.broadcast_to(self._fixed_params(0.0), (p, self.n + 3, self.d)).copy()
        w[:, 1:1 + self.n_inner] = via
        # Split the phase derivatives into the via/end-position part (a, c) and the end-velocity
        # part (b, e): q' = a + T b, q'' = c + T e, so q̇ = a u + b, q̈ = c u² + e u with u = 1/T.
        a = np.einsum("ej,pjd->ped", self.dP, w)
        c = np.einsum("ej,pjd->ped", self.ddP, w)
        vel_ends = np.zeros((p, self.n + 3, self.d))
        vel_ends[:, self.n + 1] = self.qd0
        vel_ends[:, self.n + 2] = self.qdT
        b = np.einsum("ej,pjd->ped", self.dP, vel_ends)
        e = np.einsum("ej,pjd->ped", self.ddP, vel_ends)
        u = self._max_inverse_duration(a, b, c, e)
        T = 1.0 / u
        wT = w + T[:, None, None] * vel_ends
        q = np.einsum("ej,pjd->ped", self.P, wT)
        qd = np.einsum("ej,pjd->ped", self.dP, wT) / T[:, None, None]
        qdd = np.einsum("ej,pjd->ped", self.ddP, wT) / T[:, None, None] ** 2
        return Trajectories(self.phase, q, qd, qdd, T, via)

    def _max_inverse_duration(self, a, b, c, e) -> np.ndarray:
        """Largest u = 1/T with |a u + b| <= v_max and |c u² + e u| <= a_max for all u' in (0, u]."""
        v, acc = self.v_max[None, None], self.a_max[None, None]
        big = 1e9
        with np.errstate(divide="ignore", invalid="ignore"):
            # velocity: a u + b <= v (a > 0) and a u + b >= -v (a < 0)
            uv = np.where(a > 1e-12, (v - b) / a, np.where(a < -1e-12, (-v - b) / a, big))
        uv = np.where(uv < 0, 0.0, uv)
        ua = np.minimum(_first_root(c, e, -acc), _first_root(c, e, acc))
        u = np.minimum(uv.min(axis=(1, 2)), ua.min(axis=(1, 2)))
        return np.maximum(u, 1e-9)

    # --- ask / tell ---------------------------------------------------------------------------
    def ask(self) -> Trajectories:
        if self.es is None:
            self._x = np.zeros((1, 0))
            return self.build(np.zeros((1, 0, self.d)))
        self._x = np.asarray(self.es.ask(), float)
        return self.build(self.via_from_x(self._x))

    def tell(self, costs: np.ndarray, trajectories: Trajectories | None = None) -> None:
        costs = np.asarray(costs, float)
        i = int(np.argmin(costs))
        if costs[i] < self.best_cost:
            self.best_cost = float(costs[i])
            self.best = None if trajectories is None else _pick(trajectories, i)
        if self.es is not None:
            self.es.tell(list(self._x), costs.tolist())

    def stop(self) -> bool:
        return self.es is None or bool(self.es.stop())

    def optimize(self, cost, iterations: int, callback=None) -> tuple[Trajectories, list[float]]:
        """Run ``iterations`` ask/score/tell rounds with ``cost(trajectories) -> (P,)``; returns the best
        trajectory (as a population of one) and the best cost after each iteration."""
        history = []
        for it in range(iterations):
            traj = self.ask()
            if self.es is None:
                self.tell(np.asarray(cost(traj), float), traj)
                history.append(self.best_cost)
                break
            c = np.asarray(cost(traj), float)
            self.tell(c, traj)
            history.append(self.best_cost)
            if callback is not None:
                callback(it, self.best_cost)
            if self.stop():
                break
        return self.best, history


def _first_root(c: np.ndarray, e: np.ndarray, k) -> np.ndarray:
    """Smallest positive u where c u² + e u crosses the bound -k (k < 0 means the upper bound |k|):
    i.e. the first positive root of c u² + e u + k = 0 (inf if none)."""
    k = np.broadcast_to(k, c.shape)
    disc = e * e - 4 * c * k
    out = np.full(c.shape, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0))
        r1 = np.where(np.abs(c) > 1e-12, (-e - sq) / (2 * c), np.where(np.abs(e) > 1e-12, -k / e, np.inf))
        r2 = np.where(np.abs(c) > 1e-12, (-e + sq) / (2 * c), np.inf)
    ok = disc >= 0
    for r in (r1, r2):
        good = ok & (r > 0) & np.isfinite(r)
        out = np.where(good & (r < out), r, out)
    return out


def _pick(t: Trajectories, i: int) -> Trajectories:
    return Trajectories(t.phase, t.q[i:i + 1], t.qd[i:i + 1], t.qdd[i:i + 1], t.T[i:i + 1], t.via[i:i + 1])
