"""The paper's planning study for one task (§VII-A/B): tool selection over repeated keyframe
optimizations, one full plan per method, and its disturbed open-loop episodes.

For each method (``mee``, ``pcc``, ``norob``):

1. **Tool selection.** ``runs`` keyframe optimizations (``Planner(task, method, seed=s).keyframe(env)``,
   s = seed … seed+runs−1; each seed is also the scene's reset seed, so the object's start jitter varies
   between runs): how often each tool wins, and each tool's best keyframe value per run (mean, std, max
   over the runs where that tool had a feasible keyframe).
2. **Plan.** A full plan (keyframe, then trajectory) with the seed of the first run that chose the
   method's most frequent tool (ties: the task's tool order), or with ``plan_seed`` when given.
3. **Episodes.** :class:`~.episodes.DisturbedEpisodes` of that plan, disturbance seed ``seed`` for every
   method (paired: episode e has the same force sequence whatever the method).

Optionally (``per_tool``), the paper's Fig. 4 study: an MEE plan for every tool (reach constraint off:
the figure asks how robust each tool can be, whether or not the robot reaches it) and its episodes.
"""
from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ..execution.sim import PlanCheck
from ..tasks.spec import load_task
from .episodes import DisturbedEpisodes, summarize


@dataclass
class MethodRun:
    """Everything measured for one method (or one tool in the per-tool study)."""
    method: str
    selection: dict | None = None
    plan: dict | None = None
    summary: dict | None = None
    episodes: list = field(default_factory=list)      # per episode: {episode, end_m, mean_m, escaped, ...}
    # further readings of the force timing (disturbance pulse -> {"summary", "episodes"}) for the same
    # plan and force sequences; ``summary``/``episodes`` above are the first (primary) reading's
    readings: dict = field(default_factory=dict)
    error: str | None = None
    traceback: str | None = None                       # of an unexpected failure (kept in results.json)
    seconds: dict = field(default_factory=dict)
    # for the figures (not in results.json): tracked positions (N, 3) of the reference and each episode,
    # and the tool's poses (4x4) at the start and end of the plan
    reference: np.ndarray | None = None
    paths: list = field(default_factory=list)
    tool_poses: np.ndarray | None = None

    def to_json(self) -> dict:
        return {"method": self.method, "selection": self.selection, "plan": self.plan, "summary": self.summary,
                "episodes": self.episodes, "readings": self.readings, "error": self.error,
                "traceback": self.traceback, "seconds": self.seconds}


def tool_selection(task: str, method: str, runs: int, seed: int = 0, *, budget_scale: float = 1.0,
                   progress: bool = False, planner_kwargs: dict | None = None) -> dict:
    """``runs`` keyframe optimizations with seeds seed … seed+runs−1 (see the module docstring)."""
    from tqdm import tqdm

    from ..planning.planner import Planner
    from ..tasks.direct import make_direct_env

    spec = load_task(task)
    kw = dict(planner_kwargs or {})
    env = None
    records = []
    shared = {}
    try:
        for s in tqdm(range(seed, seed + runs), desc=f"{method} keyframes", disable=not progress, leave=False):
            p = Planner(spec.name, method, seed=s, budget_scale=budget_scale, **shared, **kw)
            if not shared:
                # models and reach checkers are the same for every seed: build them once
                shared = {"models": p.models(), "reach": p.reach()}
            if env is None:
                env = make_direct_env(spec.name, p.tools[0], s)
            else:
                env.reset(seed=s)
            t0 = time.perf_counter()
            key = p.keyframe(env)
            records.append({
                "seed": s, "tool": key.tool if key.feasible else None, "value": float(key.value),
                "per_tool": {t: float(b.value) for t, b in key.per_tool.items()},
                "feasible": {t: bool(b.feasible) for t, b in key.per_tool.items()},
                "unsettled": {t: b.unsettled_value for t, b in key.per_tool.items()},
                "seconds": time.perf_counter() - t0})
    finally:
        if env is not None:
            env.close()
    tools = list(kw.get("tools") or spec.tools)
    freq = Counter(r["tool"] for r in records)
    counts = {t: int(freq.get(t, 0)) for t in tools}
    counts["none feasible"] = int(freq.get(None, 0))
    values = {}
    for t in tools:
        v = np.array([r["per_tool"][t] for r in records if r["feasible"].get(t)], float)
        values[t] = {"feasible_runs": int(len(v)), "mean": float(v.mean()) if len(v) else None,
                     "std": float(v.std()) if len(v) else None, "max": float(v.max()) if len(v) else None}
    best = max(tools, key=lambda t: (counts[t], -tools.index(t)))
    chosen = best if counts[best] > 0 else None
    plan_seed = next((r["seed"] for r in records if r["tool"] == chosen), None) if chosen else None
    return {"runs": records, "frequency": counts, "values": values, "chosen": chosen, "plan_seed": plan_seed,
            "seconds": float(sum(r["seconds"] for r in records))}


def _episode_rows(results) -> list:
    return [{"episode": r.episode, "end_m": r.end_deviation, "mean_m": r.mean_deviation, "escaped": r.escaped,
             "final_com": [float(x) for x in r.final_com], "stopped": r.stopped, "reason": r.reason,
             "compensation_N": float(r.compensation[2]), "wall_seconds": r.wall_seconds} for r in results]


def evaluate_plan(run: MethodRun, plan, *, episodes: int, seed: int, pulses: list | None = None,
                  progress: bool = False, recorder_for=None, desc: str = "episodes") -> MethodRun:
    """Fill ``run`` with the plan's description and its disturbed episodes. ``pulses``: the force timings
    to run (``disturbance.PULSES``), the first being the primary reading (default: the task's configured
    one only); every reading uses the same plan, reference and force sequences."""
    t0 = time.perf_counter()
    key = plan.keyframe
    run.plan = {"tool": plan.tool, "seed": plan.seed, "samples": int(len(plan.timed.times)),
                "steps": int(len(plan.timed.times) - 1), "duration_s": float(plan.timed.duration),
                "keyframe_value": float(key.value), "tool_values": {t: float(v) for t, v in plan.tool_values.items()},
                "s_tool": np.asarray(key.tool_values, float).tolist(),
                "s_obj": None if key.obj_state is None else np.asarray(key.obj_state, float).tolist(),
                "timings_s": {k: float(v) for k, v in plan.timings.items()},
                "info": {k: (float(v) if isinstance(v, (int, float, np.floating)) else str(v))
                         for k, v in plan.info.items()}}
    with DisturbedEpisodes.from_plan(plan, seed=seed) as de:
        pulses = list(pulses or [de.protocol.pulse])
        de.protocol.pulse = pulses[0]
        run.plan["pulse"] = pulses[0]
        ref = de.reference()
        check = de.run(None)        # an undisturbed repeat: must not deviate (determinism check)
        results = de.run_many(episodes, progress=progress, desc=desc,
                              recorder_for=None if recorder_for is None else (lambda e: recorder_for(run.method, e)))
        run.plan["undisturbed_repeat_max_deviation_m"] = float(check.deviation.max())
        run.plan["tracked"] = de.tracked
        run.plan["control_samples"] = int(len(ref.times))
        run.plan["reference_escaped"] = bool(ref.escaped)
        run.plan["reference_final_com"] = [float(x) for x in ref.final_com]
        run.plan["reference_success"] = bool(ref.info["evaluation"].get("success", False))
        run.summary = summarize(results)
        run.episodes = _episode_rows(results)
        run.reference = ref.positions
        run.paths = [r.positions for r in results]
        run.tool_poses = np.stack([plan.timed.poses[0], plan.timed.poses[-1]])
        run.seconds["episodes"] = time.perf_counter() - t0
        run.seconds["per_episode"] = float(np.mean([r.wall_seconds for r in results])) if results else None
        for other in pulses[1:]:
            t1 = time.perf_counter()
            de.protocol.pulse = other
            res = de.run_many(episodes, progress=progress, desc=f"{desc} ({other})")
            run.readings[other] = {"summary": summarize(res), "episodes": _episode_rows(res),
                                   "seconds": time.perf_counter() - t1}
    return run


def run_method(task: str, method: str, *, runs: int, episodes: int, seed: int = 0, budget_scale: float = 1.0,
               workers: int = 1, plan_seed: int | None = None, pulses: list | None = None, progress: bool = False,
               recorder_for=None) -> MethodRun:
    """Steps 1–3 of the module docstring for one method; a planning failure is kept as ``error``."""
    from ..planning.insertion import PlanningError
    from ..planning.planner import Planner

    run = MethodRun(method)
    if runs > 0:
        run.selection = tool_selection(task, method, runs, seed, budget_scale=budget_scale, progress=progress)
        run.seconds["selection"] = run.selection["seconds"]
    s = plan_seed if plan_seed is not None else (run.selection or {}).get("plan_seed", seed)
    if s is None:
        run.error = f"no feasible keyframe in any of the {runs} runs: nothing to plan"
        return run
    t0 = time.perf_counter()
    try:
        with PlanCheck(task, s, "direct") as check:
            plan = Planner(task, method, seed=s, workers=workers, budget_scale=budget_scale, progress=progress,
                           check=check).plan()
    except PlanningError as e:
        run.error = str(e)
        return run
    except Exception as e:   # noqa: BLE001 — one method's crash must not lose the other methods' hours
        import traceback

        run.error = f"planning crashed: {type(e).__name__}: {e}"
        run.traceback = traceback.format_exc()
        return run
    run.seconds["plan"] = time.perf_counter() - t0
    if run.selection and run.selection["chosen"] and plan.tool != run.selection["chosen"] and plan_seed is None:
        run.selection["note"] = (f"the plan of seed {s} chose {plan.tool}, its keyframe run chose "
                                 f"{run.selection['chosen']} (keyframe optimization not reproducible?)")
    try:
        return evaluate_plan(run, plan, episodes=episodes, seed=seed, pulses=pulses, progress=progress,
                             recorder_for=recorder_for, desc=f"{method} episodes")
    except Exception as e:   # noqa: BLE001 — as above
        import traceback

        run.error = f"evaluation crashed: {type(e).__name__}: {e}"
        run.traceback = traceback.format_exc()
        return run


def run_per_tool(task: str, *, episodes: int, seed: int = 0, budget_scale: float = 1.0, workers: int = 1,
                 method: str = "mee", pulses: list | None = None, progress: bool = False) -> dict:
    """The Fig. 4 study: a ``method`` plan per tool (reach constraint off) and its episodes."""
    from ..planning.insertion import PlanningError
    from ..planning.planner import Planner

    spec = load_task(task)
    out = {}
    for tool in spec.tools:
        run = MethodRun(method)
        t0 = time.perf_counter()
        try:
            with PlanCheck(spec.name, seed, "direct") as check:
                plan = Planner(spec.name, method, tools=[tool], seed=seed, workers=workers, budget_scale=budget_scale,
                               progress=progress, use_reach=False, check=check).plan()
        except PlanningError as e:
            run.error = str(e)
            out[tool] = run
            continue
        run.seconds["plan"] = time.perf_counter() - t0
        out[tool] = evaluate_plan(run, plan, episodes=episodes, seed=seed, pulses=pulses, progress=progress,
                                  desc=f"{tool} episodes")
    return out
