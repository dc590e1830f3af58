"""One description per robot, read from ``configs/robots/<uid>.yaml`` into a typed, validated
:class:`RobotDescription`: its URDF, arm joints (and, from the URDF, their position and speed limits),
flange, TCP (suction) frame and offset, IK link, home pose, IK seeds and tolerances, and the
simulator's joint drives.

The simulator's agent (``tasks/agents``), the reach checks (``tasks/reach.py``), the planner's arm paths
(``planning/arm_path.py``) and the xArm hardware backend (``execution/xarm.py``) all read the robot from
here, so the rig and the simulator cannot disagree about it. A rig file (``hardware/<rig>.yaml``) adds
only what belongs to one physical installation (address, base placement, envelope), and is checked
against this description when it is loaded.

Units: metres, radians, seconds (the YAML may write ``5 cm``, ``30 deg``).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..config import ConfigNode, available, load_named
from ..geometry.transforms import euler_to_quat, make_pose


def _pose(node: ConfigNode) -> np.ndarray:
    p = node.opt("p", [0.0, 0.0, 0.0], "vec", length=3, dim="length")
    rpy = node.opt("rpy", [0.0, 0.0, 0.0], "vec", length=3, dim="angle")
    node.done()
    return make_pose(p, euler_to_quat(*rpy))


@dataclass(frozen=True, eq=False)
class Suction:
    """A suction cup on the flange: a cylinder of ``cup_radius`` × ``cup_length`` (m) along the flange's
    z axis; ``grab_distance`` (m): how close the simulated cup must come to a body to grab it."""

    cup_radius: float
    cup_length: float
    grab_distance: float


@dataclass(frozen=True, eq=False)
class SimDrive:
    """The simulator's PD joint drives (ManiSkill ``pd_joint_pos``): stiffness N·m/rad, damping
    N·m·s/rad, force limit N·m."""

    stiffness: float
    damping: float
    force_limit: float
    disable_self_collisions: bool


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """A robot (see the module docstring). Poses 4x4; ``tcp_offset`` is the TCP in the flange frame."""

    uid: str
    urdf_source: str
    """``mani_skill:<path under ManiSkill's assets>`` or ``agent`` (the registered agent's URDF)."""
    flange: str | None
    arm_joints: tuple[str, ...]
    tcp_link: str
    tcp_offset: np.ndarray | None
    ik_link: str
    home: np.ndarray | None
    """Arm joint angles (rad) of the home pose, or None: the ManiSkill agent's ``rest`` keyframe."""
    ik_seeds: np.ndarray
    reach_tolerance: tuple[float, float]
    """(m, rad): an IK solution farther than this from its target is unreachable (execution)."""
    plan_reach_tolerance: tuple[float, float]
    """(m, rad): the planner's reach constraint, stricter than ``reach_tolerance`` (a margin)."""
    suction: Suction | None = None
    gripper_open: float | None = None
    """The gripper action that keeps the fingers open (robots with a parallel gripper)."""
    sim: SimDrive | None = None
    file: str = ""
    _limits: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n(self) -> int:
        return len(self.arm_joints)

    @property
    def has_suction(self) -> bool:
        return self.suction is not None

    # --- what the URDF says ------------------------------------------------------------------
    def urdf_path(self) -> str:
        """The URDF the simulator, the reach checks and the rig's kinematics load (a derived one with
        the suction cup for suction robots)."""
        if self.has_suction:
            from .urdf import suction_urdf

            return suction_urdf(self)
        return str(self.source_urdf())

    def source_urdf(self) -> Path:
        if self.urdf_source == "agent":
            from mani_skill.agents.registration import REGISTERED_AGENTS

            import mani_skill.agents.robots  # noqa: F401  (registers ManiSkill's robots)

            return Path(REGISTERED_AGENTS[self.uid].agent_cls.urdf_path)
        from mani_skill import PACKAGE_ASSET_DIR

        return Path(PACKAGE_ASSET_DIR) / self.urdf_source.split(":", 1)[1]

    def joint_limits(self) -> np.ndarray:
        """(n, 2) lower/upper position limits (rad) of the arm joints, from the URDF."""
        return self._urdf_limits()["position"].copy()

    def velocity_limits(self) -> np.ndarray:
        """(n,) joint speed limits (rad/s) from the URDF's ``<limit velocity=…>`` (inf where none)."""
        return self._urdf_limits()["velocity"].copy()

    def _urdf_limits(self) -> dict:
        if not self._limits:
            root = ET.parse(self.source_urdf()).getroot()
            joints = {j.get("name"): j for j in root.iter("joint")}
            pos, vel = [], []
            for name in self.arm_joints:
                lim = joints[name].find("limit")
                pos.append([float(lim.get("lower")), float(lim.get("upper"))])
                vel.append(float(lim.get("velocity", "inf")))
            self._limits["position"] = np.array(pos)
            self._limits["velocity"] = np.array(vel)
        return self._limits

    def home_qpos(self) -> np.ndarray:
        """Full qpos (every active joint of the URDF, the agent's order) of the home pose."""
        if self.home is not None:
            return self.home.copy()
        from mani_skill.agents.registration import REGISTERED_AGENTS

        import mani_skill.agents.robots  # noqa: F401

        return np.asarray(REGISTERED_AGENTS[self.uid].agent_cls.keyframes["rest"].qpos, dtype=float)


def robot_names() -> list[str]:
    return available("robots")


@lru_cache(maxsize=None)
def load_robot(uid: str) -> RobotDescription:
    """The description ``configs/robots/<uid>.yaml`` (ConfigError naming the file and key if invalid;
    KeyError listing the known robots if there is none)."""
    c = load_named("robots", uid)
    c.req("uid", str, choices=[uid])
    urdf = c.node("urdf")
    source = urdf.req("source", str)
    if source != "agent" and not source.startswith("mani_skill:"):
        raise urdf.error("source", f"{source!r} is neither 'agent' nor 'mani_skill:<path>'")
    flange = urdf.opt("flange", None, str)
    urdf.done()
    arm = tuple(c.req("arm_joints", "strs"))
    if not arm:
        raise c.error("arm_joints", "needs at least one joint")
    suction = None
    s = c.node("suction", optional=True)
    if s is not None:
        suction = Suction(s.req("cup_radius", float, min=1e-3, dim="length"),
                          s.req("cup_length", float, min=1e-3, dim="length"),
                          s.req("grab_distance", float, min=0, dim="length"))
        s.done()
    g = c.node("gripper", optional=True)
    gripper_open = None
    if g is not None:
        gripper_open = g.req("open", float)
        g.done()
    if (suction is None) == (gripper_open is None):
        raise c.error("suction", "a robot has either a suction cup ('suction') or a gripper ('gripper')")
    tcp = c.node("tcp")
    tcp_link = tcp.req("link", str)
    off = tcp.node("offset", optional=True)
    tcp_offset = None if off is None else _pose(off)
    tcp.done()
    if suction is not None:
        if tcp_offset is None:
            raise c.error("tcp.offset", "is missing (a suction TCP sits at the cup's lip)")
        expect = make_pose((0.0, 0.0, suction.cup_length))
        if np.abs(tcp_offset - expect).max() > 1e-9:
            raise c.error("tcp.offset", f"must be the cup's lip: p [0, 0, {suction.cup_length} m], rpy 0 "
                                        "(suction.cup_length)")
    ik_link = c.req("ik_link", str)
    raw_home = c.data.get("home")
    if raw_home == "agent_keyframe":
        c.req("home", str)
        home = None
    else:
        home = np.array(c.req("home", "vec", length=len(arm), dim="angle"), dtype=float)
    seeds = c.data.get("ik_seeds", [])
    c._read.add("ik_seeds")
    if not isinstance(seeds, list):
        raise c.error("ik_seeds", "expected a list of joint vectors")
    ik_seeds = []
    for i, sd in enumerate(seeds):
        node = ConfigNode({"seed": sd}, c.file, c.key(f"ik_seeds[{i}]"))
        ik_seeds.append(node.req("seed", "vec", length=len(arm), dim="angle"))
    tol = c.node("tolerances")
    tols = {}
    for k in ("reach", "plan_reach"):
        t = tol.node(k)
        tols[k] = (t.req("position", float, min=1e-6, dim="length"), t.req("orientation", float, min=1e-6, dim="angle"))
        t.done()
    tol.done()
    sim = None
    sn = c.node("sim", optional=True)
    if sn is not None:
        sim = SimDrive(sn.req("stiffness", float, min=0), sn.req("damping", float, min=0),
                       sn.req("force_limit", float, min=0), sn.opt("disable_self_collisions", False, bool))
        sn.done()
    c.done()
    desc = RobotDescription(
        uid=uid, urdf_source=source, flange=flange, arm_joints=arm, tcp_link=tcp_link, tcp_offset=tcp_offset,
        ik_link=ik_link, home=home, ik_seeds=np.array(ik_seeds, dtype=float).reshape(-1, len(arm)),
        reach_tolerance=tols["reach"], plan_reach_tolerance=tols["plan_reach"], suction=suction,
        gripper_open=gripper_open, sim=sim, file=c.file)
    return desc
