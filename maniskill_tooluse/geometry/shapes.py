"""Reusable generators of convex pieces: the vocabulary the tool and object builders are written in.

Every function returns a list of :class:`~.pieces.Piece` s in the caller's frame (metres, radians).
Curved parts are approximated by convex pieces only: a bent wire is a chain of capsules along a
polyline, an annulus is a ring of hull sectors, a curved shell is a row of hull strips. Hulls keep at
most 32 vertices (PhysX's cooked hulls stay small and collision checks fast).

Wire paths are drawn like a turtle in a plane: :func:`wire_path` starts at a point with a heading and
follows ``line`` and ``arc`` steps, so a hook, a crook or a hanger is a short list of steps in its
config rather than code.
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from .pieces import Piece, box, capsule_between, hull
from .transforms import make_pose

MAX_HULL_VERTICES = 32


# --- wires ------------------------------------------------------------------------------------
def polyline_capsules(points: np.ndarray, radius: float, closed: bool = False, name: str = "wire") -> list[Piece]:
    """Capsules of ``radius`` along consecutive ``points`` (n, 3) — a bent wire. Consecutive capsules
    share their end spheres, so the wire has no gaps at the bends."""
    pts = np.asarray(points, dtype=float)
    n = len(pts)
    pairs = [(i, i + 1) for i in range(n - 1)] + ([(n - 1, 0)] if closed else [])
    out = []
    for k, (i, j) in enumerate(pairs):
        if np.linalg.norm(pts[j] - pts[i]) > 1e-9:
            out.append(capsule_between(pts[i], pts[j], radius, name=f"{name}{k}"))
    return out


def wire_path(steps: Sequence[tuple], start=(0.0, 0.0, 0.0), heading: float = 0.0,
              plane=((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)), max_arc_step: float = np.deg2rad(30)) -> np.ndarray:
    """Centre-line points of a planar wire.

    steps: ``("line", length)`` goes straight; ``("arc", radius, angle)`` turns by ``angle`` (radians,
    positive = counter-clockwise in the plane, i.e. from the plane's first axis toward its second) on a
    circle of ``radius``; arcs become n + 1 chords tangent to the circle (n = angle / ``max_arc_step``
    rounded up), so the polyline stays outside the circle and its heading is continuous. ``start`` is a 3-D
    point, ``heading`` the initial direction angle in the plane, ``plane`` the two in-plane unit axes
    (u, v) of the 3-D frame (default: the x-z plane, so positive turns bend upward).
    Returns points (n, 3)."""
    u, v = (np.asarray(a, dtype=float) for a in plane)
    p = np.zeros(2)
    h = float(heading)
    pts2 = [p.copy()]
    for step in steps:
        kind = step[0]
        if kind == "line":
            p = p + step[1] * np.array([np.cos(h), np.sin(h)])
            pts2.append(p.copy())
        elif kind == "arc":
            r, ang = float(step[1]), float(step[2])
            n = max(1, int(np.ceil(abs(ang) / max_arc_step - 1e-9)))
            side = 1.0 if ang >= 0 else -1.0
            # Centre of the turning circle lies to the left (ccw) or right of the heading.
            c = p + side * r * np.array([-np.sin(h), np.cos(h)])
            a0 = h - side * np.pi / 2
            # Circumscribed polyline: every chord is tangent to the circle (the first and last at the
            # arc's ends, so the heading stays continuous), so the wire never cuts inside the bend:
            # the inside of a crook or hook has exactly its nominal radius.
            delta = ang / n
            rv = r / np.cos(delta / 2)
            for k in range(1, n + 1):
                a = a0 + (k - 0.5) * delta
                pts2.append(c + rv * np.array([np.cos(a), np.sin(a)]))
            a_end = a0 + ang
            p = c + r * np.array([np.cos(a_end), np.sin(a_end)])
            pts2.append(p.copy())
            h += ang
        else:
            raise ValueError(f"wire step {step!r}: kind must be 'line' or 'arc'")
    pts2 = np.array(pts2)
    return np.asarray(start, dtype=float) + pts2[:, :1] * u + pts2[:, 1:2] * v


def ring_capsules(inner_radius: float, wire_radius: float, n: int, centre=(0.0, 0.0, 0.0),
                  name: str = "ring") -> list[Piece]:
    """A closed ring (torus) of ``n`` capsules in the x-y plane around ``centre``. The chords' vertices
    sit slightly outside the circle so that the hole's inscribed radius is exactly ``inner_radius``."""
    r_mid = (inner_radius + wire_radius) / np.cos(np.pi / n)
    a = 2 * np.pi * np.arange(n) / n
    pts = np.stack([r_mid * np.cos(a), r_mid * np.sin(a), np.zeros(n)], axis=1) + np.asarray(centre, float)
    return polyline_capsules(pts, wire_radius, closed=True, name=name)


# --- solids -----------------------------------------------------------------------------------
def annulus_sectors(inner_radius: float, outer_radius: float, height: float, n: int,
                    subdiv: int = 2, name: str = "sector") -> list[Piece]:
    """A thick ring (axis z, centred at the origin, z in [-height/2, height/2]) as ``n`` convex hull
    sectors. Each sector's outer face follows the outer circle with ``subdiv`` chords (its vertices on
    the circle, so the bounding box is exactly 2·outer_radius wide when n is a multiple of 4); its inner
    face is one chord, pushed out so the hole's inscribed radius is exactly ``inner_radius``."""
    r_in = inner_radius / np.cos(np.pi / n)
    if r_in >= outer_radius * np.cos(np.pi / (n * subdiv)):
        raise ValueError("annulus too thin for its sector count")
    out = []
    for s in range(n):
        a_out = 2 * np.pi * (s + np.arange(subdiv + 1) / subdiv) / n
        a_in = 2 * np.pi * (s + np.arange(2)) / n
        xy = np.concatenate([np.stack([outer_radius * np.cos(a_out), outer_radius * np.sin(a_out)], axis=1),
                             np.stack([r_in * np.cos(a_in), r_in * np.sin(a_in)], axis=1)])
        v = np.concatenate([np.c_[xy, np.full(len(xy), z)] for z in (-height / 2, height / 2)])
        out.append(hull(v, name=f"{name}{s}"))
    return out


def prism(polygon_xy: np.ndarray, z0: float, z1: float, pose: np.ndarray | None = None, name: str = "prism") -> Piece:
    """A convex prism: the convex polygon (n, 2) extruded over z in [z0, z1], then moved by ``pose``."""
    poly = np.asarray(polygon_xy, dtype=float)
    v = np.concatenate([np.c_[poly, np.full(len(poly), z)] for z in (z0, z1)])
    if pose is not None:
        v = v @ pose[:3, :3].T + pose[:3, 3]
    return hull(v, name=name)


def regular_polygon(radius: float, n: int, circumscribed: bool = False) -> np.ndarray:
    """Vertices (n, 2) of a regular n-gon; ``circumscribed`` puts the edges (not the vertices) on the
    circle of ``radius``."""
    r = radius / np.cos(np.pi / n) if circumscribed else radius
    a = 2 * np.pi * np.arange(n) / n
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def disc(radius: float, thickness: float, n: int = 16, centre=(0.0, 0.0, 0.0), name: str = "disc") -> Piece:
    """A round plate (axis z) as a regular-n-gon prism centred at ``centre``."""
    c = np.asarray(centre, dtype=float)
    return prism(regular_polygon(radius, n), c[2] - thickness / 2, c[2] + thickness / 2,
                 make_pose(c * [1, 1, 0]), name=name)


def frustum_x(x0: float, r0: float, x1: float, r1: float, n: int = 12, centre_yz=(0.0, 0.0),
              name: str = "cone") -> Piece:
    """A truncated cone along x from (x0, radius r0) to (x1, radius r1), its axis through ``centre_yz``."""
    a = 2 * np.pi * np.arange(n) / n
    cy, cz = centre_yz
    rings = [np.stack([np.full(n, x), cy + r * np.cos(a), cz + r * np.sin(a)], axis=1) for x, r in ((x0, r0), (x1, r1))]
    return hull(np.concatenate(rings), name=name)


def lofted_hull(sections: Iterable[tuple[float, float, float]], n: int = 8, axis_yz=(0.0, 0.0),
                phase: float = 0.5, name: str = "loft") -> Piece:
    """Convex hull of elliptic cross-sections (regular n-gons on the ellipse, the first vertex at angle
    ``phase``·2π/n) along x: ``sections`` = (x, half_width_y, half_thickness_z). With ``phase`` 0 and
    even n, the sections have a vertex at ±y (sharp rims) and, for n = 6, flat top and bottom faces.

    PhysX cooks exactly the same hull only when every face is either planar or clearly bent: give
    consecutive sections the same aspect ratio (a frustum, planar faces) to be safe."""
    a = 2 * np.pi * (np.arange(n) + phase) / n
    cy, cz = axis_yz
    v = [np.stack([np.full(n, x), cy + hw * np.cos(a), cz + ht * np.sin(a)], axis=1) for x, hw, ht in sections]
    return hull(np.concatenate(v), name=name)


def plate(size_xyz, centre=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), name: str = "plate") -> Piece:
    """A box of full size (x, y, z) centred at ``centre``."""
    return box(0.5 * np.asarray(size_xyz, dtype=float), centre, q, name=name)


def slotted_plate(length: float, width: float, thickness: float, n_slots: int, slot_width: float,
                  slot_length: float, centre=(0.0, 0.0, 0.0), name: str = "blade") -> list[Piece]:
    """A flat plate (x = length, y = width) with ``n_slots`` parallel slots along x cut through it:
    boxes for the bars between the slots plus the solid strips in front of and behind the slots."""
    c = np.asarray(centre, dtype=float)
    bars = n_slots + 1
    bar_w = (width - n_slots * slot_width) / bars
    if bar_w <= 0 or slot_length >= length:
        raise ValueError("slots do not fit in the plate")
    end = (length - slot_length) / 2
    out = [plate((end, width, thickness), c + [(length - end) / 2, 0, 0], name=f"{name}_front"),
           plate((end, width, thickness), c - [(length - end) / 2, 0, 0], name=f"{name}_back")]
    for i in range(bars):
        y = -width / 2 + bar_w / 2 + i * (bar_w + slot_width)
        out.append(plate((slot_length, bar_w, thickness), c + [0, y, 0], name=f"{name}_bar{i}"))
    return out


def trough_profile(half_width: float, side_height: float, exponent: float, n: int) -> np.ndarray:
    """Points (n+1, 2) (y, z) of a symmetric trough's underside, z = side_height·|y/half_width|^exponent,
    y from -half_width to +half_width; the lowest point (0, 0) is a vertex when n is even."""
    y = np.linspace(-half_width, half_width, n + 1)
    return np.stack([y, side_height * np.abs(y / half_width) ** exponent], axis=1)


def shell_strips(profile_yz: np.ndarray, x0: float, x1: float, thickness: float,
                 name: str = "shell") -> tuple[list[Piece], np.ndarray]:
    """A curved shell extruded along x in [x0, x1]: one convex hull strip per profile segment, the
    profile (n, 2) being the underside and the top surface offset by ``thickness`` along the normal
    (toward the concave side, +z at the bottom). Returns (pieces, top-surface profile (n, 2))."""
    prof = np.asarray(profile_yz, dtype=float)
    top = prof + thickness * _up_normals(prof)
    out = []
    for i in range(len(prof) - 1):
        yz = np.array([prof[i], prof[i + 1], top[i + 1], top[i]])
        v = np.concatenate([np.c_[np.full(4, x), yz] for x in (x0, x1)])
        out.append(hull(v, name=f"{name}{i}"))
    return out, top


def wall_strips(bottom_yz: np.ndarray, top_z: float, x0: float, x1: float, name: str = "wall") -> list[Piece]:
    """A wall across a trough (its x in [x0, x1]) filling from the curve ``bottom_yz`` (n, 2) up to
    ``top_z``: one convex hull per curve segment (the back lip of a shovel)."""
    b = np.asarray(bottom_yz, dtype=float)
    out = []
    for i in range(len(b) - 1):
        if b[i, 1] >= top_z and b[i + 1, 1] >= top_z:
            continue
        yz = np.array([b[i], b[i + 1], [b[i + 1, 0], top_z], [b[i, 0], top_z]])
        v = np.concatenate([np.c_[np.full(4, x), yz] for x in (x0, x1)])
        out.append(hull(v, name=f"{name}{i}"))
    return out


def _up_normals(prof: np.ndarray) -> np.ndarray:
    """Unit normals (n, 2) of a y-z curve, on the side of +z (vertex normals from adjacent segments)."""
    d = np.gradient(prof, axis=0)
    t = d / np.linalg.norm(d, axis=1, keepdims=True)
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    nrm *= np.where(nrm[:, 1:2] < 0, -1.0, 1.0)
    return nrm


def transformed(pieces: Iterable[Piece], t: np.ndarray) -> list[Piece]:
    """The same pieces with their poses pre-multiplied by ``t`` (move them into another frame)."""
    out = []
    for p in pieces:
        out.append(Piece(p.kind, t @ p.pose, half_size=p.half_size, radius=p.radius,
                         half_length=p.half_length, vertices=p.vertices, name=p.name))
    return out


def lowest_point(points: np.ndarray, tol: float = 1e-4) -> np.ndarray:
    """The lowest (min z) of ``points`` (n, 3); when several are within ``tol`` of the minimum (a flat
    run), the middle of that run — where a hung ring would settle on a level peg."""
    pts = np.asarray(points, dtype=float)
    zmin = pts[:, 2].min()
    idx = np.flatnonzero(pts[:, 2] <= zmin + tol)
    if len(idx) == 1:
        return pts[idx[0]].copy()
    # consecutive run containing the first minimum; its midpoint along the path
    run = [idx[0]]
    for i in idx[1:]:
        if i == run[-1] + 1:
            run.append(i)
    seg = pts[run]
    lens = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(seg, axis=0), axis=1))]
    s = lens[-1] / 2
    k = int(np.searchsorted(lens, s, side="right") - 1)
    k = min(k, len(seg) - 2)
    w = (s - lens[k]) / max(lens[k + 1] - lens[k], 1e-12)
    return seg[k] + w * (seg[k + 1] - seg[k])
