"""ScissorsHanging-v1: an xArm7 with a suction cup hangs a pair of scissors on a wall hook (paper §VII)."""
from __future__ import annotations

import numpy as np

from mani_skill.utils.registration import register_env

from ..config import ConfigError
from ..geometry.pieces import Body, Link, hull
from ..geometry.transforms import euler_to_quat, make_pose
from . import sim_build
from .agents.xarm7_suction import CUP_LENGTH, CUP_RADIUS, SuctionCup
from .base import ToolUseEnv, _pose_values, pose7
from .spec import POSE_VARIABLES, load_task

_SPEC = load_task("ScissorsHanging")


def _cup_body() -> Body:
    """The free suction cup of direct control: a 12-sided cylinder whose lip is the TCP frame's origin,
    the cup extending along the TCP's -z axis."""
    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.stack([CUP_RADIUS * np.cos(a), CUP_RADIUS * np.sin(a)], axis=1)
    verts = np.concatenate([np.c_[ring, np.zeros(12)], np.c_[ring, np.full(12, -CUP_LENGTH)]])
    return Body("suction_cup", [Link("cup", [hull(verts)], 0.05)])


@register_env(_SPEC.env_id, max_episode_steps=_SPEC.max_episode_steps)
class ScissorsHangingEnv(ToolUseEnv):
    """
    **Task Description:**
    A pair of scissors lies flat on the table. An xArm7 with a suction cup picks them up by blade A,
    carries them above a hook fixed on the wall (coat hook, treble hook or slatwall hook; ``tool=``)
    and releases them so that finger ring A hangs on the hook's wire.

    **Randomizations:**
    - the scissors' ring-A centre is drawn uniformly within ``scene.object_start.jitter_xy`` of (x, y)
      and their yaw uniformly in ±``jitter_yaw``; they lie flat, closed (opening angle 0)
    - robot mode: the arm's rest joint angles get Gaussian noise of ``robot_init_qpos_noise`` rad

    **Success Conditions:**
    - the suction is off, the scissors touch the hook (on any of its prongs), ring A moves slower than
      ``goal.max_ring_speed`` (hanging, maybe still swinging, not sliding off), and the scissors' centre
      of mass is at least ``goal.min_height`` above the table. ``ring_at_work_point`` reports whether
      ring A is within ``goal.capture_radius`` of the hook's work point (the prong the labels sample
      around); ``at_rest`` whether every link is slower than ``goal.rest``.

    Direct control (``tool_control="direct"``): the hook is fixed, so the action moves a free suction
    cup instead: its TCP pose (x, y, z, roll, pitch, yaw; world frame, Rz·Ry·Rx) mapped from [-1, 1] to
    ``scene.cup.bounds``, plus one suction dimension (> 0 = on).
    """

    task_name = "ScissorsHanging"
    SUPPORTED_ROBOTS = ["xarm7_suction", "none"]
    tool_body_type = "static"
    holds_tool = False
    _direct_extra_dims = 1

    def __init__(self, *args, robot_init_qpos_noise: float = 0.02, **kwargs):
        super().__init__(*args, robot_init_qpos_noise=robot_init_qpos_noise, **kwargs)

    # --- config --------------------------------------------------------------------------------
    def _read_scene(self, scene):
        if "wall" not in scene.fixtures:
            raise ConfigError(self.task_spec.file, "scene.wall", "is missing (the wall the hook is mounted on)")
        if scene.cup is None:
            raise ConfigError(self.task_spec.file, "scene.cup", "is missing (the suction cup of direct control)")
        self.cup_start = np.array(scene.cup.start)
        self.cup_bounds = np.array(scene.cup.bounds)

    def _read_goal(self, goal):
        self.capture_radius, self.min_height, self.max_ring_speed = goal.capture_radius, goal.min_height, goal.max_ring_speed
        self.rest_speed, self.rest_angular_speed = goal.rest_speed, goal.rest_angular_speed

    # --- scene ---------------------------------------------------------------------------------
    def _load_task_scene(self, options):
        self.wall = self.fixtures["wall"]
        self.cup = None
        self.cup_suction = None
        if self.tool_control == "direct":
            self.cup = sim_build.build_actor(self.scene, _cup_body(), "suction_cup", "kinematic", self.cup_start,
                                             sim_build.material(*sim_build.TOOL_FRICTION))
            self.cup_suction = SuctionCup(self.scene.sub_scenes[0], self.cup.root, self.cup.root.get_collision_shapes())

    def _direct_body(self):
        return self.cup

    def _direct_bounds(self):
        return self.cup_bounds[:, 0].copy(), self.cup_bounds[:, 1].copy()

    def _direct_poses(self, values):
        v = np.asarray(values, dtype=float).reshape(-1, 6)
        return make_pose(v[:, :3], euler_to_quat(v[:, 3], v[:, 4], v[:, 5]))

    def _direct_values(self, pose):
        return _pose_values(pose, POSE_VARIABLES)

    def _direct_extra_state(self):
        return np.array([1.0 if self.cup_suction.on else -1.0])

    def _apply_direct_extra(self, extra):
        self.cup_suction.command(bool(extra[0] > 0))

    # --- episode -------------------------------------------------------------------------------
    def _sample_object_start(self, rng):
        return self._table_start(self.object_start, self._rest_height(), rng), np.zeros(self.object_body.dof)

    def _initialize_task(self, rng):
        if self.cup is not None:
            self.cup_suction.reset()
            self.cup.set_state(self.cup_start)
            self._driven_target = self.cup_start.copy()

    def _task_before_substep(self):
        if self.cup_suction is not None:
            self.cup_suction.update()

    @property
    def suction(self) -> SuctionCup:
        """The suction in use: the free cup's (direct mode) or the robot's."""
        return self.cup_suction if self.cup_suction is not None else self.agent.suction

    def hook_work_point(self) -> np.ndarray:
        """(3,) world position of the hook's holding point (its work frame's origin)."""
        return (self.tool_pose() @ self.work_frame)[:3, 3]

    # --- evaluation ----------------------------------------------------------------------------
    def _evaluate(self):
        root, _ = self.object_state()
        ring_dist = float(np.linalg.norm(root[:3, 3] - self.hook_work_point()))
        lin, ang = self.obj.velocities()
        # velocity of ring A's centre (link 0's frame origin) from its centre-of-mass motion
        com0 = root[:3, :3] @ self.object_body.link_coms[0] + root[:3, 3]
        ring_speed = float(np.linalg.norm(lin[0] + np.cross(ang[0], root[:3, 3] - com0)))
        com_z = float(self.object_com()[2])
        held = self.suction.holding
        on_hook, = self.object_touches(self.tool.root)
        at_rest = (float(np.linalg.norm(lin, axis=1).max()) <= self.rest_speed
                   and float(np.linalg.norm(ang, axis=1).max()) <= self.rest_angular_speed)
        return dict(
            # Hanging on the hook — on any of its prongs: released, resting on the hook, above the table,
            # ring A not sliding or falling.
            success=bool(not held and on_hook and com_z >= self.min_height and ring_speed <= self.max_ring_speed),
            grasped=bool(held),
            on_hook=bool(on_hook),
            ring_distance=ring_dist,
            ring_at_work_point=bool(ring_dist <= self.capture_radius),
            ring_speed=ring_speed,
            com_height=com_z,
            at_rest=bool(at_rest),
        )

    def _task_obs(self):
        out = dict(hook_point=self.hook_work_point())
        if self.cup is not None:
            out["cup_pose"] = pose7(self.cup.root_pose())
            out["suction"] = np.array([float(self.cup_suction.on), float(self.cup_suction.holding)])
        return out

    def _dense_reward(self, info):
        # Ring close to the hook is better; being held there is worth less than hanging freely.
        d = float(info["ring_distance"][0])
        return (1.0 - np.tanh(5.0 * d)) * (0.5 if bool(info["grasped"][0]) else 0.9)
