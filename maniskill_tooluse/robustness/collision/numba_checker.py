"""Batched object↔tool collision and distance queries, compiled with numba: the labeller's inner loop.

Every :class:`~maniskill_tooluse.geometry.pieces.Piece` is ``conv(core_points) ⊕ ball(core_radius)``
(a box is its corners, a capsule its segment plus radius, a sphere its centre plus radius, a hull its
vertices), so one algorithm covers all piece pairs: GJK distance between the two cores, minus both
radii. These are exactly the pieces the simulator is built from (``geometry/sapien_shapes.py``), and
:mod:`maniskill_tooluse.robustness.collision.physx_checker` answers the same questions with PhysX for the
agreement test.

Distance values (metres):

- separated pieces: the exact Euclidean distance between the two shapes (GJK converged to 1 nm);
- overlapping cores (the shapes interpenetrate by at least the sum of their radii, or two boxes/hulls
  touch or overlap): ``-(r1 + r2) - OVERLAP_FLAG``, i.e. a strictly negative number that is *not* a
  penetration depth — the labeller only needs the sign (start states must be collision free) and the
  clearance of separated states;
- a ball-dilated piece whose core is outside the other core but closer than the radii gives
  ``core distance - r1 - r2 < 0``, a true (negative) signed value for that pair.

Self-collision of the object is ignored: the simulator disables collisions between adjacent links of an
articulation (PhysX's default for parent/child pairs), and the object links that are not adjacent
(fish segments two or more apart, the two scissor blades stacked in z) never meet within their joint
limits, so object↔object pairs would only ever report the disabled adjacent contacts.

Frames: object link poses and the tool pose are world poses (4x4). The tool is rigid: its pieces are
baked into the tool frame at joint angles 0. Each sample's object links are transformed into the tool
frame once (one 4x4 product per link) and the GJK support mapping of an object piece rotates the
search direction into the piece's link frame instead of transforming its points. Optional obstacles
(e.g. a table slab) are fixed bodies with a world pose; they are queried in the world frame.

Broadphase: a bounding sphere per object link and per piece, and a bounding-sphere tree over the tool's
pieces (median split, stored in pre-order with skip links so traversal needs no stack). A pair is pruned
when a lower bound on its distance is at least the current threshold: first the spheres'
``|c1 - c2| - r1 - r2``, then at the leaves each piece's sphere against the other's oriented bounding
box (which cuts the GJK calls by about half for the long capsules and thin plates of the tools).
:meth:`CollisionChecker.collides` uses ``margin`` as the threshold and stops at the first pair below it;
:meth:`CollisionChecker.distance` searches below growing thresholds (1, 4, 16, 64 cm, then ∞), so
near-contact configurations are settled with tight pruning.

Compilation: the kernels are compiled on first use and cached on disk (``cache=True``; numba's cache
directory defaults here to ``~/.cache/maniskill_tooluse/numba`` unless ``NUMBA_CACHE_DIR`` is set). A fresh
cache costs ≈ 10 s once per machine; later processes load the kernels in ≈ 0.3 s. Batches of 256 or
more run over numba's thread pool (``numba.set_num_threads``; one thread per labeller worker process
avoids oversubscription); smaller ones on the calling thread.
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Sequence

import numpy as np

import numba
from numba import njit, prange

from ...geometry.pieces import Body

# numba's on-disk cache must be writable and should not be __pycache__ beside the source (shared by
# every checkout user, and read-only when installed): unless the user chose a directory, use ours. The
# locator reads numba.config when each @njit below is applied, so this works whatever imported numba first.
if not numba.config.CACHE_DIR:
    numba.config.CACHE_DIR = os.environ.get(
        "NUMBA_CACHE_DIR", str(Path.home() / ".cache" / "maniskill_tooluse" / "numba"))

#: Subtracted from ``-(r1 + r2)`` when two cores overlap, so that touching boxes (radius 0) have a
#: strictly negative distance and count as colliding even with ``margin = 0``.
OVERLAP_FLAG = 1e-9
#: GJK stops when the gap between its upper and lower distance bounds is below this (metres) ...
GJK_ABS_TOL = 1e-9
#: ... or below this fraction of the current distance.
GJK_REL_TOL = 1e-9
#: Cores closer than this (metres) are treated as overlapping.
GJK_OVERLAP_TOL = 1e-9
GJK_MAX_ITER = 64
#: Samples per parallel task (each task allocates its small scratch arrays once).
_CHUNK = 64
#: Thresholds (metres) of the successive rounds of an exact distance query (see ``_sample``).
DISTANCE_ROUNDS = (0.01, 0.04, 0.16, 0.64, np.inf)
#: Batches smaller than this run on the calling thread only.
SERIAL_BELOW = 256


# ------------------------------------------------------------------------------------------------
# GJK on conv(points) of two point sets; A is given in its own frame and placed by (R, t).
# ------------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _support_a(pts, lo, hi, r, t, dx, dy, dz):
    """Support point of R·conv(pts[lo:hi]) + t in world direction d (returned in the world frame)."""
    # Direction in A's frame: R^T d.
    lx = r[0, 0] * dx + r[1, 0] * dy + r[2, 0] * dz
    ly = r[0, 1] * dx + r[1, 1] * dy + r[2, 1] * dz
    lz = r[0, 2] * dx + r[1, 2] * dy + r[2, 2] * dz
    best = -1e300
    k = lo
    for i in range(lo, hi):
        s = pts[i, 0] * lx + pts[i, 1] * ly + pts[i, 2] * lz
        if s > best:
            best = s
            k = i
    px, py, pz = pts[k, 0], pts[k, 1], pts[k, 2]
    return (r[0, 0] * px + r[0, 1] * py + r[0, 2] * pz + t[0],
            r[1, 0] * px + r[1, 1] * py + r[1, 2] * pz + t[1],
            r[2, 0] * px + r[2, 1] * py + r[2, 2] * pz + t[2])


@njit(cache=True, inline="always")
def _support_b(pts, lo, hi, dx, dy, dz):
    best = -1e300
    k = lo
    for i in range(lo, hi):
        s = pts[i, 0] * dx + pts[i, 1] * dy + pts[i, 2] * dz
        if s > best:
            best = s
            k = i
    return pts[k, 0], pts[k, 1], pts[k, 2]


@njit(cache=True)
def _closest_segment(w, i, j):
    """Closest point to the origin on segment w[i]w[j]: (vx, vy, vz, keep_mask over the 4 slots)."""
    ax, ay, az = w[i, 0], w[i, 1], w[i, 2]
    ex, ey, ez = w[j, 0] - ax, w[j, 1] - ay, w[j, 2] - az
    ee = ex * ex + ey * ey + ez * ez
    s = -(ax * ex + ay * ey + az * ez)
    if s <= 0.0 or ee <= 0.0:
        return ax, ay, az, 1 << i
    if s >= ee:
        return w[j, 0], w[j, 1], w[j, 2], 1 << j
    u = s / ee
    return ax + u * ex, ay + u * ey, az + u * ez, (1 << i) | (1 << j)


@njit(cache=True)
def _closest_triangle(w, i, j, k):
    """Closest point to the origin on triangle w[i]w[j]w[k] (Voronoi regions, Ericson §5.1.5)."""
    ax, ay, az = w[i, 0], w[i, 1], w[i, 2]
    bx, by, bz = w[j, 0], w[j, 1], w[j, 2]
    cx, cy, cz = w[k, 0], w[k, 1], w[k, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    d1 = -(abx * ax + aby * ay + abz * az)
    d2 = -(acx * ax + acy * ay + acz * az)
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 1 << i
    d3 = -(abx * bx + aby * by + abz * bz)
    d4 = -(acx * bx + acy * by + acz * bz)
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, 1 << j
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        u = d1 / (d1 - d3)
        return ax + u * abx, ay + u * aby, az + u * abz, (1 << i) | (1 << j)
    d5 = -(abx * cx + aby * cy + abz * cz)
    d6 = -(acx * cx + acy * cy + acz * cz)
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, 1 << k
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        u = d2 / (d2 - d6)
        return ax + u * acx, ay + u * acy, az + u * acz, (1 << i) | (1 << k)
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        u = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + u * (cx - bx), by + u * (cy - by), bz + u * (cz - bz), (1 << j) | (1 << k)
    den = va + vb + vc
    # A (numerically) degenerate triangle has no interior region: take the best of its edges.
    scale = (abx * abx + aby * aby + abz * abz) * (acx * acx + acy * acy + acz * acz)
    if den <= 1e-14 * scale or den <= 0.0:
        best = _closest_segment(w, i, j)
        c1 = _closest_segment(w, i, k)
        c2 = _closest_segment(w, j, k)
        b2 = best[0] ** 2 + best[1] ** 2 + best[2] ** 2
        if c1[0] ** 2 + c1[1] ** 2 + c1[2] ** 2 < b2:
            best = c1
            b2 = c1[0] ** 2 + c1[1] ** 2 + c1[2] ** 2
        if c2[0] ** 2 + c2[1] ** 2 + c2[2] ** 2 < b2:
            best = c2
        return best
    v = vb / den
    u = vc / den
    return (ax + abx * v + acx * u, ay + aby * v + acy * u, az + abz * v + acz * u,
            (1 << i) | (1 << j) | (1 << k))


@njit(cache=True)
def _outside_face(w, i, j, k, m):
    """True when the origin may lie on the far side of face (i, j, k) from vertex m (or the tetrahedron
    is flat, when every face must be examined)."""
    abx, aby, abz = w[j, 0] - w[i, 0], w[j, 1] - w[i, 1], w[j, 2] - w[i, 2]
    acx, acy, acz = w[k, 0] - w[i, 0], w[k, 1] - w[i, 1], w[k, 2] - w[i, 2]
    nx = aby * acz - abz * acy
    ny = abz * acx - abx * acz
    nz = abx * acy - aby * acx
    sp = -(nx * w[i, 0] + ny * w[i, 1] + nz * w[i, 2])
    sd = nx * (w[m, 0] - w[i, 0]) + ny * (w[m, 1] - w[i, 1]) + nz * (w[m, 2] - w[i, 2])
    nn = nx * nx + ny * ny + nz * nz
    dm2 = (w[m, 0] - w[i, 0]) ** 2 + (w[m, 1] - w[i, 1]) ** 2 + (w[m, 2] - w[i, 2]) ** 2
    if sd * sd <= 1e-20 * nn * dm2:
        return True
    return sp * sd < 0.0


@njit(cache=True)
def _closest_simplex(w, n):
    """Closest point of conv(w[:n]) to the origin; returns (vx, vy, vz, keep_mask, inside)."""
    if n == 1:
        return w[0, 0], w[0, 1], w[0, 2], 1, False
    if n == 2:
        r = _closest_segment(w, 0, 1)
        return r[0], r[1], r[2], r[3], False
    if n == 3:
        r = _closest_triangle(w, 0, 1, 2)
        return r[0], r[1], r[2], r[3], False
    best2 = 1e300
    bx = by = bz = 0.0
    bmask = 15
    tested = False
    faces = ((0, 1, 2, 3), (0, 1, 3, 2), (0, 2, 3, 1), (1, 2, 3, 0))
    for f in faces:
        if _outside_face(w, f[0], f[1], f[2], f[3]):
            tested = True
            r = _closest_triangle(w, f[0], f[1], f[2])
            d2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
            if d2 < best2:
                best2 = d2
                bx, by, bz, bmask = r[0], r[1], r[2], r[3]
    if not tested:
        return 0.0, 0.0, 0.0, 15, True
    return bx, by, bz, bmask, False


@njit(cache=True)
def _gjk(pa, alo, ahi, ra, ta, ca, pb, blo, bhi, cb, stop_above, w):
    """Distance between the cores R·conv(pa[alo:ahi]) + t and conv(pb[blo:bhi]).

    ca, cb: interior points of the two cores (bounding centres, world) used for the first direction.
    stop_above: return early with a lower bound as soon as the cores are proven farther apart than
    this (metres). w: (4, 3) scratch for the simplex. Returns the distance (>= 0) or -1.0 when the
    cores overlap (or touch within GJK_OVERLAP_TOL).
    """
    dx, dy, dz = ca[0] - cb[0], ca[1] - cb[1], ca[2] - cb[2]
    if dx * dx + dy * dy + dz * dz < 1e-30:
        dx = 1.0
    # First vertex: support of A - B in direction -d.
    sa = _support_a(pa, alo, ahi, ra, ta, -dx, -dy, -dz)
    sb = _support_b(pb, blo, bhi, dx, dy, dz)
    w[0, 0], w[0, 1], w[0, 2] = sa[0] - sb[0], sa[1] - sb[1], sa[2] - sb[2]
    n = 1
    vx, vy, vz = w[0, 0], w[0, 1], w[0, 2]
    v2 = vx * vx + vy * vy + vz * vz
    stop2 = stop_above * stop_above
    for _ in range(GJK_MAX_ITER):
        if v2 <= GJK_OVERLAP_TOL * GJK_OVERLAP_TOL:
            return -1.0
        sa = _support_a(pa, alo, ahi, ra, ta, -vx, -vy, -vz)
        sb = _support_b(pb, blo, bhi, vx, vy, vz)
        qx, qy, qz = sa[0] - sb[0], sa[1] - sb[1], sa[2] - sb[2]
        vw = vx * qx + vy * qy + vz * qz
        # vw / |v| is a lower bound on the distance (separating plane through the support point).
        if vw > 0.0 and vw * vw > stop2 * v2:
            return vw / np.sqrt(v2)
        vn = np.sqrt(v2)
        if v2 - vw <= (GJK_ABS_TOL + GJK_REL_TOL * vn) * vn:
            return vn
        w[n, 0], w[n, 1], w[n, 2] = qx, qy, qz
        n += 1
        res = _closest_simplex(w, n)
        if res[4]:
            return -1.0
        nv2 = res[0] * res[0] + res[1] * res[1] + res[2] * res[2]
        if nv2 >= v2:
            # No progress (rounding): the current estimate is as good as it gets.
            return vn
        vx, vy, vz = res[0], res[1], res[2]
        v2 = nv2
        # Keep only the simplex vertices that support the closest point.
        mask = res[3]
        m = 0
        for i in range(n):
            if mask & (1 << i):
                if m != i:
                    w[m, 0], w[m, 1], w[m, 2] = w[i, 0], w[i, 1], w[i, 2]
                m += 1
        n = m
    return np.sqrt(v2)


# ------------------------------------------------------------------------------------------------
# Per-sample query against one static set (the tool in its frame, or the obstacles in the world).
# ------------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _sphere_box_gap(px, py, pz, bc, br, bh):
    """Distance from the point p to the oriented box (centre bc, axes = columns of br, half bh)."""
    dx, dy, dz = px - bc[0], py - bc[1], pz - bc[2]
    e2 = 0.0
    for k in range(3):
        u = abs(br[0, k] * dx + br[1, k] * dy + br[2, k] * dz) - bh[k]
        if u > 0.0:
            e2 += u * u
    return np.sqrt(e2)


@njit(cache=True, inline="always")
def _sphere_box_gap_moving(c, r, t, bc, br, bh):
    """Distance from the fixed point c to an object piece's box given in its link frame, the link
    placed by (r, t): the point is taken into the link frame instead of moving the box."""
    dx, dy, dz = c[0] - t[0], c[1] - t[1], c[2] - t[2]
    lx = r[0, 0] * dx + r[1, 0] * dy + r[2, 0] * dz
    ly = r[0, 1] * dx + r[1, 1] * dy + r[2, 1] * dz
    lz = r[0, 2] * dx + r[1, 2] * dy + r[2, 2] * dz
    return _sphere_box_gap(lx, ly, lz, bc, br, bh)


@njit(cache=True)
def _query_set(rel, obj, fixed, thresh, first_hit, w, wc):
    """Smallest pair distance below ``thresh`` between the object (link poses ``rel`` (L, 4, 4) in the
    fixed set's frame) and a fixed piece set; returns ``thresh`` unchanged when no pair gets below it.
    first_hit: stop at the first pair below ``thresh`` (collision query). obj, fixed: packed arrays
    (``CollisionChecker._obj_arrays``, ``_PieceSet.packed``)."""
    o_link_off, o_link_c, o_link_r, o_pts, o_off, o_rad, o_c, o_r, o_bc, o_br, o_bh = obj
    s_pts, s_off, s_rad, s_c, s_bc, s_br, s_bh, n_c, n_r, n_piece, n_skip = fixed
    best = thresh
    nl = o_link_off.shape[0] - 1
    nn = n_r.shape[0]
    if nn == 0:
        return best
    for l in range(nl):
        r = rel[l, :3, :3]
        t = rel[l, :3, 3]
        # Link sphere against the root sphere of the fixed tree.
        cx = r[0, 0] * o_link_c[l, 0] + r[0, 1] * o_link_c[l, 1] + r[0, 2] * o_link_c[l, 2] + t[0]
        cy = r[1, 0] * o_link_c[l, 0] + r[1, 1] * o_link_c[l, 1] + r[1, 2] * o_link_c[l, 2] + t[1]
        cz = r[2, 0] * o_link_c[l, 0] + r[2, 1] * o_link_c[l, 1] + r[2, 2] * o_link_c[l, 2] + t[2]
        d = np.sqrt((cx - n_c[0, 0]) ** 2 + (cy - n_c[0, 1]) ** 2 + (cz - n_c[0, 2]) ** 2)
        if d - o_link_r[l] - n_r[0] >= best:
            continue
        for p in range(o_link_off[l], o_link_off[l + 1]):
            px = r[0, 0] * o_c[p, 0] + r[0, 1] * o_c[p, 1] + r[0, 2] * o_c[p, 2] + t[0]
            py = r[1, 0] * o_c[p, 0] + r[1, 1] * o_c[p, 1] + r[1, 2] * o_c[p, 2] + t[1]
            pz = r[2, 0] * o_c[p, 0] + r[2, 1] * o_c[p, 1] + r[2, 2] * o_c[p, 2] + t[2]
            wc[0], wc[1], wc[2] = px, py, pz
            rp = o_r[p]
            # Pre-order walk of the sphere tree: a pruned node jumps to the end of its subtree.
            i = 0
            while i < nn:
                d = np.sqrt((px - n_c[i, 0]) ** 2 + (py - n_c[i, 1]) ** 2 + (pz - n_c[i, 2]) ** 2)
                if d - rp - n_r[i] >= best:
                    i = n_skip[i]
                    continue
                q = n_piece[i]
                if q >= 0 and (_sphere_box_gap(px, py, pz, s_bc[q], s_br[q], s_bh[q]) - rp >= best
                               or _sphere_box_gap_moving(s_c[q], r, t, o_bc[p], o_br[p], o_bh[p]) - n_r[i] >= best):
                    # The tighter boxes separate the pair (each bound is <= the true distance).
                    q = -2
                if q >= 0:
                    radii = o_rad[p] + s_rad[q]
                    core = _gjk(o_pts, o_off[p], o_off[p + 1], r, t, wc,
                                s_pts, s_off[q], s_off[q + 1], s_c[q], best + radii, w)
                    dist = core - radii if core >= 0.0 else -radii - OVERLAP_FLAG
                    if dist < best:
                        best = dist
                        if first_hit or best < 0.0:
                            # Below the threshold (collision) or touching: nothing more to learn.
                            return best
                i += 1
    return best


@njit(cache=True)
def _sample(b, obj_poses, tool_poses, margin, first_hit, obj, tool, obst, w, wc, rel, inv):
    """Min distance for sample b (below ``margin`` when first_hit, else exact)."""
    nl = obj_poses.shape[1]
    tp = tool_poses[0] if tool_poses.shape[0] == 1 else tool_poses[b]
    # Rigid inverse of the tool pose, then the object's links into the tool frame.
    for i in range(3):
        for j in range(3):
            inv[i, j] = tp[j, i]
        inv[i, 3] = -(tp[0, i] * tp[0, 3] + tp[1, i] * tp[1, 3] + tp[2, i] * tp[2, 3])
    for l in range(nl):
        for i in range(3):
            for j in range(4):
                s = inv[i, 3] if j == 3 else 0.0
                for k in range(3):
                    s += inv[i, k] * obj_poses[b, l, k, j]
                rel[l, i, j] = s
    if first_hit:
        best = _query_set(rel, obj, tool, margin, True, w, wc)
        if best >= margin:
            # Obstacles are fixed in the world: query them with the world link poses.
            best = _query_set(obj_poses[b], obj, obst, margin, True, w, wc)
        return best
    # Exact distance: search below growing thresholds. Pruning against a small threshold is far
    # stronger than against the best-so-far of an unordered search, and near-contact samples (the
    # labeller's) finish in the first round; a result below the threshold is exact.
    for thresh in DISTANCE_ROUNDS:
        best = _query_set(rel, obj, tool, thresh, False, w, wc)
        if best >= 0.0:
            best = _query_set(obj_poses[b], obj, obst, best, False, w, wc)
        if best < thresh:
            return best
    return best


@njit(cache=True, parallel=True)
def _batch_parallel(obj_poses, tool_poses, margin, first_hit, obj, tool, obst):
    b_count = obj_poses.shape[0]
    out = np.empty(b_count)
    n_chunks = (b_count + _CHUNK - 1) // _CHUNK
    for ch in prange(n_chunks):
        # Scratch per chunk, not per sample: allocation would cost as much as a GJK call.
        w = np.empty((4, 3))
        wc = np.empty(3)
        rel = np.empty((obj_poses.shape[1], 4, 4))
        inv = np.empty((3, 4))
        for b in range(ch * _CHUNK, min(b_count, (ch + 1) * _CHUNK)):
            out[b] = _sample(b, obj_poses, tool_poses, margin, first_hit, obj, tool, obst, w, wc, rel, inv)
    return out


@njit(cache=True)
def _batch_serial(obj_poses, tool_poses, margin, first_hit, obj, tool, obst):
    # Small batches (a planner's single validity check) skip the thread pool's wake-up cost.
    b_count = obj_poses.shape[0]
    out = np.empty(b_count)
    w = np.empty((4, 3))
    wc = np.empty(3)
    rel = np.empty((obj_poses.shape[1], 4, 4))
    inv = np.empty((3, 4))
    for b in range(b_count):
        out[b] = _sample(b, obj_poses, tool_poses, margin, first_hit, obj, tool, obst, w, wc, rel, inv)
    return out


# ------------------------------------------------------------------------------------------------
# Packing pieces into flat arrays.
# ------------------------------------------------------------------------------------------------
class _PieceSet:
    """Flat arrays of pieces: core points (N, 3) with offsets, radii, bounding spheres and oriented
    bounding boxes (centre, axes as the columns of a 3x3 rotation, half extents including the radius)."""

    def __init__(self, pieces: list[tuple[np.ndarray, float, np.ndarray]]):
        # pieces: (core points (n, 3) in the set's frame, core radius, the piece frame's rotation there)
        self.count = len(pieces)
        off = np.zeros(self.count + 1, dtype=np.int64)
        for i, (pts, _, _) in enumerate(pieces):
            off[i + 1] = off[i] + len(pts)
        self.off = off
        self.pts = np.ascontiguousarray(np.concatenate([p for p, _, _ in pieces]) if pieces else np.zeros((0, 3)))
        self.rad = np.array([r for _, r, _ in pieces], dtype=float)
        self.c = np.zeros((self.count, 3))
        self.r = np.zeros(self.count)
        self.box_c = np.zeros((self.count, 3))
        self.box_r = np.zeros((self.count, 3, 3))
        self.box_h = np.zeros((self.count, 3))
        for i, (pts, rad, rot) in enumerate(pieces):
            c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
            self.c[i] = c
            self.r[i] = np.linalg.norm(pts - c, axis=1).max() + rad
            self.box_c[i], self.box_r[i], self.box_h[i] = _obb(pts, rad, rot)

    def packed(self, tree) -> tuple:
        """Arrays the kernels read for a fixed set: pieces, boxes, then its sphere tree."""
        return (self.pts, self.off, self.rad, self.c, self.box_c, self.box_r, self.box_h, *tree)


def _obb(pts: np.ndarray, rad: float, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A tight oriented box around conv(pts) ⊕ ball(rad): the smallest of the boxes aligned with the
    piece frame, the set frame and the points' principal axes."""
    cands = [np.asarray(rot, float), np.eye(3)]
    if len(pts) > 1:
        _, _, vt = np.linalg.svd(pts - pts.mean(axis=0))
        r = vt.T
        if np.linalg.det(r) < 0:
            r[:, 2] *= -1
        cands.append(r)
    best = None
    for r in cands:
        local = pts @ r
        lo, hi = local.min(axis=0), local.max(axis=0)
        half = 0.5 * (hi - lo) + rad
        vol = float(np.prod(half))
        if best is None or vol < best[0]:
            best = (vol, r @ (0.5 * (lo + hi)), r, half)
    return best[1], best[2], best[3]


def _rigid_pieces(body: Body, pose: np.ndarray) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """A body's pieces at joint angles 0, core points in the frame in which the body sits at ``pose``."""
    links = body.fk(pose)[0]
    out = []
    for li, piece in body.pieces:
        pts = piece.core_points @ links[li, :3, :3].T + links[li, :3, 3]
        out.append((np.ascontiguousarray(pts, dtype=float), piece.core_radius, links[li, :3, :3] @ piece.pose[:3, :3]))
    return out


def _enclosing(c: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, float]:
    """A (not minimal) sphere enclosing spheres (c_i, r_i)."""
    centre = 0.5 * ((c - r[:, None]).min(axis=0) + (c + r[:, None]).max(axis=0))
    return centre, float((np.linalg.norm(c - centre, axis=1) + r).max())


def _build_tree(ps: _PieceSet):
    """Bounding-sphere tree over a piece set in pre-order: (centres, radii, piece or -1, skip)."""
    nodes_c, nodes_r, nodes_piece, nodes_skip = [], [], [], []

    def build(idx: np.ndarray):
        me = len(nodes_r)
        c, r = _enclosing(ps.c[idx], ps.r[idx])
        nodes_c.append(c)
        nodes_r.append(r)
        nodes_skip.append(-1)
        if len(idx) == 1:
            nodes_piece.append(int(idx[0]))
        else:
            nodes_piece.append(-1)
            cen = ps.c[idx]
            axis = int(np.argmax(cen.max(axis=0) - cen.min(axis=0)))
            order = idx[np.argsort(cen[:, axis], kind="stable")]
            half = len(order) // 2
            build(order[:half])
            build(order[half:])
        nodes_skip[me] = len(nodes_r)

    if ps.count:
        build(np.arange(ps.count))
    return (np.array(nodes_c, dtype=float).reshape(-1, 3), np.array(nodes_r, dtype=float),
            np.array(nodes_piece, dtype=np.int64), np.array(nodes_skip, dtype=np.int64))


_WARM = False  # the kernels are compiled (or loaded) once per process


class CollisionChecker:
    """Collision and clearance between an articulated object and a fixed rigid tool (plus obstacles).

    obj: the object Body (its link poses are given per query). tool: the tool Body (rigid; its pieces
    are taken at joint angles 0 in the tool frame). obstacles: extra fixed bodies with their world
    pose (4, 4), e.g. a table slab. The first construction in a process compiles (or loads from
    numba's cache) the kernels; ``warmup=True`` does that here, not on the first query
    (``compile_seconds`` records how long it took; 0 for later checkers of the process).
    """

    def __init__(self, obj: Body, tool: Body, obstacles: Sequence[tuple[Body, np.ndarray]] = (),
                 warmup: bool = True):
        self.obj, self.tool = obj, tool
        self.n_links = len(obj.links)
        # Object pieces in their link frames, grouped by link.
        pieces, link_off = [], [0]
        for link in obj.links:
            for piece in link.pieces:
                pieces.append((np.ascontiguousarray(piece.core_points, dtype=float), piece.core_radius,
                               piece.pose[:3, :3]))
            link_off.append(len(pieces))
        self._obj = _PieceSet(pieces)
        self._link_off = np.array(link_off, dtype=np.int64)
        self._link_c = np.zeros((self.n_links, 3))
        self._link_r = np.zeros(self.n_links)
        for l in range(self.n_links):
            sl = slice(link_off[l], link_off[l + 1])
            self._link_c[l], self._link_r[l] = _enclosing(self._obj.c[sl], self._obj.r[sl])
        self._tool = _PieceSet(_rigid_pieces(tool, np.eye(4)))
        self._tool_tree = _build_tree(self._tool)
        obst = []
        for body, pose in obstacles:
            obst += _rigid_pieces(body, np.asarray(pose, dtype=float).reshape(4, 4))
        self._obst = _PieceSet(obst)
        self._obst_tree = _build_tree(self._obst)
        o = self._obj
        self._obj_arrays = (self._link_off, self._link_c, self._link_r, o.pts, o.off, o.rad, o.c, o.r,
                            o.box_c, o.box_r, o.box_h)
        self._tool_arrays = self._tool.packed(self._tool_tree)
        self._obst_arrays = self._obst.packed(self._obst_tree)
        self.compile_seconds = 0.0
        global _WARM
        if warmup and not _WARM:
            t0 = time.perf_counter()
            # Both kernels: the serial one (small batches) and the parallel one.
            far = np.tile(np.eye(4), (SERIAL_BELOW, self.n_links, 1, 1))
            self.distance(far[:1], np.eye(4))
            self.distance(far, np.eye(4))
            self.compile_seconds = time.perf_counter() - t0
            _WARM = True

    @property
    def tool_bounding_sphere(self) -> tuple[np.ndarray, float]:
        """(centre (3,), radius) of the tool's pieces in the tool frame (metres)."""
        return self._tool_tree[0][0].copy(), float(self._tool_tree[1][0])

    def _run(self, obj_link_poses, tool_poses, margin: float, first_hit: bool) -> np.ndarray:
        obj_link_poses = np.asarray(obj_link_poses, dtype=float)
        if obj_link_poses.ndim == 3:
            obj_link_poses = obj_link_poses[None]
        if obj_link_poses.ndim != 4 or obj_link_poses.shape[1:] != (self.n_links, 4, 4):
            raise ValueError(f"obj_link_poses must have shape (B, {self.n_links}, 4, 4), "
                             f"got {obj_link_poses.shape}")
        tool_poses = np.asarray(tool_poses, dtype=float)
        if tool_poses.ndim == 2:
            tool_poses = tool_poses[None]
        if tool_poses.ndim != 3 or tool_poses.shape[1:] != (4, 4) or tool_poses.shape[0] not in (
                1, obj_link_poses.shape[0]):
            raise ValueError(f"tool_poses must have shape (4, 4) or ({obj_link_poses.shape[0]}, 4, 4), "
                             f"got {tool_poses.shape}")
        if not margin >= 0.0:
            raise ValueError(f"margin must be a non-negative distance in metres, got {margin}")
        kernel = _batch_serial if obj_link_poses.shape[0] < SERIAL_BELOW else _batch_parallel
        return kernel(np.ascontiguousarray(obj_link_poses), np.ascontiguousarray(tool_poses), float(margin),
                      first_hit, self._obj_arrays, self._tool_arrays, self._obst_arrays)

    def collides(self, obj_link_poses, tool_poses, margin: float = 0.0) -> np.ndarray:
        """(B,) bool: the object is closer than ``margin`` (metres) to the tool or an obstacle.

        obj_link_poses: (B, L, 4, 4) world poses of the object's links (``Body.fk``); tool_poses:
        (4, 4) or (B, 4, 4) world pose of the tool frame. ``margin`` is the tool dilation ε of partial
        caging: ``collides(..., ε) == (distance(...) < ε)``; with 0 it is plain interpenetration
        (touching boxes count as colliding)."""
        return self._run(obj_link_poses, tool_poses, margin, True) < margin

    def distance(self, obj_link_poses, tool_poses) -> np.ndarray:
        """(B,) smallest distance (metres) between the object and the tool ∪ obstacles.

        Exact (to ~1 nm) when separated; <= 0 when touching or penetrating, in which case the value is
        only a flag (see the module docstring), not a penetration depth. Same arguments as
        :meth:`collides`."""
        return self._run(obj_link_poses, tool_poses, 0.0, False)


def numba_threads() -> int:
    """Threads numba's parallel loops use (``NUMBA_NUM_THREADS``)."""
    return numba.get_num_threads()
