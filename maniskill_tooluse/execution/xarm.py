"""The xArm hardware backend of the executor (SPEC §5): a UFactory xArm7 with a suction cup, driven
through ``xarm-python-sdk`` (``xarm.wrapper.XArmAPI``; the registry's package named ``xarm`` is an
unrelated servo library), with a safety envelope on both sides of the link.

:class:`XArmExecutor` implements :class:`~.base.Executor` for a rig file (:mod:`.rig`):

* **Bring-up** (:meth:`XArmExecutor.connect`), in the SDK's documented order, every return code
  checked: connect (within ``controller.connect_timeout``), clean error and warning, motion enable,
  mode 0, state 0; TCP offset and payload; collision sensitivity; self-collision detection; the
  controller-side envelope (reduced mode with the TCP boundary box and the fence on, reduced TCP and
  joint speed, reduced joint ranges); the suction switched off (refused while it holds something);
  the envelope read back with ``get_reduced_states`` and compared with the rig file (a mismatch refuses
  to run); then servo mode (1) and state 0.
* **Software envelope before any motion** (:mod:`.envelope`): the whole trajectory, every control
  sample, is checked first; a trajectory that fails is refused with the sample, the quantity and the
  limit, and nothing is sent.
* **Execution** (:meth:`XArmExecutor.execute`): joint targets streamed with ``set_servo_angle_j`` once
  per control period, the return code of every command checked and the joints read back every
  period. Motion stops (``set_state(4)``; the SDK's ``emergency_stop`` only repeats that for up to 3 s)
  before the next command on a non-zero code, a controller error or warning (the SDK's callback), a lost
  connection (callback), a tracking error above the rig's tolerance, or Ctrl-C. Suction goes through
  ``set_vacuum_gripper(on, wait=True, timeout=…)`` (the SDK's ``set_suction_cup`` is an alias of it); a
  pick is confirmed with ``get_vacuum_gripper`` (1: object held) before the carry goes on. After a stop
  the result says what state the suction is in, and a pick that was not confirmed is switched off.

Units at the link follow the SDK: the API is opened with ``is_radian=True`` (angles rad), lengths mm;
everything on this side is SI in the task's world frame (the rig's ``base_in_world`` maps it to the
robot's base frame). The kinematics are the simulator's (:mod:`maniskill_tooluse.robots.kinematics`).
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
import math
import signal
import socket
import sys
import threading
import time

import numpy as np

from ..motion import TimedTrajectory
from ..planning.arm_path import ArmPath
from ..tasks.reach import ReachChecker
from ..tasks.spec import load_task
from .base import ExecutionResult, Executor, StepCallback
from .envelope import EnvelopeReport, check_envelope
from .xarm_sdk import CODES, MOTION_METHODS, READY_STATES, STOP_STATE, pose_to_sdk  # noqa: F401  (re-exported)

class RigError(RuntimeError):
    """The rig cannot be used: the controller is unreachable, a bring-up step failed, or the
    controller's envelope differs from the rig file. The message is one line for the user."""


def code_text(code) -> str:
    return f"{code} ({CODES.get(code, 'see the SDK API codes')})"


def _code(ret) -> int:
    """The code of an SDK return: ``code`` or ``(code, value…)`` (``set_fence_mode`` returns a list)."""
    if isinstance(ret, (list, tuple)):
        return int(ret[0])
    return int(ret)


def import_sdk():
    """``(XArmAPI, x_code)`` from xarm-python-sdk; ``import xarm`` prints the SDK's version to stdout."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        from xarm.core.config import x_code
        from xarm.core.utils import log
        from xarm.wrapper import XArmAPI
    # the SDK's log handlers bind sys.stdout when first imported: give them the real one back
    for h in (log.Logger.stream_handler, log.stream_handler):
        if h.stream is buf:
            h.setStream(sys.__stdout__)
    return XArmAPI, x_code


def controller_message(kind: str, code: int) -> str:
    """``controller error 31: Collision Caused Abnormal Current`` (titles from the SDK's code maps)."""
    try:
        _, x_code = import_sdk()
        table = x_code.ControllerErrorCodeMap if kind == "error" else x_code.ControllerWarnCodeMap
        title = table.get(int(code), {}).get("en", {}).get("title", "")
    except Exception:  # pragma: no cover - the SDK is a dependency
        title = ""
    return f"controller {kind} {code}" + (f": {title}" if title else "")


def open_controller(rig):
    """An ``XArmAPI`` connected to the rig's controller (``is_radian=True``), or :class:`RigError` within
    ``controller.connect_timeout`` when it does not answer. The SDK's constructor may block for ~12 s on a
    host that accepts the connection but never replies, so it runs in a thread that is given up after
    the timeout (a connection it makes after that is closed at once); the SDK's log, which repeats every
    failed call while connecting, is silenced until the thread ends, and its process-wide socket timeout
    (1 s) is restored."""
    from xarm.core.utils.log import logger

    XArmAPI, _ = import_sdk()
    result: dict = {}
    gave_up = threading.Event()
    level = logger.level
    logger.setLevel(logging.CRITICAL + 10)

    def work():
        try:
            api = XArmAPI(rig.address, is_radian=True)
            if gave_up.is_set():
                api.disconnect()
            result["api"] = api
        except Exception as e:  # the SDK raises a bare Exception('connect socket failed')
            result["error"] = e
        finally:
            logger.setLevel(level)

    old = socket.getdefaulttimeout()
    th = threading.Thread(target=work, name="xarm-connect", daemon=True)
    th.start()
    th.join(rig.connect_timeout)
    socket.setdefaulttimeout(old)
    if th.is_alive():
        gave_up.set()
    where = f"{rig.file}: controller.address {rig.address}"
    if th.is_alive():
        raise RigError(f"{where}: the controller did not answer within {rig.connect_timeout:g} s "
                       "(controller.connect_timeout); check its power, the cable and the address")
    if "error" in result:
        raise RigError(f"{where}: cannot connect to the controller ({result['error']}); check its power, the "
                       "cable and the address")
    api = result["api"]
    if not getattr(api, "connected", False):
        raise RigError(f"{where}: the controller did not stay connected")
    return api


class WallClock:
    """Real time: the control loop sleeps until each period's deadline."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        d = t - time.monotonic()
        if d > 0:
            time.sleep(d)


class XArmExecutor(Executor):
    """The xArm backend (see the module docstring).

    ``rig``: a loaded :class:`~.rig.Rig`; ``api``: an object with the ``XArmAPI`` methods used here (the
    controller fake, :class:`~.xarm_fake.FakeXArmAPI`); without it :meth:`connect` opens the rig's
    controller (``controller.kind: xarm``) or builds the sim-backed fake (``sim_fake``; ``seed`` is its
    scene's reset seed). The commanded frame is the suction TCP (``"tcp"``), the control period the rig's.
    """

    frame = "tcp"
    has_suction = True

    def __init__(self, rig, *, api=None, seed: int = 0, fake_options: dict | None = None):
        self.rig = rig
        self.dt = rig.period
        self.spec = load_task(rig.task)
        self.seed = int(seed)
        self.reach = ReachChecker(self.spec, tolerance=rig.robot.reach_tolerance)
        self.reach.set_root_pose(rig.base_in_world)
        # IK on the rig keeps the rig's joint ranges (inside the URDF's), not only the URDF's
        kin = self.reach.kin
        self.reach.kin = dataclasses.replace(kin, lower=np.maximum(kin.lower, rig.joint_ranges[:, 0]),
                                             upper=np.minimum(kin.upper, rig.joint_ranges[:, 1]))
        self.arm = ArmPath(self.reach, 0, max_velocity=rig.limits.joint_speed, frame="tcp")
        self.api = api
        self._own_api = api is None
        self._fake_options = dict(fake_options or {})
        self._connected = False
        self._suction = False
        self._fault: str | None = None
        self._stop_reason: str | None = None
        self._interrupted = False
        self._executing = False
        self.bringup: list[tuple[str, int]] = []
        """(step, return code) of every bring-up call, in order."""
        self.envelope_readback: dict = {}
        self.last_report: EnvelopeReport | None = None

    # ------------------------------------------------------------------------------------------ #
    # Connection and bring-up
    # ------------------------------------------------------------------------------------------ #
    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def clock(self):
        return getattr(self.api, "clock", None) or WallClock()

    @property
    def sim_env(self):
        """The simulator scene behind a sim-backed fake (its truth for the recording), else None."""
        return getattr(self.api, "env", None)

    def _open(self) -> None:
        if self.api is not None:
            return
        if self.rig.controller_kind == "sim_fake":
            from .xarm_fake import SimXArmAPI

            self.api = SimXArmAPI(self.rig, seed=self.seed, **self._fake_options)
        else:
            self.api = open_controller(self.rig)
        self._own_api = True

    def _call(self, step: str, fn, *args, **kwargs) -> int:
        """One bring-up call; a non-zero code is a RigError naming the step."""
        code = _code(fn(*args, **kwargs))
        self.bringup.append((step, code))
        if code != 0:
            raise RigError(f"{self.rig.file}: bring-up step {step} returned {code_text(code)}; nothing was moved")
        return code

    def _register_callbacks(self) -> None:
        self.api.register_error_warn_changed_callback(self._on_error_warn)
        self.api.register_connect_changed_callback(self._on_connect)

    def connect(self) -> None:
        if self._connected:
            return
        self._open()
        api, rig = self.api, self.rig
        try:
            self._register_callbacks()
            self._call("clean_error", api.clean_error)
            self._call("clean_warn", api.clean_warn)
            self._call("motion_enable", api.motion_enable, enable=True)
            self._call("set_mode(0)", api.set_mode, 0)
            self._call("set_state(0)", api.set_state, state=0)
            off = pose_to_sdk(rig.tcp_offset)
            self._call("set_tcp_offset", api.set_tcp_offset, off, is_radian=True, wait=True)
            self._call("set_tcp_load", api.set_tcp_load, rig.payload_mass, (rig.payload_cog * 1e3).tolist(), wait=True)
            self._call("set_collision_sensitivity", api.set_collision_sensitivity, rig.collision_sensitivity)
            self._call("set_self_collision_detection", api.set_self_collision_detection, True)
            self._call("set_reduced_tcp_boundary", api.set_reduced_tcp_boundary, rig.controller_boundary())
            self._call("set_fence_mode", api.set_fence_mode, True)
            self._call("set_reduced_max_tcp_speed", api.set_reduced_max_tcp_speed, rig.limits.tcp_speed * 1e3)
            self._call("set_reduced_max_joint_speed", api.set_reduced_max_joint_speed, rig.limits.joint_speed,
                       is_radian=True)
            self._call("set_reduced_joint_range", api.set_reduced_joint_range, rig.controller_joint_ranges(),
                       is_radian=True)
            self._call("set_reduced_mode", api.set_reduced_mode, True)
            # the suction starts in a known state: off, with nothing held (an object still held from an
            # earlier stop is the operator's to take, not ours to drop)
            code, held = self.suction_state()
            if code != 0:
                raise RigError(f"{rig.file}: bring-up: get_vacuum_gripper returned {code_text(code)} "
                               f"(suction.hardware_version {rig.suction_hardware}?)")
            if held == 1:
                raise RigError(f"{rig.file}: bring-up: the suction cup holds an object; take it off (or release "
                               "it in UFACTORY Studio) before a run")
            self._call("set_vacuum_gripper(off)", api.set_vacuum_gripper, False, wait=False,
                       hardware_version=rig.suction_hardware)
            mismatches = self.compare_envelope()
            if mismatches:
                raise RigError(f"{rig.file}: the controller's envelope differs from the rig file: "
                               + "; ".join(mismatches) + "; refusing to run")
            self._call(f"set_mode({rig.mode})", api.set_mode, rig.mode)
            self._call("set_state(0)", api.set_state, state=0)
            code, ew = api.get_err_warn_code()
            if _code(code) != 0 or any(ew[:2]):
                raise RigError(f"{rig.file}: after bring-up the controller reports error/warning {ew[:2]} "
                               f"(code {code_text(_code(code))})")
            code, state = api.get_state()
            if _code(code) != 0 or state not in READY_STATES:
                raise RigError(f"{rig.file}: after bring-up the controller is in state {state} (code "
                               f"{code_text(_code(code))}), not ready to move")
            self._suction = False
        except BaseException:
            self._disconnect()
            raise
        self._fault = None
        self._connected = True

    def connect_read_only(self) -> dict:
        """Dry run: open the link and read, never set: errors and warnings, the joints, the controller's
        envelope against the rig file. Returns what was read (``joints``, ``error_warn``, ``mismatches``)."""
        self._open()
        self._register_callbacks()
        code, ew = self.api.get_err_warn_code()
        q = self._measured_joints()
        out = {"error_warn": list(ew[:2]) if _code(code) == 0 else None, "joints": q,
               "mismatches": self.compare_envelope()}
        self._connected = True
        return out

    def compare_envelope(self) -> list[str]:
        """The controller's reduced-mode settings (``get_reduced_states``) against the rig file: one line
        per difference ([] when they agree)."""
        rig = self.rig
        code, st = self.api.get_reduced_states(is_radian=True)
        if _code(code) != 0:
            return [f"get_reduced_states returned {code_text(_code(code))}"]
        if len(st) < 7:
            return ["the controller reports no reduced joint ranges or fence state (firmware before 1.2.11)"]
        on, boundary, tcp_speed, joint_speed, ranges, fence = st[0], list(st[1]), st[2], st[3], list(st[4]), st[5]
        self.envelope_readback = dict(reduced_mode=on, tcp_boundary_mm=boundary, tcp_speed_mm_s=tcp_speed,
                                      joint_speed_rad_s=joint_speed, joint_ranges_rad=ranges, fence=fence)
        out = []
        if not on:
            out.append("reduced mode is off")
        if not fence:
            out.append("the TCP boundary fence is off")
        want = rig.controller_boundary()
        names = ["x_max", "x_min", "y_max", "y_min", "z_max", "z_min"]
        for n, a, b in zip(names, boundary, want):
            if abs(float(a) - b) > 1.0:
                out.append(f"TCP boundary {n} {a} mm read back, {b} mm from the rig file (workspace)")
        if abs(float(tcp_speed) - rig.limits.tcp_speed * 1e3) > 0.5:
            out.append(f"reduced TCP speed {float(tcp_speed):g} mm/s read back, {rig.limits.tcp_speed * 1e3:g} mm/s "
                       "in the rig file (limits.tcp_speed)")
        if abs(float(joint_speed) - rig.limits.joint_speed) > 1e-3:
            out.append(f"reduced joint speed {math.degrees(float(joint_speed)):.2f} deg/s read back, "
                       f"{math.degrees(rig.limits.joint_speed):.2f} deg/s in the rig file (limits.joint_speed)")
        want_r = rig.controller_joint_ranges()
        for i, name in enumerate(rig.robot.arm_joints):
            for side, a, b in (("min", ranges[2 * i], want_r[2 * i]), ("max", ranges[2 * i + 1], want_r[2 * i + 1])):
                if abs(float(a) - b) > 1e-3:
                    out.append(f"{name} {side} {math.degrees(float(a)):.2f} deg read back, {math.degrees(b):.2f} deg "
                               f"in the rig file (joint_ranges.{name})")
        return out

    def compare_kinematics(self, q: np.ndarray, samples: int = 5) -> list[dict]:
        """Dry run, connected: the controller's own kinematics against ours on a few joint samples: the
        TCP of ``get_forward_kinematics`` against our forward kinematics, and ``get_inverse_kinematics`` of
        our TCP pose (seeded with our joints) against our joints. Base frame; mm, deg."""
        idx = np.unique(np.linspace(0, len(q) - 1, samples).round().astype(int))
        rows = []
        for k in idx:
            ours = self.reach.kin.fk(q[k]) @ self.reach.tips[0]
            code, pose = self.api.get_forward_kinematics(list(map(float, q[k])), input_is_radian=True,
                                                          return_is_radian=True)
            row = {"sample": int(k), "fk_code": _code(code)}
            if _code(code) == 0:
                row["fk_position_mm"] = float(np.linalg.norm(np.array(pose[:3]) - ours[:3, 3] * 1e3))
            code, ang = self.api.get_inverse_kinematics(pose_to_sdk(ours), input_is_radian=True,
                                                         return_is_radian=True, ref_angles=list(map(float, q[k])))
            row["ik_code"] = _code(code)
            if _code(code) == 0:
                row["ik_joint_deg"] = float(np.degrees(np.abs(np.array(ang[:len(q[k])]) - q[k]).max()))
            rows.append(row)
        return rows

    def _disconnect(self) -> None:
        api = self.api
        if api is None:
            return
        for name, cb in (("release_error_warn_changed_callback", self._on_error_warn),
                         ("release_connect_changed_callback", self._on_connect)):
            try:
                getattr(api, name)(cb)
            except Exception:
                pass
        if self._own_api:
            try:
                api.disconnect()
            except Exception:
                pass
            self.api = None

    def close(self) -> None:
        if self.api is not None:
            self._disconnect()
        self._connected = False

    # --- callbacks (the SDK's report thread; the fake calls them synchronously) ----------------
    def _on_error_warn(self, item: dict) -> None:
        err, warn = int(item.get("error_code", 0) or 0), int(item.get("warn_code", 0) or 0)
        if err:
            self._fault = self._fault or controller_message("error", err)
        elif warn:
            self._fault = self._fault or controller_message("warning", warn)

    def _on_connect(self, item: dict) -> None:
        if not item.get("connected", True):
            self._fault = self._fault or "connection to the controller lost"

    # ------------------------------------------------------------------------------------------ #
    # State
    # ------------------------------------------------------------------------------------------ #
    def _measured_joints(self) -> np.ndarray | None:
        code, q = self.api.get_servo_angle(is_radian=True)
        if _code(code) != 0:
            return None
        return np.asarray(q[:self.rig.robot.n], dtype=float)

    def measured_joints(self) -> np.ndarray:
        """The arm joints (rad) as the controller reports them (RuntimeError if it cannot)."""
        self._require_connected()
        q = self._measured_joints()
        if q is None:
            raise RuntimeError("the controller did not report its joints")
        return q

    def suction_state(self) -> tuple[int, int | None]:
        """``(code, state)`` of ``get_vacuum_gripper``: state 1 an object held, 0 none."""
        code, state = self.api.get_vacuum_gripper(hardware_version=self.rig.suction_hardware)
        return _code(code), (int(state) if _code(code) == 0 else None)

    def describe_suction(self) -> str:
        """The suction's state in words (what a report after a stop says)."""
        try:
            code, state = self.suction_state()
        except Exception as e:  # a dead link
            code, state = -1, None
            del e
        cmd = "on" if self._suction else "off"
        if code != 0:
            return (f"unknown: the controller did not answer ({code_text(code)}); last commanded {cmd} (the "
                    "controller keeps its tool outputs when the link drops)")
        if self._suction:
            return "on, holding the object" if state == 1 else "on, nothing held"
        return "off" + (" (the sensor still reads an object)" if state == 1 else "")

    def read_state(self) -> dict:
        """``time`` (s, the executor's clock), ``frame``, ``pose`` (4x4 world TCP by forward kinematics of
        the measured joints), ``joints`` (rad), ``suction`` (commanded), ``holding`` (the sensor), ``code``
        (of the joint read-back); with a sim-backed fake also the scene's truth (``object_pose``,
        ``object_joints``, ``tool_pose``)."""
        self._require_connected()
        code, q = self.api.get_servo_angle(is_radian=True)
        q = np.asarray(q[:self.rig.robot.n], dtype=float) if _code(code) == 0 else np.full(self.rig.robot.n, np.nan)
        pose = self.arm.world_pose(q) if np.isfinite(q).all() else np.full((4, 4), np.nan)
        sc, st = self.suction_state()
        out = dict(time=self.clock.now(), frame=self.frame, pose=pose, joints=q, suction=self._suction,
                   holding=None if sc != 0 else bool(st), code=_code(code))
        truth = getattr(self.api, "sim_truth", None)
        if truth is not None:
            out.update(truth())
        return out

    # ------------------------------------------------------------------------------------------ #
    # Suction and stop
    # ------------------------------------------------------------------------------------------ #
    def set_suction(self, on: bool) -> None:
        """Switch the suction; on waits for the pick (``set_vacuum_gripper(True, wait=True)``) and
        confirms it with ``get_vacuum_gripper``. RuntimeError (with the code) if either fails; a pick
        that is not confirmed is switched off again, so the suction is never left in an unknown state."""
        self._require_connected()
        why = self._switch_suction(bool(on))
        if why:
            raise RuntimeError(why)

    def _switch_suction(self, on: bool) -> str:
        rig, api = self.rig, self.api
        if on:
            self._suction = True
            code = _code(api.set_vacuum_gripper(True, wait=True, timeout=rig.suction_timeout,
                                                hardware_version=rig.suction_hardware))
            if code == 0:
                sc, st = self.suction_state()
                if sc == 0 and st == 1:
                    return ""
                why = (f"suction: no pick confirmed (get_vacuum_gripper returned {code_text(sc)}, state {st})")
            else:
                why = f"suction: set_vacuum_gripper(on) returned {code_text(code)} within {rig.suction_timeout:g} s"
            # not held: switch it off again, so its state is known
            off = _code(api.set_vacuum_gripper(False, wait=False, hardware_version=rig.suction_hardware))
            if off == 0:
                self._suction = False
            return why + ("; switched off again" if off == 0 else f"; switching it off returned {code_text(off)}")
        code = _code(api.set_vacuum_gripper(False, wait=False, hardware_version=rig.suction_hardware))
        if code != 0:
            return f"suction: set_vacuum_gripper(off) returned {code_text(code)}"
        self._suction = False
        return ""

    def stop(self, reason: str = "stop requested") -> None:
        """Ask a running :meth:`execute` to stop before its next command (it then calls
        ``set_state(4)``); outside execute, ``set_state(4)`` now. The suction keeps its state."""
        self._stop_reason = str(reason) or "stop requested"
        if not self._executing and self.api is not None:
            self._halt()

    def _halt(self) -> dict:
        """``set_state(4)`` and what state the suction is in."""
        try:
            code = _code(self.api.set_state(state=STOP_STATE))
        except Exception:
            code = -1
        return {"set_state_4": code, "suction": self.describe_suction()}

    # ------------------------------------------------------------------------------------------ #
    # Execution
    # ------------------------------------------------------------------------------------------ #
    def check(self, traj: TimedTrajectory, q_measured: np.ndarray | None = None) -> tuple[EnvelopeReport, np.ndarray | None, str]:
        """The software envelope of ``traj`` (on the control grid): (report, the joint targets, "" or why
        they could not be made). ``traj.joints`` are the targets; without them IK follows the poses from
        ``q_measured``."""
        traj = self.check_trajectory(traj)
        q = traj.joints
        if q is None:
            if q_measured is None:
                return EnvelopeReport(self.rig.file, len(traj), self.dt), None, "no joints and no measured start"
            q, why = self.arm.plan_joints(traj, q_measured)
            if q is None:
                return EnvelopeReport(self.rig.file, len(traj), self.dt), None, why
        rep = check_envelope(self.rig, self.arm, traj.times, q, traj.poses, q_measured)
        return rep, q, ""

    def execute(self, traj: TimedTrajectory, on_step: StepCallback | None = None) -> ExecutionResult:
        self._require_connected()
        traj = self.check_trajectory(traj)
        api, rig = self.api, self.rig
        t_wall = time.perf_counter()
        self._stop_reason = None
        info: dict = dict(backend="xarm", rig=rig.file, dt=self.dt, events=[], codes=[])
        rec = dict(times=[], commanded=[], achieved=[], joints=[], suction=[], object_poses=[], object_joints=[])
        q_meas = self._measured_joints()
        if q_meas is None:
            return self._refused(traj, info, "the controller did not report its joints", t_wall)
        rep, q, why = self.check(traj, q_meas)
        self.last_report = rep
        info["envelope"] = rep.as_dict()
        if why or not rep.ok:
            return self._refused(traj, info, f"envelope: {why or rep.reason()}", t_wall)
        if self._fault:
            return self._refused(traj, info, self._fault, t_wall)
        code, state = api.get_state()
        if _code(code) != 0 or state not in READY_STATES:
            return self._refused(traj, info, f"not ready: the controller is in state {state} (code "
                                             f"{code_text(_code(code))})", t_wall)
        n = len(traj)
        events = list(traj.events)
        ei = 0
        reason, stopped = "", False
        clock = self.clock
        old_handler = self._install_sigint()
        self._executing = True
        late = 0
        try:
            t0 = clock.now()
            for k in range(n):
                while ei < len(events) and events[ei][0] <= traj.times[k] + 1e-9:
                    name = events[ei][1]
                    t_before = clock.now()
                    why = self._switch_suction(name == "suction_on")
                    t0 += clock.now() - t_before     # the schedule resumes after the wait
                    info["events"].append((k, float(traj.times[k]), name))
                    ei += 1
                    if why:
                        reason, stopped = why, True
                        break
                if stopped:
                    break
                code, qm = api.get_servo_angle(is_radian=True)
                code = _code(code)
                qm = np.asarray(qm[:rig.robot.n], dtype=float) if code == 0 else np.full(rig.robot.n, np.nan)
                state = self._state(qm, code)
                self._record(rec, traj, k, state)
                reason = self._fault_now(k, traj, q, qm, code)
                if reason:
                    stopped = True
                    break
                if on_step is not None:
                    state.update(step=k, time=float(traj.times[k]), commanded=traj.poses[k])
                    r = on_step(k, state)
                    if isinstance(r, str) and r:
                        self._stop_reason = r
                if self._stop_reason:
                    reason, stopped = self._stop_reason, k < n - 1
                    break
                if k == n - 1:
                    break
                c = _code(api.set_servo_angle_j(q[k + 1].tolist(), is_radian=True))
                if c != 0:
                    info["codes"].append((k + 1, "set_servo_angle_j", c))
                    reason, stopped = f"command refused: set_servo_angle_j at sample {k + 1} returned {code_text(c)}", True
                    break
                deadline = t0 + (k + 1) * self.dt
                clock.sleep_until(deadline)
                behind = clock.now() - deadline
                if behind > 0.5 * self.dt:
                    # the loop fell behind (a busy host): the schedule slips rather than sending the next
                    # targets faster than one per period (each target is at most one period's step away)
                    late += 1
                    t0 += behind
        except BaseException:
            self._halt()          # whatever went wrong here, the arm does not wait for the next target
            raise
        finally:
            self._executing = False
            self._restore_sigint(old_handler)
            info["late_periods"] = late
        if stopped:
            info["stop"] = self._halt()
            info["interrupted"] = self._interrupted
        else:
            info["suction_after"] = self.describe_suction()
        info["commands_sent"] = getattr(api, "motion_commands", None)
        return self._result(rec, info, stopped, reason, t_wall)

    def _state(self, qm, code) -> dict:
        pose = self.arm.world_pose(qm) if np.isfinite(qm).all() else np.full((4, 4), np.nan)
        out = dict(time=self.clock.now(), frame=self.frame, pose=pose, joints=qm, suction=self._suction, code=code)
        truth = getattr(self.api, "sim_truth", None)
        if truth is not None:
            out.update(truth())
        return out

    def _fault_now(self, k, traj, q, qm, code) -> str:
        """Why motion must stop at sample k, or ""."""
        if self._interrupted:
            return "interrupted (Ctrl-C)"
        if self._fault:
            return f"{self._fault} (at sample {k}, t = {traj.times[k]:.2f} s)"
        if code != 0:
            return f"joint read-back at sample {k} returned {code_text(code)}"
        dq = np.abs(qm - q[k])
        j = int(np.argmax(dq))
        if dq[j] > self.rig.tracking_joint:
            return (f"tracking: at sample {k} (t = {traj.times[k]:.2f} s) {self.rig.robot.arm_joints[j]} is "
                    f"{math.degrees(dq[j]):.2f} deg from its target (tolerance "
                    f"{math.degrees(self.rig.tracking_joint):.2f} deg, {self.rig.file}: tolerances.tracking.joint)")
        dp = float(np.linalg.norm(self.arm.world_pose(qm)[:3, 3] - self.arm.world_pose(q[k])[:3, 3]))
        if dp > self.rig.tracking_position:
            return (f"tracking: at sample {k} (t = {traj.times[k]:.2f} s) the TCP is {dp * 1e3:.1f} mm from its "
                    f"target (tolerance {self.rig.tracking_position * 1e3:.1f} mm, {self.rig.file}: "
                    "tolerances.tracking.position)")
        return ""

    def _install_sigint(self):
        self._interrupted = False
        if threading.current_thread() is not threading.main_thread():
            return None

        def handler(signum, frame):
            self._interrupted = True

        return signal.signal(signal.SIGINT, handler)

    def _restore_sigint(self, old) -> None:
        if old is not None:
            signal.signal(signal.SIGINT, old)

    def _record(self, rec, traj, k, state) -> None:
        rec["times"].append(traj.times[k])
        rec["commanded"].append(traj.poses[k])
        rec["achieved"].append(state["pose"])
        rec["joints"].append(state["joints"])
        rec["suction"].append(state["suction"])
        rec["object_poses"].append(state.get("object_pose"))
        rec["object_joints"].append(state.get("object_joints"))

    def _refused(self, traj, info, reason, t_wall) -> ExecutionResult:
        """Refused before any motion: one sample (the present state), nothing sent."""
        rec = dict(times=[], commanded=[], achieved=[], joints=[], suction=[], object_poses=[], object_joints=[])
        q = self._measured_joints()
        qm = q if q is not None else np.full(self.rig.robot.n, np.nan)
        self._record(rec, traj, 0, self._state(qm, 0 if q is not None else -1))
        info["refused"] = True
        info["suction_after"] = self.describe_suction()
        return self._result(rec, info, True, reason, t_wall, evaluate=False)

    def _result(self, rec, info, stopped, reason, t_wall, evaluate=True) -> ExecutionResult:
        success = None
        evaluate_fn = getattr(self.api, "evaluate", None)
        if evaluate and evaluate_fn is not None:
            ev = evaluate_fn()
            info["evaluation"] = ev
            success = bool(ev.get("success", False))
        info["wall_seconds"] = time.perf_counter() - t_wall
        obj = rec["object_poses"]
        has_obj = bool(obj) and obj[0] is not None
        return ExecutionResult(
            times=np.asarray(rec["times"], dtype=float), commanded=np.asarray(rec["commanded"]),
            achieved=np.asarray(rec["achieved"]), frame=self.frame, joints=np.asarray(rec["joints"]),
            suction=np.asarray(rec["suction"], dtype=bool), object_poses=np.asarray(obj) if has_obj else None,
            object_joints=np.asarray(rec["object_joints"]) if has_obj else None, success=success, info=info,
            stopped=stopped, reason=reason)
