"""Write a Body's collision pieces as a triangle mesh file (OBJ, GLB, STL, PLY) for recordings and
inspection. What is written is exactly the pieces' geometry (capsules and spheres tessellated), at
given link poses (world frame, metres) or the rest pose.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .pieces import Body
from .transforms import transform_points

EXPORT_SUFFIXES = (".obj", ".glb", ".stl", ".ply")


def body_trimesh(body: Body, link_poses: np.ndarray | None = None, per_piece: bool = False):
    """A ``trimesh.Trimesh`` of the whole body (or a ``trimesh.Scene`` with one named mesh per piece when
    ``per_piece``) at ``link_poses`` (L, 4, 4); the rest pose at the origin when omitted."""
    import trimesh

    if link_poses is None:
        link_poses = body.fk(np.eye(4))[0]
    link_poses = np.asarray(link_poses, dtype=float).reshape(len(body.links), 4, 4)
    if not per_piece:
        v, f = body.mesh(link_poses)
        return trimesh.Trimesh(v, f, process=False)
    scene = trimesh.Scene()
    for k, (li, piece) in enumerate(body.pieces):
        v, f = piece.mesh
        mesh = trimesh.Trimesh(transform_points(link_poses[li], v), f, process=False)
        scene.add_geometry(mesh, node_name=f"{body.links[li].name}/{piece.name or k}", geom_name=f"piece{k}")
    return scene


def export_body(body: Body, path: str | os.PathLike, link_poses: np.ndarray | None = None,
                per_piece: bool = False) -> Path:
    """Write ``body`` to ``path``; the format follows the suffix (.obj, .glb, .stl, .ply). Returns the path."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in EXPORT_SUFFIXES:
        raise ValueError(f"cannot export to {path.name!r}; allowed suffixes: {', '.join(EXPORT_SUFFIXES)}")
    if per_piece and suffix in (".stl", ".ply"):
        raise ValueError(f"{suffix} holds one mesh; export per_piece as .obj or .glb")
    path.parent.mkdir(parents=True, exist_ok=True)
    body_trimesh(body, link_poses, per_piece).export(str(path))
    return path
