"""A third, independent collision backend: python-fcl over the same convex pieces.

FCL has exact primitives (box, sphere, capsule) and GJK/EPA for convex hulls, so it referees the
disagreements between the numba checker and PhysX (whose contact generation is approximate) and gives
the benchmark a C++ library baseline. Same ``collides(obj_link_poses, tool_poses, margin)`` API; the
queries run in the world frame, one FCL broad-phase tree (dynamic AABB) for the tool and obstacles and
one for the object, updated per sample.
"""
from __future__ import annotations

from typing import Sequence

import fcl
import numpy as np

from ...geometry.pieces import Body, Piece

# FCL capsules lie along their local z axis; ours (SAPIEN's) along x. R maps FCL's frame into ours.
_Z_TO_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def fcl_geometry(piece: Piece) -> tuple[fcl.CollisionGeometry, np.ndarray]:
    """(FCL geometry, its pose (4, 4) in the piece frame) of one piece."""
    local = np.eye(4)
    if piece.kind == "box":
        return fcl.Box(*(2.0 * np.asarray(piece.half_size))), local
    if piece.kind == "sphere":
        return fcl.Sphere(piece.radius), local
    if piece.kind == "capsule":
        local[:3, :3] = _Z_TO_X
        return fcl.Capsule(piece.radius, 2.0 * piece.half_length), local
    v, f = piece.mesh_local
    faces = np.hstack([np.full((len(f), 1), 3), f]).ravel().astype(np.int64)
    return fcl.Convex(np.asarray(v, dtype=float), len(f), faces), local


class FclCollisionChecker:
    """obj: the object Body; tool: the rigid tool Body (joint angles 0); obstacles: fixed bodies with
    world poses (4, 4)."""

    def __init__(self, obj: Body, tool: Body, obstacles: Sequence[tuple[Body, np.ndarray]] = ()):
        self.n_links = len(obj.links)
        self._geoms = []  # FCL needs the geometries kept alive as long as the objects
        self._obj = []  # (link index, offset (4, 4) link frame → FCL frame, CollisionObject)
        for li, piece in obj.pieces:
            g, local = fcl_geometry(piece)
            self._geoms.append(g)
            self._obj.append((li, piece.pose @ local, fcl.CollisionObject(g, fcl.Transform())))
        self._tool = []  # (offset in the tool frame, CollisionObject)
        for li, piece in tool.pieces:
            g, local = fcl_geometry(piece)
            self._geoms.append(g)
            self._tool.append((tool.fk(np.eye(4))[0, li] @ piece.pose @ local, fcl.CollisionObject(g, fcl.Transform())))
        fixed = [o for _, o in self._tool]
        for body, pose in obstacles:
            links = body.fk(np.asarray(pose, float).reshape(4, 4))[0]
            for li, piece in body.pieces:
                g, local = fcl_geometry(piece)
                self._geoms.append(g)
                t = links[li] @ piece.pose @ local
                fixed.append(fcl.CollisionObject(g, fcl.Transform(t[:3, :3], t[:3, 3])))
        self._fixed = fcl.DynamicAABBTreeCollisionManager()
        self._fixed.registerObjects(fixed)
        self._fixed.setup()
        self._moving = fcl.DynamicAABBTreeCollisionManager()
        self._moving.registerObjects([o for _, _, o in self._obj])
        self._moving.setup()
        self._tool_pose = None

    def _place(self, link_poses: np.ndarray, tool_pose: np.ndarray) -> None:
        if self._tool_pose is None or not np.array_equal(tool_pose, self._tool_pose):
            for off, o in self._tool:
                t = tool_pose @ off
                o.setTransform(fcl.Transform(t[:3, :3], t[:3, 3]))
            self._fixed.update()
            self._tool_pose = tool_pose.copy()
        for li, off, o in self._obj:
            t = link_poses[li] @ off
            o.setTransform(fcl.Transform(t[:3, :3], t[:3, 3]))
        self._moving.update()

    def collides(self, obj_link_poses, tool_poses, margin: float = 0.0) -> np.ndarray:
        """(B,) bool: object closer than ``margin`` (m) to the tool or an obstacle (world frame poses:
        obj_link_poses (B, L, 4, 4), tool_poses (4, 4) or (B, 4, 4)). margin 0 uses FCL's boolean
        collision test, margin > 0 its signed distance."""
        obj_link_poses = np.asarray(obj_link_poses, dtype=float).reshape(-1, self.n_links, 4, 4)
        n = len(obj_link_poses)
        tool_poses = np.asarray(tool_poses, dtype=float)
        tool_poses = np.broadcast_to(tool_poses, (n, 4, 4)) if tool_poses.ndim == 2 else tool_poses
        out = np.zeros(n, dtype=bool)
        for i in range(n):
            self._place(obj_link_poses[i], tool_poses[i])
            if margin <= 0.0:
                data = fcl.CollisionData()
                self._moving.collide(self._fixed, data, fcl.defaultCollisionCallback)
                out[i] = data.result.is_collision
            else:
                data = fcl.DistanceData(fcl.DistanceRequest(enable_signed_distance=True))
                self._moving.distance(self._fixed, data, fcl.defaultDistanceCallback)
                out[i] = data.result.min_distance < margin
        return out
