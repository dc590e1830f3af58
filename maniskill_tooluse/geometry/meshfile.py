"""Bring-your-own tool: a mesh file (OBJ/STL/GLB/PLY) convex-decomposed with CoACD into hull pieces
that keep the mesh's shape.

A decomposition must keep a concave tool's hollow: at CoACD's default threshold a bowl's pieces reach
3 mm into its inside (a cup's hollow filled is a solid lump to the labeller and the simulator). So the
pieces are measured against the mesh (:mod:`.decomposition`: how far their surface lies outside the
mesh, how far the mesh's surface, the inner one included, lies outside them, their volume over the
mesh's) and CoACD's concavity threshold is chosen per part of the mesh: from ``threshold`` (default
0.05) down, each try's threshold scaled by the tolerance over the error seen, until the pieces are
within ``tolerance`` (default 1 mm) and ``volume_tolerance`` (10 %); a mesh that no threshold down to
:data:`THRESHOLD_FLOOR` brings within them is refused with every try's figures. A mesh of several
closed parts (a bowl and the handle poking into it) is decomposed part by part; a part inside another
(a cavity, a duplicate shell) and an inside-out part are refused, with the reason.

Every CoACD run is cached as an ``.npz`` under ``$TOOLUSE_CACHE_DIR/coacd/runs/`` (default
``~/.cache/maniskill_tooluse``), and the chosen decomposition with its figures under
``$TOOLUSE_CACHE_DIR/coacd/`` (one per file content, scale, threshold, vertex cap and tolerances).
CoACD runs in a child Python process (``python -m maniskill_tooluse.geometry.meshfile``): its C++ core
prints progress, may use all cores and can abort on a bad mesh, none of which should reach the caller.
No ``__main__`` guard is needed in the caller's script.

The mesh's own frame becomes the tool frame (after ``scale``); grasp/work frames come from the config's
``frames`` section (identity if omitted).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .decomposition import DEFAULT_TOLERANCE, DEFAULT_VOLUME_TOLERANCE, Quality, measure
from .pieces import Piece
from .registry import Build, BuildContext, register_builder, single_link
from ..config import cache_dir
from ..datasets.files import atomic_write

MESH_SUFFIXES = (".obj", ".stl", ".glb", ".gltf", ".ply", ".off")
DEFAULT_THRESHOLD = 0.05  # CoACD's concavity threshold: lower = more, smaller parts
MAX_HULL_VERTICES = 32
COACD_VERSION_TAG = "coacd-1"
#: The finest CoACD threshold tried before a mesh is refused (a bowl of 6 cm radius and 4 mm wall needs
#: ~0.015 for 1 mm, with 170 pieces; at 0.005 it had 784 pieces and took 3 minutes).
THRESHOLD_FLOOR = 0.004
#: CoACD runs per part before a mesh is refused.
MAX_TRIES = 4


#: A tool's plausible size: its largest extent after scaling, metres. A mesh drawn in millimetres and
#: given no ``scale`` is 1000x too large, and so outside.
TOOL_EXTENT_M = (0.01, 2.0)
#: Thinner than this fraction of its largest extent (or than 0.1 mm) is flat: no volume to decompose.
FLAT_FRACTION = 1e-4


class MeshError(ValueError):
    """A mesh file that cannot be a tool; the message names the file and the check that failed."""

    def __init__(self, path, check: str, message: str):
        self.path, self.check = str(path), check
        super().__init__(f"mesh file {path}: {check}: {message}")


def load_mesh(path: str | os.PathLike, scale: float = 1.0, allow_open: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) in metres, triangles (m, 3)) of a mesh file, scenes merged into one mesh,
    validated before anything is decomposed (:class:`MeshError` names the file and the check):
    readable, not empty, finite coordinates, solid (not flat), watertight unless ``allow_open``, and a
    tool's size after ``scale`` (:data:`TOOL_EXTENT_M`)."""
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(path, "type", f"unsupported suffix {path.suffix!r}; allowed: {', '.join(MESH_SUFFIXES)}")
    if not path.is_file():
        raise MeshError(path, "exists", "no such file")
    if path.stat().st_size == 0:
        raise MeshError(path, "not empty", "the file is empty (0 bytes)")
    if not (np.isfinite(scale) and scale > 0):
        raise MeshError(path, "scale", f"scale must be a positive finite number, got {scale}")
    import trimesh

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # process=False: trimesh's cleaning would drop NaN vertices (and their faces) silently
            raw = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:   # noqa: BLE001 — trimesh raises many kinds on a file that is not a mesh
        raise MeshError(path, "readable", f"not a readable {path.suffix} mesh "
                                          f"({type(e).__name__}: {' '.join(str(e).split())[:200]})") from None
    if not isinstance(raw, trimesh.Trimesh) or len(raw.faces) == 0:
        raise MeshError(path, "readable", f"no triangles found: not a {path.suffix} mesh, or an empty one")
    v = np.asarray(raw.vertices, dtype=float)
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise MeshError(path, "finite", f"{int(bad.sum())} of {len(v)} vertices have NaN or infinite coordinates")
    mesh = trimesh.Trimesh(v, np.asarray(raw.faces), process=True)
    if len(mesh.faces) == 0:
        raise MeshError(path, "solid", "every triangle is degenerate (zero area)")
    v = np.asarray(mesh.vertices, dtype=float) * scale
    extent = float(np.ptp(v, axis=0).max())
    centred = v - v.mean(axis=0)
    thickness = float(np.ptp(centred @ np.linalg.svd(centred, full_matrices=False)[2][-1])) if len(v) >= 3 else 0.0
    if thickness <= max(FLAT_FRACTION * extent, 1e-4):
        raise MeshError(path, "solid", f"flat: {thickness * 1e3:.3g} mm thick across {extent * 1e3:.3g} mm "
                                       f"({len(mesh.faces)} triangle{'s' if len(mesh.faces) != 1 else ''}); a tool needs a volume")
    if not allow_open and not mesh.is_watertight:
        edges = trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)
        raise MeshError(path, "watertight", f"not watertight ({len(edges)} open edges): close the mesh, or allow it "
                                            "explicitly (tooluse-add-tool --allow-open; config params.allow_open: true)")
    lo, hi = TOOL_EXTENT_M
    if not lo <= extent <= hi:
        hint = " (a mesh in millimetres needs --scale 0.001)" if extent > hi and extent / 1000 <= hi else ""
        raise MeshError(path, "scale", f"{extent:.4g} m across after scale {scale:g}: a tool is {lo:g} to {hi:g} m{hint}")
    return v, np.asarray(mesh.faces, dtype=np.int64)


class DecompositionError(MeshError):
    """No decomposition setting brings the pieces within the tolerance; the message has every try's figures."""


def mesh_parts(v: np.ndarray, f: np.ndarray, path, allow_open: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
    """The closed parts of a mesh (connected components), each wound outward (a part whose triangles all
    face inward is turned outside in), checked: a part inside another is a cavity or a duplicate shell,
    refused (:class:`MeshError` naming the part). Parts may overlap (their union is the tool). An open
    mesh (``allow_open``) is one part, not checked."""
    import trimesh

    from .decomposition import mesh_volume, winding_number

    mesh = trimesh.Trimesh(v, f, process=False)
    if allow_open and not mesh.is_watertight:
        return [(v, f)]
    comps = mesh.split(only_watertight=False) if mesh.body_count > 1 else [mesh]
    parts = [(np.asarray(c.vertices, float), np.asarray(c.faces, np.int64)) for c in comps]
    parts = [(pv, pf if mesh_volume(pv, pf) > 0 else pf[:, ::-1].copy()) for pv, pf in parts]
    parts.sort(key=lambda vf: -mesh_volume(*vf))
    n = len(parts)
    for i, (pv, pf) in enumerate(parts):
        for j, (qv, qf) in enumerate(parts):
            if i != j and np.all(winding_number(pv, qv, qf) > 0.5):
                raise MeshError(path, "parts", f"part {i + 1} of {n} ({len(pf)} triangles) lies inside part {j + 1}: "
                                               "a cavity or a duplicate shell; a tool is one solid, remove it")
    return parts


def decomposition_key(path: str | os.PathLike, scale: float, threshold: float | None, max_vertices: int,
                      tolerance: float = DEFAULT_TOLERANCE, volume_tolerance: float = DEFAULT_VOLUME_TOLERANCE) -> str:
    h = hashlib.sha256(Path(path).read_bytes())
    h.update(json.dumps([COACD_VERSION_TAG, float(scale), None if threshold is None else float(threshold),
                         int(max_vertices), float(tolerance), float(volume_tolerance)]).encode())
    return h.hexdigest()[:32]


def cache_path(key: str, runs: bool = False) -> Path:
    d = cache_dir() / "coacd" / ("runs" if runs else "")
    d.mkdir(parents=True, exist_ok=True)
    return d / f"{key}.npz"


def _run_key(v: np.ndarray, f: np.ndarray, threshold: float, max_vertices: int) -> str:
    h = hashlib.sha256(np.ascontiguousarray(v, np.float64).tobytes())
    h.update(np.ascontiguousarray(f, np.int64).tobytes())
    h.update(json.dumps([COACD_VERSION_TAG, float(threshold), int(max_vertices)]).encode())
    return h.hexdigest()[:32]


def _coacd(v: np.ndarray, f: np.ndarray, threshold: float, max_vertices: int, timeout: float, path) -> tuple[list[np.ndarray], bool]:
    """CoACD's parts of one closed part (cached per part content and setting) and whether cached."""
    out = cache_path(_run_key(v, f, threshold, max_vertices), runs=True)
    if out.exists():
        return _read_parts(out), True
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "in.npz"
        dst = Path(tmp) / "out.npz"
        np.savez(src, vertices=v, faces=f, threshold=threshold, max_vertices=max_vertices)
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])  # so the child imports this same package
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        proc = subprocess.run([sys.executable, "-m", "maniskill_tooluse.geometry.coacd_child", str(src), str(dst)],
                              capture_output=True, text=True, timeout=timeout, env=env)
        if proc.returncode != 0 or not dst.exists():
            tail = (proc.stderr or proc.stdout)[-2000:]
            raise RuntimeError(f"CoACD failed on {path} (exit {proc.returncode}):\n{tail}")
        # write-then-rename so concurrent users never read a half-written cache file
        atomic_write(out, lambda tmp: shutil.copyfile(dst, tmp))
    return _read_parts(out), False


def _next_threshold(t: float, q: Quality, tolerance: float) -> float:
    """The next (finer) threshold after ``t`` missed: scaled by tolerance / error (CoACD's error falls
    about in proportion to its threshold; 0.8 for spare), between t / 6 and t / 1.5."""
    err = max(q.surface_error, 1e-9)
    ratio = 0.8 * tolerance / err if q.surface_error > tolerance else 1 / 1.5
    return float(np.clip(t * ratio, t / 6, t / 1.5))


@dataclass
class Decomposition:
    """Hull pieces (vertex arrays, metres, mesh frame) of a mesh, whether they came from the cache, and
    per part the settings tried and the figures (:class:`.decomposition.Quality`) of each."""
    pieces: list[np.ndarray]
    cached: bool
    report: list[dict]

    def describe(self) -> str:
        out = []
        for r in self.report:
            last = r["tries"][-1]
            head = f"part {r['part']} of {len(self.report)}: " if len(self.report) > 1 else ""
            if last.get("quality") is None:
                out.append(f"{head}threshold {last['threshold']:.3g}: {last['pieces']} pieces (open mesh: not measured)")
            else:
                out.append(f"{head}threshold {last['threshold']:.3g}: {Quality(**_q_args(last['quality'])).describe()}")
        return "; ".join(out)


def _q_args(d: dict) -> dict:
    return {k: (tuple(v) if k.endswith("_at") else v) for k, v in d.items() if k != "surface_error"}


def decompose(path: str | os.PathLike, scale: float = 1.0, threshold: float | None = None,
              max_vertices: int = MAX_HULL_VERTICES, timeout: float = 600.0, allow_open: bool = False,
              tolerance: float = DEFAULT_TOLERANCE, volume_tolerance: float = DEFAULT_VOLUME_TOLERANCE) -> Decomposition:
    """The hull pieces of a mesh file that keep its shape (see the module docstring). The mesh is validated
    (:func:`load_mesh`, :func:`mesh_parts`) before the cache is consulted, so a bad mesh is refused
    however it was cached. ``threshold``: CoACD's first threshold (default :data:`DEFAULT_THRESHOLD`);
    finer ones follow while the pieces miss the tolerances. :class:`DecompositionError` when none
    reaches them."""
    path = Path(path).resolve()
    v, f = load_mesh(path, scale, allow_open)
    parts = mesh_parts(v, f, path, allow_open)
    key = decomposition_key(path, scale, threshold, max_vertices, tolerance, volume_tolerance)
    out = cache_path(key)
    if out.exists():
        with np.load(out) as d:
            report = json.loads(str(d["report"])) if "report" in d.files else []
        return Decomposition(_read_parts(out), True, report)
    pieces, report, failed = [], [], []
    measured = not (allow_open and len(parts) == 1 and not _watertight(v, f))
    for i, (pv, pf) in enumerate(parts):
        t = float(threshold if threshold is not None else DEFAULT_THRESHOLD)
        tries = []
        while True:
            raw, _ = _coacd(pv, pf, t, max_vertices, timeout, path)
            hulls = [pc.vertices for pc in _hull_pieces(raw, max_vertices)]
            if not hulls:
                raise DecompositionError(path, "decomposition", f"CoACD gave no solid parts for part {i + 1} at threshold {t:.3g}")
            if not measured:
                tries.append({"threshold": t, "pieces": len(hulls), "quality": None})
                break
            q = measure([(pv, pf)], hulls)
            tries.append({"threshold": t, "pieces": len(hulls), "quality": q.as_dict()})
            if q.within(tolerance, volume_tolerance):
                break
            nxt = _next_threshold(t, q, tolerance)
            if len(tries) >= MAX_TRIES or t <= THRESHOLD_FLOOR:
                failed.append((i, tries))
                break
            t = max(nxt, THRESHOLD_FLOOR)
        pieces += hulls
        report.append({"part": i + 1, "triangles": int(len(pf)), "tries": tries})
    if failed:
        lines = []
        for i, tries in failed:
            figs = "; ".join(f"threshold {x['threshold']:.3g}: {Quality(**_q_args(x['quality'])).describe()}" for x in tries)
            lines.append((f"part {i + 1} of {len(parts)}: " if len(parts) > 1 else "") + figs)
        raise DecompositionError(path, "decomposition", f"no CoACD threshold down to {THRESHOLD_FLOOR:g} brings the pieces "
                                 f"within {tolerance * 1e3:g} mm of the mesh and {volume_tolerance:.0%} of its volume ("
                                 + " | ".join(lines) + "); loosen --tolerance / params.tolerance, or simplify the mesh")
    verts = np.concatenate(pieces)
    offsets = np.cumsum([0] + [len(x) for x in pieces])
    atomic_write(out, lambda tmp: _save_npz(tmp, verts, offsets, report))
    return Decomposition(pieces, False, report)


def _save_npz(tmp, verts, offsets, report) -> None:
    with open(tmp, "wb") as fh:
        np.savez(fh, vertices=verts, offsets=offsets, report=np.array(json.dumps(report)))


def _watertight(v, f) -> bool:
    import trimesh

    return bool(trimesh.Trimesh(v, f, process=False).is_watertight)


def _read_parts(path: Path) -> list[np.ndarray]:
    with np.load(path) as d:
        verts, offsets = d["vertices"], d["offsets"]
    return [verts[offsets[i]:offsets[i + 1]] for i in range(len(offsets) - 1)]


def _hull_pieces(parts: list[np.ndarray], max_vertices: int) -> list[Piece]:
    """Hull pieces of the parts; parts with too many hull vertices are thinned by farthest-point
    sampling (keeps the extent), flat parts (zero volume) are dropped."""
    from scipy.spatial import ConvexHull, QhullError

    pieces = []
    for i, v in enumerate(parts):
        try:
            hv = v[ConvexHull(v).vertices]
        except QhullError:
            continue
        if len(hv) > max_vertices:
            hv = _farthest_points(hv, max_vertices)
        try:
            pieces.append(Piece("hull", np.eye(4), vertices=hv, name=f"part{i}"))
        except (ValueError, QhullError):
            continue
    return pieces


def _farthest_points(v: np.ndarray, k: int) -> np.ndarray:
    idx = [int(np.argmax(np.linalg.norm(v - v.mean(axis=0), axis=1)))]
    d = np.linalg.norm(v - v[idx[0]], axis=1)
    for _ in range(k - 1):
        j = int(np.argmax(d))
        idx.append(j)
        d = np.minimum(d, np.linalg.norm(v - v[j], axis=1))
    return v[idx]


@register_builder("mesh_file")
def build_mesh_file(ctx: BuildContext) -> Build:
    """A rigid tool from a mesh file: ``path`` (relative to the config's folder, or absolute),
    ``scale`` (mesh units → metres, default 1), optional CoACD ``threshold`` (the first one tried),
    ``max_hull_vertices``, ``tolerance`` (a length, default 1 mm) and ``volume_tolerance`` (a fraction,
    default 0.1) that the pieces must keep to the mesh (:func:`decompose`)."""
    p = ctx.params
    raw = p.req("path", str)
    scale = p.opt("scale", 1.0, float, min=1e-9)
    threshold = p.opt("threshold", None, float, min=1e-3, max=1.0)
    max_v = p.opt("max_hull_vertices", MAX_HULL_VERTICES, int, min=8, max=256)
    allow_open = p.opt("allow_open", False, bool)
    tolerance = p.opt("tolerance", DEFAULT_TOLERANCE, float, min=1e-5, max=0.05, dim="length")
    volume_tolerance = p.opt("volume_tolerance", DEFAULT_VOLUME_TOLERANCE, float, min=1e-3, max=10.0)
    p.done()
    if not np.isfinite(scale):
        raise p.error("scale", f"must be finite, got {scale}")
    path = Path(raw) if Path(raw).is_absolute() else ctx.folder / raw
    if not path.is_file():
        raise p.error("path", f"mesh file {path} not found")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise p.error("path", f"unsupported mesh type {path.suffix!r}; allowed: {', '.join(MESH_SUFFIXES)}")
    t0 = time.perf_counter()
    try:
        dec = decompose(path, scale, threshold, max_v, allow_open=allow_open, tolerance=tolerance,
                        volume_tolerance=volume_tolerance)
    except MeshError as e:
        raise p.error("path", str(e)) from None
    pieces = [Piece("hull", np.eye(4), vertices=hv, name=f"part{i}") for i, hv in enumerate(dec.pieces)]
    if not pieces:
        raise p.error("path", f"CoACD gave no solid parts for {path}")
    return Build(single_link(ctx.name, pieces, ctx.mass), {"grasp": np.eye(4), "work": np.eye(4)},
                 {"mesh": str(path.resolve()), "coacd_cached": dec.cached, "decompose_seconds": time.perf_counter() - t0,
                  "decomposition": dec.report, "decomposition_summary": dec.describe()})


def _child_main(src: str, dst: str) -> None:
    """Child-process entry: read a mesh from ``src`` (.npz), run CoACD, write parts to ``dst``."""
    import coacd

    coacd.set_log_level("error")
    d = np.load(src)
    mesh = coacd.Mesh(d["vertices"], d["faces"])
    parts = coacd.run_coacd(mesh, threshold=float(d["threshold"]), max_ch_vertex=int(d["max_vertices"]), seed=0)
    verts = [np.asarray(pv, dtype=float) for pv, _ in parts]
    offsets = np.cumsum([0] + [len(x) for x in verts])
    np.savez(dst, vertices=np.concatenate(verts) if verts else np.zeros((0, 3)), offsets=offsets)

