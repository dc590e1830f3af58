"""Trajectory optimization (paper Eq. 4) with VP-STO over simulated rollouts.

    cost = w_goal ‖s_obj^G − s_obj^T‖ + w_kt ‖s*_tool − s_tool^{T_k}‖ + w_ko ‖s*_obj − s_obj^{T_k}‖
           − β' Σ_t Q̊(s_obj^t, s_tool^t)

over the driven tool's trajectory: the start is fixed, the end is free (a via-point) when the goal is
a cost, T_k = ``keyframe_phase`` · T. Object states come from rollouts in the simulator; the robustness
of every (candidate, step) pair is answered by the learned metric in one batch. The tool's distance is
measured in its variables scaled by their ranges (metres and radians mixed fairly); object distances
are root-position distances in metres.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..robustness.cspace import states_from_poses
from .rollout import Rollouts
from .vpsto import VPSTO, Trajectories


@dataclass
class TrajectorySetup:
    q0: np.ndarray                       # start configuration of the driven tool (k,)
    qT: np.ndarray                       # end configuration (fixed) or the CMA-ES mean of a free end
    free_end: bool
    v_max: np.ndarray
    a_max: np.ndarray
    scale: np.ndarray                    # per-variable ranges for the tool distance
    goal: Callable[[np.ndarray, np.ndarray], np.ndarray]   # (roots (P,4,4), joints (P,dof)) -> distance (P,)
    keyframe_phase: float = 0.0
    keyframe_tool: np.ndarray | None = None
    keyframe_obj: np.ndarray | None = None   # root position (3,) at the keyframe
    n_via: int = 5
    popsize: int = 100
    iterations: int = 50
    steps: int = 100
    sigma0: float = 0.5
    beta: float = 0.0
    w_goal: float = 1.0
    w_key_tool: float = 1.0
    w_key_obj: float = 1.0
    seed: int = 0
    low: np.ndarray | None = None        # tool-variable bounds: the rollouts see clipped values and the
    high: np.ndarray | None = None       # cost pays w_bounds × the mean excess (in ranges) per step
    w_bounds: float = 10.0
    reach: Callable | None = None        # tool values (N, k) -> reach violation (N,) >= 0, checked at
    reach_samples: int = 10              # this many points along each candidate; the cost pays
    w_reach: float = 10.0                # w_reach × their mean violation


@dataclass
class TrajectoryPlan:
    values: np.ndarray          # (S+1, k) driven configurations at the step boundaries (start included)
    times: np.ndarray           # (S+1,) seconds
    duration: float
    cost: float
    terms: dict                 # the cost's terms for the best candidate (unweighted)
    history: list = field(default_factory=list)        # best cost per iteration
    mean_history: list = field(default_factory=list)   # population mean cost per iteration
    robustness: np.ndarray | None = None               # Q̊ along the best rollout (S+1,)
    obj_roots: np.ndarray | None = None                # (S+1, 4, 4) along the best rollout
    # the terms as they enter the cost (weights and signs applied; they sum to ``cost``): goal, key_tool,
    # key_obj, robustness (−β' Σ Q̊), bounds, reach — see :meth:`TrajectoryOptimizer.cost_terms`
    cost_terms: dict = field(default_factory=dict)


DIVERGED_COST = 1e6
"""Cost of a candidate whose rollout diverged (worse than any real one)."""


class TrajectoryOptimizer:
    """VP-STO on Eq. (4); ``robustness(tool_values (N, k), obj_states (N, d)) -> Q̊ (N,)`` or None."""

    def __init__(self, setup: TrajectorySetup, rollouts: Rollouts, start_state: dict, space,
                 robustness: Callable | None = None, tool_values_of: Callable | None = None):
        self.s, self.rollouts, self.start, self.space = setup, rollouts, start_state, space
        self.robustness = robustness
        # Map driven configurations to the metric's tool variables (identity for the Panda tasks).
        self.tool_values_of = tool_values_of or (lambda v: v)
        self.vp = VPSTO(setup.q0, setup.qT, v_max=setup.v_max, a_max=setup.a_max, n_via=setup.n_via,
                        n_eval=setup.steps + 1, pop_size=setup.popsize, sigma0=setup.sigma0, seed=setup.seed,
                        free_end=setup.free_end)
        self.best: TrajectoryPlan | None = None
        self.candidates: list[TrajectoryPlan] = []   # the best candidate of every iteration
        self.history, self.mean_history = [], []

    def evaluate(self, traj: Trajectories):
        s = self.s
        values = traj.q[:, 1:]                      # targets of the S steps
        excess = np.zeros(len(values))
        if s.low is not None:
            over = np.maximum(s.low - traj.q, 0.0) + np.maximum(traj.q - s.high, 0.0)
            excess = (over / s.scale).sum(axis=2).mean(axis=1)
            values = np.clip(values, s.low, s.high)
        dt = traj.T / s.steps
        r = self.rollouts.run(self.start, values, dt)
        p = len(values)
        terms = {"goal": s.goal(r.obj_roots[:, -1], r.obj_joints[:, -1])}
        k = int(round(s.keyframe_phase * s.steps))
        if s.keyframe_tool is not None:
            terms["key_tool"] = np.linalg.norm((traj.q[:, k] - s.keyframe_tool) / s.scale, axis=1)
        if s.keyframe_obj is not None:
            terms["key_obj"] = np.linalg.norm(r.obj_roots[:, k, :3, 3] - s.keyframe_obj, axis=1)
        # A rollout whose physics diverged (non-finite object state; seen in FishScooping at 250 Hz, ~1 in
        # 30 candidates now and then) is not queried and scores DIVERGED_COST.
        finite = (np.isfinite(r.obj_roots).reshape(p, -1).all(axis=1)
                  & np.isfinite(r.obj_joints).reshape(p, -1).all(axis=1))
        q_path = np.zeros((p, s.steps + 1))
        if self.robustness is not None and s.beta:
            states = states_from_poses(self.space, r.obj_roots, r.obj_joints)          # (P, S+1, d)
            tv = self.tool_values_of(traj.q.reshape(-1, traj.q.shape[-1]))
            rows = np.repeat(finite, s.steps + 1)
            q = np.zeros(len(rows))
            if rows.any():
                q[rows] = np.asarray(self.robustness(tv[rows], states.reshape(-1, states.shape[-1])[rows]), float)
            q_path = q.reshape(p, -1)
        terms["robustness"] = q_path.sum(axis=1)
        terms["bounds"] = excess
        if s.reach is not None:
            idx = np.linspace(0, s.steps, s.reach_samples).round().astype(int)
            pts = np.clip(traj.q[:, idx], s.low, s.high) if s.low is not None else traj.q[:, idx]
            v = np.asarray(s.reach(pts.reshape(-1, pts.shape[-1])), float).reshape(p, -1)
            terms["reach"] = v.mean(axis=1)
            excess = excess + (s.w_reach / s.w_bounds) * terms["reach"]
        cost = s.w_goal * terms["goal"] - s.beta * terms["robustness"] + s.w_bounds * excess
        cost = cost + s.w_key_tool * terms.get("key_tool", 0.0) + s.w_key_obj * terms.get("key_obj", 0.0)
        cost = np.where(finite & np.isfinite(cost), cost, DIVERGED_COST)
        return cost, terms, r, q_path

    def cost_terms(self, terms: dict) -> dict:
        """The summands of Eq. (4)'s cost of one candidate from its (unweighted) ``terms``, as
        :meth:`evaluate` adds them up: their sum is the candidate's cost (a finite rollout)."""
        s = self.s
        out = {"goal": s.w_goal * terms["goal"]}
        if "key_tool" in terms:
            out["key_tool"] = s.w_key_tool * terms["key_tool"]
        if "key_obj" in terms:
            out["key_obj"] = s.w_key_obj * terms["key_obj"]
        out["robustness"] = -s.beta * terms["robustness"]
        out["bounds"] = s.w_bounds * terms["bounds"]
        if "reach" in terms:
            out["reach"] = s.w_reach * terms["reach"]
        return {k: float(v) for k, v in out.items()}

    def run(self, progress: bool = False, callback=None) -> TrajectoryPlan:
        from tqdm import tqdm

        bar = tqdm(range(self.s.iterations), desc="trajectory", disable=not progress, leave=False)
        for it in bar:
            traj = self.vp.ask()
            cost, terms, r, q_path = self.evaluate(traj)
            self.vp.tell(cost, traj)
            i = int(np.argmin(cost))
            top_terms = {k: float(np.asarray(v)[i]) for k, v in terms.items()}
            top = TrajectoryPlan(
                values=traj.q[i].copy(), times=traj.times[i].copy(), duration=float(traj.T[i]),
                cost=float(cost[i]), terms=top_terms, robustness=q_path[i].copy(), obj_roots=r.obj_roots[i].copy(),
                cost_terms=self.cost_terms(top_terms))
            self.candidates.append(top)
            if self.best is None or top.cost < self.best.cost:
                self.best = top
            self.history.append(self.best.cost)
            self.mean_history.append(float(np.mean(cost)))
            bar.set_postfix(best=f"{self.best.cost:.4g}")
            if callback is not None:
                callback(it, self.best.cost, float(np.mean(cost)))
            if self.vp.stop():
                break
        self.best.history, self.best.mean_history = self.history, self.mean_history
        return self.best

    def ranked(self, n: int) -> list[TrajectoryPlan]:
        """Up to ``n`` distinct candidates, lowest cost first: the best of each iteration (the first is
        :attr:`best`), each carrying the optimization's history."""
        out, seen = [], set()
        for c in sorted(self.candidates, key=lambda c: c.cost):
            key = (c.cost, c.duration)
            if key in seen or c.cost >= DIVERGED_COST:
                continue
            seen.add(key)
            c.history, c.mean_history = self.history, self.mean_history
            out.append(c)
            if len(out) == n:
                break
        return out
