"""Building a pair's route library (``tooluse-label --task T --tool N --routes``): the held starts of
their own stream, the independent converged searches from each, and the library saved after every
start. The library itself (its file, its config, reading it) is :mod:`.routes`, which the datasets
read without importing the builder."""
from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np

from ...datasets.files import OutputLock
from ...datasets.labels import HELD_ENERGY
from ..search.bottleneck import BottleneckSearch
from .dataset import check_resumable, code_version, continues, draw_start, load_label_config
from .routes import ROUTE_STREAM, RouteLibrary, load_routes, routes_path


def build_routes(task: str, tool: str, *, seed: int = 0, resume: bool = False, overwrite: bool = False,
                 root: str | os.PathLike | None = None, label_config: str | os.PathLike | None = None,
                 progress: bool = True) -> Path:
    """Build (or, with ``resume``, continue) the route library of (task, tool); saved after every start,
    so an interrupted build loses at most the start it was searching. One builder per library (its
    :class:`~maniskill_tooluse.datasets.files.OutputLock`, held from reading the old file to the last
    save); with ``overwrite`` the old library stays until the first new route replaces it."""
    from ...tasks.spec import load_task

    spec = load_task(task)
    tool = spec.check_tool(tool)
    cfg = load_label_config(spec.name, label_config)
    if cfg.routes is None:
        raise ValueError(f"configs/labels.yaml: tasks.{spec.name}.routes is not set: {spec.name}'s labels use no routes")
    path = routes_path(spec.name, tool, root)
    with OutputLock(path, "route library"):
        return _build(spec, tool, cfg, path, seed, resume, overwrite, progress)


def _build(spec, tool: str, cfg, path: Path, seed: int, resume: bool, overwrite: bool, progress: bool) -> Path:
    from ...geometry.registry import load_object, load_tool
    from ..problem import EscapeProblem

    rc = cfg.routes
    meta = {"task": spec.name, "tool": tool, "seed": seed, "routes": rc.as_dict(), "budget": cfg.raw,
            "code_version": code_version()}
    lib = RouteLibrary([], [], 0, meta)
    resuming = continues(path, resume, overwrite)
    keep_old = not resuming and path.exists()
    if resuming:
        old = load_routes(path)
        check_resumable(path, old.meta, meta, ("task", "tool", "seed", "routes", "budget"))
        lib = RouteLibrary(old.routes, old.bottlenecks, old.tried, meta)
    problem = EscapeProblem(spec, load_object(spec.object), load_tool(tool))
    field = problem.mee_field()
    params = dataclasses.replace(cfg.search, restarts=1, max_evals=rc.max_evals, max_nodes=rc.max_nodes)
    from tqdm import tqdm

    bar = tqdm(total=rc.starts, initial=len(lib.routes), desc=f"{spec.name}/{tool}/routes", unit="start",
               disable=not progress)
    try:
        while len(lib.routes) < rc.starts and lib.tried < rc.max_tries:
            j = lib.tried
            _, start, _, _ = draw_start(problem, cfg, np.random.default_rng([seed, ROUTE_STREAM, j]))
            best = None
            t0 = time.perf_counter()
            for g in range(rc.searches + 1):
                # Independent searches first (each may find a pass the others miss), then one given
                # every route so far, this start's best among them, to bend them lower still.
                known = [] if g < rc.searches else lib.routes + ([best.path] if best is not None else [])
                r = BottleneckSearch(problem.space, field, problem.escaped, problem.search_box(), start, params,
                                     np.random.default_rng([seed, ROUTE_STREAM, j, g]), routes=known).run()
                if not r.escaped or r.value <= HELD_ENERGY:
                    best = None     # caged (no route to learn) or not held (no pass to cross)
                    break
                if best is None or r.bottleneck < best.bottleneck:
                    best = r
            lib.tried += 1
            if best is not None:
                lib.routes.append(best.path)
                lib.bottlenecks.append(float(best.bottleneck))
                bar.update(1)
                bar.set_postfix(best=f"{min(lib.bottlenecks):.5f} J", last=f"{best.bottleneck:.5f} J",
                                s=f"{time.perf_counter() - t0:.0f}")
            lib.meta["saved"] = time.strftime("%Y-%m-%dT%H:%M:%S")
            if lib.routes or not keep_old:
                lib.save(path)
    finally:
        bar.close()
    if len(lib.routes) < rc.starts:
        raise RuntimeError(f"{path}: only {len(lib.routes)} held starts in {lib.tried} draws (routes.max_tries)")
    return path
