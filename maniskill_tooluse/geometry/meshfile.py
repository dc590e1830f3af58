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
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .pieces import Piece
from .registry import Build, BuildContext, register_builder, single_link
from ..config import cache_dir

MESH_SUFFIXES = (".obj", ".stl", ".glb", ".gltf", ".ply", ".off")
DEFAULT_THRESHOLD = 0.05  # CoACD's concavity threshold: lower = more, smaller parts
MAX_HULL_VERTICES = 32
COACD_VERSION_TAG = "coacd-1"


def load_mesh(path: str | os.PathLike, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) in metres, triangles (m, 3)) of a mesh file, scenes merged into one mesh."""
    import trimesh

    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"mesh file {path}: unsupported suffix {path.suffix!r}; allowed: {', '.join(MESH_SUFFIXES)}")
    mesh = trimesh.load(str(path), force="mesh", process=True)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"mesh file {path}: no triangles found")
    return np.asarray(mesh.vertices, dtype=float) * scale, np.asarray(mesh.faces, dtype=np.int64)


def decomposition_key(path: str | os.PathLike, scale: float, threshold: float, max_vertices: int) -> str:
    h = hashlib.sha256(Path(path).read_bytes())
    h.update(json.dumps([COACD_VERSION_TAG, float(scale), float(threshold), int(max_vertices)]).encode())
    return h.hexdigest()[:32]


def cache_path(key: str) -> Path:
    d = cache_dir() / "coacd"
    d.mkdir(parents=True, exist_ok=True)
    return d / f"{key}.npz"


def decompose(path: str | os.PathLike, scale: float = 1.0, threshold: float = DEFAULT_THRESHOLD,
              max_vertices: int = MAX_HULL_VERTICES, timeout: float = 600.0) -> tuple[list[np.ndarray], bool]:
    """Convex parts (list of vertex arrays (k, 3), metres) of a mesh file and whether they came from the
    cache. Runs CoACD in a child process on a cache miss."""
    path = Path(path).resolve()
    key = decomposition_key(path, scale, threshold, max_vertices)
    out = cache_path(key)
    if out.exists():
        return _read_parts(out), True
    v, f = load_mesh(path, scale)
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
        tmp_out = out.with_suffix(f".{os.getpid()}.tmp.npz")
        os.replace(dst, tmp_out)
        os.replace(tmp_out, out)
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
    p.done()
    path = Path(raw) if Path(raw).is_absolute() else ctx.folder / raw
    if not path.is_file():
        raise p.error("path", f"mesh file {path} not found")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise p.error("path", f"unsupported mesh type {path.suffix!r}; allowed: {', '.join(MESH_SUFFIXES)}")
    t0 = time.perf_counter()
    parts, cached = decompose(path, scale, threshold, max_v)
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
