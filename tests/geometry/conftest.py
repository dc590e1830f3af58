"""Shared helpers for the geometry tests: independent point/segment geometry (not the package's)."""
from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.spatial import ConvexHull

from maniskill_tooluse.config import REPO_ROOT, parse_quantity

CONFIGS = REPO_ROOT / "configs"


def raw_config(kind: str, name: str) -> dict:
    """The YAML as plain data, read without the package's loader."""
    return yaml.safe_load((CONFIGS / kind / f"{name}.yaml").read_text())


def q(value) -> float:
    return parse_quantity(value)


def seg_point_distance(a, b, p):
    """Distances (n,) from points p (n, 3) to the segment a-b."""
    a, b, p = np.asarray(a, float), np.asarray(b, float), np.atleast_2d(p)
    d = b - a
    t = np.clip(((p - a) @ d) / max(d @ d, 1e-18), 0, 1)
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1)


def inside_piece(piece, pose, pts, tol=0.0):
    """Boolean (n,): points (world, n×3) inside a piece whose link sits at ``pose`` (4×4)."""
    pts = np.atleast_2d(pts)
    t = pose @ piece.pose
    local = (pts - t[:3, 3]) @ t[:3, :3]  # world → piece frame
    if piece.kind == "box":
        return np.all(np.abs(local) <= np.asarray(piece.half_size) + tol, axis=1)
    if piece.kind == "sphere":
        return np.linalg.norm(local, axis=1) <= piece.radius + tol
    if piece.kind == "capsule":
        h = piece.half_length
        return seg_point_distance((-h, 0, 0), (h, 0, 0), local) <= piece.radius + tol
    eq = ConvexHull(piece.vertices).equations
    return np.all(local @ eq[:, :3].T + eq[:, 3] <= tol, axis=1)


def inside_body(body, pts, link_poses=None, tol=0.0):
    if link_poses is None:
        link_poses = body.fk(np.eye(4))[0]
    pts = np.atleast_2d(pts)
    out = np.zeros(len(pts), bool)
    for li, pc in body.pieces:
        out |= inside_piece(pc, link_poses[li], pts, tol)
    return out


@pytest.fixture
def tmp_configs(tmp_path, monkeypatch):
    """A private copy of configs/ (TOOLUSE_CONFIG_DIR) and cache dir, so tests may edit files."""
    import shutil

    dst = tmp_path / "configs"
    shutil.copytree(CONFIGS, dst)
    monkeypatch.setenv("TOOLUSE_CONFIG_DIR", str(dst))
    monkeypatch.setenv("TOOLUSE_CACHE_DIR", str(tmp_path / "cache"))
    return dst


def write_l_obj(path, w=0.03):
    """A watertight L-shaped prism (20 cm × 10 cm, 3 cm bars, w thick in y) as an OBJ file. Volume:
    (0.2·0.03 + 0.03·0.07)·w."""
    p = np.array([(0, 0), (0.2, 0), (0.2, 0.1), (0.17, 0.1), (0.17, 0.03), (0, 0.03)])
    v = [(x, y, z) for y in (-w / 2, w / 2) for x, z in p]
    fan = [(4, 5, 0), (4, 0, 1), (4, 1, 2), (4, 2, 3)]  # from the reflex vertex: valid for the L
    f = [(a, b, c) for a, b, c in fan] + [(a + 6, c + 6, b + 6) for a, b, c in fan]
    for i in range(6):
        j = (i + 1) % 6
        f += [(i, j + 6, j), (i, i + 6, j + 6)]
    with open(path, "w") as fh:
        fh.write("".join(f"v {x} {y} {z}\n" for x, y, z in v))
        fh.write("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))
    return (0.2 * 0.03 + 0.03 * 0.07) * w


def grid_mesh(xs, ys, zs, filled):
    """(vertices, triangles) of a watertight, outward-wound mesh of the union of grid cells
    ``filled[i, j, k]`` (cell i spans xs[i]..xs[i+1], ...): a face wherever a filled cell meets an
    empty one."""
    xs, ys, zs = (np.asarray(a, float) for a in (xs, ys, zs))
    filled = np.asarray(filled, bool)
    pad = np.pad(filled, 1)
    verts, index, faces = [], {}, []

    def vid(*ijk):
        if ijk not in index:
            index[ijk] = len(verts)
            verts.append((xs[ijk[0]], ys[ijk[1]], zs[ijk[2]]))
        return index[ijk]
    for i, j, k in zip(*np.nonzero(filled)):
        for axis in range(3):
            for s in (-1, 1):
                n = [i + 1, j + 1, k + 1]
                n[axis] += s
                if pad[tuple(n)]:
                    continue
                c = [i, j, k]
                c[axis] += s > 0
                a1, a2 = [(1, 2), (0, 2), (0, 1)][axis]
                quad = []
                for d1, d2 in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    p = list(c)
                    p[a1] += d1
                    p[a2] += d2
                    quad.append(vid(*p))
                if (axis == 1) == (s > 0):
                    quad = quad[::-1]
                faces += [(quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3])]
    return np.array(verts), np.array(faces)


def write_obj(path, v, f):
    with open(path, "w") as fh:
        fh.write("".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in v))
        fh.write("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))
    return path


#: The box cup of the mesh tests (m): 6 cm inside, 5 mm walls and floor, 5 cm tall.
CUP_INNER, CUP_WALL, CUP_HEIGHT = 0.06, 0.005, 0.05


def cup_mesh(scale=1.0):
    a, w = CUP_INNER / 2, CUP_WALL
    xs = np.array([-a - w, -a, a, a + w]) * scale
    filled = np.ones((3, 3, 2), bool)
    filled[1, 1, 1] = False
    return grid_mesh(xs, xs, np.array([0.0, CUP_WALL, CUP_HEIGHT]) * scale, filled)
