"""What the three tool-use tasks share: the task spec, the tool choice, the table, the object and the
tool built from their Bodies, the two ways of moving the tool, timed external forces, a fast physics
path for planner rollouts, and the object/tool state accessors the labeller, planner and evaluator use.

Frames and units (everywhere in this module): world frame with the table top at z = 0 and the robot
base at ``scene.robot_base``; poses are 4x4 matrices (``p_world = T @ p_local``); metres, kilograms,
radians, newtons, seconds. Object joint angles are in the Body's joint order.

Tool control (``tool_control=`` kwarg):

* ``"robot"`` (default): the robot's controller drives. A Panda holds the tool rigidly: the tool is a
  kinematic body whose kinematic target is ``T_tcp · grasp⁻¹`` at every physics substep (link
  ``panda_hand_tcp``, ``grasp`` from the tool's ``info["frames"]``; a parallel gripper's grasp turned by
  180° about its approach axis is the same grasp, and IK keeps whichever of the two fits the arm
  better), so the tool pushes the object through contacts but never slips in the hand (it trails the
  hand by one 2 ms substep). Robot and held tool do not collide with each other. At reset the arm is
  placed by IK so that the tool sits at the spec's nominal tool pose; if that pose is out of reach the
  arm goes as close as IK gets and the tool sits wherever the hand is (``tool_reachable`` false).
* ``"direct"``: the tool is a kinematic body and the action is its target configuration: the task's
  ``tool_space`` variables, absolute, each mapped from [-1, 1] to its bounds, reached by linear
  interpolation (position; slerp for rotation) over the control step's substeps. The robot stays parked
  at its rest keyframe with all its collisions disabled. This is the planner's rollout mode.

Public API (besides the gymnasium/ManiSkill one): ``set_tool_config``, ``tool_config``,
``set_tool_pose``, ``tool_pose``, ``set_object_state``, ``object_state``, ``object_link_poses``,
``object_energy``, ``object_mass``, ``object_com``, ``apply_object_force``, ``clear_object_forces``,
``set_driven_target``, ``set_driven_pose_target``, ``action_to_values``, ``values_to_action``,
``hold_action``, ``step_physics``, ``step_fast``.
"""
from __future__ import annotations

import gc
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
import sapien
import torch
from gymnasium.utils import seeding

from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.utils import common
from mani_skill.utils.structs.types import SimConfig

from ..config import ConfigError
from ..geometry.pieces import Body
from ..geometry.sapien_shapes import to_sapien_pose
from ..geometry.transforms import invert, make_pose, matrix_to_quat, slerp, transform_points
from ..robots.description import load_robot
from . import sim_build
from .energy import EnergyField
from .sim_build import BuiltBody, pose_matrix
from .spec import ObjectStart, SceneSpec, TaskSpec, load_task

TOOL_CONTROLS = ("robot", "direct")


def pose7(t: np.ndarray) -> np.ndarray:
    """(7,) position + wxyz quaternion of a 4x4 pose."""
    return np.concatenate([t[:3, 3], matrix_to_quat(t[:3, :3])])


def _pose_values(pose: np.ndarray, names) -> np.ndarray:
    """Pose variables ``names`` (x, y, z, roll, pitch, yaw; Rz·Ry·Rx Euler angles) of a 4x4 pose."""
    r = pose[:3, :3]
    comp = dict(x=pose[0, 3], y=pose[1, 3], z=pose[2, 3], roll=np.arctan2(r[2, 1], r[2, 2]),
                pitch=-np.arcsin(np.clip(r[2, 0], -1.0, 1.0)), yaw=np.arctan2(r[1, 0], r[0, 0]))
    return np.array([comp[n] for n in names], dtype=float)


def _registry():
    # imported lazily: the geometry registry builds meshes and is not needed to register the envs
    from ..geometry import registry

    return registry


class ToolUseEnv(BaseEnv):
    """Base class of TapePulling, FishScooping and ScissorsHanging (see the module docstring).

    Subclasses set ``task_name`` and implement ``_read_scene`` / ``_read_goal`` (their own config keys),
    ``_load_task_scene``, ``_sample_object_start``, ``_evaluate`` and ``_dense_reward``.
    """

    task_name: str = ""
    SUPPORTED_ROBOTS = ["panda", "xarm7_suction", "none"]
    SUPPORTED_REWARD_MODES = ("normalized_dense", "dense", "sparse", "none")
    tool_body_type = "kinematic"
    """PhysX body type of the tool: kinematic (moved by the robot or directly) or static (hooks)."""
    holds_tool = True
    """Whether the robot holds the tool in its hand (Panda tasks); hooks are fixed to the wall."""
    max_dense_reward = 1.0
    reconfigure_on_seed = True
    """Rebuild the PhysX scene on every seeded reset: PhysX keeps contact caches across teleports, so
    without a fresh scene the same start state can evolve differently (≈1 mm after a hard impact)."""
    gc_every = 25
    """Run the garbage collector after every gc_every-th scene rebuild (see ``_clear``)."""

    @property
    def ik_tolerance(self) -> tuple[float, float]:
        """(metres, radians): IK placements farther than this from the target count as unreachable (the
        robot description's ``tolerances.reach``)."""
        return load_robot(self.task_spec.robot).reach_tolerance

    @property
    def grasp_link_name(self) -> str:
        """The link holding the tool (the robot description's TCP link)."""
        return load_robot(self.task_spec.robot).tcp_link

    def __init__(self, *args, tool: str | None = None, tool_control: str = "robot", robot_uids=None,
                 robot_init_qpos_noise: float = 0.0, **kwargs):
        self.task_spec: TaskSpec = load_task(self.task_name)
        spec = self.task_spec
        self.tool_name = spec.check_tool(spec.default_tool if tool is None else tool)
        if tool_control not in TOOL_CONTROLS:
            raise ValueError(f"tool_control {tool_control!r} unknown; allowed: {', '.join(TOOL_CONTROLS)}")
        self.tool_control = tool_control
        self.robot_init_qpos_noise = float(robot_init_qpos_noise)
        self._read_sections()
        reg = _registry()
        self.object_body = reg.load_object(spec.object)
        self._tool_bodies: dict = {}
        self._load_tool_body = reg.load_tool
        self.energy_field = EnergyField(spec.energy, self.object_body)
        self._forces: list = []
        self._plan: deque = deque()
        self._driven_target: np.ndarray | None = None
        self.tool_reachable = True
        super().__init__(*args, robot_uids=spec.robot if robot_uids is None else robot_uids, **kwargs)
        if self.tool_control == "direct":
            k = len(self._lo) + self._direct_extra_dims
            space = gym.spaces.Box(-1.0, 1.0, (k,), dtype=np.float32)
            self.single_action_space = space
            self._orig_single_action_space = space
            self.action_space = gym.spaces.Box(-1.0, 1.0, (1, k), dtype=np.float32)

    # ------------------------------------------------------------------------------------------ #
    # Config
    # ------------------------------------------------------------------------------------------ #
    def _read_sections(self) -> None:
        """Take the task's parsed ``scene`` (:class:`~.spec.SceneSpec`) and ``goal`` (:mod:`.goals`)."""
        scene = self.task_spec.scene
        if scene is None:
            raise ConfigError(self.task_spec.file, "scene", "is missing")
        self._fixtures = dict(scene.fixtures)
        self.robot_base = np.array(scene.robot_base)
        self.floor_z = scene.floor_z
        self.object_angular_damping = (sim_build.ANGULAR_DAMPING if scene.object_angular_damping is None
                                       else scene.object_angular_damping)
        self.object_start = scene.object_start
        self._read_scene(scene)
        if self.task_spec.goal is None:
            raise ConfigError(self.task_spec.file, "goal", "is missing")
        self._read_goal(self.task_spec.goal)

    def _read_scene(self, scene: SceneSpec) -> None:
        """Check and take what the task needs of its parsed scene beyond the common parts."""

    def fixture_bodies(self) -> list[tuple[str, "Body", np.ndarray]]:
        """The scene's static boxes as (name, Body, world pose), from the same numbers the simulator's
        actors are built from (:mod:`.fixtures`), for collision checks outside the simulator (e.g. the
        planner's)."""
        return [(name, f.body(), f.pose) for name, f in self._fixtures.items()]

    def _read_goal(self, goal) -> None:
        """Take what the task needs of its parsed goal (:mod:`.goals`)."""

    # ------------------------------------------------------------------------------------------ #
    # Simulation setup
    # ------------------------------------------------------------------------------------------ #
    @property
    def _default_sim_config(self):
        spec = load_task(self.task_name)
        return SimConfig(sim_freq=int(round(spec.sim_freq)), control_freq=int(round(spec.control_freq)))

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=self.robot_base.tolist()))

    @property
    def tool_body(self):
        """The current tool's Body (geometry, frames)."""
        if self.tool_name not in self._tool_bodies:
            self._tool_bodies[self.tool_name] = self._load_tool_body(self.tool_name)
        return self._tool_bodies[self.tool_name]

    def _load_scene(self, options: dict):
        scene = self.scene
        table_mat = sim_build.material(*sim_build.TABLE_FRICTION)
        self.fixtures = {name: sim_build.build_box(scene, name, f.half_size, f.pose, "static", table_mat)
                         for name, f in self._fixtures.items()}
        self.table = self.fixtures["table"]
        fb = scene.create_actor_builder()
        # PhysX planes face +x: turn the normal up.
        fb.add_plane_collision(sapien.Pose(p=[0, 0, self.floor_z], q=[0.7071068, 0, -0.7071068, 0]), material=table_mat)
        fb.initial_pose = sapien.Pose()
        self.floor = fb.build_static("floor")

        self._load_task_scene(options)

        tool = self.tool_body
        frames = tool.info.get("frames", {})
        self.grasp_frame = np.asarray(frames.get("grasp", np.eye(4)), dtype=float)
        self.work_frame = np.asarray(frames.get("work", np.eye(4)), dtype=float)
        nominal = self.task_spec.tool_space.nominal
        self.tool = sim_build.build_actor(scene, tool, "tool", self.tool_body_type, nominal,
                                          sim_build.material(*sim_build.TOOL_FRICTION))
        # The object starts clear of everything; _initialize_episode places it.
        park = make_pose((0.0, 0.0, 2.0))
        self.obj = sim_build.build_body(scene, self.object_body, "object", "dynamic", park,
                                        sim_build.material(*sim_build.OBJECT_FRICTION))
        for c in self.obj.links:
            c.set_angular_damping(self.object_angular_damping)

        robot_links = [] if self.agent is None else [link._objs[0] for link in self.agent.robot.links]
        if self.tool_control == "direct":
            for c in robot_links:
                sim_build.set_collision_types(c, 0, 0)
        elif self.holds_tool:
            for c in robot_links:
                sim_build.set_collision_types(c, sim_build.TYPE_ROBOT, sim_build.TYPE_DEFAULT | sim_build.TYPE_ROBOT)
            self.tool.set_collision_types(sim_build.TYPE_HELD_TOOL, sim_build.TYPE_DEFAULT)
        self._driven = self._direct_body() if self.tool_control == "direct" else None
        self._hand = None
        if self.tool_control == "robot" and self.holds_tool:
            self._hand = self.agent.robot.find_link_by_name(self.grasp_link_name)._objs[0]
            self._grasp = self.grasp_frame
            self._inv_grasp = to_sapien_pose(invert(self.grasp_frame))
        self._lo, self._hi = self._direct_bounds()

    def _clear(self):
        # BaseEnv._clear ends with gc.collect() (for GPU memory), ~0.16 s with torch loaded, which would
        # dominate every seeded reset. The old scene's reference cycles still need collecting (≈0.1 MB
        # per rebuild otherwise), so collect every gc_every-th rebuild only.
        self._close_viewer()
        self.agent = None
        self._sensors = dict()
        self._human_render_cameras = dict()
        self.scene = None
        self._hidden_objects = []
        self._rebuilds = getattr(self, "_rebuilds", 0) + 1
        if self._rebuilds % self.gc_every == 0:
            gc.collect()

    def _load_task_scene(self, options: dict) -> None:
        """Task-specific fixtures (block, wall)."""

    # ------------------------------------------------------------------------------------------ #
    # Reset
    # ------------------------------------------------------------------------------------------ #
    def reset(self, seed=None, options=None):
        """Reset; ``options={"tool": name}`` switches the tool (rebuilding the scene), ``seed`` seeds both
        ManiSkill's episode RNG (used for every randomization) and gymnasium's ``np_random`` and rebuilds
        the scene (see ``reconfigure_on_seed``), so that the same seed gives the same episode. A rebuild
        replaces the scene objects (``self.obj``, ``self.tool``, …): do not keep them across resets."""
        options = dict(options or {})
        if "tool" in options:
            name = self.task_spec.check_tool(options.pop("tool"))
            if name != self.tool_name:
                self.tool_name = name
                options["reconfigure"] = True
        if seed is not None:
            s = seed[0] if np.iterable(seed) else seed
            self._np_random, _ = seeding.np_random(int(s))
            if self.reconfigure_on_seed:
                options.setdefault("reconfigure", True)
        return super().reset(seed=seed, options=options)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        rng = self._batched_episode_rng[0]
        self._forces.clear()
        self._plan.clear()
        self._initialize_robot(rng)
        self.set_tool_pose(self.task_spec.tool_space.nominal)
        root, joints = self._sample_object_start(rng)
        self.set_object_state(root, joints)
        self._initialize_task(rng)

    def _initialize_robot(self, rng) -> None:
        if self.agent is None:   # a direct-control scene built without the robot (robot_uids="none")
            return
        robot = self.agent.robot._objs[0]
        qpos = np.asarray(self.agent.keyframes["rest"].qpos, dtype=np.float32).copy()
        noise = rng.normal(size=qpos.shape) * self.robot_init_qpos_noise
        if self.tool_control == "robot":
            qpos = qpos + noise.astype(np.float32)
        robot.set_root_pose(sapien.Pose(p=self.robot_base.tolist()))
        robot.set_qpos(qpos)
        robot.set_qvel(np.zeros_like(qpos))

    def _initialize_task(self, rng) -> None:
        """Task-specific episode state after the object is placed."""

    def _sample_object_start(self, rng) -> tuple[np.ndarray, np.ndarray | None]:
        """(root pose 4x4, joint angles) of the object at the start of an episode, drawn with ``rng``."""
        raise NotImplementedError

    def _rest_height(self, rot: np.ndarray | None = None, joints=None, gap: float = 5e-4) -> float:
        """Root height (m) at which the object, turned by ``rot`` (4x4, rotation only) with joint angles
        ``joints``, has its lowest point ``gap`` above the table top."""
        rot = np.eye(4) if rot is None else rot
        poses = self.object_body.fk(rot, None if joints is None else np.asarray(joints)[None])[0]
        low = min(float((transform_points(poses[i], p.core_points)[:, 2] - p.core_radius).min())
                  for i, p in self.object_body.pieces)
        return gap - low

    def _table_start(self, start: ObjectStart, z: float, rng, base: np.ndarray | None = None) -> np.ndarray:
        """Root pose at (x, y) + uniform jitter, height ``z``, yaw + jitter, times ``base`` (4x4)."""
        j = rng.uniform(-1.0, 1.0, size=3)
        x = start.x + start.jitter_xy * j[0]
        y = start.y + start.jitter_xy * j[1]
        yaw = start.yaw + start.jitter_yaw * j[2]
        t = make_pose((x, y, z), (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)))
        return t if base is None else t @ base

    # ------------------------------------------------------------------------------------------ #
    # Tool
    # ------------------------------------------------------------------------------------------ #
    def tool_pose(self) -> np.ndarray:
        """World pose (4x4) of the tool frame."""
        return self.tool.root_pose()

    def tool_config(self) -> np.ndarray:
        """The tool's current configuration: its pose read as the tool-space variables (metres/radians,
        order of ``task_spec.tool_space.names``; angles from Rz(yaw)·Ry(pitch)·Rx(roll))."""
        return _pose_values(self.tool_pose(), self.task_spec.tool_space.names)

    def set_tool_config(self, values) -> bool:
        """Place the tool at the task's tool-space configuration ``values`` (absolute, world frame, in the
        order of ``task_spec.tool_space.names``; metres/radians). See :meth:`set_tool_pose`."""
        values = np.asarray(values, dtype=float).reshape(-1)
        names = self.task_spec.tool_space.names
        if len(values) != len(names):
            raise ValueError(f"{self.task_name}: tool config needs {len(names)} values "
                             f"({', '.join(names) or 'none'}), got {len(values)}")
        return self.set_tool_pose(self.task_spec.tool_space.pose(values)[0])

    def set_arm_joints(self, q: np.ndarray, index) -> None:
        """Teleport the robot's joints ``index`` (positions in its qpos) to ``q`` (rad), every velocity
        zero and the joint targets reset there; a held tool moves with the hand."""
        robot = self.agent.robot._objs[0]
        qpos = np.asarray(robot.get_qpos(), dtype=float).reshape(-1).copy()
        qpos[np.asarray(index)] = q
        robot.set_qpos(qpos.astype(np.float32))
        robot.set_qvel(np.zeros(robot.dof, dtype=np.float32))
        self.agent.controller.reset()
        self._plan.clear()
        if self._hand is not None:
            self.tool.set_state(pose_matrix(self._hand.entity_pose) @ invert(self._grasp))

    def set_tool_pose(self, pose: np.ndarray) -> bool:
        """Teleport the tool frame to ``pose`` (4x4 world), velocities zero, pending tool motion dropped.

        With a robot holding the tool, the arm is moved there by IK instead (joint targets reset to the
        new joint angles) and the tool follows the hand; returns False (and leaves the tool at the hand)
        when the pose is out of reach. Otherwise returns True."""
        pose = np.asarray(pose, dtype=float)
        self._plan.clear()
        if self._hand is not None:
            ok = self._place_hand(pose)
            self.tool.set_state(pose_matrix(self._hand.entity_pose) @ invert(self._grasp))
            self.tool_reachable = ok
            return ok
        self.tool.set_state(pose)
        if self._driven is self.tool:
            self._driven_target = pose.copy()
        return True

    def _place_hand(self, tool_pose: np.ndarray) -> bool:
        """IK for the hand holding the tool at ``tool_pose``, by the planner's own reach solver
        (:class:`~.reach.ReachChecker`: batched LM from several seeds, both grasps — a parallel gripper's
        grasp turned by 180° about its approach axis is the same grasp — and Pinocchio's CLIK as a second
        opinion), so that a keyframe the planner found reachable is placed here too. The solver judges
        its solution by forward kinematics at the tool frame, within ``ik_tolerance``."""
        robot = self.agent.robot._objs[0]
        reach = self._hand_reach()
        q, violation, _, _, g = reach.solve(np.asarray(tool_pose, dtype=float)[None])
        lim = np.asarray(robot.get_qlimit(), dtype=float)
        qpos = np.clip(reach.kin.full_qpos(q[0]), lim[:, 0], lim[:, 1])
        self._grasp = reach.grasps[int(g[0])]
        self._inv_grasp = to_sapien_pose(invert(self._grasp))
        robot.set_qpos(qpos.astype(np.float32))
        robot.set_qvel(np.zeros(robot.dof, dtype=np.float32))
        self.agent.controller.reset()
        return bool(violation[0] == 0.0)

    def _hand_reach(self):
        """The reach solver of this robot and tool, rooted where the robot stands (built once per tool)."""
        from .reach import ReachChecker

        cached = getattr(self, "_hand_reach_cache", None)
        if cached is None or cached.tool != self.tool_name:
            cached = ReachChecker(self.task_spec, self.tool_name, tolerance=self.ik_tolerance)
            names = [j.name for j in self.agent.robot._objs[0].get_active_joints()]
            # ManiSkill prefixes the names with the scene and robot ("scene-0-panda_panda_joint1")
            if len(names) != len(cached.kin.joint_names) or not all(
                    n.endswith(m) for n, m in zip(names, cached.kin.joint_names)):
                raise RuntimeError(f"{self.task_name}: the reach model's joints {cached.kin.joint_names} differ "
                                   f"from the robot's {names}")
            self._hand_reach_cache = cached
        cached.set_root_pose(pose_matrix(self.agent.robot._objs[0].get_root_pose()))
        return cached

    # --- direct control -------------------------------------------------------------------------
    _direct_extra_dims = 0
    """Action dimensions after the pose variables (ScissorsHanging: suction on/off)."""

    def _direct_body(self) -> BuiltBody:
        """The kinematic body that direct actions move (the tool; ScissorsHanging: a free suction cup)."""
        return self.tool

    def _direct_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (low, high) of the direct-control variables (the tool-space variables)."""
        v = self.task_spec.tool_space.variables
        return np.array([x.low for x in v], dtype=float), np.array([x.high for x in v], dtype=float)

    def _direct_pose(self, values: np.ndarray) -> np.ndarray:
        """World pose (4x4) of the directly driven body for direct-control variable values."""
        return self._direct_poses(np.asarray(values, dtype=float)[None])[0]

    def _direct_poses(self, values: np.ndarray) -> np.ndarray:
        """World poses (B, 4, 4) of the directly driven body for direct-control values (B, k)."""
        return self.task_spec.tool_space.pose(values)

    def _direct_values(self, pose: np.ndarray) -> np.ndarray:
        """Direct-control variable values of a pose of the driven body (inverse of ``_direct_pose``)."""
        return _pose_values(pose, self.task_spec.tool_space.names)

    def hold_action(self) -> np.ndarray:
        """Direct mode: the action that keeps the driven body at its current target (extra dimensions,
        e.g. suction, keep their current state)."""
        if self._driven is None:
            raise ValueError(f"{self.task_name}: hold_action needs tool_control='direct'")
        target = self._driven_target if self._driven_target is not None else self._driven.root_pose()
        a = np.append(self.values_to_action(self._direct_values(target)), self._direct_extra_state())
        return a.astype(np.float32)

    def _direct_extra_state(self) -> np.ndarray:
        """Current values of the extra direct-control dimensions, as actions."""
        return np.zeros(self._direct_extra_dims)

    def action_to_values(self, action) -> np.ndarray:
        """Direct-control variable values (metres/radians) of an action in [-1, 1]."""
        a = np.clip(np.asarray(action, dtype=float).reshape(-1)[: len(self._lo)], -1.0, 1.0)
        return self._lo + (a + 1.0) * 0.5 * (self._hi - self._lo)

    def values_to_action(self, values) -> np.ndarray:
        """Inverse of :meth:`action_to_values` (without the extra dimensions)."""
        v = np.asarray(values, dtype=float).reshape(-1)
        span = np.where(self._hi > self._lo, self._hi - self._lo, 1.0)
        return (2.0 * (v - self._lo) / span - 1.0).astype(np.float32)

    def set_driven_target(self, values, n_substeps: int | None = None) -> None:
        """Direct mode: move the driven body to the configuration ``values`` (metres/radians) by linear
        interpolation over the next ``n_substeps`` physics substeps (default: one control step)."""
        if self._driven is None:
            raise ValueError(f"{self.task_name}: set_driven_target needs tool_control='direct' "
                             f"(this env uses {self.tool_control!r})")
        self.set_driven_pose_target(self._direct_pose(np.asarray(values, dtype=float)), n_substeps)

    def set_driven_pose_target(self, pose: np.ndarray, n_substeps: int | None = None) -> None:
        """Direct mode: like :meth:`set_driven_target` with a world pose (4x4)."""
        self._plan.clear()
        self._queue_driven_poses(np.asarray(pose, dtype=float)[None], n_substeps)

    def set_driven_path(self, values, n_substeps: int | None = None) -> None:
        """Direct mode: queue a whole path of configurations (S, k) at once: the same substep targets as
        calling :meth:`set_driven_target` with ``values[t]`` at the start of each of the next S control
        periods of ``n_substeps`` substeps (the planner's rollouts use this: one batched computation
        instead of S)."""
        self._plan.clear()
        self._queue_driven_poses(self._direct_poses(np.atleast_2d(np.asarray(values, dtype=float))), n_substeps)

    def _queue_driven_poses(self, poses: np.ndarray, n_substeps: int | None) -> None:
        """Append to the substep plan the linear/slerp interpolation from the current target through
        ``poses`` (S, 4, 4), ``n_substeps`` substeps per pose."""
        n = self._sim_steps_per_control if n_substeps is None else n_substeps
        n = np.broadcast_to(np.asarray(n, dtype=np.int64), (len(poses),))
        start = self._driven_target if self._driven_target is not None else self._driven.root_pose()
        ends = np.concatenate([start[None], poses])
        quats = np.stack([matrix_to_quat(t[:3, :3]) for t in ends])
        s = np.concatenate([np.arange(1, k + 1) / k for k in n])
        a, b = np.repeat(np.arange(len(poses)), n), np.repeat(np.arange(1, len(ends)), n)
        p = ends[a, :3, 3] + s[:, None] * (ends[b, :3, 3] - ends[a, :3, 3])
        q = slerp(quats[a], quats[b], s)
        self._plan.extend(sapien.Pose(p=pi, q=qi) for pi, qi in zip(p.astype(np.float32), q.astype(np.float32)))
        self._driven_target = poses[-1].copy()

    def _apply_direct_action(self, action: np.ndarray) -> None:
        self.set_driven_target(self.action_to_values(action))
        self._apply_direct_extra(np.asarray(action, dtype=float).reshape(-1)[len(self._lo):])

    def _apply_direct_extra(self, extra: np.ndarray) -> None:
        """Handle the action dimensions after the pose variables."""

    # ------------------------------------------------------------------------------------------ #
    # Object
    # ------------------------------------------------------------------------------------------ #
    def set_object_state(self, root_pose: np.ndarray, joints=None) -> None:
        """Teleport the object: root link pose (4x4 world), joint angles (radians, body order; zeros
        when omitted), all velocities zero."""
        self.obj.set_state(root_pose, joints)

    def object_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(root link pose 4x4 world, joint angles (dof,) in radians, body order)."""
        return self.obj.root_pose(), self.obj.joint_positions()

    def object_link_poses(self) -> np.ndarray:
        """(L, 4, 4) world poses of the object's link frames, body link order."""
        return self.obj.link_poses()

    def object_energy(self) -> float:
        """The object's energy (J) in the task's field (``tasks.energy.EnergyField``) at its current state."""
        return float(self.energy_field(self.object_link_poses()[None], self.obj.joint_positions()[None])[0])

    def object_mass(self) -> float:
        """Total mass (kg) of the object as PhysX has it."""
        return float(self.obj.masses().sum())

    def object_com(self) -> np.ndarray:
        """(3,) world centre of mass of the object (from the Body's link centres of mass)."""
        return self.object_body.com(self.object_link_poses()[None])[0]

    def object_touches(self, *components) -> list[bool]:
        """For each PhysX body component given, whether the object touches it (a contact point with
        separation below 1 mm), from the scene's current contacts."""
        obj = set(self.obj.links)
        out = [False] * len(components)
        for c in self.scene.px.get_contacts():
            b0, b1 = c.bodies
            other = b1 if b0 in obj else b0 if b1 in obj else None
            if other is None or not any(p.separation < 1e-3 for p in c.points):
                continue
            for i, comp in enumerate(components):
                out[i] |= other is comp
        return out

    def apply_object_force(self, force, point, duration: float, link: int = 0) -> None:
        """Push the object with ``force`` (3,) N (world frame, fixed direction) acting at ``point`` (3,)
        (world, at the time of the call; the point then moves with the link) on link ``link``, for
        ``duration`` seconds of simulated time (rounded to whole physics substeps, at least one).

        PhysX clears forces after every substep, so the force is re-applied before each substep (in both
        ``env.step`` and :meth:`step_physics`). Several forces may be active at once and add up."""
        if not 0 <= link < len(self.obj.links):
            raise ValueError(f"link {link} out of range; the object has {len(self.obj.links)} links")
        comp = self.obj.links[link]
        local = invert(pose_matrix(comp.entity_pose)) @ np.append(np.asarray(point, dtype=float), 1.0)
        n = max(1, int(round(float(duration) * self.sim_freq)))
        self._forces.append([comp, np.asarray(force, dtype=np.float32).reshape(3), local[:3], n])

    def clear_object_forces(self) -> None:
        """Drop every pending force."""
        self._forces.clear()

    def _apply_forces(self) -> None:
        keep = []
        for f in self._forces:
            comp, force, local, n = f
            t = pose_matrix(comp.entity_pose)
            comp.add_force_at_point(force, (t[:3, :3] @ local + t[:3, 3]).astype(np.float32))
            f[3] = n - 1
            if f[3] > 0:
                keep.append(f)
        self._forces = keep

    # ------------------------------------------------------------------------------------------ #
    # Stepping
    # ------------------------------------------------------------------------------------------ #
    def _before_simulation_step(self):
        if self._plan:
            self._driven.root.set_kinematic_target(self._plan.popleft())
        elif self._hand is not None:
            self.tool.root.set_kinematic_target(self._hand.entity_pose * self._inv_grasp)
        if self._forces:
            self._apply_forces()
        self._task_before_substep()

    def _task_before_substep(self) -> None:
        """Task-specific work before every physics substep."""

    def step_physics(self, n_substeps: int | None = None) -> None:
        """Advance the simulation by ``n_substeps`` physics substeps (default: one control step) without
        observations, rewards or the elapsed-step counter; tool motion, held tool, forces, robot
        controller and suction are updated every substep exactly as in ``env.step``."""
        n = self._sim_steps_per_control if n_substeps is None else int(n_substeps)
        px = self.scene.px
        robot = self.tool_control == "robot" and self.agent is not None
        for _ in range(n):
            if robot:
                self.agent.before_simulation_step()
            self._before_simulation_step()
            px.step()
            self._after_simulation_step()

    def step_fast(self, action) -> None:
        """Apply ``action`` as ``env.step`` would and run one control step through :meth:`step_physics`."""
        if self.tool_control == "direct":
            self._apply_direct_action(np.asarray(action, dtype=float).reshape(-1))
        else:
            a = np.asarray(common.to_numpy(action), dtype=np.float32).reshape(1, -1)
            self.agent.set_action(common.to_tensor(a, device=self.device))
        self.step_physics()

    def _step_action(self, action):
        if self.tool_control == "robot":
            return super()._step_action(action)
        if action is not None:
            a = common.to_numpy(action).astype(np.float32).reshape(-1)
            self._apply_direct_action(a)
            action = common.batch(common.to_tensor(a, device=self.device))
        self._before_control_step()
        self.step_physics()
        self._after_control_step()
        return action

    def get_state_dict(self):
        if self.agent is None:
            return self.scene.get_sim_state()
        return super().get_state_dict()

    def set_state_dict(self, state: dict, env_idx: torch.Tensor = None):
        if self.agent is None:
            # A robot-less direct scene (the planner's rollouts) takes a full scene's state: the robot's
            # articulation and controller entries have nothing to restore here.
            known = self.scene.state_dict_registry.articulations
            state = {k: v for k, v in state.items() if k != "controller"}
            if "articulations" in state:
                state["articulations"] = {k: v for k, v in state["articulations"].items() if k in known}
        super().set_state_dict(state, env_idx)
        self._plan.clear()
        self._forces.clear()
        if self._driven is not None:
            self._driven_target = self._driven.root_pose()

    # ------------------------------------------------------------------------------------------ #
    # Evaluation, observations, rewards
    # ------------------------------------------------------------------------------------------ #
    def _evaluate(self) -> dict[str, Any]:
        """Task metrics as Python scalars; must contain ``success``."""
        raise NotImplementedError

    def evaluate(self) -> dict:
        out = {"tool_reachable": self.tool_reachable}
        out.update(self._evaluate())
        return {k: torch.tensor([v], device=self.device) for k, v in out.items()}

    def _get_obs_agent(self):
        return {} if self.agent is None else super()._get_obs_agent()

    def _get_obs_extra(self, info: dict):
        root, joints = self.object_state()
        obs = dict(tool_pose=pose7(self.tool_pose()), obj_pose=pose7(root))
        if self.object_body.dof:
            obs["obj_qpos"] = joints
        obs.update(self._task_obs())
        return {k: torch.tensor(np.asarray(v, dtype=np.float32)[None], device=self.device) for k, v in obs.items()}

    def _task_obs(self) -> dict:
        return {}

    def _dense_reward(self, info: dict) -> float:
        return float(info["success"][0])

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        if bool(info["success"][0]):
            return torch.tensor([self.max_dense_reward], device=self.device)
        return torch.tensor([self._dense_reward(info)], dtype=torch.float32, device=self.device)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return self.compute_dense_reward(obs, action, info) / self.max_dense_reward
