"""Keyframe optimization (paper Eq. 3): choose the tool and the tool–object configuration that
maximize the robustness metric, subject to no interpenetration (g ≤ 0) and the robot's reach (c ≤ 0).

CMA-ES searches u ∈ [0, 1]^(1+D): ``u[0]`` picks the tool (its range split into N equal segments), the
rest are the keyframe's continuous variables normalized to their bounds. Constraints enter as a
penalty: a candidate with any violation scores ``PENALTY + violation`` (worse than every feasible one,
and graded, so the population is pulled toward feasibility). The optimizer is ask/tell (pycma's shape);
:meth:`KeyframeOptimizer.run` is the loop with a progress bar.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import cma
import numpy as np

from ..robustness.offsets import states_from_offsets
from .seeds import cma_seed

PENALTY = 1e3


@dataclass(frozen=True)
class Bound:
    name: str
    low: float
    high: float


class KeyframeSpace:
    """Decodes normalized keyframe vectors.

    Variables after the tool selector: the tool's configuration (``spec.tool_space`` variables, world
    frame), then — unless ``object_state`` pins the object where it is (TapePulling: the roll stays put
    while the tool hooks it) — the object's offset from the chosen tool's work frame (``spec.object_space``
    bounds, the frame the labels were sampled in) and its joint angles (``joint_bounds``, radians).
    """

    def __init__(self, spec, tools: list[str], space, work_frames: dict[str, np.ndarray],
                 object_state: np.ndarray | None = None, joint_bounds=None, anchor=None):
        self.spec, self.tools, self.space = spec, list(tools), space
        if not self.tools:
            raise ValueError("keyframe optimization needs at least one tool")
        self.work = np.stack([np.asarray(work_frames[t], float) for t in self.tools])
        self.object_state = None if object_state is None else np.asarray(object_state, float)
        self.tool_bounds = [Bound(v.name, v.low, v.high) for v in spec.tool_space.variables]
        self.offset_bounds = [] if self.object_state is not None else [Bound(v.name, v.low, v.high) for v in spec.object_space.bounds]
        jb = np.asarray(joint_bounds if joint_bounds is not None else space.joint_bounds, float).reshape(-1, 2)
        self.joint_bounds = [] if self.object_state is not None else [Bound(f"j{i}", lo, hi) for i, (lo, hi) in enumerate(jb)]
        self.bounds = self.tool_bounds + self.offset_bounds + self.joint_bounds
        self.dim = 1 + len(self.bounds)
        self.low = np.array([b.low for b in self.bounds])
        self.high = np.array([b.high for b in self.bounds])
        # each variable's range, 1 where it has none (a pinned variable normalizes to 0)
        self.span = np.where(self.high > self.low, self.high - self.low, 1.0)
        # Anchored tool variables (see :meth:`_anchored`): tool-variable index -> (world axis, centre, tol).
        self.anchored: dict[int, tuple[int, float, float]] = {}
        if anchor is not None and self.object_state is None:
            names = [b.name for b in self.tool_bounds]
            tol = np.broadcast_to(np.asarray(anchor.tolerance, float), (len(anchor.axes),))
            for a, t in zip(anchor.axes, tol):
                name = "xyz"[a]
                if name in names:
                    self.anchored[names.index(name)] = (a, float(anchor.position[a]), float(t))

    def tool_index(self, u0: np.ndarray) -> np.ndarray:
        n = len(self.tools)
        return np.minimum((np.clip(u0, 0, 1) * n).astype(int), n - 1)

    def decode(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tool index (P,), tool values (P, k), object states (P, dim)) of normalized vectors (P, 1+D)."""
        u = np.clip(np.atleast_2d(np.asarray(u, float)), 0.0, 1.0)
        idx = self.tool_index(u[:, 0])
        x = self.low + u[:, 1:] * (self.high - self.low)
        k = len(self.tool_bounds)
        tool_values = x[:, :k]
        if self.object_state is not None:
            return idx, tool_values, np.repeat(self.object_state[None], len(u), 0)
        m = len(self.offset_bounds)
        offsets = {b.name: x[:, k + i] for i, b in enumerate(self.offset_bounds)}
        joints = x[:, k + m:] if self.joint_bounds else None

        def states_at(tv):
            work = self.spec.tool_space.pose(tv if k else np.zeros((len(u), 0))) @ self.work[idx]
            return states_from_offsets(self.space, self.spec.object_space.nominal, work, offsets, joints)

        states = states_at(tool_values)
        if self.anchored:
            tool_values = self._anchored(u, tool_values, states)
            states = states_at(tool_values)
        return idx, tool_values, states

    def _anchored(self, u, tool_values, states):
        """Anchored keyframes (the object must lie near where it is, e.g. on the table): a tool variable
        that translates the tool along an anchored world axis (``x``, ``y``, ``z``) is not searched over
        its bounds; its coordinate instead places the object's root within the anchor's tolerance on that
        axis, and the tool value follows (clipped to its bounds; the objective still checks the anchor).
        Without this, nearly every random candidate violates the anchor (≈0.1 % feasible for the fish)."""
        tool_values = tool_values.copy()
        root = self.space.root_poses(states)[:, :3, 3]
        for j, (a, centre, tol) in self.anchored.items():
            target = centre + (2.0 * u[:, 1 + j] - 1.0) * tol
            b = self.tool_bounds[j]
            tool_values[:, j] = np.clip(tool_values[:, j] + target - root[:, a], b.low, b.high)
        return tool_values

    def encode_anchored(self, x: np.ndarray, obj_state: np.ndarray) -> np.ndarray:
        """The inverse of the anchored coordinates for one decoded vector ``x`` (D,), in place."""
        root = self.space.root_poses(np.asarray(obj_state, float)[None])[0, :3, 3]
        for j, (a, centre, tol) in self.anchored.items():
            frac = 0.5 if tol <= 0 else 0.5 + (root[a] - centre) / (2.0 * tol)
            x[j] = self.low[j] + np.clip(frac, 0.0, 1.0) * (self.high[j] - self.low[j])
        return x

    def encode_tool(self, i: int) -> float:
        """The centre of tool i's segment of u[0]."""
        return (i + 0.5) / len(self.tools)


# score_fn(tool_idx (P,), tool_values (P, k), obj_states (P, d)) -> (score (P,), violation (P,) >= 0)
ScoreFn = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class ToolBest:
    value: float = -np.inf
    tool_values: np.ndarray | None = None
    obj_state: np.ndarray | None = None
    feasible: bool = False
    evaluations: int = 0
    first_feasible: int = -1      # evaluation count at which the tool's first feasible candidate came
    # Settled keyframes (:mod:`.settled_keyframe`): the best value before settling, and how many of the
    # candidates tried came to rest as feasible keyframes (None: not settled).
    unsettled_value: float | None = None
    settled: int | None = None


@dataclass
class KeyframeResult:
    tool: str
    tool_index: int
    tool_values: np.ndarray
    obj_state: np.ndarray
    value: float
    feasible: bool
    per_tool: dict[str, ToolBest]
    history: list[float] = field(default_factory=list)   # best feasible score after each iteration
    evaluations: int = 0


class KeyframeOptimizer:
    """CMA-ES over a :class:`KeyframeSpace`, maximizing ``score`` where ``violation == 0``."""

    def __init__(self, space: KeyframeSpace, score_fn: ScoreFn, *, popsize: int = 100, sigma0: float = 0.3,
                 seed: int = 0):
        self.space, self.score_fn = space, score_fn
        self.es = cma.CMAEvolutionStrategy(np.full(space.dim, 0.5), sigma0,
                                           {"popsize": popsize, "bounds": [0.0, 1.0], "seed": cma_seed(seed, 1),
                                            "verbose": -9})
        self.per_tool = {t: ToolBest() for t in space.tools}
        # every feasible candidate per tool: (score (n,), tool values (n, k), object states (n, d)) chunks
        self._archive: dict[str, list] = {t: [] for t in space.tools}
        self.history: list[float] = []
        self.evaluations = 0
        self._u = self._x = None
        self._polish_u0 = None

    def ask(self) -> np.ndarray:
        """Normalized candidates (P, 1+D); while polishing, u[0] is fixed to the winning tool."""
        x = np.asarray(self.es.ask(), float)
        self._x = x
        if getattr(self, "_polish_u0", None) is not None:
            x = np.concatenate([np.full((len(x), 1), self._polish_u0), x], 1)
        self._u = x
        return self._u

    def evaluate(self, u: np.ndarray) -> np.ndarray:
        """CMA-ES costs (to minimize) of normalized candidates; updates the per-tool bests."""
        idx, tv, obj = self.space.decode(u)
        score, viol = self.score_fn(idx, tv, obj)
        score, viol = np.asarray(score, float), np.asarray(viol, float)
        feasible = viol <= 0
        cost = np.where(feasible, -score, PENALTY + viol)
        self.evaluations += len(u)
        for i, t in enumerate(self.space.tools):
            sel = np.flatnonzero(idx == i)
            best = self.per_tool[t]
            best.evaluations += len(sel)
            if len(sel) == 0:
                continue
            ok = sel[feasible[sel]]
            if len(ok):
                self._archive[t].append((score[ok].copy(), tv[ok].copy(), obj[ok].copy()))
            j = sel[np.argmin(cost[sel])]
            better = (feasible[j] and (not best.feasible or score[j] > best.value)) or \
                     (not best.feasible and not feasible[j] and -cost[j] > best.value)
            if better:
                best.value = float(score[j]) if feasible[j] else float(-cost[j])
                best.tool_values, best.obj_state, best.feasible = tv[j].copy(), obj[j].copy(), bool(feasible[j])
                if feasible[j] and best.first_feasible < 0:
                    first = sel[feasible[sel]].min()
                    best.first_feasible = self.evaluations - len(u) + int(first)
        return cost

    def candidates(self, tool: str, n: int, spacing: float = 0.02) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """Up to ``n`` of ``tool``'s feasible candidates, best score first, as (score, tool values, object
        state); each one's tool configuration at least ``spacing`` (a fraction of each variable's bounds,
        in the largest variable) from those before it, so that a polish's near-copies of the best do not
        fill the list."""
        chunks = self._archive[tool]
        if not chunks or n <= 0:
            return []
        score, tv, obj = (np.concatenate([c[i] for c in chunks]) for i in range(3))
        k = len(self.space.tool_bounds)
        key = (tv - self.space.low[:k]) / self.space.span[:k]
        chosen: list[int] = []
        for i in np.argsort(-score, kind="stable"):
            if all(np.abs(key[i] - key[j]).max() >= spacing for j in chosen):
                chosen.append(int(i))
                if len(chosen) == n:
                    break
        return [(float(score[i]), tv[i].copy(), obj[i].copy()) for i in chosen]

    def tell(self, costs: np.ndarray) -> None:
        self.es.tell(list(self._x), list(np.asarray(costs, float)))
        feas = [b.value for b in self.per_tool.values() if b.feasible]
        self.history.append(max(feas) if feas else -np.inf)

    def result(self) -> KeyframeResult:
        items = list(self.per_tool.items())
        feas = [(t, b) for t, b in items if b.feasible]
        pool = feas if feas else items
        # Ties (e.g. NoRob, where every feasible configuration scores 0) go to the tool found feasible
        # first, which is as random as the search itself.
        tool, best = max(pool, key=lambda tb: (tb[1].value, -tb[1].first_feasible))
        i = self.space.tools.index(tool)
        return KeyframeResult(tool, i, best.tool_values, best.obj_state, best.value, best.feasible,
                              self.per_tool, self.history, self.evaluations)

    def run(self, iterations: int = 20, progress: bool = False, callback=None, polish: int = 0,
            polish_sigma: float = 0.05) -> KeyframeResult:
        """``iterations`` joint CMA-ES iterations over tool and configuration (the paper's search), then
        ``polish`` iterations of a CMA-ES restricted to the winning tool, started at its best
        configuration with step ``polish_sigma`` (the joint search's distribution may sit on another
        tool's segment when it finds the winner, leaving the winner's optimum unrefined)."""
        from tqdm import tqdm

        if self.space.dim < 2:
            polish = 0  # nothing continuous to refine
        bar = tqdm(range(iterations + polish), desc="keyframe", disable=not progress, leave=False)
        for it in bar:
            if it == iterations:
                self._start_polish(polish_sigma)
            u = self.ask()
            self.tell(self.evaluate(u))
            best = self.history[-1]
            bar.set_postfix(best=f"{best:.4g}")
            if callback is not None:
                callback(it, best, self)
        return self.result()

    def _start_polish(self, sigma: float) -> None:
        r = self.result()
        u0 = self.space.encode_tool(r.tool_index)
        x = np.asarray(r.tool_values, float)
        if self.space.offset_bounds or self.space.joint_bounds:
            from ..robustness.offsets import offsets_from_states

            work = self.space.spec.tool_space.pose(x[None] if len(x) else np.zeros((1, 0))) @ self.space.work[r.tool_index]
            off = offsets_from_states(self.space.space, self.space.spec.object_space.nominal, work, r.obj_state[None])
            parts = [x] + [off[b.name] for b in self.space.offset_bounds]
            if self.space.joint_bounds:
                parts.append(self.space.space.joints(r.obj_state[None])[0])
            x = np.concatenate([np.atleast_1d(np.asarray(p, float)).reshape(-1) for p in parts])
            x = self.space.encode_anchored(x, r.obj_state)
        x0 = np.clip((x - self.space.low) / self.space.span, 0.0, 1.0)
        self.es = cma.CMAEvolutionStrategy(x0, sigma, {"popsize": self.es.popsize, "bounds": [0.0, 1.0],
                                                       "seed": cma_seed(self.es.opts["seed"], 7), "verbose": -9})
        self._polish_u0 = u0
