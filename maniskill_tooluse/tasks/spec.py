"""What a task is, read from ``configs/tasks/<task>.yaml``: its robot, object, candidate tools, the
spaces of the object's and the tool's configurations, its energy field and its "escaped" region.

Every stage reads the task through :class:`TaskSpec` (the simulator, the labeller, the network, the
planner), so the bounds and constants live in one YAML file. The ``scene`` section, which the simulator,
the reach checks, the VLM's picture and the reports all read, is parsed once here (:class:`SceneSpec`),
and so is the ``goal`` (:mod:`.goals`). Sections that belong to one stage only (``disturbance``,
``planner``) are kept as raw :class:`ConfigNode` s and validated by that stage.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..config import TASK_ENV_VERSION, ConfigNode, available, config_dir, load_yaml
from ..config import canonical_task as config_canonical_task, task_names as config_task_names
from ..geometry.transforms import euler_to_quat, make_pose
from ..robots.description import robot_names
from .fixtures import FIXTURE_KINDS, Fixture, read_fixtures
from .goals import read_goal

POSE_VARIABLES = ("x", "y", "z", "roll", "pitch", "yaw")
#: The dimension of each pose variable: positions are lengths, turns angles.
POSE_DIMENSIONS = {"x": "length", "y": "length", "z": "length", "roll": "angle", "pitch": "angle", "yaw": "angle"}
OBJECT_BASES = ("se2", "se3")


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


# What tasks exist is read from the configs' file names; the one rule for their names lives beside them.
task_names = config_task_names
canonical_task = config_canonical_task
ENV_VERSION = TASK_ENV_VERSION


def pose_from_node(node: ConfigNode) -> np.ndarray:
    """4x4 pose from ``{p: [x, y, z], rpy: [roll, pitch, yaw]}`` (metres, radians; both optional)."""
    p = node.opt("p", [0.0, 0.0, 0.0], "vec", length=3, dim="length")
    rpy = node.opt("rpy", [0.0, 0.0, 0.0], "vec", length=3, dim="angle")
    node.done()
    return make_pose(p, euler_to_quat(*rpy))


@dataclass(frozen=True)
class Variable:
    """One bounded scalar variable (metres or radians)."""

    name: str
    low: float
    high: float


@dataclass(frozen=True)
class ObjectSpace:
    """The object's C-space: ``se2`` (x, y, yaw at a fixed world z; roll = pitch = 0) or ``se3`` (position
    and rotation), times the object's joints.

    Starts are sampled near the tool: the object's root frame is ``work · offset · nominal`` where
    ``work`` is the tool's work frame, ``offset`` a translation (x, y, z) along the work frame's axes
    and a rotation Rz(yaw)·Ry(pitch)·Rx(roll) about them, drawn in ``bounds``, and ``nominal`` the
    object's reference pose there (e.g. scissors hanging blade-down). For
    se2 the world z is fixed to ``z`` and only x, y, yaw vary. ``joint_bounds`` are the C-space's joint
    limits (default: the body's); ``joint_sample`` a narrower [low, high] range (radians, every joint)
    for drawing starts, e.g. a fish lying nearly straight."""

    base: str
    z: float | None
    nominal: np.ndarray
    bounds: tuple[Variable, ...]
    joint_bounds: tuple[tuple[float, float], ...] | None
    joint_sample: tuple[float, float] | None = None


@dataclass(frozen=True)
class ToolSpace:
    """The tool's configuration: a nominal world pose whose listed components are variables."""

    nominal: np.ndarray
    variables: tuple[Variable, ...]

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.variables]

    def pose(self, values: np.ndarray) -> np.ndarray:
        """World poses (B, 4, 4) of the tool frame for variable values (B, k) (absolute, world frame:
        x/y/z replace the nominal position, roll/pitch/yaw the nominal Euler angles)."""
        values = np.atleast_2d(np.asarray(values, dtype=float))
        b = values.shape[0]
        base_p = self.nominal[:3, 3]
        r = self.nominal[:3, :3]
        # nominal Euler angles (extrinsic x-y-z), recovered once
        pitch0 = -np.arcsin(np.clip(r[2, 0], -1, 1))
        roll0 = np.arctan2(r[2, 1], r[2, 2])
        yaw0 = np.arctan2(r[1, 0], r[0, 0])
        comp = {"x": base_p[0], "y": base_p[1], "z": base_p[2], "roll": roll0, "pitch": pitch0, "yaw": yaw0}
        cols = {k: np.full(b, v) for k, v in comp.items()}
        for i, var in enumerate(self.variables):
            cols[var.name] = values[:, i]
        q = euler_to_quat(cols["roll"], cols["pitch"], cols["yaw"])
        return make_pose(np.stack([cols["x"], cols["y"], cols["z"]], axis=1), q)


@dataclass(frozen=True)
class EnergySpec:
    """The object's energy field (SPEC §2): gravity, optionally a planar pulling field
    ``F_p v·(x, y)`` (newtons, unit direction ``v`` in the world x-y plane) and the elastic energy of the
    object's joints (½ k α², k from the object's joints)."""

    gravity: float
    pull_force: float = 0.0
    pull_direction: tuple[float, float] = (1.0, 0.0)
    elastic: bool = False


@dataclass(frozen=True)
class EscapeSpec:
    """"Escaped" region: the object's centre of mass more than ``below`` metres under the tool's lowest
    point, or more than ``beyond`` metres (horizontally) from the tool's work-frame origin.
    ``fixtures``: the scene's fixed bodies (:mod:`.fixtures`) that are obstacles of the escape besides
    the tool: the table, a block, a wall that can hold or block the object."""

    below: float | None
    beyond: float | None
    fixtures: tuple[str, ...] = ()


@dataclass(frozen=True)
class ObjectStart:
    """Where the object starts on the table (``scene.object_start``): its root at (``x``, ``y``) turned by
    ``yaw``, each episode moved by up to ``jitter_xy`` along x and y and ``jitter_yaw`` about z (uniform;
    metres, radians)."""

    x: float
    y: float
    yaw: float = 0.0
    jitter_xy: float = 0.0
    jitter_yaw: float = 0.0


@dataclass(frozen=True, eq=False)
class CupSpec:
    """The free suction cup of direct control (``scene.cup``): its TCP frame's start pose (4x4, z the
    approach direction) and the (6, 2) bounds of its x, y, z, roll, pitch, yaw that the action's [-1, 1]
    maps to."""

    start: np.ndarray
    bounds: np.ndarray


@dataclass(frozen=True, eq=False)
class SceneSpec:
    """The simulator's scene (``scene``), parsed once: the fixtures (:mod:`.fixtures`; ``table`` always),
    the robot's base position, the floor's height, the object's start, the object links' angular damping
    (None: the simulator's default) and, for direct control of a suction cup, the cup. Its arrays are
    read-only: every reader shares them."""

    fixtures: dict[str, Fixture]
    robot_base: np.ndarray
    floor_z: float
    object_start: ObjectStart
    object_angular_damping: float | None = None
    cup: CupSpec | None = None


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _read_scene(node: ConfigNode) -> SceneSpec:
    fixtures = read_fixtures(node)
    for f in fixtures.values():
        f.half_size.setflags(write=False)
        f.pose.setflags(write=False)
    robot_base = _frozen(node.req("robot_base", "vec", length=3, dim="length"))
    floor_z = node.req("floor_z", float, max=-0.05, dim="length")
    damping = node.opt("object_angular_damping", None, float, min=0)
    st = node.node("object_start")
    start = ObjectStart(x=st.req("x", float, dim="length"), y=st.req("y", float, dim="length"),
                        yaw=st.opt("yaw", 0.0, float, dim="angle"),
                        jitter_xy=st.opt("jitter_xy", 0.0, float, min=0, dim="length"),
                        jitter_yaw=st.opt("jitter_yaw", 0.0, float, min=0, dim="angle"))
    st.done()
    cup = None
    cn = node.node("cup", optional=True)
    if cn is not None:
        start_pose = _frozen(pose_from_node(cn.node("start")))
        bounds = cn.node("bounds")
        cup = CupSpec(start_pose, _frozen([bounds.range(k, POSE_DIMENSIONS[k]) for k in POSE_VARIABLES]))
        bounds.done()
        cn.done()
    node.done()
    return SceneSpec(fixtures, robot_base, floor_z, start, damping, cup)


@dataclass
class TaskSpec:
    name: str
    env_id: str
    robot: str
    object: str
    tools: list[str]
    default_tool: str
    sim_freq: float
    control_freq: float
    max_episode_steps: int
    object_space: ObjectSpace
    tool_space: ToolSpace
    energy: EnergySpec
    escape: EscapeSpec
    file: str
    sections: dict[str, ConfigNode] = field(default_factory=dict)
    scene: SceneSpec | None = None
    goal: Any = None   # the parsed goal section (tasks/goals.py: TapeGoal, FishGoal, HangingGoal)

    def section(self, name: str) -> ConfigNode:
        """A stage-owned section (``disturbance``, ``planner``), fresh for reading (the scene and the goal
        are :attr:`scene` and :attr:`goal`, parsed)."""
        if name not in self.sections:
            raise KeyError(f"{self.file}: task has no '{name}' section")
        node = self.sections[name]
        return ConfigNode(node.data, node.file, node.path)

    def check_tool(self, tool: str) -> str:
        if tool not in self.tools:
            raise KeyError(f"unknown tool {tool!r} for {self.name}; allowed: {', '.join(self.tools)}")
        return tool


#: The sections that one stage reads: any other top-level key of a task config is refused.
STAGE_SECTIONS = ("scene", "goal", "disturbance", "planner")


def _variables(node: ConfigNode, allowed) -> tuple[Variable, ...]:
    out = []
    for k in node.keys():
        if k not in allowed:
            raise node.error(k, f"is not a pose variable; allowed: {', '.join(allowed)}")
        lo, hi = node.range(k, POSE_DIMENSIONS[k])
        out.append(Variable(k, lo, hi))
    node.done()
    return tuple(out)


def load_task(name: str) -> TaskSpec:
    """The TaskSpec of a task (any accepted spelling of its name), read from the config folder in use."""
    return _load_task(canonical_task(name), str(config_dir()))


def task_tool_metrics(metrics=("mee", "pcc")):
    """(task, tool, metric) for every tool of every task and each of ``metrics``, in the tasks' order:
    every pair a label dataset or a network can exist for."""
    for task in task_names():
        for tool in load_task(task).tools:
            for metric in metrics:
                yield task, tool, metric


@lru_cache(maxsize=None)
def _load_task(canon: str, _config_dir: str) -> TaskSpec:
    # The config folder is part of the cache key (as for the bodies, geometry/registry.py): a process that
    # points TOOLUSE_CONFIG_DIR elsewhere, as tooluse-add-tool's tests do, never sees another folder's task.
    path = Path(_config_dir) / "tasks" / f"{_snake(canon)}.yaml"
    c = load_yaml(path)
    tools = c.req("tools", "strs")
    known_tools = available("tools")
    for t in tools:
        if t not in known_tools:
            raise c.error("tools", f"tool {t!r} has no configs/tools/{t}.yaml; known: {', '.join(known_tools)}")
    obj = c.req("object", str, choices=available("objects"))
    sim = c.node("sim")
    sim_freq = sim.req("sim_freq", float, min=1, dim="frequency")
    control_freq = sim.req("control_freq", float, min=1, dim="frequency")
    steps = sim.req("max_episode_steps", int, min=1)
    sim.done()

    os_node = c.node("object_space")
    base = os_node.req("base", str, choices=OBJECT_BASES)
    z = os_node.req("z", float, dim="length") if base == "se2" else None
    nom = os_node.node("nominal", optional=True)
    obj_nominal = pose_from_node(nom) if nom is not None else np.eye(4)
    allowed = ("x", "y", "yaw") if base == "se2" else POSE_VARIABLES
    bounds = _variables(os_node.node("bounds"), allowed)
    jb = os_node.opt("joint_bounds", None, Any)
    joint_bounds = None
    if jb is not None:
        if not isinstance(jb, list):
            raise os_node.error("joint_bounds", "expected a list of [low, high] pairs")
        sub = ConfigNode({f"j{i}": v for i, v in enumerate(jb)}, path, os_node.key("joint_bounds"))
        joint_bounds = tuple(sub.range(f"j{i}", "angle") for i in range(len(jb)))
    joint_sample = os_node.range("joint_sample", "angle") if "joint_sample" in os_node else None
    os_node.opt("joint_sample", None, Any)
    os_node.done()

    ts = c.node("tool_space")
    nominal = pose_from_node(ts.node("pose"))
    tvars = _variables(ts.node("variables"), POSE_VARIABLES) if "variables" in ts else ()
    ts.opt("variables", None, Any)
    ts.done()

    en = c.node("energy")
    gravity = en.req("gravity", float, min=0, dim="acceleration")
    pull = en.node("pull", optional=True)
    pf, pdir = 0.0, (1.0, 0.0)
    if pull is not None:
        pf = pull.req("force", float, min=0, dim="force")
        d = np.array(pull.req("direction", "vec", length=2))
        if np.linalg.norm(d) < 1e-9:
            raise pull.error("direction", "must be a non-zero 2-vector")
        pdir = tuple(d / np.linalg.norm(d))
        pull.done()
    elastic = en.opt("elastic", False, bool)
    en.done()

    es = c.node("escape")
    below = es.opt("below", None, float, min=0, dim="length")
    beyond = es.opt("beyond", None, float, min=0, dim="length")
    if below is None and beyond is None:
        raise es.error("", "needs 'below' or 'beyond'")
    fixtures = tuple(es.opt("fixtures", [], "strs", choices=FIXTURE_KINDS))
    scene_keys = c.data.get("scene") if isinstance(c.data.get("scene"), dict) else {}
    for f in fixtures:
        if f not in scene_keys:
            raise es.error("fixtures", f"names {f!r}, which the scene section does not define; "
                                       f"its fixtures: {', '.join(k for k in FIXTURE_KINDS if k in scene_keys) or 'none'}")
    if len(set(fixtures)) != len(fixtures):
        raise es.error("fixtures", f"lists a fixture twice: {list(fixtures)}")
    es.done()

    sections = {}
    for s in STAGE_SECTIONS:
        node = c.node(s, optional=True)
        if node is not None and s not in ("scene", "goal"):
            sections[s] = node
    scene_node = c.node("scene", optional=True)
    scene = _read_scene(scene_node) if scene_node is not None else None
    goal_node = c.node("goal", optional=True)
    goal = read_goal(canon, goal_node) if goal_node is not None else None
    spec = TaskSpec(
        name=c.req("name", str, choices=[canon]),
        env_id=c.req("env_id", str),
        robot=c.req("robot", str, choices=robot_names()),
        object=obj,
        tools=tools,
        default_tool=c.req("default_tool", str, choices=tools),
        sim_freq=sim_freq,
        control_freq=control_freq,
        max_episode_steps=steps,
        object_space=ObjectSpace(base, z, obj_nominal, bounds, joint_bounds, joint_sample),
        tool_space=ToolSpace(nominal, tvars),
        energy=EnergySpec(gravity, pf, pdir, elastic),
        escape=EscapeSpec(below, beyond, fixtures),
        file=str(path),
        sections=sections,
        scene=scene,
        goal=goal,
    )
    c.done()
    return spec


load_task.cache_clear = _load_task.cache_clear   # forget every folder's tasks (after a config changed)
