"""Bottleneck (minimax) path search on a lazily checked, incrementally refined roadmap.

Finds a path from a start to an "escaped" region minimizing the highest cost along it — the minimum
escape energy when the cost is the object's energy, or the maximum-clearance escape when the cost is
minus the clearance. Parts are composed at the call site (as in OMPL): a C-space (metric,
interpolation, sampling), a cost field (``inf`` where the configuration is invalid, i.e. in
collision), an escaped predicate and sampling bounds; the search never knows which problem it solves.

Algorithm. Each round samples configurations, keeps the valid ones as roadmap nodes and joins every
node to its k nearest neighbours. Until an escape is connected, a round only grows the set of nodes
connected to the start (a flood that checks, per unreached neighbour, one edge at a time: about one
check per node). Once an escaped node is connected, a lazy minimax Dijkstra from the start finalizes
nodes in order of the smallest bottleneck at which they are reachable and checks an edge only when it
reaches the front of the queue (edges into nodes already reached are never checked). An edge check
covers collision and energy at ``resolution`` spacing, so neither an obstacle nor an energy peak between
its ends is missed; for MEE the energy part is cheap and the collision part is certified by margin
queries where there is room (see ``_check_edges_certified``). The first escaped node finalized gives
the round's answer, which is exact on that graph and, being a checked path, an upper bound on the true
value. Later rounds resample below the
current bottleneck (configurations whose cost cannot beat it are rejected before any collision check
when the cost has a cheap lower bound) and around the path's highest nodes, which lowers the bottleneck
as the roadmap densifies where it matters. The search stops at its time budget, at ``max_nodes`` or ``max_evals``, or
when ``patience`` rounds have not improved the answer by more than the tolerance. With the time budget out of
play the search is a pure function of its inputs and its random generator (reproducible labels).

If no escape is found before the budget runs out, ``escaped`` is False: for MEE that is the complete-
cage label q_c = 1 (no path within the budget, not a proof). The budget is shared with the walks
(below), but they cannot starve the roadmap: their evaluations (and nodes) count against it only while
they leave the roadmap at least ``roadmap_share`` of it (per restart); walks that spent more (a ball in
a cup under the fish's 48 batches of walks: the roadmap used to get one round, and the ball came out
caged) leave the roadmap the whole budget again, counted from where they stopped. The walks' nodes stay
in the roadmap and make its first rounds dearer, so a share is not enough there. Where the walks leave
the share, nothing changes. A search that stops before its roadmap spent that share (the time cap) is
marked ``starved``: out of budget, not caged.

Before the roadmap, fields marked ``walkable`` get a few walks that never rise above the start's cost
(plus the field's ``start_slack``; ``_walk``): one reaching the escaped region settles the answer, which
is the case for most random starts of an object on a tool. The Dijkstra runs compiled
(:mod:`.minimax_kernel`), with the edge checks handed back to Python in batches.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from . import minimax_kernel as mk
from ..cspace import Box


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
    #: ``free(states, margin) -> (B,) bool``: clearance at least ``margin`` (m). With ``exact_lower``
    #: (cost == lower_bound wherever valid, as for MEE) edges are checked by certified margins.
    free: Callable[[np.ndarray, float], np.ndarray] | None = None
    exact_lower: bool = False
    #: Whether walks that never rise above the start's cost are worth trying before the roadmap
    #: (``SearchParams.walk``): true for energies, where such walks are the object sliding or
    #: dropping off the tool, and for the clearance, where they are the object moving off without
    #: coming closer to the tool than it starts.
    walkable: bool = False
    #: An escape that never rises more than this above the start's cost settles the answer: the walks
    #: may go this high, and the search stops once it has such an escape. 0 for MEE (nothing is lower
    #: than the start); PCC's tolerance for the clearance (an escape keeping ε_col − tol is no partial
    #: cage, whatever its exact clearance).
    start_slack: float = 0.0


def edge_max_costs(space, cost: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray,
                   resolution: float) -> tuple[np.ndarray, int]:
    """(max cost along each edge a[i] -> b[i], endpoints included and interior points at most
    ``resolution`` apart; inf where any is invalid, cost evaluations spent)."""
    n = np.maximum(np.ceil(space.distance(a, b) / resolution).astype(int), 1)
    rep = np.repeat(np.arange(len(a)), n + 1)
    t = np.concatenate([np.arange(m + 1) / m for m in n])
    c = cost(space.interpolate(a[rep], b[rep], t))
    out = np.full(len(a), -np.inf)
    np.maximum.at(out, rep, c)
    return out, len(rep)


@dataclass(frozen=True)
class WalkParams:
    """The walks below the start's cost before the roadmap (:meth:`BottleneckSearch._walk`); the labels'
    ``walk`` section."""
    steps: int = 0                    # steps of each walk (0: no walks)
    walks: int = 8                    # walks per batch, each heading a different way
    candidates: int = 16              # candidates per walk and step
    down: float = 0.1                 # downward component of each walk's heading (horizontal part: 1)
    batches: int = 1                  # batches of ``walks`` walks, each with fresh headings; the next batch
                                      # starts only when every walk of the previous one has stopped


@dataclass(frozen=True)
class DescentParams:
    """The descent that lowers the roadmap's best path (:meth:`BottleneckSearch._descend`); the labels'
    ``descent`` section sets ``fails``, ``sweeps`` and ``split``."""
    share: float = 0.25               # of max_evals, kept for the descent (the roadmap rounds stop before it)
    candidates: int = 48              # candidates per descent step
    fails: int = 1                    # failed steps at a scale before the scale is halved
    sweeps: int = 1                   # descents from the first scale again while a sweep still lowers the path
    split: bool = False               # candidates in thirds: translate only, turn/joints only, both
    drop: float = 0.0                 # share of the candidates then lowered (along -z) to just above contact
    densify: bool = False             # when the sweeps stall, halve the long edges at the path's peak and
                                      # sweep again (steps from the resolution up), while the budget lasts


@dataclass
class SearchParams:
    """One search's budget and roadmap (the labels' ``search`` section, and the knobs no config sets),
    with its walks and its descent as parts of their own."""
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
    prefetch: int = 64                # unchecked queue entries whose edges are checked in one batch
    coarse_stride: int = 4            # first-stage spacing (in resolution steps) of an edge check
    margins: tuple = (16.0, 4.0)      # certified-free margins (× resolution) tried before the fine check
    angular_boost: float = 3.0        # rotation/joint step multiplier in local samples (see sample_near)
    restarts: int = 1                 # independent searches sharing the budget; the best answer wins
    roadmap_share: float = 0.5        # of the search's evaluations (max_evals less the descent's share) and
                                      # of max_nodes, per restart: walks that leave the roadmap less give
                                      # it the whole budget again after them (see the module docstring)
    walk: WalkParams = field(default_factory=WalkParams)
    descent: DescentParams = field(default_factory=DescentParams)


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
    source: str = "roadmap"           # what found the path: "walk", "roadmap" or "given" (escape_source)
    #: Why the roadmap stopped: "settled", "patience", "evals", "nodes" or "time" ("" when it did not run).
    stopped: str = ""
    #: No escape, and the roadmap stopped (at the time cap) before it had its guaranteed share of the
    #: budget: the search ran out of budget, which says nothing about a cage.
    starved: bool = False

    @property
    def value(self) -> float:
        """bottleneck - start cost (the escape energy for energy costs); inf when not escaped."""
        return self.bottleneck - self.start_cost if self.escaped else float("inf")


class BottleneckSearch:
    """One search from one start. ``run()`` returns a :class:`SearchResult`."""

    def __init__(self, space, field_: CostField, escaped: Callable[[np.ndarray], np.ndarray], box: Box,
                 start: np.ndarray, params: SearchParams | None = None, rng: np.random.Generator | None = None,
                 escape_source: Callable[[float], tuple[float, np.ndarray] | None] | None = None,
                 routes: Sequence[np.ndarray] = ()):
        """``escape_source(settle_level) -> (bottleneck, path) | None``: a checked escape from elsewhere
        (:mod:`..labels.physics_escape`), asked once when the walks do not settle the answer; when it gives one,
        that is the answer and no roadmap is grown.

        ``routes``: escape paths known from other starts of the same problem (:mod:`..labels.routes`), each a
        (P, dim) array of states. When the walks do not settle the answer, their states join the first
        round's roadmap with the edges between consecutive states; the search checks them like any
        other (a state or edge that collides is dropped), so the answer stays a checked path and an
        upper bound."""
        self.space, self.field, self.escaped_fn, self.box = space, field_, escaped, box
        self.escape_source = escape_source
        self.routes = [np.asarray(r, float).reshape(len(r), -1) for r in routes]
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
        self._indexed = 1                 # nodes [0, _indexed) have their neighbour lists
        # Roadmap edges (u < v), numbered in the order they were added: their lower bounds and, once
        # checked, their true costs (NaN while unchecked; inf when not free).
        self._eu = np.zeros(0, np.int64)
        self._ev = np.zeros(0, np.int64)
        self._elb = np.zeros(0)
        self._ew = np.zeros(0)
        self._reached = np.ones(1, bool)                     # flood state (the start), kept across rounds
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
        self._append(samples[keep], c[keep])
        return int(keep.sum())

    def _append(self, states: np.ndarray, costs: np.ndarray) -> None:
        """New roadmap nodes (valid states and their costs)."""
        self.states = np.concatenate([self.states, states])
        self.costs = np.concatenate([self.costs, costs])
        self.goal = np.concatenate([self.goal, np.asarray(self.escaped_fn(states), bool)])
        self.clear = np.concatenate([self.clear, np.full(len(states), np.nan)])
        self.x = np.concatenate([self.x, self.space.embed(states)])

    def _add_routes(self) -> None:
        """The known escape routes as roadmap nodes (the valid states; each costs one evaluation) and
        the edges between consecutive valid states, besides the nearest-neighbour edges every node gets;
        the edges are checked lazily, as the others are."""
        for route in self.routes:
            if len(route) == 0:
                continue
            c = self.field.cost(route)
            self.cost_evals += len(route)
            ok = np.isfinite(c)
            if not ok.any():
                continue
            n0 = len(self.states)
            self._append(route[ok], c[ok])
            self._neighbours()
            node = np.full(len(route), -1, np.int64)
            node[ok] = n0 + np.arange(int(ok.sum()))
            chain = np.flatnonzero(ok[:-1] & ok[1:])
            us, vs = node[chain], node[chain + 1]
            mine = self._eu >= n0   # the new nodes' edges (u < v): skip chain edges already among them
            have = set(zip(self._eu[mine].tolist(), self._ev[mine].tolist()))
            new = np.array([(u, v) not in have for u, v in zip(us.tolist(), vs.tolist())], bool)
            us, vs = us[new], vs[new]
            if len(us):
                self._add_edges(us, vs)

    def _neighbours(self) -> None:
        """Roadmap edges, extended incrementally: only nodes added since the last call are queried
        (their k nearest among all nodes); edges are symmetric."""
        n = len(self.states)
        if self._indexed < n:
            x = self.x
            k = min(self.p.k + 1, n)
            _, idx = cKDTree(x).query(x[self._indexed:], k=k)
            idx = np.asarray(idx).reshape(n - self._indexed, -1)
            rows = np.repeat(np.arange(self._indexed, n), idx.shape[1])
            cols = idx.reshape(-1)
            ok = (cols != rows) & (cols < n)
            # Every edge touching a new node is new; a pair found from both ends is kept once.
            pairs = np.unique(np.stack([np.minimum(rows[ok], cols[ok]), np.maximum(rows[ok], cols[ok])], 1), axis=0)
            self._indexed = n
            if len(pairs):
                self._add_edges(pairs[:, 0], pairs[:, 1])

    def _add_edges(self, us: np.ndarray, vs: np.ndarray) -> None:
        """New unchecked roadmap edges us[i] -> vs[i] (u < v) with their lower bounds: the cheap bound
        (the energy without the collision check) at the ends and three interior points when the field
        has one, else the ends' costs. The edge's cost is the maximum over all its check points, so this
        is a lower bound, and usually tight (the check computes the exact value; the search requeues
        the edge if it is higher)."""
        if self.field.lower_bound is not None:
            lb = self._edge_lower(us, vs, interior=3)
        else:
            lb = np.maximum(self.costs[us], self.costs[vs])
        self._eu = np.concatenate([self._eu, us])
        self._ev = np.concatenate([self._ev, vs])
        self._elb = np.concatenate([self._elb, lb])
        self._ew = np.concatenate([self._ew, np.full(len(us), np.nan)])

    def _flood(self) -> np.ndarray:
        """Nodes connected to the start by checked collision-free edges (any cost): the reachable set
        while no escape is known. Grows the previous round's set, checking for each unreached node
        next to it one edge at a time (the cheapest by lower bound), all such nodes in one batch, so
        an edge is checked only if it may connect a new node. Returns the reached mask."""
        self._neighbours()
        n = len(self.states)
        reached = np.zeros(n, bool)
        reached[: len(self._reached)] = self._reached
        eu, ev, elb = self._eu, self._ev, self._elb
        status = self._ew
        bad = np.isinf(status)
        stop_at = self._search_evals()
        while not reached[self.goal].any() and self.cost_evals < stop_at:
            ru, rv = reached[eu], reached[ev]
            cross = np.flatnonzero((ru != rv) & ~bad)
            if len(cross) == 0:
                break
            tgt = np.where(ru[cross], ev[cross], eu[cross])
            src = np.where(ru[cross], eu[cross], ev[cross])
            order = np.lexsort((elb[cross], tgt))
            first = order[np.r_[True, tgt[order][1:] != tgt[order][:-1]]]
            pick = cross[first]
            w = self._check_edges(src[first], tgt[first])
            status[pick] = w
            bad[pick] = ~np.isfinite(w)
            reached[tgt[first][np.isfinite(w)]] = True
        self._reached = reached
        return reached

    def _edge_points(self, us: np.ndarray, vs: np.ndarray, resolution: float | None = None):
        """Interior check points of edges us[i] -> vs[i], at most ``resolution`` apart: (edge index,
        step index, step count) per point."""
        d = np.linalg.norm(self.x[us] - self.x[vs], axis=1)
        n = np.maximum(np.ceil(d / (resolution or self.p.resolution)).astype(np.int64), 1)
        inner = n - 1
        total = int(inner.sum())
        rep = np.repeat(np.arange(len(us)), inner)
        first = np.cumsum(inner) - inner
        offs = np.arange(total) - np.repeat(first, inner) + 1
        return rep, offs, n[rep]

    def _edge_lower(self, us: np.ndarray, vs: np.ndarray, interior: int | None = None,
                    chunk: int = 200000) -> np.ndarray:
        """max(lower_bound) over each edge's end and check points (cheap: no collision query), or
        over its ends and ``interior`` evenly spaced check points (a lower bound of that)."""
        out = np.maximum(self.costs[us], self.costs[vs])
        if interior is not None:
            d = np.linalg.norm(self.x[us] - self.x[vs], axis=1)
            n = np.maximum(np.ceil(d / self.p.resolution).astype(np.int64), 1)
            k = np.minimum(n - 1, interior)
            rep = np.repeat(np.arange(len(us)), k)
            first = np.cumsum(k) - k
            j = np.arange(len(rep)) - np.repeat(first, k) + 1
            nn = n[rep]
            offs = np.maximum(np.round(j * nn / (k[rep] + 1)), 1)   # check-point indices
        else:
            rep, offs, nn = self._edge_points(us, vs)
        for s0 in range(0, len(rep), chunk):
            e = rep[s0:s0 + chunk]
            pts = self.space.interpolate(self.states[us[e]], self.states[vs[e]], offs[s0:s0 + chunk] / nn[s0:s0 + chunk])
            np.maximum.at(out, e, self.field.lower_bound(pts))
        return out

    def _check_edges(self, us: np.ndarray, vs: np.ndarray) -> np.ndarray:
        if self.field.free is not None and self.field.exact_lower and self.field.lower_bound is not None:
            return self._check_edges_certified(us, vs)
        return self._check_edges_dense(us, vs)

    def _check_edges_certified(self, us: np.ndarray, vs: np.ndarray) -> np.ndarray:
        """Edge costs for fields whose cost is the lower bound wherever valid (MEE): the cost is the
        lower bound's maximum over the edge's check points (cheap), or inf if the edge is not free.

        Freedom is certified coarse to fine: a configuration whose clearance is at least m (one
        ``free(·, m)`` query) clears every configuration within displacement m of it, i.e. the
        stretch |t - t0| <= m / D of an edge whose displacement bound is D (see
        ``ObjectCSpace.displacement_bound``). Each edge is covered by such balls for the margins in
        ``margins`` (× resolution), largest first; only the balls that fail are covered by the next
        margin, and what no margin clears is checked plainly at points ``resolution`` apart (by
        displacement bound, so at least as densely as the dense check). An edge is thus rejected
        only for a real collision at a check point, and accepted only if every check point is free —
        the dense check's answer, in far fewer queries where there is room."""
        a, b = self.states[us], self.states[vs]
        out = self._edge_lower(us, vs)
        self.edges_checked += len(us)
        D = np.maximum(self.space.displacement_bound(a, b), 1e-12)
        d_embed = np.maximum(np.linalg.norm(self.x[us] - self.x[vs], axis=1), 1e-12)
        res = self.p.resolution
        if self.field.clearance is not None:
            # The ends' clearances (exact distances, computed once per node) clear the stretches
            # t < c_u / D and t > 1 - c_v / D outright, and tell whether a margin is worth trying.
            self._ensure_clearance(np.concatenate([us, vs]))
            cu, cv = np.maximum(self.clear[us], 0.0), np.maximum(self.clear[vs], 0.0)
        else:
            cu = cv = np.zeros(len(us))
        room = np.maximum(cu, cv)
        seg_lo, seg_hi = np.minimum(0.98 * cu / D, 1.0), np.maximum(1.0 - 0.98 * cv / D, 0.0)
        seg_e = np.flatnonzero(seg_lo < seg_hi)
        seg_lo, seg_hi = seg_lo[seg_e], seg_hi[seg_e]
        for mult in self.p.margins:
            m = float(mult) * res
            if len(seg_e) == 0:
                break
            h = 0.98 * m / D[seg_e]                        # half-width of a ball, in t (2 % spare)
            nb = np.maximum(np.ceil((seg_hi - seg_lo) / (2 * h)).astype(np.int64), 1)
            plain = np.ceil((seg_hi - seg_lo) * d_embed[seg_e] / res) + 1
            # A margin ball must save plain points, and an end of the edge must have that much room
            # (near contact the balls would all fail and only add queries).
            use = (nb < plain) & (room[seg_e] >= m)
            rep = np.repeat(np.flatnonzero(use), nb[use])
            if len(rep) == 0:
                continue
            first = np.cumsum(nb[use]) - nb[use]
            i = np.arange(len(rep)) - np.repeat(first, nb[use])
            lo = seg_lo[rep] + 2 * i * h[rep]
            hi = np.minimum(lo + 2 * h[rep], seg_hi[rep])
            t = np.minimum(lo + h[rep], seg_hi[rep])
            e = seg_e[rep]
            ok = np.asarray(self.field.free(self.space.interpolate(a[e], b[e], t), m), bool)
            self.cost_evals += len(rep)
            # Balls that failed, plus the segments that skipped this margin, go to the next level.
            keep = np.flatnonzero(~use)
            seg_e = np.concatenate([seg_e[keep], e[~ok]])
            seg_lo = np.concatenate([seg_lo[keep], lo[~ok]])
            seg_hi = np.concatenate([seg_hi[keep], hi[~ok]])
        if len(seg_e):
            step = res / d_embed[seg_e]
            k = np.floor((seg_hi - seg_lo) / step).astype(np.int64) + 2   # both ends included
            rep = np.repeat(np.arange(len(seg_e)), k)
            first = np.cumsum(k) - k
            j = np.arange(len(rep)) - np.repeat(first, k)
            t = np.minimum(seg_lo[rep] + j * step[rep], seg_hi[rep])
            e = seg_e[rep]
            # Coarse points first, so most colliding edges are rejected on a fraction of theirs.
            stride = max(int(self.p.coarse_stride), 1)
            coarse = j % stride == 0
            for stage in (coarse, ~coarse):
                sel = np.flatnonzero(stage & np.isfinite(out[e]))
                if len(sel) == 0:
                    continue
                hit = ~np.asarray(self.field.free(self.space.interpolate(a[e[sel]], b[e[sel]], t[sel]), 0.0), bool)
                self.cost_evals += len(sel)
                out[np.unique(e[sel][hit])] = np.inf
        return out

    def _check_edges_dense(self, us: np.ndarray, vs: np.ndarray) -> np.ndarray:
        return self._check_edges_dense_at(us, vs, self.p.resolution)

    def _check_edges_dense_at(self, us: np.ndarray, vs: np.ndarray, resolution: float) -> np.ndarray:
        """Max cost along each edge (inf if any interior point is invalid), checked in one batch.

        Interior points lie at most ``resolution`` apart. They are checked in two stages: first every
        ``coarse_stride``-th point (and the middle one), then the rest only on the edges that are still
        valid, so an edge through an obstacle usually costs a fraction of its points. The result is the
        same as checking every point."""
        out = np.maximum(self.costs[us], self.costs[vs])
        self.edges_checked += len(us)
        rep, offs, nn = self._edge_points(us, vs, resolution)
        if len(rep) == 0:
            return out
        stride = max(int(self.p.coarse_stride), 1)
        coarse = (offs % stride == 0) | (offs == nn // 2)
        for stage in (coarse, ~coarse):
            sel = np.flatnonzero(stage & np.isfinite(out[rep]))
            if len(sel) == 0:
                continue
            e = rep[sel]
            pts = self.space.interpolate(self.states[us[e]], self.states[vs[e]], offs[sel] / nn[sel])
            c = self.field.cost(pts)
            self.cost_evals += len(sel)
            np.maximum.at(out, e, c)
        return out

    def _dijkstra(self, incumbent: float):
        """Minimax (bottleneck) Dijkstra from the start with lazily checked edges.

        A queue entry is an edge (u -> v) from the grown tree to a node outside it, keyed by the
        bottleneck max(level(u), w) at which it would reach v, w being the edge's cost if checked and
        otherwise the lower bound max(cost(u), cost(v)). An unchecked entry is checked only when it
        reaches the front (and then requeued with its true cost), so edges into nodes that were already
        reached are never checked — the LazyPRM idea applied to a bottleneck search. Ties (all entries
        beyond the path's highest point share its level) are broken by the edge's own cost, which
        drives the search downhill toward the escaped region. Unchecked entries at the front are
        checked ``prefetch`` at a time (one per target node) to batch the collision queries; that
        speculation never changes the result, only how many edges get checked. Returns (bottleneck,
        node path, reached mask) of the first escaped node reached below ``incumbent``, or
        (inf, None, reached).

        Runs compiled (:func:`.minimax_kernel.bottleneck_dijkstra`); this method supplies the roadmap and
        the edge checks."""
        self._neighbours()
        return mk.bottleneck_dijkstra(self._eu, self._ev, self._elb, self._ew, self.goal, float(self.costs[0]),
                                      float(incumbent), self._check_edges, batch_max=max(int(self.p.prefetch), 1))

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
        out, evals = edge_max_costs(self.space, self.field.cost, a, b, self.p.resolution)
        self.cost_evals += evals
        return out

    def _descent_candidates(self, centre: np.ndarray, scale: float) -> np.ndarray:
        """``descent.candidates`` perturbations of one path vertex. With ``descent.split``, a third only
        translate, a third only turn (about the root frame) and move joints, a third do both: in
        contact, as for a ring threaded on a hook, a mixed move usually collides where one of its parts
        alone would be free."""
        n = self.p.descent.candidates
        c = np.repeat(centre[None], n, 0)
        base = getattr(self.space, "base", "r3")
        if not self.p.descent.split or (base == "r3" and not getattr(self.space, "dof", 0)):
            return self.space.sample_near(c, scale, self.rng)   # nothing turns: plain moves
        k = n // 3
        pos = 2 if base == "se2" else 3
        move = self.space.sample_near(c[:k], scale, self.rng, 0.0)
        turn = self.space.sample_near(c[k:2 * k], scale, self.rng, self.p.angular_boost)
        turn[:, :pos] = c[k:2 * k, :pos]
        both = self.space.sample_near(c[2 * k:], scale, self.rng)
        return np.concatenate([move, turn, both])

    def _drop(self, cand: np.ndarray, depth: float, steps: int = 6) -> np.ndarray:
        """Each free candidate lowered along -z by the most of ``depth`` that stays free (bisection to
        ``depth / 2**steps``): a turned candidate resting on what supports it. A vertex on a plateau of
        the path (the object over a rim, raised by a slight tilt) is lowered by a turn only if the turn
        comes with the drop it allows; a random move rarely has both."""
        free = np.flatnonzero(np.isfinite(self.field.cost(cand)))
        self.cost_evals += len(cand)
        out = cand.copy()
        if not len(free):
            return out
        lo = np.zeros(len(free))                        # offsets known free (0: the candidate itself)
        hi = np.full(len(free), depth)                  # offsets not known to be free
        for _ in range(steps):
            mid = (lo + hi) / 2
            trial = cand[free]
            trial[:, 2] -= mid
            ok = np.isfinite(self.field.cost(trial))
            self.cost_evals += len(free)
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        out[free, 2] -= lo
        return out

    def _descend(self, path: np.ndarray, budget: int) -> tuple[np.ndarray, float]:
        """Lower a path's bottleneck by local moves of its worst vertex (an elastic-band-like descent):
        the worst point (a vertex, or an edge's interior peak inserted as a vertex) is replaced by the
        best nearby candidate whose two edges stay below the current bottleneck. The step scale starts
        at half the path's median edge and is halved after ``descent.fails`` failed steps in a row; a
        sweep ends below a quarter of the resolution, and up to ``descent.sweeps`` sweeps run while each
        still lowers the path. ``descent.drop``: that share of each step's candidates is lowered to just
        above contact (:meth:`_drop`). ``descent.densify``: when the sweeps stall, the long edges at the
        path's peak are halved (:meth:`_densify_at_peak`) and the sweeps start again, each from at least
        the resolution (a roadmap path can be so dense that half its median edge lies below the floor,
        and the descent never moved), until no edge there is long or the budget is spent. Every
        accepted path is fully checked, so the result remains an upper bound.

        Why both (issue 24): a cube over a cup's rim rests on the wall at rim + a only when flat; a
        vertex tilted by a few degrees sits a millimetre higher, and lowering it needs a turn *with*
        the drop the turn allows (a random move rarely has both), while its long edges, whose
        interpolated turns sweep the cube higher than either end, hold it up until they are split."""
        stop_at = self.cost_evals + budget
        seg = float(np.median(self.space.distance(path[:-1], path[1:]))) if len(path) > 1 else self.p.resolution
        floor = self.p.resolution / 4
        vc, em, ept, pts = self._profile(path)
        best = float(em.max()) if len(em) else float(vc.max())
        densify = bool(self.p.descent.densify)
        sweeps = 0
        while True:
            sweeps += 1
            scale, fails, sweep_start = (max(seg / 2, self.p.resolution) if densify else seg / 2), 0, best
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
                        return path, best  # the start itself is the bottleneck: nothing to lower
                cand = self._descent_candidates(path[i], scale)
                nd = int(round(self.p.descent.drop * len(cand)))
                if nd:
                    pick = self.rng.permutation(len(cand))[:nd]
                    cand[pick] = self._drop(cand[pick], 2 * scale)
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
                fails = 0 if accepted else fails + 1
                if fails >= max(int(self.p.descent.fails), 1):
                    scale, fails = scale / 2, 0
            if self.cost_evals >= stop_at:
                break
            if sweeps < max(int(self.p.descent.sweeps), 1) and best < sweep_start:
                continue              # another sweep while each still lowers the path
            if not densify:
                break
            dense = self._densify_at_peak(path, vc)
            if dense is None:
                break
            path, sweeps = dense, 0   # the denser path gets its sweeps again
            vc, em, ept, pts = self._profile(path)
        return path, best

    def _densify_at_peak(self, path: np.ndarray, vc: np.ndarray, reach: int = 2):
        """The path with a midpoint inserted in each edge within ``reach`` edges of its highest vertex
        (``vc``: the vertices' costs) that is longer than twice the resolution (None when there is none):
        a vertex over a rim is held up by its long edges, whose interpolated turns sweep the object
        higher than either end."""
        i = int(np.argmax(vc))
        lo, hi = max(i - reach, 0), min(i + reach, len(path) - 1)
        d = self.space.distance(path[lo:hi], path[lo + 1:hi + 1])
        long_ = np.flatnonzero(d > 2 * self.p.resolution) + lo
        if not len(long_):
            return None
        mids = self.space.interpolate(path[long_], path[long_ + 1], np.full(len(long_), 0.5))
        return np.insert(path, long_ + 1, mids, axis=0)

    # --- sampling strategy ------------------------------------------------------------------
    def _local(self, centres: np.ndarray, n: int, scales: np.ndarray) -> np.ndarray:
        idx = self.rng.integers(0, len(centres), n)
        sc = scales[self.rng.integers(0, len(scales), n)]
        return self.space.sample_near(centres[idx], sc, self.rng)

    def _ensure_clearance(self, nodes: np.ndarray) -> None:
        """Compute (once) the clearance of the given nodes; each counts as one evaluation."""
        missing = np.unique(nodes[np.isnan(self.clear[nodes])])
        if len(missing):
            self.clear[missing] = self.field.clearance(self.states[missing])
            self.cost_evals += len(missing)

    def _clearance_steps(self, nodes: np.ndarray) -> np.ndarray:
        """A local step (m) per node: about its clearance (1.5 ×, between 2 × resolution and half the
        object's radius; computed once per node), or a tenth of the radius for fields without one."""
        r = getattr(self.space, "radius", 0.05)
        if self.field.clearance is None:
            return np.full(len(nodes), 0.1 * r)
        self._ensure_clearance(nodes)
        return np.clip(1.5 * self.clear[nodes], 2 * self.p.resolution, 0.5 * r)

    def _adaptive(self, nodes: np.ndarray, n: int, weights: np.ndarray | None = None) -> np.ndarray:
        """n local samples around the given nodes, each drawn at about the node's clearance (between
        2 × resolution and half the object's radius), with a log-normal spread of the scale."""
        if weights is not None:
            weights = weights / weights.sum()
        pick = nodes[self.rng.choice(len(nodes), n, p=weights)]
        scale = self._clearance_steps(pick) * np.exp(self.rng.normal(0.0, 0.6, n))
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
        targets = self.space.sample_uniform(n, self.box, self.rng)
        _, near = cKDTree(self.x[nodes]).query(self.space.embed(targets))
        near = nodes[np.asarray(near).reshape(-1)]
        step = self._clearance_steps(near) * np.exp(self.rng.normal(0.0, 0.4, n))
        dist = np.linalg.norm(self.space.embed(targets) - self.x[near], axis=1)
        t = np.minimum(1.0, step / np.maximum(dist, 1e-12))
        return self.space.interpolate(self.states[near], targets, t)

    def run(self) -> SearchResult:
        """The search; with ``restarts`` > 1, that many independent searches (fresh roadmaps, the
        same generator continued, each with an equal share of ``max_evals`` and ``max_nodes``) and
        the best of their answers — each a checked path, so the minimum is still an upper bound. A
        search whose escape never rises above the start (nothing can be lower) ends the restarts."""
        p = self.p
        if p.restarts <= 1:
            return self._run_once()
        t0 = time.perf_counter()
        share = dataclasses.replace(p, restarts=1, max_evals=max(p.max_evals // p.restarts, 1),
                                    max_nodes=max(p.max_nodes // p.restarts, 1))
        best, evals, edges, history, rounds, complete = None, 0, 0, [], 0, False
        for r in range(p.restarts):
            sub = self if r == 0 else BottleneckSearch(self.space, self.field, self.escaped_fn, self.box,
                                                       self.states[0], share, self.rng, routes=self.routes)
            sub.p = share
            res = sub._run_once()
            if res.source == "given":
                return res
            evals += res.cost_evals
            edges += res.edges_checked
            rounds += res.rounds
            complete |= not res.starved
            history += [(h[0] + (time.perf_counter() - t0 - res.seconds), h[1], h[2] + evals - res.cost_evals)
                        for h in res.history]
            if best is None or (res.escaped and (not best.escaped or res.bottleneck < best.bottleneck)):
                best = res
            if best.escaped and self.settles(best.bottleneck):
                break
            if time.perf_counter() - t0 >= p.time_budget:
                break
        # without an escape, the answer is a cage only if some restart had its whole share
        return dataclasses.replace(best, seconds=time.perf_counter() - t0, cost_evals=evals, edges_checked=edges,
                                   rounds=rounds, history=history, starved=not best.escaped and not complete)

    def _settle_level(self) -> float:
        """The highest escape that settles the answer: the start's cost (plus the field's slack)."""
        return float(self.costs[0]) + self.p.tol_abs + self.field.start_slack

    def settles(self, bottleneck: float) -> bool:
        """Whether an escape this high settles the answer (no escape can be usefully lower: MEE; no
        partial cage: PCC)."""
        return bottleneck <= self._settle_level()

    def _search_evals(self) -> float:
        """Evaluations at which the roadmap rounds stop (the descent keeps ``descent.share``): the
        search's share S of ``max_evals``, counting the walks' evaluations, while they leave the roadmap
        ``roadmap_share`` of S; past that, what the walks spent plus S (the walks would starve the
        roadmap: it gets its whole budget after them)."""
        p = self.p
        share = p.max_evals * (1 - p.descent.share)
        pre = getattr(self, "_pre_evals", 0)
        return share if pre <= (1 - p.roadmap_share) * share else pre + share

    def _search_nodes(self) -> float:
        """Nodes at which the roadmap rounds stop: ``max_nodes`` while the walks' nodes leave the roadmap
        ``roadmap_share`` of it, else the walks' nodes plus ``max_nodes``."""
        p = self.p
        pre = getattr(self, "_pre_nodes", 0)
        return p.max_nodes if pre <= (1 - p.roadmap_share) * p.max_nodes else pre + p.max_nodes

    def _walk(self) -> tuple[list[int], float] | None:
        """Walks from the start that never rise above the start's cost, each heading its own way.

        Walk w heads along d_w: a horizontal direction (evenly spread over the walks, randomly turned)
        tilted down by ``walk.down`` (horizontal only for planar objects). Each step draws candidates
        around the walk's current node at about its clearance, keeps the valid ones no costlier than
        the start as roadmap nodes, checks the edges to the few that advance most along d_w and moves
        to the one advancing most whose edge stays below that level too; a walk that finds nothing
        retries with smaller steps and stops when even small steps fail. The first walk to reach the
        escaped region settles the answer with a fully checked path: for MEE it is the start's own cost
        (no escape is cheaper than where it starts); with the field's ``start_slack`` (PCC) the walk
        may rise that much, and any escape within it settles the label. The nodes the walks added
        stay in the roadmap either way.
        When every walk of a batch has stopped, the next of ``walk.batches`` batches sets out with
        fresh headings (and the roadmap they grew so far).

        Most random starts are not held at all: the object can move aside at its height and drop.
        The roadmap finds that answer too, but only once it has sampled a connected route below the
        start's cost in the full C-space, which in 7–15 dimensions can take many rounds; a walk that
        slides sideways and down follows such a route directly. Walks cannot climb, so an object that
        is held sends every walk into a dead end, and the roadmap search takes over."""
        p = self.p
        if p.walk.steps <= 0 or not self.field.walkable:
            return None
        if self.goal[0]:
            return [0], float(self.costs[0])
        for _ in range(max(int(p.walk.batches), 1)):
            found = self._walk_batch()
            if found is not None:
                return found
        return None

    def _walk_batch(self) -> tuple[list[int], float] | None:
        """One batch of ``walk.walks`` walks from the start (see :meth:`_walk`)."""
        p = self.p
        level = self._settle_level()
        planar = getattr(self.space, "base", "r3") == "se2"
        nw, nc = max(int(p.walk.walks), 1), max(int(p.walk.candidates), 1)
        ang = 2 * np.pi * (np.arange(nw) + self.rng.random()) / nw
        if planar:
            head = np.stack([np.cos(ang), np.sin(ang)], 1)
        else:
            head = np.stack([np.cos(ang), np.sin(ang), np.full(nw, -p.walk.down)], 1)
            head /= np.linalg.norm(head, axis=1, keepdims=True)
        dim = head.shape[1]
        cur = np.zeros(nw, np.int64)
        shrink = np.ones(nw)
        top = np.full(nw, float(self.costs[0]))
        trail = [[0] for _ in range(nw)]
        for _ in range(p.walk.steps):
            alive = np.flatnonzero(shrink >= 1 / 16)
            if len(alive) == 0:
                return None
            base = self._clearance_steps(cur[alive])
            owner = np.repeat(alive, nc)
            centres, scale = self.states[cur[owner]], np.repeat(base * shrink[alive], nc)
            # Half the candidates only translate (in contact, most turns and joint moves collide).
            half = np.arange(len(owner)) % 2 == 0
            cand = np.empty_like(centres)
            cand[half] = self.space.sample_near(centres[half], scale[half], self.rng, 0.0)
            cand[~half] = self.space.sample_near(centres[~half], scale[~half], self.rng, p.angular_boost)
            # Which candidates _add keeps (valid, not above the level) is recomputed here, so each new
            # node is known by its walk.
            n0 = len(self.states)
            c = self.field.cost(cand)
            keep = np.isfinite(c) & (c <= level)
            self.cost_evals += len(cand)
            if keep.any():
                self._append(cand[keep], c[keep])
            nodes, owner = np.arange(n0, len(self.states)), owner[keep]
            adv = np.einsum("ij,ij->i", self.states[nodes, :dim] - self.states[cur[owner], :dim], head[owner])
            # Per walk, the 4 candidates advancing most (and advancing at all) get their edges checked.
            order = np.lexsort((-adv, owner))
            rank = np.arange(len(order)) - np.searchsorted(owner[order], owner[order])
            pick = order[(rank < 4) & (adv[order] > 0)]
            w = self._check_edges(cur[owner[pick]], nodes[pick]) if len(pick) else np.zeros(0)
            ok = pick[w <= level]
            w_ok = w[w <= level]
            moved = np.zeros(nw, bool)
            for k in np.argsort(-adv[ok], kind="stable"):
                wk = owner[ok[k]]
                if moved[wk]:
                    continue
                moved[wk] = True
                cur[wk] = nodes[ok[k]]
                top[wk] = max(top[wk], float(w_ok[k]))
                trail[wk].append(int(cur[wk]))
                if self.goal[cur[wk]]:
                    return trail[wk], float(top[wk])
            shrink[moved] = 1.0
            shrink[alive[~moved[alive]]] /= 2
        return None

    def _run_once(self) -> SearchResult:
        p, t0 = self.p, time.perf_counter()
        walk = self._walk()
        if walk is not None:
            nodes, top = walk
            return SearchResult(escaped=True, bottleneck=top, start_cost=float(self.costs[0]), path=self.states[nodes],
                                seconds=time.perf_counter() - t0, rounds=0, nodes=len(self.states),
                                edges_checked=self.edges_checked, cost_evals=self.cost_evals,
                                history=[(time.perf_counter() - t0, top, self.cost_evals)], source="walk")
        given = self.escape_source(self._settle_level()) if self.escape_source is not None else None
        if given is not None:
            top, path = given
            return SearchResult(escaped=True, bottleneck=float(top), start_cost=float(self.costs[0]), path=path,
                                seconds=time.perf_counter() - t0, rounds=0, nodes=len(self.states),
                                edges_checked=self.edges_checked, cost_evals=self.cost_evals,
                                history=[(time.perf_counter() - t0, float(top), self.cost_evals)], source="given")
        r = getattr(self.space, "radius", 0.05)
        scales = np.array([2 * p.resolution, 0.1 * r, 0.3 * r, r])
        # what the walks spent: the roadmap's guaranteed share is counted from here
        self._pre_evals, self._pre_nodes = self.cost_evals, len(self.states)
        self._add(self.space.sample_uniform(p.initial_uniform, self.box, self.rng), np.inf)
        self._add(self._local(self.states[:1], p.initial_local, scales), np.inf)
        self._add_routes()
        incumbent, path, history, stale, rounds = np.inf, None, [], 0, 0
        search_evals, search_nodes = self._search_evals(), self._search_nodes()
        stopped = ""
        while True:
            rounds += 1
            if path is None and not self._flood()[self.goal[: len(self._reached)]].any():
                # No escape connected yet: the flood's reachable set is all the round needs.
                c, new_path, reached = np.inf, None, self._reached
            else:
                c, new_path, reached = self._dijkstra(incumbent)
            if new_path is not None:
                improved = incumbent - c
                incumbent, path, path_costs = c, self.states[new_path], self.costs[new_path]
                tol = p.tol_abs + p.tol_rel * abs(c - self.costs[0])
                stale = 0 if improved > tol else stale + 1
            else:
                stale += 1
            elapsed = time.perf_counter() - t0
            history.append((elapsed, incumbent, self.cost_evals))
            if self.cost_evals >= search_evals or len(self.states) >= search_nodes or elapsed >= p.time_budget:
                stopped = ("evals" if self.cost_evals >= search_evals else
                           "nodes" if len(self.states) >= search_nodes else "time")
                break
            if path is not None and rounds >= p.min_rounds and stale >= p.patience:
                stopped = "patience"
                break
            if path is not None and self.settles(incumbent):
                stopped = "settled"
                break   # the path never rises above the start (or its slack): that settles the answer
            m = p.round_samples
            if path is not None:
                # Around the path, most samples near its highest nodes; the rest uniform below the
                # incumbent (rejected cheaply when the cost has a lower bound).
                top = path[np.argsort(path_costs)[-max(1, len(path) // 3):]]
                seg = np.median(self.space.distance(path[:-1], path[1:])) if len(path) > 1 else r
                loc = np.array([seg / 4, seg / 2, seg, 2 * seg])
                batch = [self._local(top, m // 2, loc), self._local(path, m // 4, loc),
                         self.space.sample_uniform(m - m // 2 - m // 4, self.box, self.rng)]
            else:
                # Not escaped yet: flood outward from what the start can reach, favouring its least
                # explored places (coverage cells); steps follow each centre's clearance (small in
                # narrow passages).
                reach = np.flatnonzero(reached) if reached.any() else np.zeros(1, int)
                batch = [self._adaptive(reach, m // 2, self._frontier_weights(reach)), self._extend(reach, m // 4),
                         self.space.sample_uniform(m - m // 2 - m // 4, self.box, self.rng)]
            self._add(np.concatenate(batch), incumbent)
        if path is not None:
            budget = int(max(p.max_evals - self.cost_evals, p.descent.share * min(p.max_evals, 10**6)))
            path, refined = self._descend(path, budget)
            incumbent = min(incumbent, refined)
            history.append((time.perf_counter() - t0, incumbent, self.cost_evals))
        # Out of budget rather than caged: no escape, and the roadmap was cut off (the time cap) before
        # it spent its guaranteed share of the evaluations or of the nodes.
        starved = path is None and stopped == "time" and \
            self.cost_evals - self._pre_evals < p.roadmap_share * p.max_evals * (1 - p.descent.share) and \
            len(self.states) - self._pre_nodes < p.roadmap_share * p.max_nodes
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
            stopped=stopped,
            starved=starved,
        )
