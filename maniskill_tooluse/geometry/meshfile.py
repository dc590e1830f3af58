"""Bring-your-own tool: a mesh file (OBJ/STL/GLB/PLY) convex-decomposed with CoACD into hull pieces.

The decomposition runs once per (file content, scale, threshold, vertex cap) and is cached as an
``.npz`` under ``$TOOLUSE_CACHE_DIR/coacd/`` (default ``~/.cache/maniskill_tooluse/coacd/``). CoACD runs
in a child Python process (``python -m maniskill_tooluse.geometry.meshfile``): its C++ core prints
progress, may use all cores and can abort on a bad mesh, none of which should reach the caller.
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
from pathlib import Path

import numpy as np

from .pieces import Piece
from .registry import Build, BuildContext, register_builder, single_link
from ..config import cache_dir
from ..datasets.files import atomic_write

MESH_SUFFIXES = (".obj", ".stl", ".glb", ".gltf", ".ply", ".off")
DEFAULT_THRESHOLD = 0.05  # CoACD's concavity threshold: lower = more, smaller parts
MAX_HULL_VERTICES = 32
COACD_VERSION_TAG = "coacd-1"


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


def decomposition_key(path: str | os.PathLike, scale: float, threshold: float, max_vertices: int) -> str:
    h = hashlib.sha256(Path(path).read_bytes())
    h.update(json.dumps([COACD_VERSION_TAG, float(scale), float(threshold), int(max_vertices)]).encode())
    return h.hexdigest()[:32]


def cache_path(key: str) -> Path:
    d = cache_dir() / "coacd"
    d.mkdir(parents=True, exist_ok=True)
    return d / f"{key}.npz"


def decompose(path: str | os.PathLike, scale: float = 1.0, threshold: float = DEFAULT_THRESHOLD,
              max_vertices: int = MAX_HULL_VERTICES, timeout: float = 600.0,
              allow_open: bool = False) -> tuple[list[np.ndarray], bool]:
    """Convex parts (list of vertex arrays (k, 3), metres) of a mesh file and whether they came from the
    cache. The mesh is validated (:func:`load_mesh`) before the cache is consulted, so a bad mesh is
    refused however it was cached; CoACD runs in a child process on a cache miss."""
    path = Path(path).resolve()
    v, f = load_mesh(path, scale, allow_open)
    key = decomposition_key(path, scale, threshold, max_vertices)
    out = cache_path(key)
    if out.exists():
        return _read_parts(out), True
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "in.npz"
        dst = Path(tmp) / "out.npz"
        np.savez(src, vertices=v, faces=f, threshold=threshold, max_vertices=max_vertices)
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])  # so the child imports this same package
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        proc = subprocess.run([sys.executable, "-m", "maniskill_tooluse.geometry.meshfile", str(src), str(dst)],
                              capture_output=True, text=True, timeout=timeout, env=env)
        if proc.returncode != 0 or not dst.exists():
            tail = (proc.stderr or proc.stdout)[-2000:]
            raise RuntimeError(f"CoACD failed on {path} (exit {proc.returncode}):\n{tail}")
        # write-then-rename so concurrent users never read a half-written cache file
        atomic_write(out, lambda tmp: shutil.copyfile(dst, tmp))
    return _read_parts(out), False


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
    ``scale`` (mesh units → metres, default 1), optional CoACD ``threshold`` and ``max_hull_vertices``."""
    p = ctx.params
    raw = p.req("path", str)
    scale = p.opt("scale", 1.0, float, min=1e-9)
    threshold = p.opt("threshold", DEFAULT_THRESHOLD, float, min=1e-3, max=1.0)
    max_v = p.opt("max_hull_vertices", MAX_HULL_VERTICES, int, min=8, max=256)
    allow_open = p.opt("allow_open", False, bool)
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
        parts, cached = decompose(path, scale, threshold, max_v, allow_open=allow_open)
    except MeshError as e:
        raise p.error("path", str(e)) from None
    pieces = _hull_pieces(parts, max_v)
    if not pieces:
        raise p.error("path", f"CoACD gave no solid parts for {path}")
    return Build(single_link(ctx.name, pieces, ctx.mass), {"grasp": np.eye(4), "work": np.eye(4)},
                 {"mesh": str(path.resolve()), "coacd_cached": cached,
                  "decompose_seconds": time.perf_counter() - t0})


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


if __name__ == "__main__":
    _child_main(sys.argv[1], sys.argv[2])
