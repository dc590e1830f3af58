"""The robot reach constraint ``c(s_tool, r)`` (SPEC §1, §4): can the robot put its hand (Panda) or its
suction TCP (xArm7) where a tool configuration needs it, within its joint limits?

The robot's kinematics and IK live with its description (:mod:`maniskill_tooluse.robots.kinematics`);
this module maps a task's tool configurations to IK targets.

Every solution is judged by forward kinematics of the clipped joints, never by a solver's own flag, and
at the commanded frame itself (the tool frame, 0.75 m from the hand for the umbrella, where a hand
orientation error of 0.01 rad moves the tool by 7.5 mm), not at the hand.
:class:`ReachChecker` maps tool configurations or commanded-frame poses to IK targets (Panda: hand =
tool pose · grasp, and the grasp turned 180° about its approach axis, which a parallel gripper cannot
tell apart; xArm7: the TCP pose itself) and returns feasibility, a continuous violation and the joints.

Frames and units: world poses 4x4 (metres); IK targets are relative to the robot's root, which stands at
the task's ``scene.robot_base`` with identity orientation. Joint angles are the robot's *arm* joints
(radians, the description's ``arm_joints`` order); the Panda's fingers are not among them.
"""
from __future__ import annotations

import time

import numpy as np

from ..geometry.transforms import invert, make_pose
from ..robots.description import load_robot
from ..robots.kinematics import arm_kinematics
from .spec import TaskSpec, load_task


class ReachChecker:
    """Batched IK feasibility of a task's tool configurations (see the module docstring).

    ``ReachChecker(task, tool)``: ``task`` a task name (``TapePulling``, ``tape_pulling`` or
    ``TapePulling-v1``) or a :class:`TaskSpec`; ``tool`` one of its tools (default: the task's default
    tool; a hook is fixed on the wall, so for ScissorsHanging the commanded frame is the TCP whatever the
    hook). ``tolerance`` (m, rad): when an IK solution counts as reached (default: the robot
    description's ``tolerances.reach``); ``iterations``: LM iterations.

    :meth:`check_values` takes tool-space values (B, k), :meth:`check_poses` commanded-frame world poses
    (B, 4, 4); both return ``(feasible (B,) bool, violation (B,) float ≥ 0 in metres, qpos (B, n) arm
    joint angles in radians)``, with ``violation == 0`` exactly where feasible.
    """

    def __init__(self, task: str | TaskSpec, tool: str | None = None, *, tolerance=None,
                 iterations: int = 40):
        self.spec = task if isinstance(task, TaskSpec) else load_task(task)
        self.tool = self.spec.check_tool(self.spec.default_tool if tool is None else tool)
        if tolerance is None:
            tolerance = load_robot(self.spec.robot).reach_tolerance
        self.tolerance = (float(tolerance[0]), float(tolerance[1]))
        self.iterations = int(iterations)
        self.kin = arm_kinematics(self.spec.robot)
        self.root_pose = make_pose(np.array(self.spec.scene.robot_base, dtype=float))
        self._root_inv = invert(self.root_pose)
        if self.spec.tool_space.names:
            from ..geometry import registry

            frames = registry.load_tool(self.tool).info.get("frames", {})
            self.frame = "tool"
            grasp = np.asarray(frames.get("grasp", np.eye(4)), dtype=float)
            self.grasps = np.stack([grasp, grasp @ make_pose(q=(0.0, 0.0, 0.0, 1.0))])
        else:
            self.frame = "tcp"
            self.grasps = np.eye(4)[None]
        self.tips = invert(self.grasps)
        """(G, 4, 4): the commanded frame in the IK link's frame, one per grasp (IK link pose = commanded
        frame · grasp, so commanded frame = link · grasp⁻¹)."""
        self.seconds = 0.0
        """Wall time (s) of the last check."""
        self.second_opinions = 0
        """How often Pinocchio's CLIK improved on the batched solver (diagnostics)."""

    @property
    def n(self) -> int:
        """Number of arm joints in ``qpos``."""
        return self.kin.n

    def __call__(self, values):
        return self.check_values(values)

    def poses_of(self, values) -> np.ndarray:
        """Commanded-frame world poses (B, 4, 4) of tool-space values (B, k)."""
        names = self.spec.tool_space.names
        if not names:
            raise ValueError(f"{self.spec.name}: the tool is fixed (no tool variables); "
                             "use check_poses with TCP poses")
        values = np.atleast_2d(np.asarray(values, dtype=float))
        if values.ndim != 2 or values.shape[1] != len(names):
            raise ValueError(f"{self.spec.name}: tool values need {len(names)} columns ({', '.join(names)}), "
                             f"got shape {values.shape}")
        return self.spec.tool_space.pose(values)

    def check_values(self, values):
        """Feasibility of tool-space configurations (B, k) (metres/radians, ``tool_space.names`` order)."""
        return self.check_poses(self.poses_of(values))

    def set_root_pose(self, pose: np.ndarray) -> None:
        """Use ``pose`` (4x4 world) as the robot's root instead of the task's ``scene.robot_base``."""
        self.root_pose = np.asarray(pose, dtype=float).copy()
        self._root_inv = invert(self.root_pose)

    def check_poses(self, poses, seeds=None):
        """Feasibility of commanded-frame world poses (B, 4, 4) (or one 4x4). ``seeds`` (B, n) optionally
        adds one IK seed per pose (e.g. the previous solution along a path), tried first."""
        t0 = time.perf_counter()
        q, v, _, _, _ = self.solve(poses, seeds)
        self.seconds = time.perf_counter() - t0
        return v == 0.0, v, q

    def solve(self, poses, seeds=None, grasp: int | None = None):
        """Best IK over seeds and grasps for world poses (B, 4, 4) of the commanded frame: ``(q (B, n),
        violation (B,), position error (B,) m, orientation error (B,) rad, grasp index (B,))``, by
        :meth:`~maniskill_tooluse.robots.kinematics.ArmKinematics.solve` in the robot's root frame.
        ``grasp`` restricts the search to one grasp index (a tool already held one way)."""
        poses = np.asarray(poses, dtype=float)
        if poses.shape == (4, 4):
            poses = poses[None]
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ValueError(f"poses must have shape (B, 4, 4), got {poses.shape}")
        gidx = np.arange(len(self.grasps)) if grasp is None else np.array([int(grasp)])
        targets = np.einsum("ij,bjk->bik", self._root_inv, poses)  # commanded frame, root frame
        q, v, dp, dr, best_g, helped = self.kin.solve(targets, self.grasps[gidx], self.tips[gidx], self.tolerance,
                                                     self.iterations, seeds)
        self.second_opinions += helped
        return q, v, dp, dr, gidx[best_g]

    def world_fk(self, q: np.ndarray, grasp: int = 0) -> np.ndarray:
        """World pose (4x4) of the commanded frame for arm joints ``q`` (rad) and a grasp index."""
        return self.root_pose @ self.kin.fk(q) @ invert(self.grasps[grasp])
