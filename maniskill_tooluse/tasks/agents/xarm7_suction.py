"""UFactory xArm7 with a suction cup at the flange (ScissorsHanging), and the suction model it uses.

The robot is its description ``configs/robots/xarm7_suction.yaml`` (:mod:`maniskill_tooluse.robots`):
ManiSkill's bundled ``assets/robots/xarm7/xarm7.urdf`` plus two links written into a derived URDF in the
cache directory (mesh paths made absolute): ``suction_cup`` (a cylinder of ``CUP_RADIUS`` ×
``CUP_LENGTH`` along the flange's z axis) and ``suction_tcp`` at the cup's lip, whose z axis is the
approach direction (pointing out of the cup). Joints, home pose, TCP link and drives come from there too.

Suction (:class:`SuctionCup`): while switched on and not holding anything, the cup grabs the first
dynamic body whose collision shapes come within ``reach`` (3 mm) of the cup's shapes, by creating a stiff
6-DoF PhysX drive between the TCP and that body at their current relative pose; switching off removes
the drive, releasing the body with whatever velocity it has. The attachment is not part of ManiSkill's
state dict.

Every controller's action ends with one suction dimension: > 0 switches suction on, ≤ 0 off.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import sapien
import sapien.physx as physx
import torch

from mani_skill.agents.base_agent import BaseAgent, Keyframe
from mani_skill.agents.controllers import PDEEPoseControllerConfig, PDJointPosControllerConfig, deepcopy_dict
from mani_skill.agents.registration import register_agent

from ...robots.description import load_robot
from ...robots.urdf import CUP_LINK

DESCRIPTION = load_robot("xarm7_suction")
CUP_RADIUS = DESCRIPTION.suction.cup_radius
CUP_LENGTH = DESCRIPTION.suction.cup_length
SOURCE_URDF = DESCRIPTION.source_urdf()


class SuctionCup:
    """Suction on a rigid body (an articulation link or a kinematic actor) at its TCP frame.

    ``tcp``: the PhysX rigid-body component carrying the cup; its entity pose is the TCP frame.
    ``cup_shapes``: the collision shapes that must touch the object. ``exclude``: components never
    grabbed (the robot's own links). ``stiffness``/``damping``: of the linear (N/m, N·s/m) and angular
    (N·m/rad, N·m·s/rad) drive axes."""

    def __init__(self, scene: sapien.Scene, tcp, cup_shapes, exclude=(), reach: float = DESCRIPTION.suction.grab_distance,
                 stiffness=(3e3, 30.0), damping=(60.0, 0.6)):
        self.scene, self.tcp = scene, tcp
        self.cup_shapes = set(cup_shapes)
        self.exclude = set(exclude)
        self.reach = reach
        self.stiffness, self.damping = stiffness, damping
        self.on = False
        self.drive: physx.PhysxDriveComponent | None = None
        self.grasped = None
        """The grasped PhysX rigid-body component (or None)."""

    def reset(self) -> None:
        self.release()
        self.on = False

    def command(self, on: bool) -> None:
        """Switch suction on or off (off releases immediately)."""
        self.on = bool(on)
        if not self.on:
            self.release()

    def release(self) -> None:
        if self.drive is not None:
            self.drive.entity.remove_component(self.drive)
        self.drive, self.grasped = None, None

    def _candidate(self):
        best, best_sep = None, self.reach
        for c in self.scene.get_contacts():
            s0, s1 = c.shapes
            if s0 in self.cup_shapes:
                other = c.bodies[1]
            elif s1 in self.cup_shapes:
                other = c.bodies[0]
            else:
                continue
            if other in self.exclude or isinstance(other, physx.PhysxRigidStaticComponent):
                continue
            if isinstance(other, physx.PhysxRigidDynamicComponent) and other.kinematic:
                continue
            if not c.points:
                continue
            sep = min(p.separation for p in c.points)
            if sep <= best_sep:
                best, best_sep = other, sep
        return best

    def update(self) -> None:
        """Grab a touching body if suction is on and nothing is held (call before each substep)."""
        if not self.on or self.drive is not None:
            return
        other = self._candidate()
        if other is None:
            return
        rel = other.entity_pose.inv() * self.tcp.entity_pose
        d = self.scene.create_drive(self.tcp, sapien.Pose(), other, rel)
        (kl, ka), (dl, da) = self.stiffness, self.damping
        d.set_drive_property_x(kl, dl)
        d.set_drive_property_y(kl, dl)
        d.set_drive_property_z(kl, dl)
        d.set_drive_property_slerp(ka, da)
        self.drive, self.grasped = d, other

    @property
    def holding(self) -> bool:
        return self.drive is not None


def derived_urdf() -> str:
    """Path of the xArm7 + suction-cup URDF in the cache directory (written on first use)."""
    return DESCRIPTION.urdf_path()


@register_agent()
class XArm7Suction(BaseAgent):
    """xArm7 + suction cup. Controllers (each followed by the suction dimension):
    ``pd_joint_pos`` (7 absolute joint targets, rad), ``pd_joint_delta_pos`` (7 deltas in [-1, 1] →
    ±0.1 rad), ``pd_ee_delta_pose`` (TCP translation/rotation deltas in [-1, 1] → ±0.1 m / ±0.1 rad)."""

    uid = DESCRIPTION.uid
    arm_joint_names = list(DESCRIPTION.arm_joints)
    ee_link_name = DESCRIPTION.tcp_link
    arm_stiffness = DESCRIPTION.sim.stiffness
    arm_damping = DESCRIPTION.sim.damping
    arm_force_limit = DESCRIPTION.sim.force_limit
    disable_self_collisions = DESCRIPTION.sim.disable_self_collisions

    keyframes = dict(
        # The description's home pose: upright, the cup pointing down in front of the base.
        rest=Keyframe(qpos=DESCRIPTION.home_qpos(), pose=sapien.Pose()),
    )

    def __init__(self, *args, **kwargs):
        self.urdf_path = derived_urdf()
        self.suction: SuctionCup | None = None
        super().__init__(*args, **kwargs)

    @property
    def _controller_configs(self):
        joint_pos = PDJointPosControllerConfig(
            self.arm_joint_names, lower=None, upper=None, stiffness=self.arm_stiffness,
            damping=self.arm_damping, force_limit=self.arm_force_limit, normalize_action=False,
        )
        joint_delta = PDJointPosControllerConfig(
            self.arm_joint_names, lower=-0.1, upper=0.1, stiffness=self.arm_stiffness,
            damping=self.arm_damping, force_limit=self.arm_force_limit, use_delta=True,
        )
        ee_delta = PDEEPoseControllerConfig(
            joint_names=self.arm_joint_names, pos_lower=-0.1, pos_upper=0.1, rot_lower=-0.1, rot_upper=0.1,
            stiffness=self.arm_stiffness, damping=self.arm_damping, force_limit=self.arm_force_limit,
            ee_link=self.ee_link_name, urdf_path=self.urdf_path,
        )
        return deepcopy_dict(dict(pd_joint_pos=joint_pos, pd_joint_delta_pos=joint_delta, pd_ee_delta_pose=ee_delta))

    def _after_init(self):
        self.tcp = self.robot.find_link_by_name(self.ee_link_name)
        cup = self.robot.find_link_by_name(CUP_LINK)
        links = [lk._objs[0] for lk in self.robot.links]
        shapes = cup._objs[0].get_collision_shapes()
        if len(shapes) != 1:
            raise RuntimeError("xarm7_suction: the suction cup's collision shape is missing")
        self.suction = SuctionCup(self.scene.sub_scenes[0], self.tcp._objs[0], shapes, exclude=links)

    # --- action = controller action + suction -----------------------------------------------
    @property
    def single_action_space(self):
        arm = self.controller.single_action_space
        return gym.spaces.Box(np.append(arm.low, -1.0).astype(np.float32), np.append(arm.high, 1.0).astype(np.float32),
                              dtype=np.float32)

    @property
    def action_space(self):
        s = self.single_action_space
        n = self.scene.num_envs
        return gym.spaces.Box(np.tile(s.low, (n, 1)), np.tile(s.high, (n, 1)), dtype=np.float32)

    def set_action(self, action):
        action = torch.as_tensor(action)
        if action.ndim == 1:
            action = action[None]
        if torch.isnan(action).any():
            raise ValueError(f"Action cannot be NaN: {action}")
        self.controller.set_action(action[..., :-1])
        self.suction.command(bool(action[0, -1] > 0))

    def before_simulation_step(self):
        self.controller.before_simulation_step()
        self.suction.update()

    def reset(self, init_qpos: torch.Tensor = None):
        super().reset(init_qpos)
        if self.suction is not None:
            self.suction.reset()

    def get_proprioception(self):
        obs = super().get_proprioception()
        obs["suction"] = torch.tensor([[float(self.suction.on), float(self.suction.holding)]], device=self.device)
        return obs

    def is_grasping(self, object=None):
        """True (as a (1,) bool tensor) if suction holds ``object`` (a ManiSkill Actor/Articulation/Link
        or PhysX component), or anything when ``object`` is None."""
        held = self.suction.grasped
        if held is None or object is None:
            return torch.tensor([held is not None])
        objs = getattr(object, "_objs", [object])
        comps = set()
        for o in objs:
            if isinstance(o, physx.PhysxArticulation):
                comps.update(o.get_links())
            elif isinstance(o, sapien.Entity):
                comps.add(o.find_component_by_type(physx.PhysxRigidBodyComponent))
            else:
                comps.add(o)
        return torch.tensor([held in comps])

    def is_static(self, threshold: float = 0.2):
        return torch.max(torch.abs(self.robot.get_qvel()), dim=1)[0] <= threshold
