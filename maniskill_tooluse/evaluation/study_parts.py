"""The parts of a study that are computed from their inputs alone: a plan, a plan's reference execution,
a reading's episodes, and the names they are saved under. The study (:mod:`.study`) computes them in
order; :mod:`.spread` computes them on an engine's workers. Both import them from here, so neither imports
the other at module level."""
from __future__ import annotations

import time
import traceback as tb

import numpy as np

from ..execution.sim import PlanCheck
from .disturbance import Reading
from .episodes import DisturbedEpisodes, summarize
from .parts import CRASHED

METHOD_BASE = {"mee": "mee", "pcc": "pcc", "norob": "norob", "mee_beta0": "mee", "vlm": "norob"}
"""Each study method and the planner method it runs (``mee_beta0``: MEE with β' = 0 on the trajectory;
``vlm``: NoRob on the tool the VLM chose, ``planning.vlm.PLANNER_METHOD``)."""


def make_plan(task: str, method: str, seed: int, *, budget_scale: float = 1.0, workers: int = 1,
              progress: bool = False, beta: float | None = None, **planner_kwargs):
    """A full plan of ``method`` (a :data:`METHOD_BASE` key) with plan seed ``seed``; ``beta`` overrides
    the trajectory's β' (``mee_beta0``: 0). Candidates are checked by executing them as the evaluation
    does (``execution.sim.PlanCheck``)."""
    from ..planning.planner import Planner

    if method == "mee_beta0":
        beta = 0.0
    with PlanCheck(task, seed, "direct") as check:
        p = Planner(task, METHOD_BASE.get(method, method), seed=seed, workers=workers, budget_scale=budget_scale,
                    progress=progress, check=check, **planner_kwargs)
        if beta is not None:
            if not hasattr(p.tc, "beta"):
                raise ValueError(f"{task}'s trajectory has no β' to override")
            p.tc.beta = float(beta)   # the keyframe stays the method's own (MEE-guided for mee_beta0)
        return p.plan()


def plan_part(task: str, method: str, seed: int, kwargs: dict, catch_all: bool = True) -> dict:
    """A plan's part: {plan, seconds}, or {error, traceback} when planning failed (a deterministic
    :class:`~maniskill_tooluse.planning.errors.PlanningError`, or with ``catch_all`` any crash: one plan's
    crash must not lose the other plans' hours; a crash is marked :data:`~.parts.CRASHED`, so it is not kept
    as a part and the next run plans that seed again). ``kwargs``: :func:`make_plan`'s."""
    from ..planning.errors import PlanningError

    t0 = time.perf_counter()
    try:
        plan = make_plan(task, method, seed, **kwargs)
    except PlanningError as e:
        return {"error": str(e), "traceback": None}
    except Exception as e:   # noqa: BLE001 — see the docstring
        if not catch_all:
            raise
        return {"error": f"planning crashed: {type(e).__name__}: {e}", "traceback": tb.format_exc(), CRASHED: True}
    return {"plan": plan, "seconds": time.perf_counter() - t0}


def eval_name(prefix: str, reading: Reading, episodes: int, seed: int) -> str:
    """The part of ``episodes`` episodes at ``reading`` of the plan ``prefix``, disturbance seed ``seed``."""
    return f"eval-{prefix}-{reading.key}-n{episodes}-d{seed}"


def reference_part(d: DisturbedEpisodes) -> dict:
    """The reference execution's part: its tracked positions and facts, with an undisturbed repeat that must
    not deviate (the determinism check)."""
    t0 = time.perf_counter()
    ref = d.reference()
    check = d.run(None)
    return {"positions": ref.positions, "seconds": time.perf_counter() - t0, "info": {
        "undisturbed_repeat_max_deviation_m": float(check.deviation.max()), "tracked": d.tracked,
        "control_samples": int(len(ref.times)), "reference_escaped": bool(ref.escaped),
        "reference_final_com": [float(x) for x in ref.final_com],
        "reference_success": bool(ref.info["evaluation"].get("success", False))}}


def reading_part(reading: Reading, results: list, seconds: float, paths: bool = True) -> dict:
    """A reading's part from its episodes' results (in episode order): summary, rows and, for the readings
    (not the sweep's grid points), the object's paths for the figures."""
    return {"reading": reading.to_json(), "summary": summarize(results), "episodes": _episode_rows(results),
            "seconds": seconds, "paths": [r.positions.astype(np.float32) for r in results] if paths else []}


def _episode_rows(results) -> list:
    return [{"episode": r.episode, "end_m": r.end_deviation, "mean_m": r.mean_deviation, "escaped": r.escaped,
             "final_com": [float(x) for x in r.final_com], "stopped": r.stopped, "reason": r.reason,
             "compensation_N": float(r.compensation[2]), "pushes": r.info.get("pushes"),
             "truncated_pushes": r.info.get("truncated"), "wall_seconds": r.wall_seconds} for r in results]
