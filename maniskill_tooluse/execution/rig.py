"""A rig file, ``hardware/<rig>.yaml``: what belongs to one physical xArm installation, validated into a
typed :class:`Rig` once when loaded.

The robot itself (joints, URDF limits, TCP frame, kinematics) is its description
(``configs/robots/<uid>.yaml``, :mod:`maniskill_tooluse.robots`); the rig adds the controller's address,
where the robot's base stands in the task's world frame, the TCP offset and payload as mounted, the
suction hardware, and the safety envelope: the workspace box (world frame), the table height, joint
ranges inside the URDF's, speed, acceleration and per-period step caps, collision sensitivity, and the
control mode and period. Every quantity must carry its unit (``150 mm/s``, ``60 deg/s``); a bare number,
a unit of the wrong kind, a value outside its range or an unknown key is refused with the file and the
key. Values are then SI (metres, radians, seconds, kilograms).

The rig is checked against the robot description when it is loaded: TCP offset equal to the
description's, joint ranges inside the URDF's, speed caps under the URDF's, the workspace box above the
table. ``sim_fake`` rigs (``hardware/sim_rig.yaml``) run the backend against the simulator instead of a
controller (:mod:`.xarm_fake`).

The optional ``camera`` section describes the in-hand camera (:class:`CameraMount`): its device, where it
sits on the flange roughly (the hand-eye calibration measures it: ``calibration/<rig>/hand_eye.yaml``),
the TCP pose from which the object on the table is looked at, and where the ChArUco board lies for the
calibration capture. With a ``sim_fake`` controller the synthetic camera
(``configs/perception/synthetic_camera.yaml``) stands in for the device, as the simulator stands in for
the arm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import DIMENSIONS, REPO_ROOT, ConfigError, ConfigNode, UNITS, load_yaml
from ..geometry.transforms import euler_to_quat, invert, make_pose
from ..robots.description import RobotDescription, load_robot

CONTROLLER_KINDS = ("xarm", "sim_fake")
CAMERA_KINDS = ("realsense", "folder")
"""The in-hand camera's device: an Intel RealSense (``pyrealsense2``), or a folder of images replayed."""
CONTROL_MODES = {"servo_joint": 1}
"""Control mode name -> the SDK's ``set_mode`` value (1: servo motion, ``set_servo_angle_j`` per period)."""
SUCTION_HARDWARE = (1, 2)
"""The SDK's ``hardware_version`` of the vacuum gripper: 1 plug-in connection, 2 contact connection."""


def hardware_dir() -> Path:
    return REPO_ROOT / "hardware"


def rig_names() -> list[str]:
    return sorted(p.stem for p in hardware_dir().glob("*.yaml"))


def rig_path(rig: str) -> Path:
    """``rig`` as a path to a YAML file, or a name in ``hardware/``; KeyError listing the rigs otherwise."""
    p = Path(rig)
    if p.suffix in (".yaml", ".yml"):
        if not p.is_file():
            raise ConfigError(p, "", f"file not found (rigs in hardware/: {', '.join(rig_names()) or 'none'})")
        return p
    q = hardware_dir() / f"{rig}.yaml"
    if q.is_file():
        return q
    raise KeyError(f"unknown rig {rig!r}; allowed: {', '.join(rig_names()) or '(none)'} (or a path to a .yaml file)")


def _quantity(node: ConfigNode, key: str, dim: str, *, minimum=None, maximum=None, default=None, strict_min=False):
    """A quantity of dimension ``dim`` that must be written with a unit, in SI."""
    node._read.add(key)
    if key not in node.data or node.data[key] is None:
        if default is not None:
            return default
        raise node.error(key, "is missing")
    v = node.data[key]
    return _convert(node, key, v, dim, minimum, maximum, strict_min)


def _convert(node, key, v, dim, minimum=None, maximum=None, strict_min=False):
    allowed = DIMENSIONS[dim]
    if isinstance(v, bool) or not isinstance(v, (str, int, float)):
        raise node.error(key, f"expected a {dim.replace('_', ' ')} with a unit ({', '.join(allowed)}), got {v!r}")
    if not isinstance(v, str) or len(v.split()) != 2:
        raise node.error(key, f"{v!r} has no unit; write it as '<number> <unit>' with one of {', '.join(allowed)}")
    num, unit = v.split()
    if unit not in allowed:
        raise node.error(key, f"unit {unit!r} is not a {dim.replace('_', ' ')}; allowed: {', '.join(allowed)}")
    try:
        x = float(num) * UNITS[unit]
    except ValueError:
        raise node.error(key, f"{num!r} is not a number") from None
    if not math.isfinite(x):
        raise node.error(key, f"{v!r} is not finite")
    if minimum is not None and (x < minimum or (strict_min and x <= minimum)):
        raise node.error(key, f"{v} must be {'above' if strict_min else 'at least'} {minimum:g} (SI)")
    if maximum is not None and x > maximum:
        raise node.error(key, f"{v} must be at most {maximum:g} (SI)")
    return x


def _quantities(node: ConfigNode, key: str, dim: str, length: int) -> list[float]:
    node._read.add(key)
    if key not in node.data:
        raise node.error(key, "is missing")
    v = node.data[key]
    if not isinstance(v, (list, tuple)) or len(v) != length:
        raise node.error(key, f"expected a list of {length} {dim.replace('_', ' ')}s with units, got {v!r}")
    return [_convert(node, f"{key}[{i}]", x, dim) for i, x in enumerate(v)]


def _pose(node: ConfigNode) -> np.ndarray:
    p = _quantities(node, "p", "length", 3)
    rpy = _quantities(node, "rpy", "angle", 3) if "rpy" in node else [0.0, 0.0, 0.0]
    node.done()
    return make_pose(p, euler_to_quat(*rpy))


@dataclass(frozen=True, eq=False)
class Limits:
    """Software caps on every control sample (SI): TCP speed m/s, joint speed rad/s (every joint), TCP
    acceleration m/s², joint acceleration rad/s², and the largest joint (rad) and TCP (m) step between
    consecutive samples."""

    tcp_speed: float
    joint_speed: float
    tcp_acc: float
    joint_acc: float
    joint_step: float
    tcp_step: float


@dataclass(frozen=True, eq=False)
class CameraMount:
    """The rig's in-hand camera (the ``camera`` section). Poses 4x4, metres."""

    kind: str
    """:data:`CAMERA_KINDS`."""
    serial: str
    """The RealSense's serial number, or ``any`` (the first one found)."""
    folder: str
    """kind ``folder``: the images replayed (one per ``read``)."""
    width: int
    height: int
    fps: float
    mount: np.ndarray
    """Flange -> camera (OpenCV optical frame: z along the view, x right, y down in the image) as drawn;
    the calibration's starting point and the capture's planning model, not the measured value."""
    look: np.ndarray
    """World TCP pose from which the object lying on the table is looked at (``--pose-source camera``)."""
    board: np.ndarray
    """World pose of the ChArUco board lying on the table for the capture (roughly: the capture plans
    its views around it; the calibration does not need it)."""
    keep_out: np.ndarray
    """(K, 3, 2) world boxes the capture's and the look's joint moves keep the wrist, the camera and the
    TCP out of (the hooks on the wall): the envelope's box is the TCP's only."""


@dataclass(frozen=True, eq=False)
class Rig:
    """A rig (see the module docstring). Poses 4x4; lengths m, angles rad, times s."""

    name: str
    file: str
    robot: RobotDescription
    task: str
    controller_kind: str
    address: str
    connect_timeout: float
    base_in_world: np.ndarray
    """The robot's base (its root link) in the task's world frame."""
    tcp_offset: np.ndarray
    """Flange -> TCP as mounted (equal to the description's)."""
    payload_mass: float
    payload_cog: np.ndarray
    """(3,) m, in the flange frame."""
    suction_hardware: int
    suction_timeout: float
    workspace: np.ndarray
    """(3, 2) world-frame box [[x_min, x_max], [y_min, y_max], [z_min, z_max]] the TCP must stay in."""
    workspace_margin: float
    table_height: float
    joint_ranges: np.ndarray
    """(n, 2) rad, inside the URDF's limits."""
    limits: Limits
    collision_sensitivity: int
    self_collision_detection: bool
    control_mode: str
    period: float
    start_tolerance: float
    """rad: the trajectory's first joints may differ this much from the measured ones (else an approach)."""
    approach_speed: float
    """Fraction of ``limits.joint_speed`` of the approach move."""
    tracking_joint: float
    tracking_position: float
    """rad, m: the measured joints / TCP may lag the commanded ones by this much before a stop."""
    camera: CameraMount | None = None
    """The in-hand camera (None: the rig has none; ``--pose-source camera`` is refused)."""

    @property
    def mode(self) -> int:
        """The SDK's ``set_mode`` value."""
        return CONTROL_MODES[self.control_mode]

    @property
    def is_fake(self) -> bool:
        return self.controller_kind != "xarm"

    def shrunk_box(self) -> np.ndarray:
        """The workspace box less the margin on every side (world frame, m)."""
        m = self.workspace_margin
        return self.workspace + np.array([m, -m])

    def controller_boundary(self) -> list[int]:
        """The controller's reduced-mode TCP boundary ``[x_max, x_min, y_max, y_min, z_max, z_min]`` (mm,
        integers, robot base frame): the box in the base frame that holds the world-frame workspace box
        (its 8 corners transformed), rounded outward. The software envelope checks the world box itself;
        the controller's is the backstop."""
        lo, hi = self.workspace[:, 0], self.workspace[:, 1]
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        inv = invert(self.base_in_world)
        c = corners @ inv[:3, :3].T + inv[:3, 3]
        mn, mx = np.floor(np.round(c.min(axis=0) * 1e3, 6)), np.ceil(np.round(c.max(axis=0) * 1e3, 6))
        return [int(mx[0]), int(mn[0]), int(mx[1]), int(mn[1]), int(mx[2]), int(mn[2])]

    def controller_joint_ranges(self) -> list[float]:
        """``[j1_min, j1_max, …, j7_min, j7_max]`` (rad) for ``set_reduced_joint_range``."""
        return [float(x) for x in self.joint_ranges.reshape(-1)]


def load_rig(rig: str) -> Rig:
    """Load and validate ``hardware/<rig>.yaml`` (or a path); ConfigError naming the file and the key."""
    path = rig_path(rig)
    c = load_yaml(path)
    robot_name = c.req("robot", str)
    try:
        robot = load_robot(robot_name)
    except KeyError as e:
        raise c.error("robot", str(e.args[0])) from None
    if not robot.has_suction:
        raise c.error("robot", f"{robot_name!r} has no suction cup; the xArm backend drives a suction robot")
    task = c.req("task", str)
    from ..tasks.spec import load_task

    try:
        spec = load_task(task)
    except KeyError as e:
        raise c.error("task", str(e.args[0])) from None
    if spec.robot != robot.uid:
        raise c.error("task", f"{spec.name} is done by the {spec.robot}, this rig is a {robot.uid}")
    task = spec.name
    ctl = c.node("controller")
    kind = ctl.req("kind", str, choices=CONTROLLER_KINDS)
    address = ctl.req("address", str)
    timeout = _quantity(ctl, "connect_timeout", "time", minimum=0.1, maximum=60.0)
    ctl.done()
    base = _pose(c.node("base_in_world"))
    tcp = c.node("tcp")
    tcp_offset = _pose(tcp.node("offset"))
    if np.abs(tcp_offset - robot.tcp_offset).max() > 1e-4:
        raise tcp.error("offset", f"flange -> TCP {np.round(tcp_offset[:3, 3] * 1e3, 2).tolist()} mm differs from the "
                                  f"robot description's {np.round(robot.tcp_offset[:3, 3] * 1e3, 2).tolist()} mm "
                                  f"({robot.file}: tcp.offset); the simulator and the rig would disagree about the TCP")
    pay = tcp.node("payload")
    mass = _quantity(pay, "mass", "mass", minimum=0.0, maximum=3.5)
    cog = np.array(_quantities(pay, "center_of_gravity", "length", 3))
    pay.done()
    tcp.done()
    suc = c.node("suction")
    hw = suc.req("hardware_version", int, choices=SUCTION_HARDWARE)
    suction_timeout = _quantity(suc, "timeout", "time", minimum=0.1, maximum=30.0)
    suc.done()
    ws = c.node("workspace")
    box = []
    for axis in "xyz":
        lo, hi = _quantities(ws, axis, "length", 2)
        if not lo < hi:
            raise ws.error(axis, f"[{lo}, {hi}] m: the lower bound must be below the upper one")
        box.append([lo, hi])
    box = np.array(box)
    margin = _quantity(ws, "margin", "length", minimum=0.0)
    ws.done()
    if np.any(box[:, 1] - box[:, 0] <= 2 * margin):
        raise c.error("workspace.margin", f"{margin} m leaves no room in the workspace box")
    table = _quantity(c, "table_height", "length")
    if box[2, 0] < table:
        raise c.error("workspace.z", f"the box reaches {box[2, 0]:.3f} m, below the table at {table:.3f} m "
                                     "(table_height): the TCP would be allowed into the table")
    jr = c.node("joint_ranges")
    urdf = robot.joint_limits()
    ranges = []
    for j, name in enumerate(robot.arm_joints):
        lo, hi = _quantities(jr, name, "angle", 2)
        if not lo < hi:
            raise jr.error(name, f"[{lo}, {hi}] rad: the lower bound must be below the upper one")
        if lo < urdf[j, 0] - 1e-9 or hi > urdf[j, 1] + 1e-9:
            raise jr.error(name, f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg is not inside the URDF's "
                                 f"[{math.degrees(urdf[j, 0]):.1f}, {math.degrees(urdf[j, 1]):.1f}] deg")
        ranges.append([lo, hi])
    jr.done()
    lim = c.node("limits")
    vmax = float(robot.velocity_limits().min())
    limits = Limits(
        tcp_speed=_quantity(lim, "tcp_speed", "speed", minimum=0.0, maximum=1.0, strict_min=True),
        joint_speed=_quantity(lim, "joint_speed", "angular_speed", minimum=0.0, maximum=vmax, strict_min=True),
        tcp_acc=_quantity(lim, "tcp_acc", "acceleration", minimum=0.0, strict_min=True),
        joint_acc=_quantity(lim, "joint_acc", "angular_acceleration", minimum=0.0, strict_min=True),
        joint_step=_quantity(lim, "joint_step", "angle", minimum=0.0, strict_min=True),
        tcp_step=_quantity(lim, "tcp_step", "length", minimum=0.0, strict_min=True),
    )
    lim.done()
    sens = c.req("collision_sensitivity", int, min=1, max=5)
    selfcol = c.req("self_collision_detection", bool)
    if not selfcol:
        raise c.error("self_collision_detection", "must be true: the backend never runs without it")
    ctrl = c.node("control")
    mode = ctrl.req("mode", str, choices=tuple(CONTROL_MODES))
    period = _quantity(ctrl, "period", "time", minimum=1e-3, maximum=0.1)
    ctrl.done()
    if limits.joint_step < limits.joint_speed * period * (1 - 1e-9):
        raise c.error("limits.joint_step", f"{math.degrees(limits.joint_step):.3g} deg is below joint_speed × period "
                                           f"({math.degrees(limits.joint_speed * period):.3g} deg): no path at the "
                                           "speed cap could keep it")
    if limits.tcp_step < limits.tcp_speed * period * (1 - 1e-9):
        raise c.error("limits.tcp_step", f"{limits.tcp_step * 1e3:.3g} mm is below tcp_speed × period "
                                         f"({limits.tcp_speed * period * 1e3:.3g} mm)")
    tol = c.node("tolerances")
    start = _quantity(tol, "start", "angle", minimum=0.0, strict_min=True)
    approach = tol.req("approach_speed", float, min=0.01, max=1.0)
    tr = tol.node("tracking")
    tj = _quantity(tr, "joint", "angle", minimum=0.0, strict_min=True)
    tp = _quantity(tr, "position", "length", minimum=0.0, strict_min=True)
    tr.done()
    tol.done()
    camera = _camera(c.node("camera", optional=True))
    c.done()
    return Rig(name=path.stem, file=str(path), robot=robot, task=task, controller_kind=kind, address=address,
               connect_timeout=timeout, base_in_world=base, tcp_offset=tcp_offset, payload_mass=mass,
               payload_cog=cog, suction_hardware=hw, suction_timeout=suction_timeout, workspace=box,
               workspace_margin=margin, table_height=table, joint_ranges=np.array(ranges), limits=limits,
               collision_sensitivity=sens, self_collision_detection=selfcol, control_mode=mode, period=period,
               start_tolerance=start, approach_speed=approach, tracking_joint=tj, tracking_position=tp,
               camera=camera)


def _camera(node: ConfigNode | None) -> CameraMount | None:
    if node is None:
        return None
    kind = node.req("kind", str, choices=CAMERA_KINDS)
    serial = str(node.opt("serial", "any", Any))
    folder = node.opt("folder", "", str)
    if kind == "folder" and not folder:
        raise node.error("folder", "is missing (kind folder replays the images of this folder)")
    width = node.req("width", int, min=16, max=8192)
    height = node.req("height", int, min=16, max=8192)
    fps = _quantity(node, "fps", "frequency", minimum=0.1, maximum=1000.0)
    mount = _pose(node.node("mount"))
    look = _pose(node.node("look"))
    board = _pose(node.node("board"))
    boxes = []
    for k, b in enumerate(node.nodes("keep_out") if "keep_out" in node else []):
        box = [_quantities(b, axis, "length", 2) for axis in "xyz"]
        b.done()
        if any(lo >= hi for lo, hi in box):
            raise node.error(f"keep_out[{k}]", "each range must have its lower bound below the upper one")
        boxes.append(box)
    node.done()
    if look[2, 2] > -0.5:
        raise node.error("look", "the TCP must point down at the table (its z axis within 60 deg of the world's -z)")
    return CameraMount(kind=kind, serial=serial, folder=folder, width=width, height=height, fps=fps, mount=mount,
                       look=look, board=board, keep_out=np.array(boxes, dtype=float).reshape(-1, 3, 2))
