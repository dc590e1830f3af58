"""How well convex pieces keep a mesh's shape, measured against the mesh (the check a decomposition
must pass before it becomes a tool).

A concave tool is judged by its hollow: a cup whose pieces fill its inside is a solid lump to the
labeller and the simulator alike. So a decomposition is measured where it can go wrong:

* ``excess`` (m): how far the pieces' surface reaches outside the mesh — points sampled on every
  piece's surface (and its vertices), their distance to the mesh's surface when they lie outside the
  mesh. A hull spanning a cup's opening lies across the hollow, far from any wall: a large excess.
* ``deficit`` (m): how far the mesh's surface lies outside the pieces — points sampled on the mesh's
  surface, the inner surface included (and its vertices), their distance to the nearest piece when no
  piece contains them. Thinned or missing pieces show here.
* ``volume_ratio``: the pieces' summed volume over the mesh's (overlaps count twice).

``surface_error`` is the larger of the two distances; a decomposition is within tolerance when it is
at most ``tolerance`` (default 1 mm) and the volume ratio lies within ``volume_tolerance`` of 1.

Everything here is exact geometry on triangles and planes (no voxels, no ray casting library):
point-to-triangle distances (Ericson, *Real-Time Collision Detection*, 5.1.5) with candidate triangles
pruned by a k-d tree, inside tests by the generalized winding number (meshes) and by plane equations
(convex pieces). Units: metres.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import ConvexHull, cKDTree

#: Default largest surface distance between the pieces and the mesh (m).
DEFAULT_TOLERANCE = 1e-3
#: Default largest relative difference of the pieces' summed volume from the mesh's.
DEFAULT_VOLUME_TOLERANCE = 0.10
#: Surface samples per side (mesh, pieces), besides every vertex.
DEFAULT_SAMPLES = 6000


@dataclass
class Quality:
    """The figures of one decomposition against its mesh (metres; ratio dimensionless)."""
    pieces: int
    volume_ratio: float
    excess: float          # the pieces' surface outside the mesh, largest distance
    deficit: float         # the mesh's surface outside the pieces, largest distance
    excess_at: tuple       # where the largest excess was seen (mesh frame, m)
    deficit_at: tuple

    @property
    def surface_error(self) -> float:
        return max(self.excess, self.deficit)

    def within(self, tolerance: float = DEFAULT_TOLERANCE, volume_tolerance: float = DEFAULT_VOLUME_TOLERANCE) -> bool:
        return self.surface_error <= tolerance and abs(self.volume_ratio - 1.0) <= volume_tolerance

    def describe(self) -> str:
        return (f"{self.pieces} pieces, volume {self.volume_ratio:.3f}x the mesh's, pieces up to "
                f"{self.excess * 1e3:.2f} mm outside the mesh (at {_fmt(self.excess_at)}), mesh surface up to "
                f"{self.deficit * 1e3:.2f} mm outside the pieces (at {_fmt(self.deficit_at)})")

    def as_dict(self) -> dict:
        d = asdict(self)
        d["excess_at"], d["deficit_at"] = list(self.excess_at), list(self.deficit_at)
        d["surface_error"] = self.surface_error
        return d


def _fmt(p) -> str:
    return "(" + ", ".join(f"{x * 100:.1f}" for x in p) + ") cm"


# --- surfaces --------------------------------------------------------------------------------------
def sample_surface(v: np.ndarray, f: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniformly distributed over a triangle mesh's area."""
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if area.sum() <= 0 or n <= 0:
        return np.zeros((0, 3))
    idx = rng.choice(len(f), n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    a, b, c = (1 - s), s * (1 - r2), s * r2
    t = tri[idx]
    return a[:, None] * t[:, 0] + b[:, None] * t[:, 1] + c[:, None] * t[:, 2]


def hull_mesh(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, outward triangles, plane equations (k, 4): n·x + d <= 0 inside) of a convex hull."""
    h = ConvexHull(vertices)
    pts = vertices
    tris = h.simplices.copy()
    centre = pts[h.vertices].mean(axis=0)
    nrm = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, pts[tris[:, 0]] - centre) < 0
    tris[flip] = tris[flip][:, ::-1]
    return pts, tris, h.equations


def point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distances (n,) from points p[i] to triangles (a[i], b[i], c[i]) (all (n, 3)): the closest point
    by Voronoi regions of the triangle's vertices, edges and face."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        q = a + ab * v[:, None] + ac * w[:, None]                      # inside the face
        t_ab = np.clip(np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0), 0, 1)
        t_ac = np.clip(np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0), 0, 1)
        t_bc = np.clip(np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0), 0, 1)
    regions = [
        ((d1 <= 0) & (d2 <= 0), a),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None]),
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + (c - b) * t_bc[:, None]),
    ]
    done = np.zeros(len(p), bool)
    out = q.copy()
    for mask, point in regions:
        m = mask & ~done
        out[m] = point[m]
        done |= m
    return np.linalg.norm(p - out, axis=1)


class TriangleSet:
    """Exact distances from points to a set of triangles, candidates pruned by a k-d tree over the
    triangles' centroids: a triangle can be nearer than the nearest centroid's distance plus the
    largest centroid-to-vertex radius only if its centroid lies within that sum."""

    def __init__(self, v: np.ndarray, f: np.ndarray):
        self.tri = np.asarray(v, float)[np.asarray(f)]
        self.centroid = self.tri.mean(axis=1)
        self.radius = float(np.linalg.norm(self.tri - self.centroid[:, None], axis=2).max()) if len(f) else 0.0
        self.tree = cKDTree(self.centroid)

    def distance(self, points: np.ndarray, chunk: int = 400000) -> np.ndarray:
        points = np.atleast_2d(points)
        if len(self.tri) == 0:
            return np.full(len(points), np.inf)
        d0, i0 = self.tree.query(points)
        best = point_triangle_distance(points, *(self.tri[i0][:, k] for k in range(3)))
        cand = self.tree.query_ball_point(points, d0 + self.radius + 1e-12)
        rows = np.repeat(np.arange(len(points)), [len(c) for c in cand])
        cols = np.concatenate([np.asarray(c, np.int64) for c in cand]) if len(rows) else np.zeros(0, np.int64)
        for s in range(0, len(rows), chunk):
            r, c = rows[s:s + chunk], cols[s:s + chunk]
            d = point_triangle_distance(points[r], self.tri[c, 0], self.tri[c, 1], self.tri[c, 2])
            np.minimum.at(best, r, d)
        return best


def winding_number(points: np.ndarray, v: np.ndarray, f: np.ndarray, chunk: int = 250000) -> np.ndarray:
    """Generalized winding numbers (n,) of points with respect to a closed, outward-wound triangle
    mesh: 1 inside, 0 outside (the solid angles of its triangles, Van Oosterom and Strackee)."""
    points = np.atleast_2d(points)
    tri = np.asarray(v, float)[np.asarray(f)]
    out = np.zeros(len(points))
    step = max(1, chunk // max(len(tri), 1))
    for s in range(0, len(points), step):
        p = points[s:s + step][:, None, :]
        a, b, c = tri[None, :, 0] - p, tri[None, :, 1] - p, tri[None, :, 2] - p
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        num = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ijk,ijk->ij", a, b) * lc + np.einsum("ijk,ijk->ij", b, c) * la
               + np.einsum("ijk,ijk->ij", c, a) * lb)
        out[s:s + step] = (2 * np.arctan2(num, den)).sum(axis=1) / (4 * np.pi)
    return out


# --- the measure -----------------------------------------------------------------------------------
def mesh_volume(v: np.ndarray, f: np.ndarray) -> float:
    tri = np.asarray(v, float)[np.asarray(f)]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def measure(parts: list[tuple[np.ndarray, np.ndarray]], pieces: list[np.ndarray], *, samples: int = DEFAULT_SAMPLES,
            seed: int = 0, near: float = 5e-5) -> Quality:
    """The :class:`Quality` of convex ``pieces`` (vertex arrays, mesh frame) against a mesh given as
    its closed ``parts`` ((vertices, triangles) each, outward-wound; several parts may overlap, their
    union is the solid). Deterministic for a given ``seed``. An excess below ``near`` (m) is an upper
    bound: points that close to the mesh's surface are not sorted into inside and outside."""
    rng = np.random.default_rng(seed)
    hulls = [hull_mesh(np.asarray(p, float)) for p in pieces]
    vol_mesh = _union_volume_estimate(parts)
    vol_pieces = float(sum(ConvexHull(p).volume for p in pieces))
    # The pieces' surface: samples on every hull (by area) and every hull vertex.
    piece_tris = [(hv, ht) for hv, ht, _ in hulls]
    pv = np.concatenate([hv for hv, _ in piece_tris])
    pf = np.concatenate([ht + off for (_, ht), off in zip(piece_tris, np.cumsum([0] + [len(h) for h, _ in piece_tris])[:-1])])
    q = np.concatenate([sample_surface(pv, pf, samples, rng), pv])
    # ... outside the mesh (outside every part): their distance to the parts' surfaces. Whether a
    # point is inside (a winding number, the costly part) is asked only of points farther than
    # ``near`` from the surface; the others bound the excess by their distance.
    d = np.min([TriangleSet(v, f).distance(q) for v, f in parts], axis=0)
    far = np.flatnonzero(d > near)
    outside = np.ones(len(far), bool)
    for v, f in parts:
        if len(far):
            outside &= winding_number(q[far], v, f) < 0.5
    if outside.any():
        k = far[outside][int(np.argmax(d[far][outside]))]
    else:
        close = np.flatnonzero(d <= near)
        k = close[int(np.argmax(d[close]))] if len(close) else None
    excess, excess_at = (0.0, (0.0, 0.0, 0.0)) if k is None else (float(d[k]), tuple(map(float, q[k])))
    # The mesh's surface (each part's, less what lies inside another part): samples and vertices.
    areas = [_area(v, f) for v, f in parts]
    p_pts = []
    for i, (v, f) in enumerate(parts):
        n_i = int(round(samples * areas[i] / max(sum(areas), 1e-18)))
        pts = np.concatenate([sample_surface(v, f, n_i, rng), v])
        for j, (v2, f2) in enumerate(parts):
            if j != i and len(pts):
                pts = pts[winding_number(pts, v2, f2) < 0.5]
        p_pts.append(pts)
    p = np.concatenate(p_pts) if p_pts else np.zeros((0, 3))
    covered = np.zeros(len(p), bool)
    for _, _, eq in hulls:
        covered |= np.all(p @ eq[:, :3].T + eq[:, 3] <= 1e-9, axis=1)
    deficit, deficit_at = 0.0, (0.0, 0.0, 0.0)
    if (~covered).any():
        po = p[~covered]
        d = TriangleSet(pv, pf).distance(po)
        k = int(np.argmax(d))
        deficit, deficit_at = float(d[k]), tuple(map(float, po[k]))
    return Quality(len(pieces), vol_pieces / vol_mesh if vol_mesh > 0 else float("inf"), excess, deficit,
                   excess_at, deficit_at)


def _area(v, f) -> float:
    tri = np.asarray(v, float)[np.asarray(f)]
    return float(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())


def _union_volume_estimate(parts, n: int = 20000, seed: int = 1) -> float:
    """The volume of the parts' union: exact for one part (the divergence theorem), else the summed
    volumes less their overlap, the overlap estimated by seeded points in the smaller parts' boxes."""
    vols = [mesh_volume(v, f) for v, f in parts]
    if len(parts) == 1:
        return vols[0]
    rng = np.random.default_rng(seed)
    total = 0.0
    for i, (v, f) in enumerate(parts):
        # the share of part i that no earlier part holds
        lo, hi = v.min(axis=0), v.max(axis=0)
        pts = rng.uniform(lo, hi, (n, 3))
        ins = winding_number(pts, v, f) > 0.5
        if not ins.any():
            continue
        pts = pts[ins]
        free = np.ones(len(pts), bool)
        for v2, f2 in parts[:i]:
            free &= winding_number(pts, v2, f2) < 0.5
        total += vols[i] * free.mean()
    return total
