"""The simulator backend of the executor: a :class:`~maniskill_tooluse.tasks.base.ToolUseEnv` (PhysX CPU).

``SimExecutor(task, tool, control="robot"|"direct")`` follows a :class:`~maniskill_tooluse.motion.TimedTrajectory` at
the env's control frequency (100 Hz for the three tasks), one control step per trajectory period:

* ``control="robot"``: the robot's ``pd_joint_pos`` controller drives. Before moving, every sample is
  turned into arm joint targets by IK (:class:`~maniskill_tooluse.planning.arm_path.ArmPath`: the robot
  description's kinematics, as in the reach checks, warm-started from the previous sample): Panda tasks
  command the tool frame, the hand target being ``tool pose · grasp`` with the grasp the env chose when it placed the tool; ScissorsHanging commands
  the xArm7's suction TCP. A sample out of reach (error above the env's IK tolerance), a joint-speed
  limit that the path would exceed, or a start pose away from the robot's present one stops execution
  before anything moves, with the reason. Suction events switch the xArm7's suction through the
  action's last dimension.
* ``control="direct"``: the kinematic tool (Panda tasks) or the free suction cup (ScissorsHanging) is
  driven to each sample through the env's direct targets (``set_driven_pose_target``), interpolated
  over the physics substeps; suction events switch the free cup's suction.

Stepping goes through ``env.step_physics`` (no observations or rewards), so disturbances applied in
``on_step`` with ``env.apply_object_force(force, point, executor.dt)`` act during the next period. The
result reports, per sample, the commanded and achieved pose of the commanded frame, the arm joints, the
suction and the object's root pose and joints, and at the end the task's ``evaluate()``.
"""
from __future__ import annotations

import time

import numpy as np

from ..motion import TimedTrajectory
from ..planning.arm_path import ArmPath, fmt_pose, pose_error
from ..robots.description import load_robot
from ..tasks.reach import ReachChecker
from ..tasks.sim_build import pose_matrix
from ..tasks.spec import load_task
from .base import ExecutionResult, Executor, StepCallback

CONTROLS = ("robot", "direct")


class SimExecutor(Executor):
    """Executor on a ToolUseEnv (see the module docstring).

    ``task``: task name (``TapePulling``, ``TapePulling-v1``, …); ``tool``: one of its tools (default:
    the given env's, else the task's default); ``seed``: the reset seed at :meth:`connect`; ``control``: ``"robot"`` or
    ``"direct"`` (default: ``"robot"``, or the given env's); ``env``: an existing env (or gym wrapper) of
    this task to use instead of making one (it is neither reset at connect nor closed at close; in robot
    mode it must use ``control_mode="pd_joint_pos"``). ``start_tolerance`` (m, rad): how far the
    trajectory's first pose may be from the commanded frame's present pose; ``ik_tolerance`` (m, rad):
    the reach tolerance (default the env's); ``retime``: where the path
    would make a joint exceed its speed limit, slow that part down (same poses, stretched times; events
    keep their place along the path) instead of refusing it.
    """

    def __init__(self, task: str, tool: str | None = None, *, seed: int = 0, control: str | None = None,
                 env=None, start_tolerance=(5e-3, 0.05), ik_tolerance=None, retime: bool = False):
        self.spec = load_task(task)
        if tool is None:
            tool = getattr(getattr(env, "unwrapped", None), "tool_name", None) or self.spec.default_tool
        self.tool = self.spec.check_tool(tool)
        if control is None:
            control = getattr(getattr(env, "unwrapped", None), "tool_control", "robot")
        if control not in CONTROLS:
            raise ValueError(f"control {control!r} unknown; allowed: {', '.join(CONTROLS)}")
        self.control = control
        self.seed = seed
        self.frame = "tool" if self.spec.tool_space.names else "tcp"
        self.robot = load_robot(self.spec.robot)
        self.has_suction = self.robot.has_suction
        self.dt = 1.0 / float(self.spec.control_freq)
        self.start_tolerance = tuple(float(x) for x in start_tolerance)
        self.retime = bool(retime)
        self._given_env = env
        self._ik_tolerance = ik_tolerance
        self._env = None
        self._gym_env = None
        self._stop_reason: str | None = None
        self._suction = False
        self._time = 0.0
        self.reach: ReachChecker | None = None

    # ------------------------------------------------------------------------------------------ #
    # Connection
    # ------------------------------------------------------------------------------------------ #
    @property
    def is_connected(self) -> bool:
        return self._env is not None

    @property
    def env(self):
        """The ToolUseEnv (unwrapped) being driven."""
        self._require_connected()
        return self._env

    def connect(self) -> None:
        if self.is_connected:
            return
        if self._given_env is not None:
            env = self._given_env.unwrapped
            if getattr(env, "task_spec", None) is None or env.task_spec.name != self.spec.name:
                raise ValueError(f"the given env is not a {self.spec.name} env")
            if env.tool_control != self.control:
                raise ValueError(f"the given env uses tool_control={env.tool_control!r}, this executor "
                                 f"control={self.control!r}")
            if env.tool_name != self.tool:
                raise ValueError(f"the given env holds tool {env.tool_name!r}, this executor {self.tool!r}")
            self._gym_env, self._env = None, env
        else:
            import gymnasium as gym

            from ..tasks import envs  # noqa: F401  (registers the envs with ManiSkill)

            kw = dict(tool=self.tool, tool_control=self.control, sim_backend="physx_cpu", render_backend="none")
            if self.control == "robot":
                kw["control_mode"] = "pd_joint_pos"
            self._gym_env = gym.make(self.spec.env_id, **kw)
            self._env = self._gym_env.unwrapped
            self._env.reset(seed=self.seed)
        if self.control == "robot" and self._env.agent.control_mode != "pd_joint_pos":
            mode = self._env.agent.control_mode
            self.close()
            raise ValueError(f"robot control needs the env's control_mode='pd_joint_pos', it has {mode!r}")
        self._after_reset()

    def reset(self, seed: int | None = None, options: dict | None = None) -> dict:
        """Simulator only: reset the env (``env.reset(seed, options)``) and return :meth:`read_state`."""
        self._require_connected()
        self._env.reset(seed=seed, options=options)
        self._after_reset()
        return self.read_state()

    def _after_reset(self) -> None:
        env = self._env
        self._time = 0.0
        self._stop_reason = None
        self._suction = bool(self.has_suction and self._suction_obj().on)
        if env.tool_name != self.tool:  # reset(options={"tool": …}) switched tools
            self.tool, self.reach = env.tool_name, None
        if self.control != "robot":
            return
        if self.reach is None:
            tol = self._ik_tolerance
            if tol is None:
                tol = getattr(env, "ik_tolerance", self.robot.reach_tolerance)
            self.reach = ReachChecker(self.spec, self.tool, tolerance=tol)
        robot = env.agent.robot._objs[0]
        self.reach.set_root_pose(pose_matrix(robot.get_root_pose()))
        names = [j.name for j in robot.get_active_joints()]
        self._arm_index = np.array([next(i for i, n in enumerate(names) if n == a or n.endswith("_" + a))
                                    for a in self.reach.kin.arm_names])
        _ = self._grasp   # raises if the env holds the tool by neither of its grasps

    @property
    def _grasp(self) -> int:
        """Index (in ``reach.grasps``) of the grasp the env holds the tool with: it picks one of the two
        equivalent ones whenever the hand is placed (``set_tool_pose``), so it is read every time."""
        if self.frame != "tool":
            return 0
        held = np.asarray(self._env._grasp, dtype=float)
        d = [np.abs(g - held).max() for g in self.reach.grasps]
        i = int(np.argmin(d))
        if d[i] > 1e-6:
            raise RuntimeError(f"{self.spec.name}: the env's grasp frame matches neither of the tool's grasps")
        return i

    def place_arm(self, q: np.ndarray) -> None:
        """Simulator only: teleport the arm to joints ``q`` (arm joints, rad), at rest, the held tool
        with the hand (a start the approach of which is not simulated)."""
        self._require_connected()
        self._env.set_arm_joints(np.asarray(q, dtype=float), self._arm_index)

    # ------------------------------------------------------------------------------------------ #
    # A plan's start
    # ------------------------------------------------------------------------------------------ #
    def prepare(self, traj: TimedTrajectory) -> TimedTrajectory:
        """Simulator only: put the commanded frame where the plan ``traj`` starts and return the
        trajectory to execute from there (what ``tooluse-run`` executes).

        Tool-frame plans (Panda tasks): the held tool is teleported to the plan's first pose (the arm's
        approach is not simulated); in robot mode the trajectory is the plan as it is when the arm can
        follow it from there, else whichever is slower to exceed the joint-speed limits of that and the
        best of several IK chains (:meth:`path_joints`, e.g. an elbow branch that does not jump
        mid-pull), the arm placed at the chain's first joints when the chain wins. Suction plans
        (ScissorsHanging): a lead from where the cup is to the plan's first pose, then the plan; in robot
        mode, when the arm cannot follow that from where it stands, the path's joints come from the best
        IK chain and the lead becomes a joint-space move onto that branch. Raises RuntimeError when the
        first tool pose is out of the robot's reach."""
        self._require_connected()
        if traj.frame == "tool":
            if not self._env.set_tool_pose(traj.poses[0]):
                raise RuntimeError(f"the robot cannot reach the plan's first tool pose {traj.poses[0][:3, 3].round(3)}")
            self._env.step_physics(1)
            return self._held_tool_trajectory(traj) if self.control == "robot" else traj
        return self._suction_lead_trajectory(traj)

    def run_plan(self, traj: TimedTrajectory, *, start_state: dict | None = None, keep_awake: bool = False,
                 on_step: StepCallback | None = None) -> ExecutionResult:
        """Simulator only: execute a plan in a freshly rebuilt scene (``reset(seed)``; PhysX keeps contact
        caches in a reused one). With ``start_state`` (a plan's state dict) the scene is restored to it
        and ``traj`` runs as it is (the evaluation's executions); without, the start comes from
        :meth:`prepare` (``tooluse-run``'s). ``keep_awake``: the object never sleeps (see
        :meth:`keep_object_awake`)."""
        self.reset(seed=self.seed)
        if start_state is not None:
            self._env.set_state_dict(start_state)
        else:
            traj = self.prepare(traj)
        if keep_awake:
            self.keep_object_awake()
        return self.execute(traj, on_step=on_step)

    def keep_object_awake(self) -> None:
        """Sleep threshold 0 for the object: PhysX puts a body at rest to sleep and any applied force,
        even 0 N, wakes it, so a resting object would evolve differently (~1e-7 m) with forces than
        without for reasons other than the forces."""
        obj = self._env.obj
        if obj.articulation is not None:
            obj.articulation.set_sleep_threshold(0.0)
        else:
            obj.root.set_sleep_threshold(0.0)

    @property
    def arm(self) -> ArmPath:
        """Robot mode: the joint paths of the commanded frame (:class:`~maniskill_tooluse.planning.arm_path.ArmPath`)
        with the grasp the env holds the tool by, under the URDF's joint-speed limits."""
        return ArmPath(self.reach, self._grasp, frame=self.frame)

    def _followable(self, q, reason, times) -> bool:
        """Whether joints ``q`` (or None) with the executor's ``reason`` can be executed: moderate joint-speed
        excesses are retimed by the executor, larger ones (an IK branch jump) are not."""
        return self.arm.followable(q, reason, times)

    def _held_tool_trajectory(self, traj: TimedTrajectory) -> TimedTrajectory:
        q, why = self.plan_joints(traj)
        if not why:
            return traj
        q_path, why_path = self.path_joints(traj)
        excess = {}
        if self._followable(q, why, traj.times):
            excess["plan"] = float(self.speed_ratio(q, traj.times).max())
        if self._followable(q_path, why_path, traj.times):
            excess["chain"] = float(self.speed_ratio(q_path, traj.times).max()) if why_path else 0.0
        if not excess or min(excess, key=excess.get) == "plan":
            return traj         # the plan as it is (execute retimes it, or reports why it cannot)
        self.place_arm(q_path[0])
        return TimedTrajectory(traj.times, traj.poses, traj.frame, q_path, list(traj.events))

    def _suction_lead_trajectory(self, traj: TimedTrajectory) -> TimedTrajectory:
        def joined(lead_poses, lead_joints=None, path_joints=None):
            lead_t = np.arange(len(lead_poses)) * self.dt
            shift = lead_t[-1]
            joints = None if lead_joints is None else np.concatenate([lead_joints, path_joints[1:]])
            return TimedTrajectory(np.concatenate([lead_t, traj.times[1:] + shift]),
                                   np.concatenate([lead_poses, traj.poses[1:]]), traj.frame, joints,
                                   [(t + shift, n) for t, n in traj.events])

        now = self.read_state()["pose"]
        lead = TimedTrajectory.through_keyframes(np.stack([now, traj.poses[0]]), [1.5], self.dt, frame=traj.frame)
        full = joined(lead.poses)
        if self.control != "robot" or self._followable(*self.plan_joints(full), full.times):
            return full
        q_path, why = self.path_joints(traj)
        if not self._followable(q_path, why, traj.times):
            return full         # no better: let execute report why
        lead_q, lead_poses = self.joint_lead(q_path[0])
        lead_poses[-1] = traj.poses[0]
        return joined(lead_poses, lead_q, q_path)

    def close(self) -> None:
        if self._gym_env is not None:
            self._gym_env.close()
        self._gym_env = None
        self._env = None

    # ------------------------------------------------------------------------------------------ #
    # State and suction
    # ------------------------------------------------------------------------------------------ #
    def _suction_obj(self):
        return self._env.suction

    def _measured_pose(self) -> np.ndarray:
        env = self._env
        if self.frame == "tool":
            return env.tool_pose()
        if self.control == "direct":
            return env.cup.root_pose()
        return pose_matrix(env.agent.tcp._objs[0].entity_pose)

    def _arm_joints(self) -> np.ndarray | None:
        if self.control != "robot":
            return None
        q = self._env.agent.robot.get_qpos()
        q = np.asarray(q.cpu().numpy() if hasattr(q, "cpu") else q, dtype=float).reshape(-1)
        return q[self._arm_index]

    def read_state(self) -> dict:
        """``time`` (s since connect/reset), ``frame``, ``pose`` (4x4 world, measured), ``joints`` (arm,
        rad; None in direct mode), ``suction``/``holding`` (None without suction), ``tool_pose`` (4x4),
        ``object_pose`` (4x4 root link), ``object_joints`` (dof,) rad."""
        self._require_connected()
        env = self._env
        root, joints = env.object_state()
        suction = holding = None
        if self.has_suction:
            s = self._suction_obj()
            suction, holding = bool(s.on), bool(s.holding)
        return dict(time=self._time, frame=self.frame, pose=self._measured_pose(), joints=self._arm_joints(),
                    suction=suction, holding=holding, tool_pose=env.tool_pose(), object_pose=root,
                    object_joints=np.asarray(joints, dtype=float))

    def set_suction(self, on: bool) -> None:
        self._require_connected()
        if not self.has_suction:
            raise ValueError(f"{self.spec.name}: the {self.robot.uid} has no suction")
        self._suction = bool(on)
        if self.control == "direct":
            self._env.cup_suction.command(self._suction)
        else:
            self._env.agent.suction.command(self._suction)

    def stop(self, reason: str = "stop requested") -> None:
        # execution is synchronous: the loop ends after the current sample; the PD targets (or the
        # kinematic target) stay where they are, so the robot holds its pose.
        self._stop_reason = str(reason) or "stop requested"

    # ------------------------------------------------------------------------------------------ #
    # Execution
    # ------------------------------------------------------------------------------------------ #
    def speed_ratio(self, q: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Joint speed over the limit between samples of joint paths ``q`` (..., N, n)
        at ``times`` (N,): the largest ratio over the joints, shape (..., N − 1); > 1 exceeds a limit."""
        return self.arm.speed_ratio(q, times)

    def _nearest_turn(self, q: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        return self.arm.nearest_turn(q, q_prev)

    def path_joints(self, traj: TimedTrajectory, chains: int = 12, seed: int = 0) -> tuple[np.ndarray | None, str]:
        """Arm joints (N, n) for a trajectory's commanded-frame poses when the arm need not start the path
        from where it stands (:meth:`ArmPath.path_joints`, the first chain seeded from the present joints)."""
        return self.arm.path_joints(traj, self._arm_joints(), chains, seed)

    def joint_lead(self, q_goal: np.ndarray, speed_fraction: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
        """A rest-to-rest joint-space move from the present arm joints to ``q_goal`` at a fraction of the
        joint speed limits: (joints (M, n), commanded-frame poses (M, 4, 4)) sampled every ``dt``."""
        return self.arm.joint_lead(self._arm_joints(), q_goal, self.dt, speed_fraction)

    def plan_joints(self, traj: TimedTrajectory) -> tuple[np.ndarray | None, str]:
        """Robot mode: arm joint targets (N, n) for the trajectory's samples, and "" or the reason it
        cannot be followed (:meth:`ArmPath.plan_joints`, followed from the present joints)."""
        return self.arm.plan_joints(traj, self._arm_joints())

    def _joint_targets(self, q_plan: np.ndarray, times: np.ndarray) -> np.ndarray:
        """PD position targets for the planned joints (feed-forward). With only a position target the
        joint drive (torque = kp·(q* − q) − kd·q̇, gravity balanced by ManiSkill) lags a moving target by
        (kd/kp)·q̇ (≈ 0.1 s for both arms: 1 cm at 10 cm/s) and, while accelerating, by kp⁻¹·M(q)·q̈ (M
        the arm's mass matrix from the Pinocchio model); the targets lead the plan by both, within the
        joint limits."""
        if len(q_plan) < 3:
            return q_plan
        kin = self.reach.kin
        ctrl = self._env.agent.controller
        # a combined controller (Panda: arm + gripper) or the arm's own (xArm7: suction is not a joint)
        cfg = (ctrl.controllers["arm"] if hasattr(ctrl, "controllers") else ctrl).config
        kp = float(np.mean(np.atleast_1d(cfg.stiffness)))
        kd = float(np.mean(np.atleast_1d(cfg.damping)))
        qd = np.gradient(q_plan, times, axis=0)
        qdd = np.gradient(qd, times, axis=0)
        qd[-1] = 0.0  # the plan ends at rest: hold the last sample
        qdd[-1] = 0.0
        out = q_plan + (kd / kp) * qd
        arm = kin.arm_index
        for k in range(len(q_plan)):
            if np.any(qdd[k]):
                m = kin.model.compute_generalized_mass_matrix(kin.full_qpos(q_plan[k]))[np.ix_(arm, arm)]
                out[k] += m @ qdd[k] / kp
        return np.clip(out, kin.lower, kin.upper)

    def _step_action(self, q: np.ndarray) -> np.ndarray:
        if not self.has_suction:
            extra = [self.robot.gripper_open]  # gripper open, as at rest (the held tool is attached kinematically)
        else:
            extra = [1.0 if self._suction else -1.0]
        return np.concatenate([q, extra]).astype(np.float32)

    def execute(self, traj: TimedTrajectory, on_step: StepCallback | None = None) -> ExecutionResult:
        self._require_connected()
        traj = self.check_trajectory(traj)
        env = self._env
        self._stop_reason = None
        t_wall = time.perf_counter()
        n = len(traj)
        times, commanded, achieved, joints, suction, obj_poses, obj_joints = [], [], [], [], [], [], []
        info: dict = dict(control=self.control, events=[], dt=self.dt)

        def record(k, state):
            times.append(traj.times[k])
            commanded.append(traj.poses[k])
            achieved.append(state["pose"])
            joints.append(state["joints"])
            suction.append(state["suction"])
            obj_poses.append(state["object_pose"])
            obj_joints.append(state["object_joints"])

        reason = ""
        now = self._measured_pose()
        dp, dr = pose_error(now, traj.poses[0])
        if dp > self.start_tolerance[0] or dr > self.start_tolerance[1]:
            reason = (f"start: the trajectory starts {dp * 1e3:.1f} mm / {dr:.3f} rad from the {self.frame}'s "
                      f"present pose {fmt_pose(now)} (tolerance {self.start_tolerance[0] * 1e3:.1f} mm / "
                      f"{self.start_tolerance[1]:.3f} rad)")
        q_plan = None
        if not reason and self.control == "robot":
            t_ik = time.perf_counter()
            # IK of every sample and, with retime, slowed down where a joint would exceed its speed limit
            traj, q_plan, reason, more = self.arm.retimed(traj, self._arm_joints(), self.dt, 4 if self.retime else 0)
            info.update(more)
            n = len(traj)
            info["ik_seconds"] = time.perf_counter() - t_ik
            if not reason:
                q_plan = self._joint_targets(q_plan, traj.times)
        if reason:
            state = self.read_state()
            record(0, state)
            return self._result(times, commanded, achieved, joints, suction, obj_poses, obj_joints, info,
                                True, reason, t_wall, evaluate=False)

        events = list(traj.events)
        ei = 0
        stopped = False
        for k in range(n):
            while ei < len(events) and events[ei][0] <= traj.times[k] + 1e-9:
                name = events[ei][1]
                self.set_suction(name == "suction_on")
                info["events"].append((k, float(traj.times[k]), name))
                ei += 1
            state = self.read_state()
            record(k, state)
            if not np.isfinite(state["pose"]).all() or not np.isfinite(state["object_pose"]).all():
                reason, stopped = f"simulation diverged at sample {k} (t = {traj.times[k]:.2f} s)", True
                break
            if on_step is not None:
                state.update(step=k, time=float(traj.times[k]), commanded=traj.poses[k])
                r = on_step(k, state)
                if isinstance(r, str) and r:
                    self.stop(r)
            if self._stop_reason:
                reason, stopped = self._stop_reason, k < n - 1
                break
            if k == n - 1:
                break
            if self.control == "direct":
                env.set_driven_pose_target(traj.poses[k + 1])
                env.step_physics()
            else:
                env.step_fast(self._step_action(q_plan[k + 1]))
            self._time += self.dt
        info["steps_per_second"] = (len(times) - 1) / max(time.perf_counter() - t_wall, 1e-9)
        return self._result(times, commanded, achieved, joints, suction, obj_poses, obj_joints, info,
                            stopped, reason if stopped else "", t_wall)

    def _result(self, times, commanded, achieved, joints, suction, obj_poses, obj_joints, info, stopped,
                reason, t_wall, evaluate=True) -> ExecutionResult:
        success = None
        if evaluate:
            ev = {k: (v.item() if hasattr(v, "item") else v) for k, v in self._env.evaluate().items()}
            info["evaluation"] = ev
            success = bool(ev.get("success", False))
        info["wall_seconds"] = time.perf_counter() - t_wall
        return ExecutionResult(
            times=np.asarray(times, dtype=float), commanded=np.asarray(commanded), achieved=np.asarray(achieved),
            frame=self.frame, joints=None if joints[0] is None else np.asarray(joints),
            suction=None if suction[0] is None else np.asarray(suction, dtype=bool),
            object_poses=np.asarray(obj_poses), object_joints=np.asarray(obj_joints), success=success, info=info,
            stopped=stopped, reason=reason)


class PlanCheck:
    """``check(tool, start_state, timed) -> (success, reason)`` for the planner's execution check: the
    plan executed as its consumer executes it, each time in a freshly rebuilt scene of reset seed
    ``seed``. ``control="direct"``: as the evaluation does (restored to ``start_state``, the tool driven
    directly, the object kept awake); ``"robot"``: as ``tooluse-run`` does (the Panda holds the tool from
    the plan's first pose, :meth:`SimExecutor.prepare`; ``start_state`` unused). Success is the task's
    verdict after an execution that ran to its end; a first pose out of reach is a failure."""

    def __init__(self, task: str, seed: int = 0, control: str = "direct"):
        if control not in CONTROLS:
            raise ValueError(f"control {control!r} unknown; allowed: {', '.join(CONTROLS)}")
        self.task, self.seed, self.control = task, int(seed), control
        self._ex: SimExecutor | None = None

    def __call__(self, tool: str, start_state: dict | None, timed: TimedTrajectory) -> tuple[bool, str]:
        if self._ex is None or self._ex.tool != tool:
            self.close()
            self._ex = SimExecutor(self.task, tool, seed=self.seed, control=self.control, retime=True)
            self._ex.connect()
        direct = self.control == "direct"
        try:
            res = self._ex.run_plan(timed, start_state=start_state if direct else None, keep_awake=direct)
        except RuntimeError as e:       # the plan's first pose is out of the robot's reach
            return False, str(e)
        return bool(res.success) and not res.stopped, res.reason

    def close(self) -> None:
        if self._ex is not None:
            self._ex.close()
        self._ex = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
