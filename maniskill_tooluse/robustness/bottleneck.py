"""Bottleneck (minimax) path search on a lazily checked, incrementally refined roadmap.

Finds a path from a start to an "escaped" region minimizing the highest cost along it — the minimum
escape energy when the cost is the object's energy, or the maximum-clearance escape when the cost is
minus the clearance. Parts are composed at the call site (as in OMPL): a C-space (metric,
interpolation, sampling), a cost field (``inf`` where the configuration is invalid, i.e. in
collision), an escaped predicate and sampling bounds; the search never knows which problem it solves.

Algorithm. Each round samples configurations, keeps the valid ones as roadmap nodes, joins every node
to its k nearest neighbours, and runs a minimax Dijkstra from the start: nodes are finalized in order
of the smallest bottleneck at which they are reachable, an edge is checked (collision and energy at
``resolution`` spacing, so neither an obstacle nor an energy peak between its ends is missed) only when
it could improve a node. The first escaped node finalized gives the round's answer, which is exact on
that graph and, being a checked path, an upper bound on the true value. Later rounds resample below the
current bottleneck (configurations whose cost cannot beat it are rejected before any collision check
when the cost has a cheap lower bound) and around the path's highest nodes, which lowers the bottleneck
as the roadmap densifies where it matters. The search stops at its time budget, at ``max_nodes`` or ``max_evals``, or
when ``patience`` rounds have not improved the answer by more than the tolerance. With the time budget out of
play the search is a pure function of its inputs and its random generator (reproducible labels).

If no escape is found before the budget runs out, ``escaped`` is False: for MEE that is the complete-
cage label q_c = 1 (no path within the budget, not a proof).
"""
from __future__ import annotations

import heapq
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from .cspace import Box


@dataclass
class CostField:
    """Cost of configurations: ``cost(states) -> (B,)`` with ``inf`` for invalid states.

    ``lower_bound(states) -> (B,)``, if given, is a cheap bound ``<= cost`` (e.g. the energy without the
    collision check) used to reject samples that cannot improve the current answer. ``clearance(states)``,
    if given, is the distance (m) to the nearest obstacle: local samples around a node are then drawn at
    about its clearance, so that narrow passages are explored with small steps and open space with
    large ones."""

    cost: Callable[[np.ndarray], np.ndarray]
    lower_bound: Callable[[np.ndarray], np.ndarray] | None = None
    clearance: Callable[[np.ndarray], np.ndarray] | None = None


@dataclass
class SearchParams:
    time_budget: float = 1.0          # seconds (a safety cap; use max_evals for reproducible labels)
    max_nodes: int = 20000
    max_evals: int = 10**9            # cost evaluations (collision checks): a machine-independent budget
    resolution: float = 0.003         # metres of point displacement between edge checks
    k: int = 12                       # nearest neighbours per node
    initial_uniform: int = 1500
    initial_local: int = 600
    round_samples: int = 1500
    patience: int = 3                 # rounds without improvement before stopping
    tol_rel: float = 0.005            # improvement that counts, relative to (bottleneck - start cost)
    tol_abs: float = 1e-6             # ... plus this absolute amount (cost units)
    min_rounds: int = 2
    refine_fraction: float = 0.25     # share of max_evals kept for the final path descent
    refine_candidates: int = 48       # candidates per descent step
    prefetch: int = 32                # queued nodes whose edges are checked in the same batch
    explore: str = "frontier"         # no-path exploration: "frontier" (coverage cells) or "rrt"
    angular_boost: float = 3.0        # rotation/joint step multiplier in local samples (see sample_near)


@dataclass
class SearchResult:
    escaped: bool
    bottleneck: float                 # highest cost on the best path (inf if none)
    start_cost: float
    path: np.ndarray                  # (P, dim) states from start to an escaped state
    seconds: float
    rounds: int
    nodes: int
    edges_checked: int
    cost_evals: int
    history: list = field(default_factory=list)   # (seconds, bottleneck, evals) after each round

    @property
    def value(self) -> float:
        """bottleneck - start cost (the escape energy for energy costs); inf when not escaped."""
        return self.bottleneck - self.start_cost if self.escaped else float("inf")


class BottleneckSearch:
    """One search from one start. ``run()`` returns a :class:`SearchResult`."""

    def __init__(self, space, field_: CostField, escaped: Callable[[np.ndarray], np.ndarray], box: Box,
                 start: np.ndarray, params: SearchParams | None = None, rng: np.random.Generator | None = None):
        self.space, self.field, self.escaped_fn, self.box = space, field_, escaped, box
        self.p = params or SearchParams()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        start = np.asarray(start, float).reshape(1, -1)
        c0 = self.field.cost(start)[0]
        if not np.isfinite(c0):
            raise ValueError("the start configuration is invalid (in collision)")
        self.states = start.copy()
        self.costs = np.array([c0])
        self.goal = np.asarray(self.escaped_fn(start), bool).reshape(1)
        self.clear = np.full(1, np.nan)
        self.x = self.space.embed(self.states)
        self.nbrs: list[list[int]] = [[]]
        self._indexed = 1                 # nodes [0, _indexed) have their neighbour lists
        self.edge_cache: dict[tuple[int, int], float] = {}
        self.cost_evals = 1
        self.edges_checked = 0

    # --- roadmap ----------------------------------------------------------------------------
    def _add(self, samples: np.ndarray, threshold: float) -> int:
        """Evaluate samples, keep valid ones cheaper than ``threshold``; returns how many were added."""
        if len(samples) == 0:
            return 0
        if self.field.lower_bound is not None and np.isfinite(threshold):
            samples = samples[self.field.lower_bound(samples) < threshold]
            if len(samples) == 0:
                return 0
        c = self.field.cost(samples)
        self.cost_evals += len(samples)
        keep = np.isfinite(c) & (c < threshold)
        if not keep.any():
            return 0
        self.states = np.concatenate([self.states, samples[keep]])
        self.costs = np.concatenate([self.costs, c[keep]])
        self.goal = np.concatenate([self.goal, np.asarray(self.escaped_fn(samples[keep]), bool)])
        self.clear = np.concatenate([self.clear, np.full(int(keep.sum()), np.nan)])
        self.x = np.concatenate([self.x, self.space.embed(samples[keep])])
        return int(keep.sum())

    def _neighbours(self) -> list[list[int]]:
        """Neighbour lists, extended incrementally: only nodes added since the last call are queried
        (their k nearest among all nodes); edges are symmetric."""
        n = len(self.states)
        if self._indexed < n:
            x = self.x
            k = min(self.p.k + 1, n)
            _, idx = cKDTree(x).query(x[self._indexed:], k=k)
            idx = np.asarray(idx).reshape(n - self._indexed, -1)
            nbrs = self.nbrs
            nbrs.extend([] for _ in range(n - len(nbrs)))
            for i, row in zip(range(self._indexed, n), idx.tolist()):
                for j in row:
                    if j != i and j < n:
                        nbrs[i].append(j)
                        nbrs[j].append(i)
            self._indexed = n
        return self.nbrs

    def _check_edges(self, us: np.ndarray, vs: np.ndarray) -> np.ndarray:
        """Max cost along each edge (inf if any interior point is invalid), checked in one batch."""
        a, b = self.states[us], self.states[vs]
        d = np.linalg.norm(self.x[us] - self.x[vs], axis=1)
        n = np.maximum(np.ceil(d / self.p.resolution).astype(int), 1)
        out = np.maximum(self.costs[us], self.costs[vs])
        inner = n - 1
        if inner.sum() > 0:
            rep = np.repeat(np.arange(len(us)), inner)
            offs = np.concatenate([np.arange(1, m) for m in n if m > 1])
            t = offs / np.repeat(n, inner)
            pts = self.space.interpolate(a[rep], b[rep], t)
            c = self.field.cost(pts)
            self.cost_evals += len(pts)
            worst = np.full(len(us), -np.inf)
            np.maximum.at(worst, rep, c)
            out = np.maximum(out, worst)
        self.edges_checked += len(us)
        return out

    def _dijkstra(self, incumbent: float):
        n = len(self.states)
        nbrs = self._neighbours()
        best = np.full(n, np.inf)
        parent = np.full(n, -1)
        done = np.zeros(n, bool)
        costs = self.costs.tolist()
        best_l = best.tolist()
        best_l[0] = costs[0]
        heap = [(costs[0], 0)]
        cache = self.edge_cache
        prefetched: set[int] = set()
        while heap:
            c, u = heapq.heappop(heap)
            if done[u]:
                continue
            if c >= incumbent:
                break
            done[u] = True
            if self.goal[u]:
                path = [u]
                while parent[path[-1]] >= 0:
                    path.append(parent[path[-1]])
                return c, np.array(path[::-1]), done
            cand, keys = [], []
            for v in set(nbrs[u]):
                if done[v]:
                    continue
                lb = c if c > costs[v] else costs[v]
                if lb >= best_l[v] or lb >= incumbent:
                    continue
                cand.append(v)
                keys.append((u, v) if u < v else (v, u))
            if any(key not in cache for key in keys):
                # Check this node's edges together with those of the next nodes in the queue (they are
                # likely to be needed soon): one batched call instead of many small ones.
                us, vs = [], []
                for key in keys:
                    if key not in cache:
                        us.append(key[0])
                        vs.append(key[1])
                for cw, w_node in heapq.nsmallest(self.p.prefetch, heap):
                    if done[w_node] or w_node in prefetched:
                        continue
                    prefetched.add(w_node)
                    for v in set(nbrs[w_node]):
                        if done[v]:
                            continue
                        lb = cw if cw > costs[v] else costs[v]
                        if lb >= incumbent:
                            continue
                        key = (w_node, v) if w_node < v else (v, w_node)
                        if key not in cache:
                            us.append(key[0])
                            vs.append(key[1])
                pairs = np.unique(np.array([us, vs]).T, axis=0)
                w = self._check_edges(pairs[:, 0], pairs[:, 1])
                for (a_, b_), wi in zip(pairs.tolist(), w.tolist()):
                    cache[(a_, b_)] = wi
            for v, key in zip(cand, keys):
                w = cache[key]
                nc = c if c > w else w
                if nc < best_l[v]:
                    best_l[v] = nc
                    parent[v] = u
                    heapq.heappush(heap, (nc, v))
        return np.inf, None, done

    # --- path descent -----------------------------------------------------------------------
    def _profile(self, path: np.ndarray):
        """Vertex costs (P,), edge maxima (P-1,) and, per edge, the interior state where it peaks."""
        vc = self.field.cost(path)
        self.cost_evals += len(path)
        a, b = path[:-1], path[1:]
        n = np.maximum(np.ceil(self.space.distance(a, b) / self.p.resolution).astype(int), 1)
        inner = n - 1
        em = np.maximum(vc[:-1], vc[1:])
        ept = np.full(len(a), -1)
        pts = None
        if inner.sum():
            rep = np.repeat(np.arange(len(a)), inner)
            t = np.concatenate([np.arange(1, m) / m for m in n if m > 1])
            pts = self.space.interpolate(a[rep], b[rep], t)
            c = self.field.cost(pts)
            self.cost_evals += len(pts)
            for e in np.unique(rep):
                sel = np.flatnonzero(rep == e)
                k = sel[np.argmax(c[sel])]
                if c[k] > em[e]:
                    em[e], ept[e] = c[k], k
        return vc, em, ept, pts

    def _edge_max(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Max cost along edges a[i] -> b[i] (endpoints included)."""
        n = np.maximum(np.ceil(self.space.distance(a, b) / self.p.resolution).astype(int), 1)
        rep = np.repeat(np.arange(len(a)), n + 1)
        t = np.concatenate([np.arange(m + 1) / m for m in n])
        c = self.field.cost(self.space.interpolate(a[rep], b[rep], t))
        self.cost_evals += len(rep)
        out = np.full(len(a), -np.inf)
        np.maximum.at(out, rep, c)
        return out

    def _descend(self, path: np.ndarray, budget: int) -> tuple[np.ndarray, float]:
        """Lower a path's bottleneck by local moves of its worst vertex (an elastic-band-like descent):
        the worst point (a vertex, or an edge's interior peak inserted as a vertex) is replaced by the
        best nearby candidate whose two edges stay below the current bottleneck. Every accepted path is
        fully checked, so the result remains an upper bound."""
        stop_at = self.cost_evals + budget
        seg = float(np.median(self.space.distance(path[:-1], path[1:]))) if len(path) > 1 else self.p.resolution
        scale, floor = seg / 2, self.p.resolution / 4
        vc, em, ept, pts = self._profile(path)
        best = float(em.max()) if len(em) else float(vc.max())
        while self.cost_evals < stop_at and scale >= floor and len(path) > 1:
            e = int(np.argmax(em))
            if ept[e] >= 0:
                # The edge peaks inside: make that point a vertex so it can move.
                path = np.concatenate([path[: e + 1], pts[ept[e]][None], path[e + 1:]])
                vc, em, ept, pts = self._profile(path)
                continue
            i = e if vc[e] >= vc[e + 1] else e + 1
            if i == 0:
                i = 1 if len(path) > 2 else None
                if i is None or vc[0] >= em.max():
                    break  # the start itself is the bottleneck: nothing to lower
            cand = self.space.sample_near(np.repeat(path[i:i + 1], self.p.refine_candidates, 0), scale, self.rng)
            cc = self.field.cost(cand)
            self.cost_evals += len(cand)
            ok = np.isfinite(cc) & (cc < best)
            if i == len(path) - 1:
                ok &= np.asarray(self.escaped_fn(cand), bool)
            cand, cc = cand[ok], cc[ok]
            accepted = False
            if len(cand):
                order = np.argsort(cc)[:8]
                cand, cc = cand[order], cc[order]
                worst = np.maximum(cc, self._edge_max(np.repeat(path[i - 1:i], len(cand), 0), cand))
                if i + 1 < len(path):
                    worst = np.maximum(worst, self._edge_max(cand, np.repeat(path[i + 1:i + 2], len(cand), 0)))
                j = int(np.argmin(worst))
                local = max(em[i - 1], em[i] if i < len(em) else -np.inf)
                if worst[j] < local:
                    trial = path.copy()
                    trial[i] = cand[j]
                    tvc, tem, tept, tpts = self._profile(trial)
                    if tem.max() <= best:
                        path, vc, em, ept, pts = trial, tvc, tem, tept, tpts
                        best = float(em.max())
                        accepted = True
            if not accepted:
                scale /= 2
        return path, best

    # --- sampling strategy ------------------------------------------------------------------
    def _local(self, centres: np.ndarray, n: int, scales: np.ndarray) -> np.ndarray:
        idx = self.rng.integers(0, len(centres), n)
        sc = scales[self.rng.integers(0, len(scales), n)]
        return self.space.sample_near(centres[idx], sc, self.rng)

    def _adaptive(self, nodes: np.ndarray, n: int, weights: np.ndarray | None = None) -> np.ndarray:
        """n local samples around the given nodes, each drawn at about the node's clearance (between
        2 × resolution and half the object's radius), with a log-normal spread of the scale."""
        r = getattr(self.space, "radius", 0.05)
        if weights is not None:
            weights = weights / weights.sum()
        pick = nodes[self.rng.choice(len(nodes), n, p=weights)]
        if self.field.clearance is not None:
            missing = np.unique(pick[np.isnan(self.clear[pick])])
            if len(missing):
                self.clear[missing] = self.field.clearance(self.states[missing])
                self.cost_evals += len(missing)
            base = np.clip(1.5 * self.clear[pick], 2 * self.p.resolution, 0.5 * r)
        else:
            base = np.full(n, 0.1 * r)
        scale = base * np.exp(self.rng.normal(0.0, 0.6, n))
        return self.space.sample_near(self.states[pick], scale, self.rng, self.p.angular_boost)

    def _frontier_weights(self, nodes: np.ndarray) -> np.ndarray:
        """Weights favouring nodes in sparsely covered cells of a coarse grid over the root position
        (as KPIECE does with its projections): the explored set grows at its fringe, along narrow tubes
        as well as into open space, instead of densifying where it already is."""
        cell = max(2 * self.p.resolution, 1e-4)
        k = 2 if getattr(self.space, "base", "r3") == "se2" else 3
        keys = np.floor(self.states[nodes, :k] / cell).astype(np.int64)
        _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        return 1.0 / counts[inv.reshape(-1)].astype(float) ** 2

    def _extend(self, nodes: np.ndarray, n: int) -> np.ndarray:
        """RRT-style extensions: for random targets in the box, step from the nearest of ``nodes``
        toward the target by about that node's clearance. Nodes with large Voronoi regions — the
        frontier of what has been explored — are extended most, which finds narrow exits that
        Gaussian samples around random nodes miss."""
        r = getattr(self.space, "radius", 0.05)
        targets = self.space.sample_uniform(n, self.box, self.rng)
        _, near = cKDTree(self.x[nodes]).query(self.space.embed(targets))
        near = nodes[np.asarray(near).reshape(-1)]
        if self.field.clearance is not None:
            missing = np.unique(near[np.isnan(self.clear[near])])
            if len(missing):
                self.clear[missing] = self.field.clearance(self.states[missing])
                self.cost_evals += len(missing)
            step = np.clip(1.5 * self.clear[near], 2 * self.p.resolution, 0.5 * r)
        else:
            step = np.full(n, 0.1 * r)
        step = step * np.exp(self.rng.normal(0.0, 0.4, n))
        dist = np.linalg.norm(self.space.embed(targets) - self.x[near], axis=1)
        t = np.minimum(1.0, step / np.maximum(dist, 1e-12))
        return self.space.interpolate(self.states[near], targets, t)

    def run(self) -> SearchResult:
        p, t0 = self.p, time.perf_counter()
        r = getattr(self.space, "radius", 0.05)
        scales = np.array([2 * p.resolution, 0.1 * r, 0.3 * r, r])
        self._add(self.space.sample_uniform(p.initial_uniform, self.box, self.rng), np.inf)
        self._add(self._local(self.states[:1], p.initial_local, scales), np.inf)
        incumbent, path, history, stale, rounds = np.inf, None, [], 0, 0
        while True:
            rounds += 1
            c, new_path, reached = self._dijkstra(incumbent)
            if new_path is not None:
                improved = incumbent - c
                incumbent, path = c, self.states[new_path]
                tol = p.tol_abs + p.tol_rel * abs(c - self.costs[0])
                stale = 0 if improved > tol else stale + 1
            else:
                stale += 1
            elapsed = time.perf_counter() - t0
            history.append((elapsed, incumbent, self.cost_evals))
            search_evals = p.max_evals * (1 - p.refine_fraction)
            if elapsed >= p.time_budget or len(self.states) >= p.max_nodes or self.cost_evals >= search_evals:
                break
            if path is not None and rounds >= p.min_rounds and stale >= p.patience:
                break
            m = p.round_samples
            if path is not None:
                # Around the path, most samples near its highest nodes; the rest uniform below the
                # incumbent (rejected cheaply when the cost has a lower bound).
                pc = self.field.cost(path)
                top = path[np.argsort(pc)[-max(1, len(path) // 3):]]
                seg = np.median(self.space.distance(path[:-1], path[1:])) if len(path) > 1 else r
                loc = np.array([seg / 4, seg / 2, seg, 2 * seg])
                batch = [self._local(top, m // 2, loc), self._local(path, m // 4, loc),
                         self.space.sample_uniform(m - m // 2 - m // 4, self.box, self.rng)]
            else:
                # Not escaped yet: flood outward from what the start can reach. The escape must pass
                # the reachable set's costliest, least explored places, so centres are weighted by
                # cost rank; steps follow each centre's clearance (small in narrow passages).
                reach = np.flatnonzero(reached) if reached.any() else np.zeros(1, int)
                rank = np.argsort(np.argsort(self.costs[reach])) + 1.0
                mode = self.p.explore
                if mode == "frontier":
                    batch = [self._adaptive(reach, m // 2, self._frontier_weights(reach)), self._extend(reach, m // 4),
                             self.space.sample_uniform(m - m // 2 - m // 4, self.box, self.rng)]
                else:
                    batch = [self._extend(reach, m // 2), self._adaptive(reach, m // 4, rank ** 2),
                             self.space.sample_uniform(m - m // 2 - m // 4, self.box, self.rng)]
            self._add(np.concatenate(batch), incumbent)
        if path is not None:
            budget = int(max(p.max_evals - self.cost_evals, p.refine_fraction * min(p.max_evals, 10**6)))
            path, refined = self._descend(path, budget)
            incumbent = min(incumbent, refined)
            history.append((time.perf_counter() - t0, incumbent, self.cost_evals))
        return SearchResult(
            escaped=path is not None,
            bottleneck=float(incumbent),
            start_cost=float(self.costs[0]),
            path=path if path is not None else self.states[:1],
            seconds=time.perf_counter() - t0,
            rounds=rounds,
            nodes=len(self.states),
            edges_checked=self.edges_checked,
            cost_evals=self.cost_evals,
            history=history,
        )
