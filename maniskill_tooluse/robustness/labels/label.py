"""One robustness label for one configuration: minimum escape energy (MEE) or partial caging
clearance (PCC), with the paper's definitions (Preliminary; SPEC §2).

* MEE: ``Q_mee = max_path E − E(start)`` over the cheapest collision-free escape; no escape within the
  budget → completely caged, ``q_c = 1`` and ``Q_mee = inf``.
* PCC: the escape maximizing its smallest clearance has clearance ε* (a minimax search on −clearance);
  any dilation ε > ε* blocks every escape, so ε_min = ε*. With ε_col the start's clearance, the object
  is partially caged (``q_pc = 1``, ``Q_pcc = −ε_min``) when ε_min < ε_col (a dilation in [0, ε_col]
  cages it without touching it); otherwise ``q_pc = 0`` and ``Q_pcc`` is undefined (NaN). No escape at
  all (a complete cage) gives ε_min = 0.
* Out of budget: a search that found no escape before its roadmap had its guaranteed share of the
  budget (``SearchParams.roadmap_share``; the time cap cut it short) proves nothing. Its label is
  ``budget_out`` (column, True), neither caged nor free: ``caged`` False and ``value`` NaN, left out of
  training and counted by the dataset summary.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from ..search.bitstar import bitstar_search
from ..search.bottleneck import BottleneckSearch, SearchParams
from .physics_escape import PhysicsEscapes
from ..problem import EscapeProblem

METRICS = ("mee", "pcc")
METHODS = ("roadmap", "bitstar")


@dataclass
class Label:
    caged: bool          # q_c (MEE) or q_pc (PCC)
    value: float         # Q_mee (J, inf when caged) or Q_pcc (m, NaN when not partially caged)
    seconds: float
    start_cost: float    # E(start) (J) or ε_col (m)
    bottleneck: float    # highest energy on the path (J) or ε* (m)
    nodes: int
    edges: int
    evals: int
    rounds: int
    physics: float | None = None   # with physics escapes: their best (J above the start; inf: none; NaN: not tried)
    budget_out: bool | None = None  # True: stopped for lack of budget, no verdict (absent otherwise)

    def as_row(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}


def check_start(problem: EscapeProblem, start: np.ndarray) -> None:
    if problem.collides(start[None])[0]:
        raise ValueError("the start configuration is in collision with the tool; labels need a collision-free start")


def label_mee(problem: EscapeProblem, start: np.ndarray, params: SearchParams, rng: np.random.Generator,
              method: str = "roadmap", physics: "PhysicsEscapes | None" = None, routes=()) -> Label:
    """``physics``: when the walks do not settle the label, the simulator's escapes (:mod:`.physics_escape`)
    are tried next; a checked one is the label (an upper bound, as a roadmap path is) and the roadmap
    runs only when no push escapes. On 40 held shovel starts every physics bound was below the roadmap's
    label (median 0.15 against 37 mJ). ``routes``: known escape paths the roadmap starts with (:mod:`.routes`)."""
    check_start(problem, start)
    t0 = time.perf_counter()
    if method == "bitstar":
        r = bitstar_search(problem.space, problem.mee_field(), problem.escaped, problem.search_box(), start,
                           time_budget=params.time_budget, resolution=params.resolution,
                           seed=int(rng.integers(2**31)))
    elif method == "roadmap":
        field = problem.mee_field()
        tried = {}

        def from_physics(level):
            tried["result"] = ph = physics.best(start, field, params.resolution, level)
            return (ph.bottleneck, ph.path) if ph.path is not None else None
        r = BottleneckSearch(problem.space, field, problem.escaped, problem.search_box(), start, params, rng,
                             escape_source=from_physics if physics is not None else None, routes=routes).run()
    else:
        raise ValueError(f"unknown search method {method!r}; allowed: {', '.join(METHODS)}")
    bound = None
    if physics is not None:   # NaN: not tried (the walks settled the label); inf: no push escaped
        ph = tried.get("result") if method == "roadmap" else None
        bound = float("nan") if ph is None else float(ph.bottleneck - r.start_cost)
    out = bool(getattr(r, "starved", False))
    return Label(
        caged=not r.escaped and not out, value=float("nan") if out else r.value, seconds=time.perf_counter() - t0,
        start_cost=r.start_cost, bottleneck=r.bottleneck, nodes=r.nodes, edges=r.edges_checked, evals=r.cost_evals,
        rounds=r.rounds, physics=bound, budget_out=True if out else None,
    )


def label_pcc(problem: EscapeProblem, start: np.ndarray, params: SearchParams, rng: np.random.Generator,
              tol: float = 5e-4) -> Label:
    """``tol`` (m): ε_min must be below ε_col by this much to count as partially caged.

    An escape is no partial cage exactly when it settles the search (its clearance stays within
    ``tol`` of ε_col, up to the search's numeric slack ``params.tol_abs``): the label asks the search,
    so the two cannot disagree (a separate test without the slack once called walks that ended a
    fraction of a micrometre past ``tol`` partial cages: 11 of the slatwall hook's 1000 labels)."""
    check_start(problem, start)
    t0 = time.perf_counter()
    eps_col = float(problem.clearance(start[None])[0])
    search = BottleneckSearch(problem.space, problem.clearance_field(tol), problem.escaped, problem.search_box(),
                              start, params, rng)
    r = search.run()
    if r.escaped:
        eps_min, partial = -r.bottleneck, not search.settles(r.bottleneck)
    elif r.starved:   # out of budget: no verdict
        eps_min, partial = float("nan"), False
    else:   # a complete cage: any dilation blocks every escape
        eps_min = 0.0
        partial = eps_min < eps_col - tol - params.tol_abs
    return Label(
        caged=bool(partial), value=-eps_min if partial else float("nan"), seconds=time.perf_counter() - t0,
        start_cost=eps_col, bottleneck=eps_min, nodes=r.nodes, edges=r.edges_checked, evals=r.cost_evals,
        rounds=r.rounds, budget_out=True if r.starved else None,
    )
