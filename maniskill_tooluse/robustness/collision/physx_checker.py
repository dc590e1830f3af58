"""Reference collision checker: the simulator itself (SAPIEN 3 / PhysX on the CPU).

It builds the same collision shapes the task environments use (``geometry/sapien_shapes.add_link_pieces``)
in a private scene: the tool (and any obstacles) as static actors, every object link as its own dynamic
actor with gravity off — not an articulation, because link poses come straight from ``Body.fk`` and
are set freely. A query sets the link poses, zeroes velocities, steps once and reads the contacts that
PhysX's narrow phase generated for those poses (PLATFORM-NOTES: a kinematic probe touching a static
body produces no contacts, so the probe must be dynamic).

PhysX reports a shape pair's contact points once the shapes are within the sum of their contact
offsets; each point carries a signed separation (negative = penetration). ``collides(…, margin)`` is
true when any object↔tool/obstacle point has separation < margin, so every shape's contact offset is
set to ``margin + CONTACT_SLACK`` (the pair's reporting distance is twice that). Object links never
collide with each other here (collision groups), matching the numba checker.

It is slow (one simulation step per configuration, ≈ 7–20 k configurations/s) and exists to validate
:class:`maniskill_tooluse.robustness.collision.numba_checker.CollisionChecker`. The scene uses the process-wide PhysX
scene config (PCM contact generation on by default, as in ManiSkill), so it reproduces what the
simulator would report.

What PhysX's contacts are, measured against exact distances (numba GJK, confirmed by FCL and by a QP)
on random near-contact poses of single piece pairs (1–2 cm pieces, contact offsets 5 mm each):

- sphere–sphere, sphere–box, sphere–capsule: exact (to float32);
- box–box, box–capsule, capsule–capsule and any pair with a convex hull (PCM): the smallest reported
  separation is never below the true signed distance, but often above it — by > 0.1 mm in 10–30 % of
  near-contact poses, by up to 1–4 mm at the 99th percentile — and in some poses no contact point is
  generated at all (both separated within the contact distance and penetrating: capsule/box–hull
  overlaps up to ≈ 6–9 mm deep were seen unreported, while slightly shallower and deeper poses were
  reported exactly). For example a 5 mm capsule tilted 30° over another: true −2.0 mm, reported
  −0.5 mm. With PCM off the misses vanish but separations err by several mm in both directions.

So PhysX can call a grazing collision free, practically never the reverse. In the agreement test these
account for the 0.0–0.4 % of configurations where PhysX and the numba checker differ; FCL sides with
the numba checker on every one of them.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import sapien
from sapien import physx

from ...geometry.pieces import Body
from ...geometry.sapien_shapes import add_link_pieces

#: Extra contact offset (metres) beyond the queried margin, so that points just outside it are
#: generated too and the sign decision is PhysX's, not the reporting cut-off's.
CONTACT_SLACK = 0.005
# Collision groups: object shapes are of type 1 and touch type 2 (tool, obstacles) only.
_OBJ_GROUPS = [1, 2, 0, 0]
_FIXED_GROUPS = [2, 1, 0, 0]


def _pose(t: np.ndarray) -> sapien.Pose:
    return sapien.Pose(np.asarray(t, dtype=np.float32))


class PhysxCollisionChecker:
    """Same queries as the numba checker (``collides``), answered by one PhysX step per sample.

    obj: the object Body; tool: the tool Body (rigid, joint angles 0); obstacles: fixed bodies with
    world poses (4, 4). timestep: the (irrelevant but required) step length in seconds.
    """

    def __init__(self, obj: Body, tool: Body, obstacles: Sequence[tuple[Body, np.ndarray]] = (),
                 timestep: float = 1.0 / 500.0):
        self.obj, self.tool = obj, tool
        # A bare PhysX system: no render system (there is no render device on this machine).
        self.scene = sapien.Scene([physx.PhysxCpuSystem()])
        self.scene.set_timestep(timestep)
        self._offset = None
        self._fixed_shapes, self._obj_shapes = [], []
        self._tool_entities = self._build_static(tool, np.eye(4), f"tool:{tool.name}")
        self._tool_rest = tool.fk(np.eye(4))[0]  # tool links in the tool frame
        for k, (body, pose) in enumerate(obstacles):
            self._build_static(body, np.asarray(pose, float).reshape(4, 4), f"obstacle{k}:{body.name}")
        self._links = []
        for i, link in enumerate(obj.links):
            b = self.scene.create_actor_builder()
            add_link_pieces(b, link)
            b.set_name(f"obj:{obj.name}:{link.name}")
            ent = b.build()
            comp = ent.find_component_by_type(physx.PhysxRigidDynamicComponent)
            comp.disable_gravity = True
            self._check_shapes(comp, link, ent.name)
            for s in comp.collision_shapes:
                s.set_collision_groups(_OBJ_GROUPS)
            self._obj_shapes += comp.collision_shapes
            self._links.append((ent, comp))
        self._obj_components = {id(c): i for i, (_, c) in enumerate(self._links)}
        self._tool_pose = None
        self._set_offset(CONTACT_SLACK)

    def _build_static(self, body: Body, pose: np.ndarray, name: str):
        """One static actor per body link (rigid bodies at joint angles 0)."""
        ents = []
        for li, link_pose in enumerate(body.fk(pose)[0]):
            b = self.scene.create_actor_builder()
            add_link_pieces(b, body.links[li])
            b.set_name(f"{name}:{body.links[li].name}")
            b.set_initial_pose(_pose(link_pose))
            ent = b.build_static()
            comp = ent.find_component_by_type(physx.PhysxRigidStaticComponent)
            self._check_shapes(comp, body.links[li], ent.name)
            for s in comp.collision_shapes:
                s.set_collision_groups(_FIXED_GROUPS)
            self._fixed_shapes += comp.collision_shapes
            ents.append(ent)
        return ents

    @staticmethod
    def _check_shapes(comp, link, name):
        # PLATFORM-NOTES: a mesh that fails to cook silently leaves the actor without that shape.
        if len(comp.collision_shapes) != len(link.pieces):
            raise RuntimeError(f"PhysX actor {name!r} has {len(comp.collision_shapes)} collision shapes, "
                               f"expected {len(link.pieces)} (a hull failed to cook?)")

    def _set_offset(self, offset: float):
        if self._offset == offset:
            return
        for s in self._fixed_shapes + self._obj_shapes:
            s.set_contact_offset(offset)
        self._offset = offset

    def _place_tool(self, tool_pose: np.ndarray):
        if self._tool_pose is not None and np.array_equal(self._tool_pose, tool_pose):
            return
        for ent, link_pose in zip(self._tool_entities, self._tool_rest):
            ent.set_pose(_pose(tool_pose @ link_pose))
        self._tool_pose = tool_pose.copy()

    def min_separation(self, link_poses: np.ndarray, tool_pose: np.ndarray, margin: float = 0.0) -> float:
        """Smallest separation (metres) of any object↔fixed contact point PhysX reports for one
        configuration (link poses (L, 4, 4), tool pose (4, 4), world); ``inf`` without contacts.
        Points are generated up to ``margin + CONTACT_SLACK`` per shape."""
        self._set_offset(max(margin, 0.0) + CONTACT_SLACK)
        self._place_tool(np.asarray(tool_pose, float))
        zero = np.zeros(3)
        for (ent, comp), t in zip(self._links, link_poses):
            ent.set_pose(_pose(t))
            comp.set_linear_velocity(zero)
            comp.set_angular_velocity(zero)
        self.scene.step()
        best = np.inf
        for contact in self.scene.get_contacts():
            a, b = contact.bodies
            obj_a, obj_b = id(a) in self._obj_components, id(b) in self._obj_components
            if obj_a == obj_b:
                continue
            for p in contact.points:
                best = min(best, p.separation)
        return float(best)

    def collides(self, obj_link_poses, tool_poses, margin: float = 0.0) -> np.ndarray:
        """(B,) bool: some contact point between the object and the tool/obstacles has separation
        < margin (metres). obj_link_poses (B, L, 4, 4), tool_poses (4, 4) or (B, 4, 4), world frame."""
        obj_link_poses = np.asarray(obj_link_poses, dtype=float)
        if obj_link_poses.ndim == 3:
            obj_link_poses = obj_link_poses[None]
        n = obj_link_poses.shape[0]
        if obj_link_poses.shape[1:] != (len(self._links), 4, 4):
            raise ValueError(f"obj_link_poses must have shape (B, {len(self._links)}, 4, 4), "
                             f"got {obj_link_poses.shape}")
        tool_poses = np.asarray(tool_poses, dtype=float)
        tool_poses = np.broadcast_to(tool_poses, (n, 4, 4)) if tool_poses.ndim == 2 else tool_poses
        return np.array([self.min_separation(obj_link_poses[i], tool_poses[i], margin) < margin
                         for i in range(n)], dtype=bool)
