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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...config import REPO_ROOT
from ...datasets.files import atomic_write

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
