"""The paper's planning study for one task (§VII-B/C): tool selection over repeated keyframe
optimizations, full plans per method (one per plan seed), and their disturbed open-loop episodes.

For each method (``mee``, ``pcc``, ``norob``, ``vlm``; ``mee_beta0`` is the β' ablation: MEE's keyframe,
the trajectory planned with β' = 0):

1. **Tool selection.** ``runs`` keyframe optimizations (``Planner(task, method, seed=s).keyframe(env)``,
   s = seed … seed+runs−1; each seed is also the scene's reset seed, so the object's start jitter varies
   between runs): how often each tool wins, and each tool's best keyframe value per run (mean, std, max
   over the runs where that tool had a feasible keyframe). ``vlm``: ``runs`` requests to the vision-language
   model instead (:func:`~maniskill_tooluse.planning.vlm.vlm_selection`, its confidences per tool), and
   every plan of step 2 plans the tool it chose most often, as NoRob does (that tool only, β = 0).
2. **Plans.** A full plan (keyframe, then trajectory) per plan seed s of ``plan_seeds`` (s is the
   scene's reset seed and the optimizers' seed, as in step 1). Without ``plan_seeds``: one plan, with
   ``plan_seed`` or else the seed of the first run that chose the method's most frequent tool (ties:
   the task's tool order).
3. **Episodes.** :class:`~.episodes.DisturbedEpisodes` of every plan, disturbance seed ``seed`` for every
   method and plan (paired: episode e has the same force sequence whatever the method, plan or reading),
   at the primary reading (the task's ``disturbance.duration``, magnitude 1), at further durations
   (``durations``), and optionally on the sweep grid (``sweep``: magnitudes × durations, ``sweep_episodes``
   each).

Across plans, :func:`over_plans` gives the mean of the per-plan mean end deviations (and of the share of
episodes lost) with a 95 % t-interval, and :func:`paired` the per-seed differences between two methods
with theirs (``docs/protocol.md``).

Every finished plan and every (plan, reading) is saved as a part (:class:`~.parts.Parts`) when
``parts`` is given, so an interrupted study resumes without recomputing them.

Optionally (``per_tool``), the paper's Fig. 5 study: an MEE plan for every tool (reach constraint off:
the figure asks how robust each tool can be, whether or not the robot reaches it) and its episodes.
"""
from __future__ import annotations

import time
import traceback as tb
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ..tasks.spec import load_task
from .disturbance import Reading, duration_label
from .episodes import DisturbedEpisodes, summarize_rows
from .study_parts import METHOD_BASE, eval_name, plan_part, reading_part, reference_part

LABEL = {"mee": "MEE", "pcc": "PCC", "norob": "NoRob", "mee_beta0": "MEE, β' = 0", "vlm": "VLM"}


# ---------------------------------------------------------------------------------------------- #
# Statistics over plans
# ---------------------------------------------------------------------------------------------- #
def t_interval(values, level: float = 0.95) -> dict:
    """Mean and the half-width of its two-sided ``level`` t-interval, ``t_{(1+level)/2, n−1} · s / √n``
    with s the sample standard deviation (ddof 1); NaN values are dropped. n < 2: half-width NaN."""
    from scipy.stats import t

    x = np.asarray([v for v in values if v is not None], float)
    x = x[np.isfinite(x)]
    n = len(x)
    mean = float(x.mean()) if n else float("nan")
    if n < 2:
        return {"n": n, "mean": mean, "ci": float("nan"), "std": float("nan")}
    s = float(x.std(ddof=1))
    return {"n": n, "mean": mean, "ci": float(t.ppf(0.5 + level / 2, n - 1) * s / np.sqrt(n)), "std": s}


def paired_difference(a: dict, b: dict, level: float = 0.95) -> dict:
    """``a − b`` per common key (plan seed) of two {seed: value} maps, with the mean and t-interval of
    the differences (:func:`t_interval`)."""
    seeds = sorted(s for s in a if s in b and a[s] is not None and b[s] is not None
                   and np.isfinite(a[s]) and np.isfinite(b[s]))
    d = [float(a[s] - b[s]) for s in seeds]
    return {"seeds": seeds, "differences": d, **t_interval(d, level)}


# ---------------------------------------------------------------------------------------------- #
# Results of one plan and of one method
# ---------------------------------------------------------------------------------------------- #
@dataclass
class PlanRun:
    """One plan of one method (plan seed ``seed``) and everything measured on it."""
    method: str
    seed: int
    plan: dict | None = None              # describe_plan(...) plus the reference execution's facts
    primary: str | None = None            # key of the primary reading in ``readings``
    readings: dict = field(default_factory=dict)   # reading key -> {reading, summary, episodes (rows), seconds}
    sweep: dict = field(default_factory=dict)      # the grid: reading key -> the same, sweep_episodes each
    error: str | None = None
    traceback: str | None = None
    seconds: dict = field(default_factory=dict)
    # for the figures (not in results.json), primary reading: tracked positions (N, 3) of the reference and
    # each episode, the tool's poses (4x4) at the start and end of the plan
    reference: np.ndarray | None = None
    paths: list = field(default_factory=list)
    tool_poses: np.ndarray | None = None

    @property
    def summary(self) -> dict | None:
        r = self.readings.get(self.primary) if self.primary else None
        return None if r is None else r["summary"]

    @property
    def episodes(self) -> list:
        r = self.readings.get(self.primary) if self.primary else None
        return [] if r is None else r["episodes"]

    def value(self, key: str | None = None, *, sweep: bool = False, field_: str = "end_deviation_mean_m"):
        """A summary figure of reading ``key`` (None: the primary) or of a sweep point."""
        src = self.sweep if sweep else self.readings
        r = src.get(self.primary if key is None else key)
        return None if r is None else r["summary"].get(field_)

    def to_json(self) -> dict:
        return {"method": self.method, "seed": self.seed, "plan": self.plan, "primary": self.primary,
                "readings": self.readings, "sweep": self.sweep, "error": self.error, "traceback": self.traceback,
                "seconds": self.seconds}


@dataclass
class MethodRun:
    """One method: its tool selection and its plans. ``plan``, ``summary``, ``episodes``, ``readings``,
    ``reference``, ``paths``, ``tool_poses`` are those of the shown plan (the first that was evaluated),
    for the one-plan tables and figures."""
    method: str
    selection: dict | None = None
    plans: list = field(default_factory=list)
    error: str | None = None
    traceback: str | None = None
    seconds: dict = field(default_factory=dict)

    @property
    def shown(self) -> PlanRun | None:
        return next((p for p in self.plans if p.summary), self.plans[0] if self.plans else None)

    @property
    def evaluated(self) -> list:
        return [p for p in self.plans if p.summary]

    def _of_shown(self, name, default=None):
        p = self.shown
        return default if p is None else getattr(p, name)

    plan = property(lambda self: self._of_shown("plan"))
    summary = property(lambda self: self._of_shown("summary"))
    episodes = property(lambda self: self._of_shown("episodes", []))
    reference = property(lambda self: self._of_shown("reference"))
    paths = property(lambda self: self._of_shown("paths", []))
    tool_poses = property(lambda self: self._of_shown("tool_poses"))

    @property
    def first_error(self) -> str | None:
        """The method's error, or its first plan's when no plan was evaluated."""
        if self.error or self.evaluated:
            return self.error
        return next((f"plan seed {p.seed}: {p.error}" for p in self.plans if p.error), None)

    @property
    def readings(self) -> dict:
        """The shown plan's other readings at the weight's magnitude, keyed by duration label
        (``physics_step``): {summary, episodes, seconds}."""
        p = self.shown
        if p is None:
            return {}
        return {duration_label(r["reading"]["duration"]): r for k, r in p.readings.items()
                if k != p.primary and r["reading"]["magnitude"] == 1.0}

    def to_json(self) -> dict:
        return {"method": self.method, "selection": self.selection, "error": self.error, "traceback": self.traceback,
                "seconds": self.seconds, "shown_plan_seed": None if self.shown is None else self.shown.seed,
                "plans": [p.to_json() for p in self.plans]}


def over_plans(run: MethodRun, key: str | None = None, *, sweep: bool = False) -> dict:
    """Per-plan mean end deviation, mean-over-steps deviation and share of episodes lost at reading ``key``
    (None: each plan's primary; ``sweep``: a grid point), and their mean ± 95 % t-interval over plans."""
    rows = [(p.seed, p.value(key, sweep=sweep), p.value(key, sweep=sweep, field_="mean_deviation_mean_m"),
             p.value(key, sweep=sweep, field_="escaped_fraction")) for p in run.plans]
    rows = [r for r in rows if r[1] is not None]
    return {"seeds": [r[0] for r in rows], "end_m": [r[1] for r in rows], "lost": [r[3] for r in rows],
            "end": t_interval([r[1] for r in rows]), "mean": t_interval([r[2] for r in rows]),
            "lost_share": t_interval([r[3] for r in rows])}


def paired(a: MethodRun, b: MethodRun, key: str | None = None, *, sweep: bool = False) -> dict:
    """Per plan seed, ``a − b`` of the mean end deviation and of the share lost (same seed: same scene and
    the same force sequences), with the mean and 95 % t-interval of the differences."""
    def by_seed(run, f):
        return {p.seed: p.value(key, sweep=sweep, field_=f) for p in run.plans if p.value(key, sweep=sweep) is not None}
    return {"end": paired_difference(by_seed(a, "end_deviation_mean_m"), by_seed(b, "end_deviation_mean_m")),
            "lost": paired_difference(by_seed(a, "escaped_fraction"), by_seed(b, "escaped_fraction"))}


# ---------------------------------------------------------------------------------------------- #
# Tool selection
# ---------------------------------------------------------------------------------------------- #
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
            p = Planner(spec.name, METHOD_BASE.get(method, method), seed=s, budget_scale=budget_scale, **shared, **kw)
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


# ---------------------------------------------------------------------------------------------- #
# Plans
# ---------------------------------------------------------------------------------------------- #
def term_shares(cost_terms: dict) -> dict:
    """|term| / Σ |terms| of Eq. (4)'s summands."""
    total = sum(abs(v) for v in cost_terms.values())
    return {k: (abs(v) / total if total > 0 else 0.0) for k, v in cost_terms.items()}


def describe_plan(plan) -> dict:
    """The plan's figures for the report: tool, keyframe, trajectory duration, cost and its terms."""
    key = plan.keyframe
    traj = plan.trajectory
    out = {"tool": plan.tool, "seed": plan.seed, "method": plan.method, "samples": int(len(plan.timed.times)),
           "steps": int(len(plan.timed.times) - 1), "duration_s": float(plan.timed.duration),
           "keyframe_value": float(key.value), "tool_values": {t: float(v) for t, v in plan.tool_values.items()},
           "s_tool": np.asarray(key.tool_values, float).tolist(),
           "s_obj": None if key.obj_state is None else np.asarray(key.obj_state, float).tolist(),
           "timings_s": {k: float(v) for k, v in plan.timings.items()},
           "info": {k: (float(v) if isinstance(v, (int, float, np.floating)) else str(v)) for k, v in plan.info.items()}}
    if traj is not None:
        terms = dict(getattr(traj, "cost_terms", {}) or {})
        out.update(cost=float(traj.cost), terms=dict(traj.terms), cost_terms=terms, term_shares=term_shares(terms),
                   robustness_sum=float(traj.terms.get("robustness", 0.0)))
    return out


def reading_list(primary, durations=None) -> list[Reading]:
    """The primary reading (``primary``: a Reading or a duration at magnitude 1) then the other
    ``durations`` at magnitude 1, without repeats."""
    first = primary if isinstance(primary, Reading) else Reading(primary, 1.0)
    out = [first]
    for d in durations or []:
        r = d if isinstance(d, Reading) else Reading(d, 1.0)
        if r not in out:
            out.append(r)
    return out


def evaluate_plan_run(pr: PlanRun, plan, *, readings: list, episodes: int, seed: int, sweep=(),
                      sweep_episodes: int = 0, parts=None, prefix: str | None = None, progress: bool = False,
                      recorder_for=None, desc: str = "episodes") -> PlanRun:
    """Fill ``pr`` with the plan's description, its reference execution and its episodes at each of
    ``readings`` (the first is the primary; ``episodes`` each) and at each ``sweep`` point
    (``sweep_episodes`` each). A sweep point equal to one of ``readings`` takes that reading's first
    episodes (the same force sequences). With ``parts``, each finished piece is saved and reused, named
    after ``prefix`` (default ``<method>-s<seed>``): two plans must not share a prefix."""
    prefix = prefix or f"{pr.method}-s{pr.seed}"
    de = None

    def episodes_():
        nonlocal de
        if de is None:
            de = DisturbedEpisodes.from_plan(plan, seed=seed)
        return de

    def get(name, compute):
        return compute() if parts is None else parts.get(name, compute)

    def reference():
        return reference_part(episodes_())

    def run(reading, n, rec=None, paths=True):
        def compute():
            t0 = time.perf_counter()
            res = episodes_().run_many(n, reading=reading, progress=progress, desc=f"{desc} ({reading.label})",
                                       recorder_for=rec)
            return reading_part(reading, res, time.perf_counter() - t0, paths)
        return compute

    try:
        pr.plan = describe_plan(plan)
        ref = get(f"reference-{prefix}", reference)
        pr.plan.update(ref["info"], reading=readings[0].to_json(), pulse=readings[0].duration)
        pr.reference = ref["positions"]
        pr.tool_poses = np.stack([plan.timed.poses[0], plan.timed.poses[-1]])
        pr.primary = readings[0].key
        for i, reading in enumerate(readings):
            rec = None
            if i == 0 and recorder_for is not None:
                rec = lambda e: recorder_for(pr.method, e)   # noqa: E731
            v = get(eval_name(prefix, reading, episodes, seed), run(reading, episodes, rec))
            if i == 0:
                pr.paths = v.get("paths", [])
                pr.seconds["per_episode"] = (float(np.mean([e["wall_seconds"] for e in v["episodes"]]))
                                             if v["episodes"] else None)
            pr.readings[reading.key] = {k: v[k] for k in ("reading", "summary", "episodes", "seconds")}
        pr.seconds["episodes"] = float(sum(r["seconds"] for r in pr.readings.values()))
        for point in sweep:
            same = pr.readings.get(point.key)
            if same is not None and len(same["episodes"]) >= sweep_episodes:   # (spread.sweep_parts: the same rule)
                rows = same["episodes"][:sweep_episodes]
                pr.sweep[point.key] = {"reading": point.to_json(), "summary": summarize_rows(rows), "episodes": rows,
                                       "seconds": 0.0, "from_reading": point.key}
                continue
            v = get(eval_name(prefix, point, sweep_episodes, seed), run(point, sweep_episodes, paths=False))
            pr.sweep[point.key] = {k: v[k] for k in ("reading", "summary", "episodes", "seconds")}
        if sweep:
            pr.seconds["sweep"] = float(sum(r["seconds"] for r in pr.sweep.values()))
    finally:
        if de is not None:
            de.close()
    return pr


def plan_tag(beta: float | None, tools: list | None) -> str:
    """What a plan's part names add after the method: ``-beta0`` (β' overridden), ``-<tool>+<tool>`` (the
    candidates, when not the task's)."""
    return ("" if beta is None else f"-beta{beta:g}") + ("" if tools is None else "-" + "+".join(tools))


def plan_and_evaluate(task: str, method: str, seed: int, *, episodes: int, dseed: int, readings: list,
                      sweep=(), sweep_episodes: int = 0, budget_scale: float = 1.0, workers: int = 1,
                      beta: float | None = None, tools: list | None = None, parts=None, progress: bool = False,
                      recorder_for=None) -> PlanRun:
    """Plan ``method`` with plan seed ``seed`` (saved as a part) and evaluate it; failures are kept in the
    PlanRun (a planning failure is deterministic and saved too, a crash is not: the next run plans again).
    ``tools``: the candidates (default the
    task's), part of the parts' names when given (the VLM's choice may change with its model)."""
    pr = PlanRun(method, int(seed))
    tag = plan_tag(beta, tools)
    kw = {} if tools is None else {"tools": list(tools)}

    def compute():
        return plan_part(task, method, seed, dict(budget_scale=budget_scale, workers=workers, progress=progress,
                                                  beta=beta, **kw))

    got = compute() if parts is None else parts.get(f"plan-{method}{tag}-s{seed}", compute)
    if "plan" not in got:
        pr.error, pr.traceback = got["error"], got["traceback"]
        return pr
    pr.seconds["plan"] = got["seconds"]
    try:
        evaluate_plan_run(pr, got["plan"], readings=readings, episodes=episodes, seed=dseed, sweep=sweep,
                          sweep_episodes=sweep_episodes, parts=parts, prefix=f"{method}{tag}-s{seed}",
                          progress=progress, recorder_for=recorder_for, desc=f"{LABEL.get(method, method)} s{seed}")
    except Exception as e:   # noqa: BLE001 — as above
        pr.error = f"evaluation crashed: {type(e).__name__}: {e}"
        pr.traceback = tb.format_exc()
    return pr


def run_method(task: str, method: str, *, runs: int, episodes: int, seed: int = 0, budget_scale: float = 1.0,
               workers: int = 1, plan_seed: int | None = None, plan_seeds: list | None = None,
               pulses: list | None = None, durations: list | None = None, primary=None, sweep=(),
               sweep_episodes: int = 0, beta: float | None = None, parts=None, progress: bool = False,
               recorder_for=None, selection: dict | None = None, engine=None, recorded: int | None = None) -> MethodRun:
    """Steps 1–3 of the module docstring for one method. ``primary``: the primary reading (default the
    task's configured duration at magnitude 1); ``durations`` (or its earlier name ``pulses``): further
    durations at magnitude 1, the first of them the primary when ``primary`` is None. ``selection``: a tool
    selection already made (``vlm``: :func:`~maniskill_tooluse.planning.vlm.vlm_selection`'s), used
    instead of making one. ``engine``: a Ray engine (:mod:`maniskill_tooluse.engines`) spreads the plans
    and their episodes over its workers first (:mod:`.spread`), with the same results; ``recorded``: how
    many of the first plan's primary episodes ``recorder_for`` records (those run here, in the driver;
    None: that reading is not spread). Tool selection runs here either way."""
    from tqdm import tqdm

    from .disturbance import configured_protocol

    run = MethodRun(method)
    tools = None
    if method == "vlm":
        # the model chooses the tool (runs seed … seed+runs−1, at least one), then every plan seed plans that
        # tool as NoRob does. Not a part: the VLM's own cache replays answers, keyed by the model.
        if selection is None:
            from ..planning.vlm import vlm_selection

            selection = vlm_selection(task, max(runs, 1), seed)
        run.selection = selection
        run.seconds["selection"] = selection["seconds"]
        tools = [selection["chosen"]]
    elif selection is not None:
        run.selection = selection
        run.seconds["selection"] = selection["seconds"]
    elif runs > 0:
        def select():
            return tool_selection(task, method, runs, seed, budget_scale=budget_scale, progress=progress)
        run.selection = select() if parts is None else parts.get(f"selection-{method}-r{runs}-d{seed}", select)
        run.seconds["selection"] = run.selection["seconds"]
    durations = list(durations or pulses or [])
    if primary is None:
        primary = Reading(durations.pop(0), 1.0) if durations else configured_protocol(load_task(task)).reading
    readings = reading_list(primary, durations)
    if plan_seeds:
        seeds = [int(s) for s in plan_seeds]
    else:
        s = plan_seed if plan_seed is not None else (run.selection or {}).get("plan_seed", seed)
        if s is None:
            run.error = f"no feasible keyframe in any of the {runs} runs: nothing to plan"
            return run
        seeds = [int(s)]
    if engine is not None and engine.name != "local":
        from .spread import PlanJob, spread

        tag, kw = plan_tag(beta, tools), ({} if tools is None else {"tools": list(tools)})
        jobs = [PlanJob(f"plan-{method}{tag}-s{s}", f"{method}{tag}-s{s}", task, method, s,
                        dict(budget_scale=budget_scale, workers=workers, progress=False, beta=beta, **kw), True,
                        readings, episodes, seed, list(sweep), sweep_episodes,
                        recorded=_recorded(recorder_for, recorded) if s == seeds[0] else 0) for s in seeds]
        parts = spread(engine, jobs, parts, progress=progress, recorder_for=recorder_for,
                       desc=LABEL.get(method, method))
    for s in tqdm(seeds, desc=f"{LABEL.get(method, method)} plans", disable=not progress or len(seeds) < 2, leave=False):
        pr = plan_and_evaluate(task, method, s, episodes=episodes, dseed=seed, readings=readings, sweep=sweep,
                               sweep_episodes=sweep_episodes, budget_scale=budget_scale, workers=workers, beta=beta,
                               tools=tools, parts=parts, progress=progress,
                               recorder_for=recorder_for if s == seeds[0] else None)
        run.plans.append(pr)
    sel = run.selection
    first = run.shown
    if sel and sel["chosen"] and first and first.plan and first.plan["tool"] != sel["chosen"] and not plan_seeds \
            and plan_seed is None:
        sel["note"] = (f"the plan of seed {first.seed} chose {first.plan['tool']}, its keyframe run chose "
                       f"{sel['chosen']} (keyframe optimization not reproducible?)")
    return run


def evaluate_plan(run: MethodRun, plan, *, episodes: int, seed: int, pulses: list | None = None,
                  durations: list | None = None, progress: bool = False, recorder_for=None,
                  desc: str = "episodes") -> MethodRun:
    """Evaluate one ready plan into ``run`` (a new PlanRun appended): the first of ``durations`` (or
    ``pulses``) is the primary reading (default: the task's configured one), the others are run on the
    same plan, reference and force sequences at the weight's magnitude."""
    from .disturbance import configured_protocol

    ds = list(durations or pulses or [])
    primary = Reading(ds.pop(0), 1.0) if ds else configured_protocol(load_task(plan.task)).reading
    pr = evaluate_plan_run(PlanRun(run.method, int(plan.seed)), plan, readings=reading_list(primary, ds),
                           episodes=episodes, seed=seed, progress=progress, recorder_for=recorder_for, desc=desc)
    run.plans.append(pr)
    return run


def _recorded(recorder_for, recorded: int | None) -> int | None:
    """Episodes of the primary reading the driver records itself: none without a recorder, all of them
    (None: the reading is not spread) when the count is not known."""
    if recorder_for is None:
        return 0
    return recorded


def per_tool_kwargs(tool: str, budget_scale: float, workers: int, progress: bool) -> dict:
    """:func:`~.study_parts.make_plan`'s arguments of the per-tool study's plan of ``tool`` (that tool only, reach off)."""
    return dict(budget_scale=budget_scale, workers=workers, progress=progress, tools=[tool], use_reach=False)


def run_per_tool(task: str, *, episodes: int, seed: int = 0, budget_scale: float = 1.0, workers: int = 1,
                 method: str = "mee", durations: list | None = None, pulses: list | None = None, parts=None,
                 progress: bool = False, engine=None) -> dict:
    """The Fig. 5 study: a ``method`` plan per tool (reach constraint off) and its episodes. ``engine``: see
    :func:`run_method`."""
    from .disturbance import configured_protocol

    spec = load_task(task)
    ds = list(durations or pulses or [])
    primary = Reading(ds.pop(0), 1.0) if ds else configured_protocol(spec).reading
    readings = reading_list(primary, ds)
    if engine is not None and engine.name != "local":
        from .spread import PlanJob, spread

        jobs = [PlanJob(f"plan-pertool-{method}-{tool}-s{seed}", f"pertool-{method}-{tool}-s{seed}", spec.name, method,
                        seed, per_tool_kwargs(tool, budget_scale, workers, False), False, readings, episodes, seed)
                for tool in spec.tools]
        parts = spread(engine, jobs, parts, progress=progress, desc="per tool")
    out = {}
    for tool in spec.tools:
        run = MethodRun(method)
        pr = PlanRun(method, seed)

        def compute():
            return plan_part(spec.name, method, seed, per_tool_kwargs(tool, budget_scale, workers, progress), catch_all=False)

        got = compute() if parts is None else parts.get(f"plan-pertool-{method}-{tool}-s{seed}", compute)
        if "plan" not in got:
            pr.error = got["error"]
        else:
            pr.seconds["plan"] = got["seconds"]
            evaluate_plan_run(pr, got["plan"], readings=readings, episodes=episodes, seed=seed, parts=parts,
                              prefix=f"pertool-{method}-{tool}-s{seed}", progress=progress, desc=f"{tool} episodes")
        run.plans.append(pr)
        out[tool] = run
    return out
