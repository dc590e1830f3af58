"""Labelled datasets: sample collision-free configurations in task bounds and label them, in parallel,
resumably, reproducibly.

Row ``i`` of a dataset is a pure function of (configs, seed, i): its random generator is
``default_rng([seed, i])``, which draws the tool's configuration, the object's start (rejection until
collision-free) and the search's samples; search budgets are counted in evaluations, not seconds. So a
run interrupted (Ctrl-C, a killed worker, a crash) and resumed with ``--resume`` yields exactly the rows
of an uninterrupted run. Rows are saved atomically (write a temporary file, then rename) every few
seconds, on interrupt and at the end, in ``data/labels/<task>/<tool>/<metric>.parquet`` with the
provenance (config, seed, budget, code version) in the Parquet metadata. Rows are labelled on an engine
(:mod:`maniskill_tooluse.engines`: local processes, or Ray with ``--engine ray``) and handed back to the
job, which alone writes the file, so the file and its rows are the same on either.
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...config import config_dir, load_yaml
from ...datasets.files import OutputLock
from ...datasets.labels import RESUME_KEYS, column_names, dataset_path, provenance, read_dataset, write_dataset
from ...engines import Work, WorkersLost
from ...engines.version import code_version  # noqa: F401  (the provenance's code version; routes import it from here)
from ...tasks.spec import POSE_DIMENSIONS, load_task
from ..search.bottleneck import DescentParams, SearchParams, WalkParams
from .label import METRICS, label_mee, label_pcc
from ..problem import EscapeProblem
from .physics_escape import PhysicsEscape, PhysicsEscapes, physics_for
from .routes import RouteLibrary, RoutesConfig, load_routes, routes_path
from .settling import Settle, Settler, settler_for

SEARCH_KEYS = {
    "resolution": float, "k": int, "initial_uniform": int, "initial_local": int, "round_samples": int,
    "patience": int, "min_rounds": int, "tol_rel": float, "max_evals": int, "max_nodes": int,
}
#: The search keys that are quantities (the others are counts and fractions).
SEARCH_DIMS = {"resolution": "length"}
#: Optional search keys: absent, their SearchParams default holds and they are absent from the budget a
#: dataset records (so datasets labelled before they existed still resume).
SEARCH_OPTIONAL = {"restarts": int,   # independent roadmap searches sharing max_evals; the best answer wins
                   # the share of the search's budget the roadmap keeps, whatever the walks spend (absent: 0.5,
                   # SearchParams.roadmap_share; the shipped budgets never reach it)
                   "roadmap_share": float}
#: (min, max) of the optional search keys.
SEARCH_OPTIONAL_RANGE = {"restarts": (1, None), "roadmap_share": (0.05, 1.0)}
#: The walks that labels try before the roadmap (``BottleneckSearch._walk``): below the start's energy
#: (MEE), or never closer to the tool than the start's clearance less the PCC tolerance (PCC).
#: A key of a section is the field of the same name of SearchParams' part (``walk.steps`` is
#: ``SearchParams.walk.steps``, ``descent.fails`` is ``SearchParams.descent.fails``).
WALK_KEYS = {"steps": int, "walks": int, "candidates": int, "down": float, "batches": int}   # WalkParams field: type
WALK_OPTIONAL = ("batches",)   # absent: 1 batch (and absent from the budget a dataset records)
#: The descent that lowers the roadmap's best path (``BottleneckSearch._descend``), all keys optional:
#: absent, the descent halves its step after each failure, runs one sweep and mixes every move, and the
#: key is absent from the budget a dataset records.
DESCENT_KEYS = {"fails": int, "sweeps": int, "split": bool, "drop": (float, 0.0, 1.0),   # DescentParams field: type,
                "densify": bool}                                                          # or (type, min, max)
#: The names under which a dataset's budget (its provenance, compared key by key on ``--resume``)
#: records keys that the YAML has renamed since, so that the shipped datasets still resume:
#: ``search.time_budget`` is recorded as ``time_cap``, ``walk.walks`` as ``walk.walkers``.
RECORDED_TIME_BUDGET = "time_cap"
RECORDED_WALK_KEYS = {"walks": "walkers"}


@dataclass(frozen=True)
class Focus:
    """A share of a dataset's starts drawn in a sub-box of the task's bounds (``tasks.<Task>.focus``):
    more rows where the labels are not constant, for the network to learn from. Each row records
    whether it was drawn so (column ``focused``)."""
    fraction: float
    tool: dict        # tool variable -> (low, high)
    object: dict      # object_space offset -> (low, high)


@dataclass
class LabelConfig:
    search: SearchParams
    pcc_tol: float
    max_draws: int
    raw: dict
    focus: tuple[Focus, ...] | None = None   # boxes tried in order, each with its own share
    settle: Settle | None = None
    physics: PhysicsEscape | None = None
    routes: RoutesConfig | None = None     # MEE searches start with the pair's route library (.routes)


def load_label_config(task: str, path: str | os.PathLike | None = None) -> LabelConfig:
    """Search budgets for a task from ``configs/labels.yaml`` (its ``tasks.<Task>`` overrides applied)."""
    c = load_yaml(path or config_dir() / "labels.yaml")
    s = c.node("search")
    values = {k: s.req(k, kind, min=0, dim=SEARCH_DIMS.get(k)) for k, kind in SEARCH_KEYS.items()}
    values.update({k: s.req(k, kind, min=SEARCH_OPTIONAL_RANGE[k][0], max=SEARCH_OPTIONAL_RANGE[k][1])
                   for k, kind in SEARCH_OPTIONAL.items() if k in s})
    time_budget = s.req("time_budget", float, min=0, dim="time")
    s.done()
    w = c.node("walk")
    walk = {k: w.req(k, kind, min=0) for k, kind in WALK_KEYS.items() if k not in WALK_OPTIONAL or k in w}
    w.done()
    dn = c.node("descent", optional=True)
    descent = _keys_of(dn, DESCENT_KEYS, "descent", 1) if dn is not None else {}
    tasks = c.node("tasks")
    focus = settle = physics = routes = None
    for name in tasks.keys():
        node = tasks.node(name)
        try:
            canon = load_task(name).name
        except KeyError as e:
            raise tasks.error(name, str(e)) from None
        search, walks, descents, focus_of, settle_of, physics_of, routes_of = {}, {}, {}, None, None, None, None
        for k in node.keys():
            if k == "descent":
                descents = _keys_of(node.node("descent"), DESCENT_KEYS, "descent", 1)
            elif k == "walk":
                walks = _keys_of(node.node("walk"), WALK_KEYS, "walk", 0)
            elif k == "focus":
                focus_of = _focuses_of(node, load_task(canon))
            elif k == "settle":
                settle_of = _settle_of(node.node("settle"), load_task(canon))
            elif k == "physics_escape":
                physics_of = _physics_of(node.node("physics_escape"), load_task(canon))
            elif k == "routes":
                routes_of = _routes_of(node.node("routes"), load_task(canon))
            elif k in SEARCH_OPTIONAL:
                search[k] = node.req(k, SEARCH_OPTIONAL[k], min=SEARCH_OPTIONAL_RANGE[k][0], max=SEARCH_OPTIONAL_RANGE[k][1])
            elif k not in SEARCH_KEYS:
                raise node.error(k, f"is not a search key; allowed: {', '.join([*SEARCH_KEYS, *SEARCH_OPTIONAL])}, "
                                    "walk, descent, focus, settle, physics_escape, routes")
            else:
                search[k] = node.req(k, SEARCH_KEYS[k], min=0, dim=SEARCH_DIMS.get(k))
        node.done()
        if canon == task:
            values.update(search)
            walk.update(walks)
            descent.update(descents)
            focus, settle, physics, routes = focus_of, settle_of, physics_of, routes_of
    tasks.done()
    p = c.node("pcc")
    tol = p.req("tol", float, min=0, dim="length")
    p.done()
    sm = c.node("sampling")
    draws = sm.req("max_draws", int, min=1)
    sm.done()
    c.done()
    raw = dict(values, **{RECORDED_TIME_BUDGET: time_budget}, pcc_tol=tol, max_draws=draws,
               walk={RECORDED_WALK_KEYS.get(k, k): v for k, v in walk.items()})
    fixtures = load_task(task).escape.fixtures
    if fixtures:   # the escape problem's obstacles besides the tool: labels made without them differ
        raw["fixtures"] = list(fixtures)
    if descent:
        raw["descent"] = descent
    if focus is not None:
        boxes = [{"fraction": f.fraction, "tool": {k: list(v) for k, v in f.tool.items()},
                  "object": {k: list(v) for k, v in f.object.items()}} for f in focus]
        raw["focus"] = boxes[0] if len(boxes) == 1 else boxes   # one box: the form datasets have recorded
    if settle is not None:
        raw["settle"] = {"fraction": settle.fraction, "drop": settle.drop, "duration": settle.duration}
    if physics is not None:
        raw["physics_escape"] = {"headings": physics.headings, "accelerations": list(physics.accelerations),
                                 "duration": physics.duration, "max_lift": physics.max_lift, "lift_step": physics.lift_step}
    if routes is not None:
        raw["routes"] = routes.as_dict()
    params = SearchParams(time_budget=time_budget, **values, walk=WalkParams(**walk), descent=DescentParams(**descent))
    return LabelConfig(params, tol, draws, raw, focus, settle, physics, routes)


def _routes_of(node, spec) -> RoutesConfig:
    """A task's ``routes`` node (see :mod:`.routes`): ``starts``, ``searches``, ``max_evals`` and
    ``max_nodes`` (each >= 1), optional ``max_tries``; only for tasks whose tool has no variables (a
    route is a path of world-frame states, valid for one placement of the tool)."""
    if spec.tool_space.variables:
        names = ", ".join(v.name for v in spec.tool_space.variables)
        raise node.error("starts", f"{spec.name}'s tool moves (variables {names}): routes need a fixed tool")
    allowed = ("starts", "searches", "max_evals", "max_nodes", "max_tries")
    for k in node.keys():
        if k not in allowed:
            raise node.error(k, f"is not a routes key; allowed: {', '.join(allowed)}")
    values = {k: node.req(k, int, min=1) for k in allowed[:4]}
    values["max_tries"] = node.opt("max_tries", 400, int, min=1)
    node.done()
    return RoutesConfig(**values)


def _physics_of(node, spec) -> PhysicsEscape:
    """A task's ``physics_escape`` node (see :mod:`.physics_escape`): ``headings`` >= 1, ``accelerations``
    (× g, each > 0), ``duration`` (s, > 0), optional ``max_lift`` and ``lift_step`` (m, > 0)."""
    headings = node.req("headings", int, min=1)
    accels = node.req("accelerations", "vec", min=0)
    duration = node.req("duration", float, min=0, dim="time")
    max_lift = node.opt("max_lift", 8e-3, float, min=0, dim="length")
    lift_step = node.opt("lift_step", 5e-4, float, min=0, dim="length")
    node.done()
    if not accels or min(accels) <= 0:
        raise node.error("accelerations", f"needs at least one acceleration, each above 0, got {accels}")
    for key, v in (("duration", duration), ("lift_step", lift_step)):
        if v <= 0:
            raise node.error(key, f"must be above 0, got {v}")
    return PhysicsEscape(headings, tuple(sorted(float(a) for a in accels)), duration, max_lift, lift_step)


def _settle_of(node, spec) -> Settle:
    """A task's ``settle`` node: ``fraction`` in (0, 1], ``drop`` (m, >= 0) and ``duration`` (s, > 0);
    only for objects with a height to fall from (not the planar SE(2) ones)."""
    if spec.object_space.base == "se2":
        raise node.error("fraction", f"{spec.name}'s object is planar (se2): it has no height to settle from")
    fraction = node.req("fraction", float, min=0, max=1)
    drop = node.req("drop", float, min=0, dim="length")
    duration = node.req("duration", float, min=0, dim="time")
    node.done()
    for key, v in (("fraction", fraction), ("duration", duration)):
        if v <= 0:
            raise node.error(key, f"must be above 0, got {v}")
    return Settle(fraction, drop, duration)


def _focuses_of(task_node, spec) -> tuple[Focus, ...]:
    """A task's ``focus``: one box (a mapping) or several (a list of mappings), whose fractions sum to
    at most 1."""
    if isinstance(task_node.data.get("focus"), list):
        boxes = tuple(_focus_of(n, spec) for n in task_node.nodes("focus"))
        if not boxes:
            raise task_node.error("focus", "an empty list; give one box or several")
    else:
        boxes = (_focus_of(task_node.node("focus"), spec),)
    total = sum(b.fraction for b in boxes)
    if total > 1 + 1e-9:
        raise task_node.error("focus", f"the boxes' fractions sum to {total:g}, above 1")
    return boxes


def _focus_of(node, spec) -> Focus:
    """A task's ``focus`` node: ``fraction`` in (0, 1] and sub-ranges of its ``tool`` variables and
    ``object`` offsets, each inside the task's bounds."""
    fraction = node.req("fraction", float, min=0, max=1)
    if fraction <= 0:
        raise node.error("fraction", f"must be in (0, 1], got {fraction}")
    boxes = {}
    for part, variables in (("tool", spec.tool_space.variables), ("object", spec.object_space.bounds)):
        bounds = {v.name: (v.low, v.high) for v in variables}
        sub = node.node(part, optional=True)
        box = {}
        for k in (sub.keys() if sub is not None else []):
            if k not in bounds:
                raise sub.error(k, f"is not a {part} variable of {spec.name}; allowed: {', '.join(bounds) or 'none'}")
            lo, hi = sub.range(k, POSE_DIMENSIONS[k])
            if lo < bounds[k][0] - 1e-12 or hi > bounds[k][1] + 1e-12:
                raise sub.error(k, f"[{lo:g}, {hi:g}] is not inside the task's bounds [{bounds[k][0]:g}, {bounds[k][1]:g}]")
            box[k] = (lo, hi)
        if sub is not None:
            sub.done()
        boxes[part] = box
    node.done()
    return Focus(fraction, boxes["tool"], boxes["object"])


def _keys_of(node, keys: dict, what: str, least) -> dict:
    """The values of a node whose keys must all be in ``keys`` (config key: type, or (type, min, max));
    numbers at least ``least`` unless their key gives a range. An unknown key is named with the
    allowed ones."""
    out = {}
    for k in node.keys():
        if k not in keys:
            raise node.error(k, f"is not a {what} key; allowed: {', '.join(keys)}")
        kind = keys[k]
        if isinstance(kind, tuple):
            kind, lo, hi = kind
            out[k] = node.req(k, kind, min=lo, max=hi)
        else:
            out[k] = node.req(k, kind) if kind is bool else node.req(k, kind, min=least)
    node.done()
    return out


# --- one row ---------------------------------------------------------------------------------
def pick_focus(focus, rng: np.random.Generator) -> int:
    """The focus box a start is drawn in (-1: none, the task's bounds), by one draw from ``rng``: box k
    with probability ``focus[k].fraction``."""
    if focus is None:
        return -1
    boxes = (focus,) if isinstance(focus, Focus) else tuple(focus)
    u, acc = rng.random(), 0.0
    for k, b in enumerate(boxes):
        acc += b.fraction
        if u < acc:
            return k
    return -1


#: Tool configurations a start tries before giving up when no object fits around the one drawn.
TOOL_ATTEMPTS = 20


def sample_start(problem: EscapeProblem, rng: np.random.Generator, max_draws: int, focus=None, with_box: bool = False):
    """(tool values, collision-free object state, focused) drawn in the task's bounds; with a ``focus``
    (one :class:`Focus` or several), in box k's sub-ranges with probability ``focus[k].fraction`` (one
    more draw from ``rng``, first). A moving tool is drawn again while it overlaps a fixture of the escape
    problem (a tool through the table is no configuration to learn). ``with_box``: the fourth value is
    the box's index (-1: none)."""
    k = pick_focus(focus, rng)
    box = None if k < 0 else ((focus,) if isinstance(focus, Focus) else tuple(focus))[k]
    moving = bool(problem.spec.tool_space.variables)
    for _ in range(TOOL_ATTEMPTS if moving else 1):
        tool, drawn = _draw_tool(problem, rng, box, max_draws, moving)
        state = _draw_object(problem, rng, box, max_draws - drawn)
        if state is not None:
            out = (tool, state, k >= 0)
            return (*out, k) if with_box else out
        # no object fits around this tool (e.g. a blade drawn against the block, with the object's offsets
        # reaching into it): like a tool through a fixture, no configuration to learn; a moving tool is
        # drawn again, in the same box (rows whose first tool had room draw exactly as before)
    raise RuntimeError(f"no collision-free start found in {max_draws} draws around the tool at {tool}"
                       + (f" (and {TOOL_ATTEMPTS - 1} other tool configurations)" if moving else ""))


def _draw_tool(problem: EscapeProblem, rng: np.random.Generator, box, max_draws: int, moving: bool):
    """(tool values, draws used): set on ``problem``; a moving tool drawn again while it overlaps a fixture
    (a fixed one, a hook on its wall, is where the scene has it, touching or not)."""
    for drawn in range(1, max_draws + 1):
        tool = problem.sample_tool_values(1, rng, box.tool if box else None)[0]
        problem.set_tool(tool)
        if not moving or not problem.tool_penetrates_fixtures():
            return tool, drawn
    raise RuntimeError(f"no tool configuration clear of the fixtures in {max_draws} draws")


def _draw_object(problem: EscapeProblem, rng: np.random.Generator, box, max_draws: int):
    """A collision-free object state around the tool set on ``problem``, in batches of 64 draws while
    ``max_draws`` last; None when none is free."""
    drawn = 0
    while drawn < max_draws:
        cand = problem.sample_object_states(64, rng, box.object if box else None)
        drawn += len(cand)
        free = np.flatnonzero(~problem.collides(cand))
        if len(free):
            return cand[free[0]]
    return None


def draw_start(problem: EscapeProblem, cfg: LabelConfig, rng: np.random.Generator, settler: Settler | None = None,
               with_box: bool = False):
    """(tool values, start, focused, settled) as a dataset row draws them from its generator: the
    start of :func:`sample_start`, then, with the task's ``settle`` set, dropped onto the tool in the
    simulator for a share of the rows (by ``settler``; one is made for this row if not given, so
    callers labelling many rows pass :func:`.settling.settler_for`'s; one more draw from ``rng``,
    after the start's)."""
    tool, start, focused, box = sample_start(problem, rng, cfg.max_draws, cfg.focus, with_box=True)
    settled = False
    if cfg.settle is not None and rng.random() < cfg.settle.fraction:
        settler = settler or Settler(problem, cfg.settle)
        start, settled = settler.drop(tool, start)
    return (tool, start, focused, settled, box) if with_box else (tool, start, focused, settled)


def label_start(problem: EscapeProblem, cfg: LabelConfig, metric: str, start: np.ndarray, rng: np.random.Generator,
                physics: PhysicsEscapes | None = None, params: SearchParams | None = None,
                routes: RouteLibrary | None = None):
    """The label of ``start`` (the tool where ``problem`` has it) with the task's search (``params``
    instead when given) and, for MEE, the simulator's escapes when the task configures them (``physics``:
    :func:`.physics_escape.physics_for`'s; one is made if not given) and the pair's route library when
    the task configures routes (``routes``: :func:`routes_for`'s; required then)."""
    params = params or cfg.search
    if metric == "mee":
        if cfg.physics is not None and physics is None:
            physics = physics_for(problem, cfg.physics)
        if cfg.routes is not None and routes is None:
            raise ValueError("this task's MEE labels search with its route library: pass routes=routes_for(...)")
        return label_mee(problem, start, params, rng, physics=physics if cfg.physics is not None else None,
                         routes=routes.routes if cfg.routes is not None else ())
    return label_pcc(problem, start, params, rng, cfg.pcc_tol)


def routes_for(task: str, tool: str, cfg: LabelConfig, metric: str = "mee",
               root: str | os.PathLike | None = None) -> RouteLibrary | None:
    """The route library the (task, tool) pair's ``metric`` labels search with, or None when they use
    none (PCC labels, tasks without ``routes``). A missing library, or one built with other
    configs, is an error that names the command that builds it."""
    if metric != "mee" or cfg.routes is None:
        return None
    path = routes_path(task, tool, root)
    build = f"tooluse-label --task {task} --tool {tool} --routes"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: {task}'s MEE labels search with a route library; build it with `{build}`")
    lib = load_routes(path)
    if lib.meta.get("routes") != cfg.routes.as_dict() or lib.meta.get("budget") != cfg.raw:
        raise ValueError(f"{path} was built with other label configs; rebuild it with `{build} --overwrite`")
    if len(lib.routes) < cfg.routes.starts:
        raise ValueError(f"{path} holds {len(lib.routes)} of its {cfg.routes.starts} routes; finish it with `{build} --resume`")
    return lib


def label_row(problem: EscapeProblem, cfg: LabelConfig, metric: str, seed: int, index: int,
              settler: Settler | None = None, physics: PhysicsEscapes | None = None,
              routes: RouteLibrary | None = None) -> dict:
    rng = np.random.default_rng([seed, index])
    tool, start, focused, settled, box = draw_start(problem, cfg, rng, settler, with_box=True)
    lab = label_start(problem, cfg, metric, start, rng, physics, routes=routes)
    tool_cols, obj_cols = column_names(problem.spec, problem.space)
    row = {"index": index}
    row.update(dict(zip(tool_cols, map(float, tool))))
    row.update(dict(zip(obj_cols, map(float, start))))
    if cfg.focus is not None:
        row["focused"] = focused
        if len(cfg.focus) > 1:
            row["focus_box"] = box
    if cfg.settle is not None:
        row["settled"] = settled
    row.update(lab.as_row())
    return row


# --- the workers (of either engine) -----------------------------------------------------------
def label_setup(task: str, tool: str, metric: str, seed: int, cfg: LabelConfig, routes: RouteLibrary | None) -> dict:
    """A worker's state for labelling rows of (task, tool, metric, seed): the escape problem, the
    settler and simulator escapes the configs ask for, and the route library (``routes``, the engine's
    shared input: sent once per worker, not read from disk there)."""
    from ...geometry.registry import load_object, load_tool

    spec = load_task(task)
    problem = EscapeProblem(spec, load_object(spec.object), load_tool(tool))
    return dict(problem=problem, cfg=cfg, metric=metric, seed=seed, settler=settler_for(problem, cfg.settle),
                physics=physics_for(problem, cfg.physics) if metric == "mee" else None, routes=routes)


def label_index(w: dict, index: int) -> dict:
    """Row ``index`` (:func:`label_row`) with a worker's state."""
    return label_row(w["problem"], w["cfg"], w["metric"], w["seed"], index, w["settler"], w["physics"], w["routes"])


# --- the job ---------------------------------------------------------------------------------
def continues(path: Path, resume: bool, overwrite: bool) -> bool:
    """Whether a job writing ``path`` continues what is there. No file, or ``overwrite``, starts afresh;
    with ``overwrite`` the file stays where it is until the job saves its first rows over it (so a job
    killed before then loses nothing). An existing file without either flag, or both flags at once, is
    an error naming them."""
    if resume and overwrite:
        raise ValueError("--resume and --overwrite contradict each other: --resume continues the existing "
                         "rows, --overwrite replaces them; give one")
    if not path.exists():
        return False
    if overwrite:
        return False
    if not resume:
        raise FileExistsError(f"{path} exists; pass --resume to continue it or --overwrite to replace it")
    return True


def check_resumable(path: Path, old: dict, new: dict, keys) -> None:
    """A saved output may be continued only if its provenance agrees on ``keys``; the first that differs
    is named."""
    for k in keys:
        if old.get(k) != new[k]:
            raise ValueError(f"{path}: cannot resume, its {k} {old.get(k)!r} differs from {new[k]!r}")


class LabelJob:
    """``tooluse-label`` for one (task, tool, metric).

    The job holds its dataset's lock (:class:`~maniskill_tooluse.datasets.files.OutputLock`) from
    construction, when it reads what is there, to the end of :meth:`run`; a second job on the same
    dataset is refused with the holder's pid. A job built but not run releases it with :meth:`close`
    (or on garbage collection)."""

    def __init__(self, task: str, tool: str, metric: str, n: int, *, seed: int = 0, workers: int = 2,
                 resume: bool = False, overwrite: bool = False, out: str | os.PathLike | None = None,
                 label_config: str | os.PathLike | None = None, save_every: float = 5.0, progress: bool = True,
                 routes_root: str | os.PathLike | None = None, engine=None):
        """``routes_root``: where the pair's route library is (default: the shipped ``data/labels``,
        whatever ``out`` is). ``engine``: where the rows are labelled (:mod:`maniskill_tooluse.engines`;
        default a pool of ``workers`` local processes); the rows, the file and its provenance are the
        same whichever engine labels them."""
        spec = load_task(task)
        self.task, self.tool = spec.name, spec.check_tool(tool)
        if metric not in METRICS:
            raise ValueError(f"unknown metric {metric!r}; allowed: {', '.join(METRICS)}")
        if n < 1:
            raise ValueError(f"--n must be at least 1, got {n}")
        if workers < 1:
            raise ValueError(f"--workers must be at least 1, got {workers}")
        if not (np.isfinite(save_every) and save_every > 0):
            raise ValueError(f"--save-every must be a positive number of seconds, got {save_every}")
        self.metric, self.n, self.seed, self.workers = metric, n, seed, workers
        if engine is None:
            from ...engines.local import LocalEngine

            engine = LocalEngine(workers)
        self.engine = engine
        self.label_config = label_config
        self.cfg = load_label_config(self.task, label_config)
        self.routes_root = routes_root
        self.routes = routes_for(self.task, self.tool, self.cfg, metric, routes_root)
        self.path = dataset_path(self.task, self.tool, metric, out)
        self.save_every, self.progress = save_every, progress
        self.rows: dict[int, dict] = {}
        self.meta = provenance(self.task, self.tool, metric, seed, self.budget(), code_version(),
                               {name: (config_dir() / rel).read_text() for name, rel in self._config_files(spec).items()})
        # One writer per dataset, from reading what is there to the last save (released by run()).
        self.lock = OutputLock(self.path, "dataset").acquire()
        try:
            resuming = continues(self.path, resume, overwrite)
            # --overwrite of an existing dataset: it stays until the first new rows replace it (see save())
            self._keep_old = not resuming and self.path.exists()
            if resuming:
                table, meta = read_dataset(self.path)
                check_resumable(self.path, meta, self.meta, RESUME_KEYS)
                self.rows = {r["index"]: r for r in table.to_pylist()}
        except BaseException:
            self.lock.release()
            raise

    def close(self) -> None:
        """Release the dataset's lock without running."""
        self.lock.release()

    def __enter__(self) -> "LabelJob":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def budget(self) -> dict:
        """The budget this metric's labels depend on: the route library's (with its digest) only
        for MEE labels that search with one."""
        raw = {k: v for k, v in self.cfg.raw.items() if k != "routes"}
        if self.routes is not None:
            raw["routes"] = dict(self.cfg.raw["routes"], digest=self.routes.digest)
        return raw

    def _config_files(self, spec) -> dict[str, str]:
        return {"task": f"tasks/{Path(spec.file).name}", "tool": f"tools/{self.tool}.yaml",
                "object": f"objects/{spec.object}.yaml", "labels": "labels.yaml"}

    def save(self) -> None:
        """Write the rows (atomically). With ``--overwrite``, nothing is written before the first new
        row: the old dataset stays whole until it can be replaced by something."""
        if self._keep_old and not self.rows:
            return
        self.meta["rows"] = len(self.rows)
        self.meta["saved"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        write_dataset(self.path, self.rows, self.meta)

    def _todo(self):
        """Indices still to label, lazily (``--n`` may be large; only labelled rows take memory)."""
        return (i for i in range(self.n) if i not in self.rows)

    def _remaining(self) -> int:
        return self.n - sum(1 for i in self.rows if 0 <= i < self.n)

    def run(self) -> Path:
        from tqdm import tqdm

        if not self.lock.held:
            raise RuntimeError(f"this job on {self.path} has already run; make a new LabelJob")
        try:
            remaining = self._remaining()
            bar = tqdm(total=self.n, initial=self.n - remaining, desc=f"{self.task}/{self.tool}/{self.metric}",
                       unit="label", disable=not self.progress, smoothing=0.05)
            restarts = 0
            try:
                while remaining:
                    try:
                        self._run_engine(self._todo(), remaining, bar)
                    except WorkersLost as e:
                        restarts += 1
                        self.save()
                        if restarts > 5:
                            raise RuntimeError(f"workers keep dying ({e}); {len(self.rows)} rows saved in {self.path}; "
                                               "fix the cause and rerun with --resume") from None
                        bar.write(f"a worker died; {len(self.rows)} rows saved; restarting the workers", file=sys.stderr)
                    remaining = self._remaining()
            except KeyboardInterrupt:
                self.save()
                bar.close()
                raise
            self.save()
            bar.close()
            return self.path
        finally:
            self.lock.release()

    def work(self) -> Work:
        """What each worker of the engine does: :func:`label_setup` once (the route library is its shared
        input), then :func:`label_index` per row."""
        return Work(label_setup, label_index, (self.task, self.tool, self.metric, self.seed, self.cfg), self.routes,
                    name="label")

    def _run_engine(self, todo, remaining: int, bar) -> None:
        """Label ``todo`` on the engine; each row is kept as it comes back, saved every ``save_every``
        seconds (and by :meth:`run` at the end, on a lost worker and on Ctrl-C)."""
        last = time.monotonic()

        def on_result(i: int, row: dict) -> None:
            self.rows[i] = row
            bar.update(1)

        def on_tick() -> None:
            nonlocal last
            if time.monotonic() - last > self.save_every:
                self.save()
                last = time.monotonic()

        self.engine.map(self.work(), todo, on_result, on_tick, remaining=remaining)
