"""The one geometric description of every tool and object: bodies made of convex pieces.

A :class:`Body` is a tree of :class:`Link` s joined by revolute :class:`Joint` s; each link carries convex
:class:`Piece` s in its own frame. The simulator (SAPIEN collision shapes), the robustness labeller's
collision checker and the mesh export of recordings all read these same pieces, so what is labelled
is exactly what is simulated.

Every piece is, for collision purposes, ``conv(core_points) ⊕ ball(core_radius)``: a box is its 8
corners with radius 0, a capsule its two segment end points with its radius, a sphere its centre with
its radius, a hull its vertices with radius 0. Dilating a tool by ε (partial caging clearance) is then
adding ε to every radius.

Units: metres, kilograms, radians. Frames: a piece's ``pose`` is in its link's frame; a joint's
``origin`` is in its parent link's frame and turns about its own local **x** axis (PhysX's convention),
the child link's frame coinciding with the joint frame at angle 0.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.spatial import ConvexHull

from .transforms import make_pose, rot_x, transform_points

PIECE_KINDS = ("box", "sphere", "capsule", "hull")


@dataclass(frozen=True, eq=False)
class Piece:
    """One convex collision shape in its link's frame.

    kind: ``box`` (``half_size``), ``sphere`` (``radius``), ``capsule`` (``radius``, ``half_length``
    of the segment along the piece's local x axis, as in SAPIEN), or ``hull`` (``vertices`` (n, 3)
    in the piece frame).
    """

    kind: str
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    half_size: tuple[float, float, float] | None = None
    radius: float = 0.0
    half_length: float = 0.0
    vertices: np.ndarray | None = None
    name: str = ""

    def __post_init__(self):
        if self.kind not in PIECE_KINDS:
            raise ValueError(f"piece kind {self.kind!r} unknown; allowed: {', '.join(PIECE_KINDS)}")
        object.__setattr__(self, "pose", np.asarray(self.pose, dtype=float).reshape(4, 4))
        if self.kind == "box":
            if self.half_size is None or len(self.half_size) != 3 or min(self.half_size) <= 0:
                raise ValueError(f"box piece {self.name!r} needs three positive half_size values")
            object.__setattr__(self, "half_size", tuple(float(v) for v in self.half_size))
        elif self.kind in ("sphere", "capsule"):
            if self.radius <= 0:
                raise ValueError(f"{self.kind} piece {self.name!r} needs a positive radius")
            if self.kind == "capsule" and self.half_length <= 0:
                raise ValueError(f"capsule piece {self.name!r} needs a positive half_length")
        else:
            v = np.asarray(self.vertices, dtype=float)
            if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 4:
                raise ValueError(f"hull piece {self.name!r} needs vertices of shape (n>=4, 3)")
            hull = ConvexHull(v)
            if hull.volume <= 1e-12:
                raise ValueError(f"hull piece {self.name!r} is flat (zero volume)")
            # Keep only the hull's own vertices: PhysX does the same when cooking.
            object.__setattr__(self, "vertices", v[hull.vertices].copy())

    # --- collision description -------------------------------------------------------------
    @cached_property
    def core_points_local(self) -> np.ndarray:
        """Points (n, 3) in the piece frame whose convex hull is the piece's core."""
        if self.kind == "box":
            hx, hy, hz = self.half_size
            s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
            return s * np.array([hx, hy, hz])
        if self.kind == "sphere":
            return np.zeros((1, 3))
        if self.kind == "capsule":
            return np.array([[-self.half_length, 0, 0], [self.half_length, 0, 0]], dtype=float)
        return np.asarray(self.vertices, dtype=float)

    @cached_property
    def core_points(self) -> np.ndarray:
        """Core points (n, 3) in the link frame."""
        return transform_points(self.pose, self.core_points_local)

    @property
    def core_radius(self) -> float:
        """Radius of the ball swept over the core (0 for boxes and hulls)."""
        return self.radius if self.kind in ("sphere", "capsule") else 0.0

    @cached_property
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """(centre (3,), radius) in the link frame enclosing the whole piece."""
        pts = self.core_points
        c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        return c, float(np.linalg.norm(pts - c, axis=1).max() + self.core_radius)

    # --- mass properties --------------------------------------------------------------------
    @cached_property
    def volume(self) -> float:
        """Volume in m^3."""
        if self.kind == "box":
            return float(8 * np.prod(self.half_size))
        if self.kind == "sphere":
            return float(4 / 3 * np.pi * self.radius**3)
        if self.kind == "capsule":
            r = self.radius
            return float(np.pi * r * r * 2 * self.half_length + 4 / 3 * np.pi * r**3)
        return float(ConvexHull(self.vertices).volume)

    @cached_property
    def centroid(self) -> np.ndarray:
        """Centre of volume (3,) in the link frame."""
        if self.kind != "hull":
            return self.pose[:3, 3].copy()
        v, f = self.mesh_local
        c0 = v.mean(axis=0)
        a, b, c = v[f[:, 0]] - c0, v[f[:, 1]] - c0, v[f[:, 2]] - c0
        vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
        cen = (a + b + c) / 4.0 + c0
        local = (vol[:, None] * cen).sum(axis=0) / vol.sum()
        return transform_points(self.pose, local[None])[0]

    # --- triangle mesh (recordings, export) -------------------------------------------------
    @cached_property
    def mesh_local(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (n, 3), triangles (m, 3)) in the piece frame, outward-wound."""
        if self.kind == "sphere":
            pts = _fibonacci_sphere(48) * self.radius
        elif self.kind == "capsule":
            cap = _fibonacci_sphere(48) * self.radius
            cap[:, 0] += np.where(cap[:, 0] >= 0, self.half_length, -self.half_length)
            pts = cap
        else:
            pts = self.core_points_local
        hull = ConvexHull(pts)
        tris = hull.simplices.copy()
        # Orient every triangle outward (scipy leaves the winding arbitrary).
        centre = pts.mean(axis=0)
        n = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
        flip = np.einsum("ij,ij->i", n, pts[tris[:, 0]] - centre) < 0
        tris[flip] = tris[flip][:, ::-1]
        return pts, tris

    @property
    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices, triangles) in the link frame."""
        v, f = self.mesh_local
        return transform_points(self.pose, v), f


def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)


@dataclass(frozen=True, eq=False)
class Joint:
    """Revolute joint turning about its frame's local x axis.

    origin: pose (4, 4) of the joint frame in the parent link's frame. lower/upper: limits (rad).
    stiffness: N·m/rad toward angle 0 (the elastic energy is ½·k·α²). damping: N·m·s/rad.
    """

    origin: np.ndarray
    lower: float
    upper: float
    stiffness: float = 0.0
    damping: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "origin", np.asarray(self.origin, dtype=float).reshape(4, 4))
        if not self.lower <= 0.0 <= self.upper:
            raise ValueError(f"joint limits [{self.lower}, {self.upper}] must contain the rest angle 0")


@dataclass(frozen=True, eq=False)
class Link:
    """A rigid link: its pieces, mass (kg), parent link index and the joint to that parent."""

    name: str
    pieces: tuple[Piece, ...]
    mass: float
    parent: int | None = None
    joint: Joint | None = None

    def __post_init__(self):
        object.__setattr__(self, "pieces", tuple(self.pieces))
        if not self.pieces:
            raise ValueError(f"link {self.name!r} has no pieces")
        if self.mass <= 0:
            raise ValueError(f"link {self.name!r} needs a positive mass, got {self.mass}")
        if (self.parent is None) != (self.joint is None):
            raise ValueError(f"link {self.name!r}: a parent needs a joint and a joint a parent")

    @cached_property
    def volume(self) -> float:
        return float(sum(p.volume for p in self.pieces))

    @property
    def density(self) -> float:
        """kg/m^3 that gives this link its mass when every piece is filled (overlaps counted twice)."""
        return self.mass / self.volume

    @cached_property
    def com(self) -> np.ndarray:
        """Centre of mass (3,) in the link frame (uniform density over the pieces)."""
        w = np.array([p.volume for p in self.pieces])
        c = np.array([p.centroid for p in self.pieces])
        return (w[:, None] * c).sum(axis=0) / w.sum()


@dataclass(frozen=True, eq=False)
class Body:
    """A tool or object: links in topological order (link 0 is the root, parents come first)."""

    name: str
    links: tuple[Link, ...]
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "links", tuple(self.links))
        if not self.links or self.links[0].parent is not None:
            raise ValueError(f"body {self.name!r}: link 0 must be the root (no parent)")
        for i, link in enumerate(self.links[1:], start=1):
            if link.parent is None or not 0 <= link.parent < i:
                raise ValueError(f"body {self.name!r}: link {link.name!r} must follow its parent")

    @property
    def dof(self) -> int:
        """Number of revolute joints."""
        return len(self.links) - 1

    @property
    def mass(self) -> float:
        return float(sum(link.mass for link in self.links))

    @property
    def joints(self) -> list[Joint]:
        return [link.joint for link in self.links[1:]]

    @cached_property
    def joint_limits(self) -> np.ndarray:
        """(dof, 2) lower/upper limits in radians."""
        return np.array([[j.lower, j.upper] for j in self.joints], dtype=float).reshape(-1, 2)

    @cached_property
    def joint_stiffness(self) -> np.ndarray:
        return np.array([j.stiffness for j in self.joints], dtype=float)

    @cached_property
    def link_masses(self) -> np.ndarray:
        return np.array([link.mass for link in self.links])

    @cached_property
    def link_coms(self) -> np.ndarray:
        """(L, 3) centres of mass in each link's frame."""
        return np.stack([link.com for link in self.links])

    @property
    def pieces(self) -> list[tuple[int, Piece]]:
        """All pieces as (link index, piece)."""
        return [(i, p) for i, link in enumerate(self.links) for p in link.pieces]

    def fk(self, base: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        """World poses (B, L, 4, 4) of every link for root poses ``base`` (B, 4, 4) and joint angles
        ``q`` (B, dof) in radians."""
        base = np.asarray(base, dtype=float)
        if base.ndim == 2:
            base = base[None]
        b = base.shape[0]
        out = np.empty((b, len(self.links), 4, 4))
        out[:, 0] = base
        if self.dof:
            q = np.zeros((b, self.dof)) if q is None else np.asarray(q, dtype=float).reshape(b, self.dof)
            for i, link in enumerate(self.links[1:], start=1):
                out[:, i] = out[:, link.parent] @ link.joint.origin @ rot_x(q[:, i - 1])
        return out

    def world_coms(self, link_poses: np.ndarray) -> np.ndarray:
        """(B, L, 3) link centres of mass in the world for link poses (B, L, 4, 4)."""
        return np.einsum("blij,lj->bli", link_poses[..., :3, :3], self.link_coms) + link_poses[..., :3, 3]

    def com(self, link_poses: np.ndarray) -> np.ndarray:
        """(B, 3) whole-body centre of mass in the world."""
        m = self.link_masses
        return (self.world_coms(link_poses) * m[None, :, None]).sum(axis=1) / m.sum()

    def mesh(self, link_poses: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One triangle mesh (vertices, triangles) of the whole body at link poses (L, 4, 4)
        (rest pose at the origin when omitted), for export and recordings."""
        if link_poses is None:
            link_poses = self.fk(np.eye(4))[0]
        verts, tris, n = [], [], 0
        for li, piece in self.pieces:
            v, f = piece.mesh
            verts.append(transform_points(link_poses[li], v))
            tris.append(f + n)
            n += len(v)
        return np.concatenate(verts), np.concatenate(tris)


def box(half_size, p=(0, 0, 0), q=(1, 0, 0, 0), name="") -> Piece:
    return Piece("box", make_pose(p, q), half_size=tuple(half_size), name=name)


def sphere(radius, p=(0, 0, 0), name="") -> Piece:
    return Piece("sphere", make_pose(p), radius=float(radius), name=name)


def capsule(radius, half_length, p=(0, 0, 0), q=(1, 0, 0, 0), name="") -> Piece:
    return Piece("capsule", make_pose(p, q), radius=float(radius), half_length=float(half_length), name=name)


def hull(vertices, p=(0, 0, 0), q=(1, 0, 0, 0), name="") -> Piece:
    return Piece("hull", make_pose(p, q), vertices=np.asarray(vertices, dtype=float), name=name)


def capsule_between(a, b, radius, name="") -> Piece:
    """A capsule whose segment runs from point ``a`` to point ``b`` (link frame)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return sphere(radius, a, name)
    x = d / length
    # Shortest rotation taking the x axis onto d.
    c = float(np.clip(x[0], -1.0, 1.0))
    axis = np.cross([1.0, 0.0, 0.0], x)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        q = (1.0, 0.0, 0.0, 0.0) if c > 0 else (0.0, 0.0, 0.0, 1.0)
    else:
        ang = np.arctan2(s, c)
        axis = axis / s
        q = (np.cos(ang / 2), *(np.sin(ang / 2) * axis))
    return capsule(radius, length / 2, (a + b) / 2, q, name)
