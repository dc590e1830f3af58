"""The controller fake: how the xArm backend is tested without a rig (there is no offline simulator in
the SDK).

:class:`FakeXArmAPI` implements the subset of ``xarm.wrapper.XArmAPI`` that the backend uses, with the
SDK's conventions: return values ``code`` or ``(code, value)``; modes and states (``set_mode(1)`` servo,
``set_state(0)`` ready → state 2, ``set_state(4)`` stopped); radians or degrees after the constructor's
``is_radian`` and each call's own; millimetres; joint angles read back rounded to 1e-6 as the SDK does;
``set_servo_angle_j`` refusing joints outside the URDF's ranges with −8, an uncleared error with 1 and a
controller that is not ready (stopped, not enabled, not in servo mode) with 9; the vacuum gripper's
``wait=True`` returning 41 when no pick is confirmed in time. Its signatures are the SDK's (a test reads
them with ``inspect.signature`` and binds every recorded call against the real class).

It records every call (:attr:`FakeXArmAPI.calls`: name, arguments, return code, the fake's time), and
injects :class:`Fault` s: a controller error mid-trajectory (22 self-collision, 31 collision current, 35
safety boundary, …), a warning, a dropped connection, a suction timeout (41), "not ready" (9), a command
refused (−7/−8), an arm that stops following (tracking), a Ctrl-C, and a controller that keeps an
envelope value other than the one it was sent.

Time is the fake's own (:attr:`FakeXArmAPI.clock`): it advances only when the backend waits for the
next control period (or for the suction), one period at a time, so a test runs as fast as the machine
allows and faults land at exact control periods.

:class:`SimXArmAPI` is the sim-backed fake: its joints follow the streamed targets in the ScissorsHanging
simulator (the xArm7 with its suction cup, PhysX), its suction is the simulated cup, and it exposes the
scene's truth (``sim_truth``, ``evaluate``) for the recording and the success count.
"""
from __future__ import annotations

import signal
from dataclasses import dataclass, field

import numpy as np

from .xarm_sdk import MOTION_METHODS, pose_to_sdk

FAULT_KINDS = ("error", "warning", "disconnect", "suction_timeout", "not_ready", "refuse", "stall", "sigint",
               "envelope")
HAS_ERROR, NOT_READY, NOT_CONNECTED, OUT_OF_RANGE, SUCTION_TIMEOUT = 1, 9, -1, -8, 41


@dataclass
class Fault:
    """A fault the fake injects. ``kind`` (:data:`FAULT_KINDS`); ``at``: the motion command (1-based
    count of ``set_servo_angle_j`` calls) it is tied to: ``error``/``warning``/``disconnect``/``stall``/
    ``sigint`` happen during the control period after that command, ``not_ready``/``refuse`` are that
    command's return code; ``code``: the controller error or warning code (error, warning) or the
    returned code (refuse: −7 or −8; not_ready: 9). ``suction_timeout``: the next pick is never
    confirmed. ``envelope``: ``values`` ({name: value}) the controller reports in ``get_reduced_states``
    instead of what it was sent (``tcp_speed`` mm/s, ``joint_speed`` rad/s, ``boundary`` [6] mm,
    ``joint_ranges`` [14] rad, ``reduced_mode``/``fence`` bool)."""

    kind: str
    at: int = 1
    code: int | None = None
    values: dict = field(default_factory=dict)
    fired_at: float | None = None
    """The fake's time (s) when it happened."""

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind {self.kind!r} unknown; allowed: {', '.join(FAULT_KINDS)}")
        if self.code is None:
            self.code = {"error": 31, "warning": 11, "not_ready": NOT_READY, "refuse": -7}.get(self.kind)


@dataclass
class Call:
    name: str
    args: tuple
    kwargs: dict
    time: float
    ret: object = None


class FakeClock:
    """The fake's time: ``now()``; ``sleep_until(t)`` advances the fake period by period until ``t``."""

    def __init__(self, api: "FakeXArmAPI"):
        self.api = api

    def now(self) -> float:
        return self.api.time

    def sleep_until(self, t: float) -> None:
        while self.api.time + 1e-9 < t:
            self.api._advance()


def _recorded(fn):
    """Record a call (name, arguments, return value, time) in ``self.calls``."""
    name = fn.__name__

    def wrapper(self, *args, **kwargs):
        call = Call(name, args, dict(kwargs), self.time)
        self.calls.append(call)
        call.ret = fn(self, *args, **kwargs)
        return call.ret

    wrapper.__name__ = name
    wrapper.__doc__ = fn.__doc__
    wrapper.__wrapped__ = fn
    return wrapper


class FakeXArmAPI:
    """A fake xArm7 controller (see the module docstring): joints follow each streamed target exactly
    within one control period (an ideal servo). ``faults``: :class:`Fault` s; ``joints`` (7,) rad: where
    the arm stands; ``period`` s: the control period; ``kinematics``: an object with ``fk(q)`` (base
    frame, the TCP) and ``ik(pose, seed)`` used by the controller-kinematics calls (optional);
    ``joint_limits`` (7, 2) rad: the ranges the SDK checks client-side (default: the xArm7's URDF)."""

    def __init__(self, port=None, is_radian=False, do_not_open=False, *, faults=(), joints=None,
                 period: float = 0.01, kinematics=None, joint_limits=None, **kwargs):
        from ..robots.description import load_robot

        desc = load_robot("xarm7_suction")
        self.port = port
        self._is_radian = bool(is_radian)
        self.calls: list[Call] = []
        self.faults = list(faults)
        self.period = float(period)
        self.time = 0.0
        self.clock = FakeClock(self)
        self.joint_limits = np.asarray(desc.joint_limits() if joint_limits is None else joint_limits, float)
        self._q = np.asarray(desc.home_qpos() if joints is None else joints, dtype=float).copy()
        self._target = self._q.copy()
        self.kinematics = kinematics
        self._connected = not do_not_open
        self._enabled = False
        self._mode = 0
        self._state = 4
        self._error = 0
        self._warn = 0
        self._cb_error = []
        self._cb_connect = []
        self._vacuum_on = False
        self._holding = False
        self._stalled = False
        self._reduced = dict(reduced_mode=False, boundary=[0] * 6, tcp_speed=0.0, joint_speed=0.0,
                             joint_ranges=[0.0] * 14, fence=False, rebound=False)
        self.settings: dict = {}
        self.motion_commands = 0
        self.fault_log: list[tuple[float, str]] = []

    # --- the fake's own ----------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def error_code(self) -> int:
        return self._error

    @property
    def warn_code(self) -> int:
        return self._warn

    @property
    def state(self) -> int:
        return self._state

    @property
    def mode(self) -> int:
        return self._mode

    @property
    def default_is_radian(self) -> bool:
        return self._is_radian

    def motion_calls(self) -> list[Call]:
        return [c for c in self.calls if c.name in MOTION_METHODS]

    def _rad(self, x, is_radian):
        is_radian = self._is_radian if is_radian is None else is_radian
        return np.asarray(x, float) if is_radian else np.radians(np.asarray(x, float))

    def _out(self, x, is_radian):
        is_radian = self._is_radian if is_radian is None else is_radian
        return np.asarray(x, float) if is_radian else np.degrees(np.asarray(x, float))

    def _fire(self, fault: Fault) -> None:
        fault.fired_at = self.time
        self.fault_log.append((self.time, fault.kind))
        if fault.kind == "error":
            self._error, self._state = int(fault.code), 4
            for cb in list(self._cb_error):
                cb({"error_code": self._error, "warn_code": self._warn})
        elif fault.kind == "warning":
            self._warn = int(fault.code)
            for cb in list(self._cb_error):
                cb({"error_code": self._error, "warn_code": self._warn})
        elif fault.kind == "disconnect":
            self._connected = False
            for cb in list(self._cb_connect):
                cb({"connected": False, "reported": False})
        elif fault.kind == "stall":
            self._stalled = True
        elif fault.kind == "sigint":
            signal.raise_signal(signal.SIGINT)

    def _due(self, kinds) -> list[Fault]:
        return [f for f in self.faults if f.kind in kinds and f.fired_at is None and self.motion_commands >= f.at]

    def _advance(self) -> None:
        """One control period: the arm moves to its target (unless stalled or stopped), faults due fire."""
        self._step_arm()
        self.time += self.period
        for f in self._due(("error", "warning", "disconnect", "stall", "sigint")):
            self._fire(f)

    def _step_arm(self) -> None:
        if self._state != 4 and not self._stalled and self._connected:
            self._q = self._target.copy()

    def _can_move(self) -> int:
        if not self._connected:
            return NOT_CONNECTED
        if self._error:
            return HAS_ERROR
        if not self._enabled or self._state == 4 or self._mode != 1:
            return NOT_READY
        return 0

    def _pick_confirmed(self) -> bool:
        return not any(f.kind == "suction_timeout" for f in self.faults)

    # --- connection ----------------------------------------------------------------------------
    @_recorded
    def connect(self, port=None, baudrate=None, timeout=None, axis=None, **kwargs):
        self._connected = True

    @_recorded
    def disconnect(self):
        self._connected = False

    @_recorded
    def register_error_warn_changed_callback(self, callback=None):
        self._cb_error.append(callback)
        return True

    @_recorded
    def register_connect_changed_callback(self, callback=None):
        self._cb_connect.append(callback)
        return True

    @_recorded
    def release_error_warn_changed_callback(self, callback=None):
        if callback in self._cb_error:
            self._cb_error.remove(callback)
        return True

    @_recorded
    def release_connect_changed_callback(self, callback=None):
        if callback in self._cb_connect:
            self._cb_connect.remove(callback)
        return True

    # --- errors, enable, mode, state -------------------------------------------------------------
    @_recorded
    def clean_error(self):
        if not self._connected:
            return NOT_CONNECTED
        self._error = 0
        return 0

    @_recorded
    def clean_warn(self):
        if not self._connected:
            return NOT_CONNECTED
        self._warn = 0
        return 0

    @_recorded
    def motion_enable(self, enable=True, servo_id=None):
        if not self._connected:
            return NOT_CONNECTED
        self._enabled = bool(enable)
        return 0

    @_recorded
    def set_mode(self, mode=0, detection_param=0):
        if not self._connected:
            return NOT_CONNECTED
        self._mode = int(mode)
        return 0

    @_recorded
    def set_state(self, state=0):
        if not self._connected:
            return NOT_CONNECTED
        if state == 0:
            if self._error:
                return HAS_ERROR
            self._state = 2
            self._target = self._q.copy()
        elif state == 4:
            self._state = 4
            self._target = self._q.copy()
        else:
            self._state = int(state)
        return 0

    @_recorded
    def get_state(self):
        if not self._connected:
            return NOT_CONNECTED, self._state
        return 0, self._state

    @_recorded
    def get_err_warn_code(self, show=False, lang='en'):
        if not self._connected:
            return NOT_CONNECTED, [self._error, self._warn]
        return 0, [self._error, self._warn]

    # --- settings ----------------------------------------------------------------------------
    @_recorded
    def set_tcp_offset(self, offset, is_radian=None, wait=True, **kwargs):
        if not self._connected:
            return NOT_CONNECTED
        off = list(map(float, offset))
        self.settings["tcp_offset"] = off[:3] + list(self._rad(off[3:6], is_radian))
        return 0

    @_recorded
    def set_tcp_load(self, weight, center_of_gravity, wait=False, **kwargs):
        if not self._connected:
            return NOT_CONNECTED
        self.settings["tcp_load"] = (float(weight), list(map(float, center_of_gravity)))
        return 0

    @_recorded
    def set_collision_sensitivity(self, value, wait=True):
        if not self._connected:
            return NOT_CONNECTED
        if not 0 <= int(value) <= 5:
            return -8
        self.settings["collision_sensitivity"] = int(value)
        return 0

    @_recorded
    def set_self_collision_detection(self, on_off):
        if not self._connected:
            return NOT_CONNECTED
        self.settings["self_collision_detection"] = bool(on_off)
        return 0

    @_recorded
    def set_reduced_tcp_boundary(self, boundary):
        if not self._connected:
            return NOT_CONNECTED
        b = list(map(int, boundary))
        for i in (0, 2, 4):   # the SDK orders each pair max, min
            if b[i] < b[i + 1]:
                b[i], b[i + 1] = b[i + 1], b[i]
        self._reduced["boundary"] = b
        return 0

    @_recorded
    def set_fence_mode(self, on):
        if not self._connected:
            return [NOT_CONNECTED]
        self._reduced["fence"] = bool(on)
        return [0]        # the SDK returns the command's reply list here, not a bare code

    @_recorded
    def set_reduced_max_tcp_speed(self, speed):
        if not self._connected:
            return NOT_CONNECTED
        self._reduced["tcp_speed"] = float(np.float32(speed))
        return 0

    @_recorded
    def set_reduced_max_joint_speed(self, speed, is_radian=None):
        if not self._connected:
            return NOT_CONNECTED
        self._reduced["joint_speed"] = float(np.float32(self._rad(speed, is_radian)))
        return 0

    @_recorded
    def set_reduced_joint_range(self, joint_range, is_radian=None):
        if not self._connected:
            return NOT_CONNECTED
        r = self._rad(joint_range, is_radian).astype(np.float32).astype(float)
        self._reduced["joint_ranges"] = r.tolist()
        return 0

    @_recorded
    def set_reduced_mode(self, on):
        if not self._connected:
            return NOT_CONNECTED
        self._reduced["reduced_mode"] = bool(on)
        return 0

    @_recorded
    def get_reduced_states(self, is_radian=None):
        if not self._connected:
            return NOT_CONNECTED, []
        r = dict(self._reduced)
        for f in self.faults:
            if f.kind == "envelope":
                r.update(f.values)
        js = self._out(r["joint_speed"], is_radian)
        jr = self._out(r["joint_ranges"], is_radian)
        return 0, [int(r["reduced_mode"]), list(r["boundary"]), float(r["tcp_speed"]), float(js),
                   [float(x) for x in np.atleast_1d(jr)], int(r["fence"]), int(r["rebound"])]

    # --- motion and state ------------------------------------------------------------------------
    @_recorded
    def set_servo_angle_j(self, angles, speed=None, mvacc=None, mvtime=None, is_radian=None, **kwargs):
        self.motion_commands += 1
        for f in self._due(("not_ready", "refuse")):
            if f.at == self.motion_commands:
                f.fired_at = self.time
                self.fault_log.append((self.time, f.kind))
                return int(f.code)
        code = self._can_move()
        if code:
            return code
        q = self._rad(angles, is_radian)[:7]
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
            return OUT_OF_RANGE
        self._target = q.copy()
        self._state = 1
        return 0

    @_recorded
    def get_servo_angle(self, servo_id=None, is_radian=None, is_real=False):
        q = [float(f"{x:.6f}") for x in self._out(self._q, is_radian)]
        if not self._connected:
            return NOT_CONNECTED, q
        if servo_id is None or servo_id == 8:
            return 0, q
        return 0, q[servo_id - 1]

    @_recorded
    def get_forward_kinematics(self, angles, input_is_radian=None, return_is_radian=None):
        if not self._connected or self.kinematics is None:
            return NOT_CONNECTED if not self._connected else -4, []
        pose = pose_to_sdk(self.kinematics.fk(self._rad(angles, input_is_radian)))
        rpy = self._out(pose[3:], return_is_radian)
        return 0, pose[:3] + list(map(float, rpy))

    @_recorded
    def get_inverse_kinematics(self, pose, input_is_radian=None, return_is_radian=None, limited=True, ref_angles=None):
        if not self._connected or self.kinematics is None:
            return NOT_CONNECTED if not self._connected else -4, []
        from ..geometry.transforms import euler_to_quat, make_pose

        rpy = self._rad(pose[3:6], input_is_radian)
        t = make_pose(np.asarray(pose[:3], float) * 1e-3, euler_to_quat(*rpy))
        seed = self._q if ref_angles is None else self._rad(ref_angles, input_is_radian)
        q = self.kinematics.ik(t, seed)
        return 0, list(map(float, self._out(q, return_is_radian)))

    # --- vacuum gripper --------------------------------------------------------------------------
    @_recorded
    def set_vacuum_gripper(self, on, wait=False, timeout=3, delay_sec=None, sync=True, hardware_version=1):
        if not self._connected:
            return NOT_CONNECTED
        self._vacuum_on = bool(on)
        self._suction_command(bool(on))
        if not wait:
            return 0
        t_end = self.time + float(timeout)
        while self.time + 1e-9 < t_end:
            if self._held() == bool(on):
                return 0
            if not self._connected or self._state == 4:
                return -9
            self._advance()
        return 0 if self._held() == bool(on) else SUCTION_TIMEOUT

    @_recorded
    def get_vacuum_gripper(self, hardware_version=1):
        if not self._connected:
            return NOT_CONNECTED, 0
        return 0, int(self._held())

    def _suction_command(self, on: bool) -> None:
        """The ideal fake picks whatever is there when switched on (unless a suction fault says not)."""
        self._holding = on and self._pick_confirmed()

    def _held(self) -> bool:
        return bool(self._vacuum_on and self._holding)


class ControllerKinematics:
    """The controller's own kinematics as the fake answers them: the robot description's (base frame,
    the TCP at the suction cup's lip)."""

    def __init__(self, uid: str = "xarm7_suction"):
        from ..robots.kinematics import arm_kinematics

        self.kin = arm_kinematics(uid)

    def fk(self, q) -> np.ndarray:
        return self.kin.fk(np.asarray(q, float))

    def ik(self, pose, seed) -> np.ndarray:
        return self.kin.ik_one(np.asarray(pose, float), np.asarray(seed, float))[0]



class SimXArmAPI(FakeXArmAPI):
    """The sim-backed fake (see the module docstring): a ScissorsHanging env with the xArm7 in robot
    control (``pd_joint_pos``), reset with ``seed``; each control period the streamed joint target (led by
    the drive's velocity lag, as a servo controller would track it) is applied and the physics steps one
    control step. ``rig``: the rig file it stands in for (its base must be where the task's robot stands,
    its period the task's control period)."""

    def __init__(self, rig, *, seed: int = 0, faults=(), **kwargs):
        import gymnasium as gym

        from ..tasks import envs  # noqa: F401  (registers the envs)
        from ..tasks.sim_build import pose_matrix
        from ..tasks.spec import load_task

        from ..geometry.sapien_shapes import to_sapien_pose

        spec = load_task(rig.task)
        dt = 1.0 / float(spec.control_freq)
        if abs(rig.period - dt) > 1e-9:
            raise ValueError(f"{rig.file}: key 'control.period': the sim-backed fake steps the simulator's control "
                             f"period {dt * 1e3:g} ms, the rig file asks for {rig.period * 1e3:g} ms")
        self._gym = gym.make(spec.env_id, tool=kwargs.pop("tool", None) or spec.default_tool, tool_control="robot",
                             control_mode="pd_joint_pos", sim_backend="physx_cpu", render_backend="none")
        self.env = self._gym.unwrapped
        self.seed = int(seed)
        self._base = to_sapien_pose(rig.base_in_world)
        self._placed = None
        self.env.reset(seed=self.seed)
        robot = self.env.agent.robot._objs[0]
        # the robot stands where the rig file puts it (the task's scene.robot_base for hardware/sim_rig.yaml)
        robot.set_root_pose(self._base)
        names = [j.name for j in robot.get_active_joints()]
        self._arm_index = np.array([next(i for i, n in enumerate(names) if n == a or n.endswith("_" + a))
                                    for a in rig.robot.arm_joints])
        self._pose_matrix = pose_matrix
        ctrl = self.env.agent.controller
        cfg = (ctrl.controllers["arm"] if hasattr(ctrl, "controllers") else ctrl).config
        self._lead = float(np.mean(np.atleast_1d(cfg.damping))) / float(np.mean(np.atleast_1d(cfg.stiffness)))
        kin = kwargs.pop("kinematics", None) or ControllerKinematics()
        super().__init__(rig.address, is_radian=kwargs.pop("is_radian", True), faults=faults, joints=self._sim_q(),
                         period=rig.period, kinematics=kin, **kwargs)
        self._prev_target = self._target.copy()

    def _sim_q(self) -> np.ndarray:
        q = self.env.agent.robot.get_qpos()
        q = np.asarray(q.cpu().numpy() if hasattr(q, "cpu") else q, dtype=float).reshape(-1)
        return q[self._arm_index]

    def _step_arm(self) -> None:
        # A servo holds its last target when stopped or stalled; otherwise it tracks the target, its
        # PD drive led by the target's velocity (torque = kp (q* - q) - kd q' lags a moving target by
        # (kd/kp) q').
        moving = self._state != 4 and not self._stalled and self._connected
        target = self._target if moving else self._prev_target
        qd = (target - self._prev_target) / self.period if moving else np.zeros_like(target)
        self._prev_target = target.copy()
        suction = 1.0 if self._vacuum_on and self._pick_confirmed() else -1.0
        action = np.concatenate([target + self._lead * qd, [suction]]).astype(np.float32)
        self.env.step_fast(action)
        self._q = self._sim_q()

    def _suction_command(self, on: bool) -> None:
        # a suction fault: the pump runs but nothing seals
        self.env.agent.suction.command(on and self._pick_confirmed())

    def _held(self) -> bool:
        return bool(self._vacuum_on and self.env.agent.suction.holding)

    # --- the scene's truth (not part of XArmAPI) --------------------------------------------------
    def sim_truth(self) -> dict:
        env = self.env
        root, joints = env.object_state()
        return dict(object_pose=root, object_joints=np.asarray(joints, dtype=float), tool_pose=env.tool_pose())

    def evaluate(self) -> dict:
        return {k: (v.item() if hasattr(v, "item") else v) for k, v in self.env.evaluate().items()}

    def set_tool(self, tool: str) -> None:
        """Mount hook ``tool`` on the wall (the plan's choice): the scene is reset with the same seed, so
        the arm and the object start where they were (the object where :meth:`place_object` put it)."""
        if tool == self.env.tool_name:
            return
        self.env.reset(seed=self.seed, options={"tool": tool})
        self.env.agent.robot._objs[0].set_root_pose(self._base)
        if self._placed is not None:
            self.env.set_object_state(*self._placed)
            self.env.step_physics(1)
        self._q = self._sim_q()
        self._target = self._q.copy()
        self._prev_target = self._q.copy()

    def place_arm(self, q) -> None:
        """Teleport the arm to joints ``q`` (rad), at rest (a dry run starts where the real arm stands)."""
        self.env.set_arm_joints(np.asarray(q, float), self._arm_index)
        self._q = self._sim_q()
        self._target = self._q.copy()
        self._prev_target = self._q.copy()

    def place_object(self, root: np.ndarray, joints=None) -> None:
        """Put the object where the operator placed it (a pose given on the command line)."""
        self._placed = (np.asarray(root, float), joints)
        self.env.set_object_state(root, joints)
        self.env.step_physics(1)

    def close_scene(self) -> None:
        if self._gym is not None:
            self._gym.close()
        self._gym = None

    @_recorded
    def disconnect(self):
        self._connected = False
        self.close_scene()
