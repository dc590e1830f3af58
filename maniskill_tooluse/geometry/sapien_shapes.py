"""Pieces → SAPIEN collision shapes: the only place where geometry enters the simulator.

Hull pieces are written once as OBJ files in a cache directory outside the source tree
(``$TOOLUSE_CACHE_DIR``, default ``~/.cache/maniskill_tooluse``) and added as convex meshes; PhysX
cooks them to the same hull. No visual shapes are added unless the scene can render (this machine has
no render device).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import sapien

from ..config import cache_dir
from .pieces import Link, Piece
from .transforms import matrix_to_quat


def to_sapien_pose(t: np.ndarray) -> sapien.Pose:
    """sapien.Pose from a 4x4 matrix."""
    return sapien.Pose(p=np.asarray(t[:3, 3], dtype=np.float32), q=np.asarray(matrix_to_quat(t[:3, :3]), dtype=np.float32))


def hull_file(piece: Piece) -> str:
    """Path of a cached OBJ holding the hull's vertices (in the piece frame)."""
    v, f = piece.mesh_local
    key = hashlib.sha1(np.ascontiguousarray(np.round(v, 9)).tobytes()).hexdigest()[:20]
    path = cache_dir() / "hulls" / f"{key}.obj"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text("\n".join(lines) + "\n")
        os.replace(tmp, path)
    return str(path)


def add_piece(builder, piece: Piece, density: float, material=None, visual: bool = False) -> None:
    """Add one piece as a collision shape (and optionally a visual) to a SAPIEN/ManiSkill builder."""
    pose = to_sapien_pose(piece.pose)
    kw = dict(pose=pose, density=density)
    if material is not None:
        kw["material"] = material
    if piece.kind == "box":
        builder.add_box_collision(half_size=piece.half_size, **kw)
        if visual:
            builder.add_box_visual(pose=pose, half_size=piece.half_size)
    elif piece.kind == "sphere":
        builder.add_sphere_collision(radius=piece.radius, **kw)
        if visual:
            builder.add_sphere_visual(pose=pose, radius=piece.radius)
    elif piece.kind == "capsule":
        builder.add_capsule_collision(radius=piece.radius, half_length=piece.half_length, **kw)
        if visual:
            builder.add_capsule_visual(pose=pose, radius=piece.radius, half_length=piece.half_length)
    else:
        path = hull_file(piece)
        builder.add_convex_collision_from_file(path, **kw)
        if visual:
            builder.add_visual_from_file(path, pose=pose)


def add_link_pieces(builder, link: Link, material=None, visual: bool = False) -> None:
    """Add every piece of a link with the density that gives the link its configured mass."""
    for piece in link.pieces:
        add_piece(builder, piece, link.density, material, visual)
