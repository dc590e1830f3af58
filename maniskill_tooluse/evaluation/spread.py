"""A study's plans and episodes spread over an engine's workers (``tooluse-eval --engine ray``).

The study itself (:func:`~.study.run_method`, :func:`~.study.run_per_tool`) stays as it is: it asks for its
parts by name (a plan, a plan's reference execution, a reading's episodes) and computes the missing ones
in order. :func:`spread` computes those parts first, on the engine, and hands the study a view in which
they are present; the study then assembles exactly what it would have computed itself:

1. the missing plans, one per task (each keeps ``workers`` CPUs: its trajectory optimizer's rollout pool);
2. the missing reference executions and episodes of every plan, one item per episode, in chunks. An
   episode is a pure function of (plan, disturbance seed, reading, episode index): every execution starts
   from a freshly rebuilt scene, so it does not matter which worker ran it or what that worker ran before.

Parts are saved (``Parts``) as they are completed, so an interrupted spread resumes like a local study.
The episodes a recorder records (``recorded``: the first plan's first episodes at the primary reading) are
run here, in the driver, with their recorders, as the local study runs them. Every plan of one spread is
the engine's shared input (sent once per worker).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ..engines import Work
from .disturbance import Reading
from .study_parts import eval_name, plan_part, reading_part, reference_part


@dataclass
class PlanJob:
    """One plan of a study and what is measured on it, named as the study names its parts."""
    plan_name: str            # the plan's part
    prefix: str               # of its reference and reading parts
    task: str
    method: str
    seed: int
    plan_kwargs: dict         # make_plan's
    catch_all: bool           # a planning crash is a result (the study's plans) or an error (per tool)
    readings: list            # the first is the primary
    episodes: int
    dseed: int                # the disturbance seed
    sweep: list = field(default_factory=list)
    sweep_episodes: int = 0
    recorded: int | None = 0  # primary episodes the driver runs with recorders (None: not spread at all)


class PartsView:
    """The parts a spread computed (in memory, and saved to ``parts`` when given), then ``parts``."""

    def __init__(self, parts, fresh: dict):
        self.parts, self.fresh = parts, fresh

    def get(self, name: str, compute):
        if name in self.fresh:
            return self.fresh[name]
        return compute() if self.parts is None else self.parts.get(name, compute)


# --- in the workers ---------------------------------------------------------------------------
def plan_setup(shared) -> None:
    return None


def plan_item(_state, item: tuple) -> dict:
    _name, task, method, seed, kwargs, catch_all = item
    return plan_part(task, method, seed, kwargs, catch_all)


def episodes_setup(shared: dict) -> dict:
    """``shared``: {prefix: (plan, disturbance seed)} of every plan of the spread."""
    return {"plans": shared, "open": None}


def _episodes_of(state: dict, prefix: str):
    from .episodes import DisturbedEpisodes

    cur = state["open"]
    if cur is not None and cur[0] == prefix:
        return cur[1]
    if cur is not None:
        cur[1].close()
        state["open"] = None
    plan, dseed = state["plans"][prefix]
    d = DisturbedEpisodes.from_plan(plan, seed=dseed)
    state["open"] = (prefix, d)
    return d


def episodes_item(state: dict, item: tuple):
    """("reference", prefix, name) → the reference part; ("episode", prefix, name, reading, e) → that
    episode's EpisodeResult."""
    d = _episodes_of(state, item[1])
    if item[0] == "reference":
        return reference_part(d)
    reading, e = item[3], item[4]
    return d.run(e, reading=reading)


# --- in the driver ----------------------------------------------------------------------------
@dataclass
class _Reading:
    job: PlanJob
    reading: Reading
    n: int
    paths: bool
    local: int                                   # episodes 0 … local-1 run in the driver (recorded)
    results: dict = field(default_factory=dict)  # episode -> EpisodeResult


def sweep_parts(job: PlanJob) -> list:
    """The sweep points that need episodes of their own: a point equal to a reading with at least as many
    episodes takes that reading's first ones (as :func:`~.study.evaluate_plan_run` does)."""
    keys = {r.key for r in job.readings}
    return [p for p in job.sweep if not (p.key in keys and job.episodes >= job.sweep_episodes)]


def spread(engine, jobs: list[PlanJob], parts=None, *, progress: bool = False, recorder_for=None,
           desc: str = "study") -> PartsView:
    """Compute the parts of ``jobs`` missing from ``parts`` on ``engine`` (see the module docstring)."""
    from tqdm import tqdm

    fresh: dict = {}

    def has(name):
        return name in fresh or (parts is not None and parts.has(name))

    def load(name):
        return fresh[name] if name in fresh else parts.load(name)

    def keep(name, value):
        fresh[name] = value
        if parts is not None and parts.save(name, value):
            parts.computed.append(name)

    # 1. plans
    todo = [j for j in jobs if not has(j.plan_name)]
    if todo:
        cpus = max(int(j.plan_kwargs.get("workers", 1)) for j in todo)
        bar = tqdm(total=len(todo), desc=f"{desc} plans", disable=not progress, leave=False)

        def on_plan(item, value):
            keep(item[0], value)
            bar.update(1)

        engine.map(Work(plan_setup, plan_item, (), None, num_cpus=cpus, name="plan", chunk=1),
                   [(j.plan_name, j.task, j.method, j.seed, j.plan_kwargs, j.catch_all) for j in todo], on_plan,
                   remaining=len(todo))
        bar.close()

    # 2. references and episodes of the plans that exist
    planned = [j for j in jobs if "plan" in load(j.plan_name)]
    items, wanted = [], {}
    for j in planned:
        ref = f"reference-{j.prefix}"
        if not has(ref):
            items.append(("reference", j.prefix, ref))
        for i, reading in enumerate(j.readings):
            local = (j.recorded if i == 0 else 0)
            if local is None:
                continue          # recorded episodes of unknown count: the study runs this reading itself
            _want(wanted, items, j, reading, j.episodes, True, min(local, j.episodes), has)
        for point in sweep_parts(j):
            _want(wanted, items, j, point, j.sweep_episodes, False, 0, has)
    if items:
        shared = {j.prefix: (load(j.plan_name)["plan"], j.dseed) for j in planned}
        bar = tqdm(total=len(items), desc=f"{desc} episodes", disable=not progress, leave=False)

        def on_episode(item, value):
            bar.update(1)
            if item[0] == "reference":
                keep(item[2], value)
                return
            w = wanted[item[2]]
            w.results[item[4]] = value
            if len(w.results) == w.n:
                keep(item[2], _part(w))

        engine.map(Work(episodes_setup, episodes_item, (), shared, name="episodes"), items, on_episode,
                   remaining=len(items))
        bar.close()
    # 3. the recorded episodes, here
    for name, w in wanted.items():
        if w.local and not has(name):
            from .episodes import DisturbedEpisodes

            with DisturbedEpisodes.from_plan(load(w.job.plan_name)["plan"], seed=w.job.dseed) as d:
                res = d.run_many(range(w.local), reading=w.reading, progress=progress,
                                 recorder_for=lambda e, m=w.job.method: recorder_for(m, e))
            w.results.update({e: r for e, r in zip(range(w.local), res)})
            keep(name, _part(w))
    return PartsView(parts, fresh)


def _want(wanted: dict, items: list, job: PlanJob, reading: Reading, n: int, paths: bool, local: int, has) -> None:
    name = eval_name(job.prefix, reading, n, job.dseed)
    if has(name) or name in wanted:
        return
    wanted[name] = _Reading(job, reading, n, paths, local)
    items += [("episode", job.prefix, name, reading, e) for e in range(local, n)]


def _part(w: _Reading) -> dict:
    res = [w.results[e] for e in range(w.n)]
    return reading_part(w.reading, res, float(sum(r.wall_seconds for r in res)), w.paths)
