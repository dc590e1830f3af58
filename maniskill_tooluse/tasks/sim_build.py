"""Bodies → ManiSkill actors and articulations (PhysX CPU).

A single-link :class:`~maniskill_tooluse.geometry.pieces.Body` becomes an actor (static, kinematic or
dynamic); a multi-link body (fish, scissors) becomes a free-floating articulation whose revolute
joints come from ``Joint.origin`` (turning about the joint frame's local x axis, as in PhysX) and whose
joint stiffness/damping become passive drives toward angle 0. Collision shapes are added only through
:func:`maniskill_tooluse.geometry.sapien_shapes.add_link_pieces`, the one path from pieces to PhysX
that the labeller's reference checker also uses, and every built link is checked to carry one shape
per piece (PhysX swallows mesh-cooking errors and would leave a shape out silently).

Link *i* of the body is link *i* of the result (matched by name), and joint *j* of the body is the
joint into link *j + 1*; :class:`BuiltBody` keeps that mapping so callers read and write joint angles in
the body's order whatever order PhysX uses internally. Units: metres, kilograms, radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien
import sapien.physx as physx

from ..geometry.pieces import Body
from ..geometry.sapien_shapes import add_link_pieces, to_sapien_pose

BODY_TYPES = ("static", "kinematic", "dynamic")

# Collision "type" bits (PhysX collision group 0; group 1 is the affinity mask). Two shapes collide iff
# (A.g0 & B.g1) or (A.g1 & B.g0); groups 2/3 (self-collision filters) are left untouched.
TYPE_DEFAULT = 1
TYPE_ROBOT = 2
TYPE_HELD_TOOL = 4

# Plausible household materials (paper/plastic/steel on a wooden table): no bounce.
OBJECT_FRICTION = (0.6, 0.5)  # (static, dynamic)
TABLE_FRICTION = (0.6, 0.5)
TOOL_FRICTION = (0.5, 0.4)

# No air drag on free objects (so impulses are exact); a little angular damping as PhysX recommends.
LINEAR_DAMPING = 0.0
ANGULAR_DAMPING = 0.05
# PhysX pushes interpenetrating bodies apart at up to 1e32 m/s by default: a fish tail pinched between
# a blade and the table is shot into the air. Cap the separation speed.
MAX_DEPENETRATION_VELOCITY = 0.5


_BUILD = {"static": lambda b, n: b.build_static(n), "kinematic": lambda b, n: b.build_kinematic(n),
          "dynamic": lambda b, n: b.build(n)}


def material(static_friction: float, dynamic_friction: float, restitution: float = 0.0) -> physx.PhysxMaterial:
    """A PhysX material (friction coefficients, restitution)."""
    return physx.PhysxMaterial(static_friction, dynamic_friction, restitution)


def pose_matrix(pose: sapien.Pose) -> np.ndarray:
    """4x4 matrix (float64) of a sapien.Pose."""
    return np.asarray(pose.to_transformation_matrix(), dtype=float)


@dataclass
class BuiltBody:
    """A body in the scene: the ManiSkill wrapper plus raw PhysX handles in the body's link order.

    ``wrapper`` is a ManiSkill ``Actor`` (one link) or ``Articulation``; ``links`` the PhysX rigid-body
    components in body link order; ``joints`` the PhysX joints in body joint order; ``qidx[j]`` the index
    of body joint *j* in the articulation's qpos vector (empty for actors).
    """

    body: Body
    wrapper: object
    body_type: str
    links: list
    joints: list
    qidx: np.ndarray
    articulation: physx.PhysxArticulation | None = None

    @property
    def root(self):
        return self.links[0]

    # --- state ----------------------------------------------------------------------------
    def root_pose(self) -> np.ndarray:
        return pose_matrix(self.root.entity_pose)

    def link_poses(self) -> np.ndarray:
        """(L, 4, 4) world poses of the link frames (the frames the pieces are given in)."""
        return np.stack([pose_matrix(c.entity_pose) for c in self.links])

    def joint_positions(self) -> np.ndarray:
        """(dof,) joint angles in body order (radians)."""
        if self.articulation is None:
            return np.zeros(0)
        return np.asarray(self.articulation.get_qpos(), dtype=float)[self.qidx]

    def set_state(self, root_pose: np.ndarray, joints: np.ndarray | None = None) -> None:
        """Teleport to ``root_pose`` (4x4 world) with joint angles ``joints`` (body order; zeros when
        omitted) and zero velocities."""
        p = to_sapien_pose(np.asarray(root_pose, dtype=float))
        if self.articulation is None:
            if self.body_type == "static":
                self.root.entity.set_pose(p)
                return
            self.root.entity.set_pose(p)
            if self.body_type == "kinematic":
                self.root.set_kinematic_target(p)
            else:
                self.root.set_linear_velocity(np.zeros(3))
                self.root.set_angular_velocity(np.zeros(3))
            return
        art = self.articulation
        dof = self.body.dof
        q = np.zeros(dof) if joints is None else np.asarray(joints, dtype=float).reshape(dof)
        qpos = np.zeros(art.dof, dtype=np.float32)
        qpos[self.qidx] = q
        art.set_root_pose(p)
        art.set_qpos(qpos)
        art.set_qvel(np.zeros(art.dof, dtype=np.float32))
        art.set_root_linear_velocity(np.zeros(3))
        art.set_root_angular_velocity(np.zeros(3))

    def masses(self) -> np.ndarray:
        """(L,) link masses as PhysX computed them from the shapes' densities (kg)."""
        return np.array([c.mass for c in self.links], dtype=float)

    def velocities(self) -> tuple[np.ndarray, np.ndarray]:
        """((L, 3) linear velocities of the link centres of mass (m/s), (L, 3) angular velocities (rad/s))."""
        lin = np.stack([np.asarray(c.linear_velocity, dtype=float) for c in self.links])
        ang = np.stack([np.asarray(c.angular_velocity, dtype=float) for c in self.links])
        return lin, ang

    def momentum(self) -> np.ndarray:
        """(3,) total linear momentum (kg·m/s)."""
        lin, _ = self.velocities()
        return (self.masses()[:, None] * lin).sum(axis=0)

    def set_collision_types(self, type_bits: int, affinity_bits: int) -> None:
        """Set PhysX collision groups 0/1 of every shape (keeping the self-collision groups 2/3)."""
        for c in self.links:
            set_collision_types(c, type_bits, affinity_bits)


def set_collision_types(component, type_bits: int, affinity_bits: int) -> None:
    """Set collision groups 0 (type) and 1 (affinity) of every shape of a PhysX rigid body component."""
    for s in component.get_collision_shapes():
        g = list(s.get_collision_groups())
        s.set_collision_groups([type_bits, affinity_bits, g[2], g[3]])


def _check_shapes(name: str, body: Body, components) -> None:
    for link, comp in zip(body.links, components):
        have = len(comp.get_collision_shapes())
        if have != len(link.pieces):
            raise RuntimeError(
                f"{name}: link {link.name!r} got {have} PhysX collision shapes for {len(link.pieces)} pieces "
                "(a convex mesh probably failed to cook; PhysX does not report it)"
            )


def _damp(component) -> None:
    component.set_linear_damping(LINEAR_DAMPING)
    component.set_angular_damping(ANGULAR_DAMPING)
    component.set_max_depenetration_velocity(MAX_DEPENETRATION_VELOCITY)


def build_actor(scene, body: Body, name: str, body_type: str = "dynamic", pose: np.ndarray | None = None,
                mat: physx.PhysxMaterial | None = None) -> BuiltBody:
    """A single-link body as a ManiSkill actor of ``body_type`` (static, kinematic or dynamic) at
    ``pose`` (4x4 world). Dynamic actors get the link's configured mass (through the pieces' density)."""
    if body_type not in BODY_TYPES:
        raise ValueError(f"body_type {body_type!r} unknown; allowed: {', '.join(BODY_TYPES)}")
    if body.dof:
        raise ValueError(f"body {body.name!r} has {len(body.links)} links; use build_articulation")
    builder = scene.create_actor_builder()
    add_link_pieces(builder, body.links[0], mat, visual=scene.can_render())
    builder.initial_pose = to_sapien_pose(np.eye(4) if pose is None else pose)
    actor = _BUILD[body_type](builder, name)
    comps = [e.find_component_by_type(physx.PhysxRigidBaseComponent) for e in actor._objs]
    _check_shapes(name, body, comps[:1])
    if body_type == "dynamic":
        _damp(comps[0])
    return BuiltBody(body, actor, body_type, comps[:1], [], np.zeros(0, dtype=int))


def build_articulation(scene, body: Body, name: str, pose: np.ndarray | None = None,
                       mat: physx.PhysxMaterial | None = None, fix_root: bool = False) -> BuiltBody:
    """A multi-link body as a ManiSkill articulation at ``pose`` (root link, 4x4 world), free-floating
    unless ``fix_root`` (root link welded to the world, e.g. to hold a fish by its head).

    Each joint is revolute about its frame's local x axis with the body's limits; its stiffness and
    damping act as a passive PD drive toward angle 0 (elastic energy ½ k α²)."""
    ab = scene.create_articulation_builder()
    builders = []
    for i, link in enumerate(body.links):
        parent = builders[link.parent] if link.parent is not None else None
        lb = ab.create_link_builder(parent)
        lb.set_name(f"{name}_{link.name}")
        add_link_pieces(lb, link, mat, visual=scene.can_render())
        if link.joint is not None:
            lb.set_joint_name(f"{name}_joint{i}")
            lb.set_joint_properties(
                "revolute",
                limits=[[link.joint.lower, link.joint.upper]],
                pose_in_parent=to_sapien_pose(link.joint.origin),
                pose_in_child=sapien.Pose(),
                friction=0.0,
                damping=link.joint.damping,
            )
        else:
            lb.set_joint_name(f"{name}_root")
        builders.append(lb)
    ab.initial_pose = to_sapien_pose(np.eye(4) if pose is None else pose)
    wrapper = ab.build(name=name, fix_root_link=fix_root)
    art: physx.PhysxArticulation = wrapper._objs[0]
    by_name = {c.name: c for c in art.get_links()}
    links = [next(c for n, c in by_name.items() if n.endswith(f"{name}_{link.name}")) for link in body.links]
    _check_shapes(name, body, links)
    active = list(art.get_active_joints())
    joints, qidx = [], []
    for link_c, link in zip(links[1:], body.links[1:]):
        j = link_c.joint
        k = next(i for i, a in enumerate(active) if a.name == j.name)
        j.set_drive_properties(link.joint.stiffness, link.joint.damping, 3.4e38, "force")
        j.set_drive_target(0.0)
        j.set_drive_velocity_target(0.0)
        joints.append(j)
        qidx.append(k)
    for c in links:
        _damp(c)
    return BuiltBody(body, wrapper, "dynamic", links, joints, np.array(qidx, dtype=int), art)


def build_body(scene, body: Body, name: str, body_type: str = "dynamic", pose: np.ndarray | None = None,
               mat: physx.PhysxMaterial | None = None) -> BuiltBody:
    """:func:`build_actor` for one-link bodies, :func:`build_articulation` (dynamic) otherwise."""
    if body.dof:
        if body_type != "dynamic":
            raise ValueError(f"multi-link body {body.name!r} can only be dynamic, not {body_type!r}")
        return build_articulation(scene, body, name, pose, mat)
    return build_actor(scene, body, name, body_type, pose, mat)


def build_box(scene, name: str, half_size, pose: np.ndarray, body_type: str = "static",
              mat: physx.PhysxMaterial | None = None):
    """A plain box actor (table, block, wall) without visuals unless the scene can render."""
    builder = scene.create_actor_builder()
    p = sapien.Pose()
    builder.add_box_collision(p, half_size=list(half_size), material=mat)
    if scene.can_render():
        builder.add_box_visual(p, half_size=list(half_size))
    builder.initial_pose = to_sapien_pose(pose)
    actor = _BUILD[body_type](builder, name)
    comp = actor._objs[0].find_component_by_type(physx.PhysxRigidBaseComponent)
    if len(comp.get_collision_shapes()) != 1:
        raise RuntimeError(f"{name}: box collision shape missing")
    return actor
