"""Escape routes of one object–tool pair, shared by every start's search (``tasks.<Task>.routes`` in
``configs/labels.yaml``; built with ``tooluse-label --task T --tool N --routes``).

A held object's cheapest escape crosses a pass (a saddle of the energy over the free C-space) that
belongs to the tool and the object, not to the start: the scissors on a hook must lift their ring over
the hook's tip whichever way they hang. Independent searches from one held start settle on different
passes, on the coat hook 1.67–3.11 mJ apart for one start, and a label that repeats within 2 % took
about eight converged searches per start. Yet the best of eight such searches crosses at nearly the
same energy from every held start (0.3159–0.3166 J on the coat hook's 13 held bench starts, whose own
energies span 0.299–0.314 J): finding the low pass is one search problem per pair, not one per start.

So the pass is searched for once, thoroughly: ``starts`` held starts drawn from their own stream
(disjoint from every dataset's rows), each searched ``searches`` times independently with a larger
budget and once more given every route so far, keep the best path of each. (Given routes from the
start, the searches settle on the first pass found: on the coat hook such a library crossed at
0.31612 J, above what independent searches reach.)
Every dataset row's search then starts with these routes in its roadmap (:class:`.BottleneckSearch`
``routes``): it has only to connect its start to a route below the route's pass, and its own sampling
and descent still look for anything lower. The routes are states and edges like any other and are
checked again by each search, so a label is still a checked path and an upper bound.

The library is a pure function of (configs, seed): its file records both, and a dataset records the
library's digest, so labels made with one library never resume with another.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import REPO_ROOT
from ..datasets.files import OutputLock, atomic_write
from .bottleneck import BottleneckSearch
from .labels import HELD_ENERGY

#: The generator stream of the routes' starts: rows of datasets draw from ``default_rng([seed, i])``,
#: these from ``default_rng([seed, ROUTE_STREAM, j])`` (and their searches from ``[..., j, g]``).
ROUTE_STREAM = 7_000_001


@dataclass(frozen=True)
class RoutesConfig:
    """``starts`` held starts searched ``searches`` times each with ``max_evals`` / ``max_nodes`` per
    search; at most ``max_tries`` starts are drawn to find them."""
    starts: int
    searches: int
    max_evals: int
    max_nodes: int
    max_tries: int = 400

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def routes_path(task: str, tool: str, root: str | os.PathLike | None = None) -> Path:
    root = Path(root) if root is not None else REPO_ROOT / "data" / "labels"
    return root / task / tool / "routes.npz"


@dataclass
class RouteLibrary:
    routes: list            # (P_k, dim) escape paths, each from its own start (its first state)
    bottlenecks: list       # each route's highest energy (J)
    tried: int              # starts drawn so far
    meta: dict

    @property
    def digest(self) -> str:
        h = hashlib.sha256()
        for r in self.routes:
            h.update(np.ascontiguousarray(r, np.float64).tobytes())
        return h.hexdigest()[:16]

    def save(self, path: Path) -> None:
        states = np.concatenate(self.routes) if self.routes else np.zeros((0, 0))
        lengths = np.array([len(r) for r in self.routes], np.int64)
        atomic_write(path, lambda tmp: np.savez(tmp, states=states, lengths=lengths,
                                                bottlenecks=np.array(self.bottlenecks, float),
                                                tried=np.array(self.tried), meta=np.array(json.dumps(self.meta))))


def load_routes(path: str | os.PathLike) -> RouteLibrary:
    """A saved library; a damaged file is a ValueError naming it."""
    import zipfile

    try:
        with np.load(path) as z:
            lengths = z["lengths"]
            states = z["states"]
            ends = np.cumsum(lengths)
            routes = [states[e - n:e] for n, e in zip(lengths, ends)]
            return RouteLibrary(routes, [float(b) for b in z["bottlenecks"]], int(z["tried"]), json.loads(str(z["meta"])))
    except FileNotFoundError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path}: not a readable route library ({type(e).__name__}: {' '.join(str(e).split())}); "
                         "rebuild it with --routes --overwrite") from None


def build_routes(task: str, tool: str, *, seed: int = 0, resume: bool = False, overwrite: bool = False,
                 root: str | os.PathLike | None = None, label_config: str | os.PathLike | None = None,
                 progress: bool = True) -> Path:
    """Build (or, with ``resume``, continue) the route library of (task, tool); saved after every start,
    so an interrupted build loses at most the start it was searching. One builder per library (its
    :class:`~maniskill_tooluse.datasets.files.OutputLock`, held from reading the old file to the last
    save); with ``overwrite`` the old library stays until the first new route replaces it."""
    from ..tasks.spec import load_task
    from .dataset import load_label_config

    spec = load_task(task)
    tool = spec.check_tool(tool)
    cfg = load_label_config(spec.name, label_config)
    if cfg.routes is None:
        raise ValueError(f"configs/labels.yaml: tasks.{spec.name}.routes is not set: {spec.name}'s labels use no routes")
    path = routes_path(spec.name, tool, root)
    with OutputLock(path, "route library"):
        return _build(spec, tool, cfg, path, seed, resume, overwrite, progress)


def _build(spec, tool: str, cfg, path: Path, seed: int, resume: bool, overwrite: bool, progress: bool) -> Path:
    from ..geometry.registry import load_object, load_tool
    from .dataset import check_resumable, code_version, continues, draw_start
    from .problem import EscapeProblem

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
