"""The VLM's image of a task, drawn from the shared geometry (there is no render device here).

The paper's image "includes geometry, size, and pose information of three candidate tools, the target
object, and the robot arm". Ours is one PNG: a column per candidate tool, each showing the same scene
with that tool at the task's nominal tool pose (the simulator holds one tool at a time), and four rows:
the scene from above and from the side, then a close-up of tool and object from above and from the side.
Everything is drawn from the convex pieces the simulator and the labeller use (:mod:`geometry.pieces`),
the fixtures of :mod:`tasks.fixtures`, the object's start from the task's ``scene.object_start`` (no
jitter), and the robot's arm as a line through its joint origins at its rest keyframe (from the same
kinematic chain as the reach checks, :mod:`tasks.reach`), with the bound of its hand's reach.

Frames and units: world frame (table top at z = 0), metres. Top views look down -z (x right, y up);
side views look along +y (x right, z up), nearer bodies drawn over farther ones.
"""
from __future__ import annotations

import io
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ...geometry.pieces import Body
from ...geometry.transforms import make_pose
from ...tasks.fixtures import Fixture, scene_fixtures
from ...tasks.spec import TaskSpec, load_task
from .config import VLMConfig

COLORS = {"tool": "#1f77b4", "object": "#ff7f0e", "robot": "#3a3a3a", "table": "#e8dfcc", "fixture": "#9a9a9a",
          "goal": "#2ca02c", "reach": "#7f7f7f", "grasp": "#d62728"}
REST_GAP = 5e-4
"""Height (m) of the object's lowest point above the table at its drawn start (as the simulator's reset)."""


@dataclass(frozen=True)
class ToolFacts:
    """One candidate as the prompt states it: size of its bounding box in its own frame (m), mass (kg),
    and where the robot holds it in the drawn pose (world, m; None for tools fixed in the scene)."""

    name: str
    size: np.ndarray
    mass: float
    grasp: np.ndarray | None


@dataclass
class Scene:
    """A task's scene at its start: the object, the candidate tools at the nominal tool pose, the
    fixtures, the robot (see the module docstring)."""

    spec: TaskSpec
    object_body: Body
    object_pose: np.ndarray
    tools: dict[str, Body]
    tool_pose: np.ndarray
    fixtures: dict[str, Fixture]
    robot_base: np.ndarray
    goal: dict = field(default_factory=dict)

    @property
    def holds_tool(self) -> bool:
        """The robot holds the tool (the tool moves); hooks are fixed on the wall."""
        return bool(self.spec.tool_space.variables)

    def grasp_point(self, tool: str) -> np.ndarray | None:
        if not self.holds_tool:
            return None
        grasp = np.asarray(self.tools[tool].info.get("frames", {}).get("grasp", np.eye(4)), float)
        return (self.tool_pose @ grasp)[:3, 3]

    def work_point(self, tool: str) -> np.ndarray:
        work = np.asarray(self.tools[tool].info.get("frames", {}).get("work", np.eye(4)), float)
        return (self.tool_pose @ work)[:3, 3]

    def tool_facts(self, tool: str) -> ToolFacts:
        v, _ = self.tools[tool].mesh()
        return ToolFacts(tool, v.max(axis=0) - v.min(axis=0), self.tools[tool].mass, self.grasp_point(tool))

    def object_size(self) -> np.ndarray:
        v, _ = self.object_body.mesh()
        return v.max(axis=0) - v.min(axis=0)

    @cached_property
    def arm(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(joint origins (n+2, 3) world at the rest keyframe, reach-sphere centre (3,) world, radius m)."""
        import warnings

        with warnings.catch_warnings():
            # SAPIEN's import notes its own Vulkan fallback; nothing is rendered here, and the command's
            # stderr is kept for its one error line
            warnings.filterwarnings("ignore", message="Failed to find system libvulkan")
            from ...robots.kinematics import arm_kinematics

            kin = arm_kinematics(self.spec.robot)
        t = kin.chain_first.copy()
        pts = [np.zeros(3), t[:3, 3].copy()]
        for k, q in enumerate(kin.rest):
            c, s = np.cos(q), np.sin(q)
            rx = np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], float)
            t = t @ rx @ kin.chain_steps[k]
            pts.append(t[:3, 3].copy())
        return np.array(pts) + self.robot_base, np.asarray(kin.center, float) + self.robot_base, float(kin.radius)


def _rest_height(body: Body, gap: float = REST_GAP) -> float:
    """Root height (m) at which ``body`` (upright, joints at 0) has its lowest point ``gap`` above z = 0."""
    poses = body.fk(np.eye(4))[0]
    low = min(float((poses[i][:3, :3] @ p.core_points.T + poses[i][:3, 3:4])[2].min() - p.core_radius)
              for i, p in body.pieces)
    return gap - low


def load_scene(task: str | TaskSpec) -> Scene:
    """The scene of ``task`` (a name or a :class:`TaskSpec`) as the simulator resets it, without jitter."""
    from ...geometry.registry import load_object, load_tool

    spec = task if isinstance(task, TaskSpec) else load_task(task)
    obj = load_object(spec.object)
    start = spec.scene.object_start
    x, y, yaw = start.x, start.y, start.yaw
    z = spec.object_space.z if spec.object_space.base == "se2" else _rest_height(obj)
    pose = make_pose((x, y, z), (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)))
    goal = spec.goal
    g = {}
    if hasattr(goal, "x_max") and hasattr(goal, "y_max"):
        g["region"] = (goal.x_max, goal.y_max)
    if hasattr(goal, "target_com"):
        g["target"] = np.array(goal.target_com)
    return Scene(spec=spec, object_body=obj, object_pose=pose, tools={t: load_tool(t) for t in spec.tools},
                 tool_pose=spec.tool_space.nominal.copy(), fixtures=scene_fixtures(spec),
                 robot_base=np.array(spec.scene.robot_base), goal=g)


# --- drawing ----------------------------------------------------------------------------------------
def _piece_polygons(body: Body, link_poses: np.ndarray, axes: tuple[int, int], depth_axis: int, sign: float):
    """(depth, polygon (k, 2)) per piece projected on ``axes``; larger depth is nearer the viewer."""
    from scipy.spatial import ConvexHull, QhullError

    out = []
    for li, piece in body.pieces:
        v, _ = piece.mesh
        w = link_poses[li][:3, :3] @ v.T + link_poses[li][:3, 3:4]
        p2 = w[list(axes)].T
        try:
            poly = p2[ConvexHull(p2, qhull_options="QJ").vertices]
        except QhullError:
            poly = p2
        out.append((sign * float(w[depth_axis].mean()), poly))
    return out


def _nice_length(span: float) -> float:
    """The shortest round scale-bar length (m) of at least a sixth of ``span`` (the panel's width)."""
    for cm in (1, 2, 5, 10, 20, 25, 50, 100):
        if cm / 100 >= span / 6:
            return cm / 100
    return 1.0


def _scale_bar(ax, span: float, where: str) -> None:
    from matplotlib.font_manager import FontProperties
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    length = _nice_length(span)
    label = f"{length * 100:g} cm" if length < 1 else f"{length:g} m"
    ax.add_artist(AnchoredSizeBar(ax.transData, length, label, where, pad=0.4, sep=3, frameon=True,
                                  size_vertical=span / 150, fontproperties=FontProperties(size=8)))


def _emptiest_corner(points: np.ndarray, limits) -> str:
    """The corner of the panel (matplotlib location name) with the fewest drawn points near it, for the
    scale bar."""
    (x0, x1), (y0, y1) = limits
    u = (points[:, 0] - x0) / (x1 - x0)
    v = (points[:, 1] - y0) / (y1 - y0)
    corners = {"lower right": (u > 0.6) & (v < 0.2), "upper right": (u > 0.6) & (v > 0.8),
               "upper left": (u < 0.4) & (v > 0.8), "lower left": (u < 0.4) & (v < 0.2)}
    return min(corners, key=lambda k: int(corners[k].sum()))


class _View:
    """One panel: which world axes it shows and from where (top: x-y from +z; side: x-z from -y)."""

    def __init__(self, kind: str):
        self.kind = kind
        self.axes, self.depth, self.sign = ((0, 1), 2, 1.0) if kind == "top" else ((0, 2), 1, -1.0)

    def p(self, point) -> tuple[float, float]:
        point = np.asarray(point, float)
        return float(point[self.axes[0]]), float(point[self.axes[1]])


def _draw_panel(ax, scene: Scene, tool: str, view: _View, limits, labels: bool) -> None:
    from matplotlib.patches import Circle, Polygon, Rectangle

    items = []   # (depth, polygon, colour, z-order class)
    for name, f in scene.fixtures.items():
        body, poses = f.body(), f.pose[None]
        colour = COLORS["table"] if name == "table" else COLORS["fixture"]
        items += [(d, poly, colour, 0 if name == "table" else 1) for d, poly in
                  _piece_polygons(body, poses, view.axes, view.depth, view.sign)]
    obj_links = scene.object_body.fk(scene.object_pose)[0]
    items += [(d, poly, COLORS["object"], 2) for d, poly in
              _piece_polygons(scene.object_body, obj_links, view.axes, view.depth, view.sign)]
    tool_links = scene.tools[tool].fk(scene.tool_pose)[0]
    items += [(d, poly, COLORS["tool"], 2) for d, poly in
              _piece_polygons(scene.tools[tool], tool_links, view.axes, view.depth, view.sign)]
    # the table under everything; then far to near
    for depth, poly, colour, cls in sorted(items, key=lambda it: (it[3] > 0, it[0])):
        ax.add_patch(Polygon(poly, closed=True, facecolor=colour, edgecolor="black" if cls else "#b9ad95",
                             linewidth=0.4, alpha=0.9 if cls == 2 else 1.0, zorder=1 + (cls > 0)))

    joints, centre, radius = scene.arm
    (bx, by) = view.p(scene.robot_base)
    if view.kind == "top":
        ax.add_patch(Circle((bx, by), 0.08, facecolor=COLORS["robot"], edgecolor="black", alpha=0.6, zorder=3))
        r_table = np.sqrt(max(radius**2 - centre[2] ** 2, 0.0))   # the reach sphere cut at the table top, z = 0
        cx, cy = view.p(centre)
        ax.add_patch(Circle((cx, cy), r_table, fill=False, linestyle=":", edgecolor=COLORS["reach"], linewidth=1.2,
                            zorder=3))
    else:
        ax.add_patch(Rectangle((bx - 0.08, scene.robot_base[2]), 0.16, joints[1, 2] - scene.robot_base[2],
                               facecolor=COLORS["robot"], edgecolor="black", alpha=0.6, zorder=3))
        cx, cz = view.p(centre)
        ax.add_patch(Circle((cx, cz), radius, fill=False, linestyle=":", edgecolor=COLORS["reach"], linewidth=1.2,
                            zorder=3))
    xy = np.array([view.p(j) for j in joints])
    ax.plot(xy[:, 0], xy[:, 1], "-o", color=COLORS["robot"], linewidth=3, markersize=3, zorder=4)

    if "region" in scene.goal and view.kind == "top":
        x_max, y_max = scene.goal["region"]
        x0 = limits[0][0]
        ax.add_patch(Rectangle((x0, -y_max), x_max - x0, 2 * y_max, fill=False, linestyle="--",
                               edgecolor=COLORS["goal"], linewidth=1.2, zorder=3))
    if "target" in scene.goal:
        ax.plot(*view.p(scene.goal["target"]), marker="*", color=COLORS["goal"], markersize=11, zorder=5)
    g = scene.grasp_point(tool)
    if g is not None:
        ax.plot(*view.p(g), marker="X", color=COLORS["grasp"], markersize=9, markeredgecolor="white", zorder=6)

    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_aspect("equal")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.tick_params(labelsize=7)
    ax.set_xlabel("x (m)", fontsize=7, labelpad=1)
    ax.set_ylabel("y (m)" if view.kind == "top" else "z (m)", fontsize=7, labelpad=1)
    drawn = np.concatenate([poly for _, poly, _, cls in items if cls > 0] + [xy])
    _scale_bar(ax, limits[0][1] - limits[0][0], _emptiest_corner(drawn, limits))
    if labels:
        _labels(ax, scene, tool, view, limits)


def _label(ax, text, point, limits, colour="black"):
    (x0, x1), (y0, y1) = limits
    if not (x0 <= point[0] <= x1 and y0 - 0.05 * (y1 - y0) <= point[1] <= y1 + 0.05 * (y1 - y0)):
        return   # the labelled thing is outside this panel
    x = float(np.clip(point[0], x0 + 0.02 * (x1 - x0), x1 - 0.02 * (x1 - x0)))
    y = float(np.clip(point[1], y0 + 0.04 * (y1 - y0), y1 - 0.06 * (y1 - y0)))
    ax.text(x, y, text, fontsize=7, color=colour, ha="center", va="bottom", zorder=8,
            bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.75))


def _labels(ax, scene: Scene, tool: str, view: _View, limits) -> None:
    v, _ = scene.object_body.mesh(scene.object_body.fk(scene.object_pose)[0])
    top = v[:, view.axes[1]].max()
    _label(ax, scene.spec.object, (float(v[:, 0].mean()), top + 0.01), limits, COLORS["object"])
    tv, _ = scene.tools[tool].mesh(scene.tools[tool].fk(scene.tool_pose)[0])
    w = scene.work_point(tool)
    _label(ax, tool, (float(w[0]), tv[:, view.axes[1]].max() + 0.01), limits, COLORS["tool"])
    bx, by = view.p(scene.robot_base)
    _label(ax, "robot base", (bx, by + (0.09 if view.kind == "top" else -0.0)), limits, COLORS["robot"])
    for name, f in scene.fixtures.items():
        if name == "table":
            continue
        hy = f.half_size[view.axes[1]]
        px, py = view.p(f.pose[:3, 3])
        _label(ax, name, (px, py + hy + 0.005), limits)
    g = scene.grasp_point(tool)
    if g is not None:
        gx, gy = view.p(g)
        _label(ax, "grasp", (gx, gy + 0.015 * (limits[1][1] - limits[1][0])), limits, COLORS["grasp"])


def _bounds(points: list[np.ndarray], axes, pad: float):
    p = np.concatenate(points)
    lo, hi = p.min(axis=0) - pad, p.max(axis=0) + pad
    return [(float(lo[a]), float(hi[a])) for a in axes]


def scene_limits(scene: Scene) -> dict[str, list]:
    """Panel limits (m): the scene views hold the robot, the object, every tool and the fixtures other
    than the table (the table is clipped); the close-ups the task's close-up square."""
    pts = [scene.object_body.mesh(scene.object_body.fk(scene.object_pose)[0])[0]]
    for t, body in scene.tools.items():
        pts.append(body.mesh(body.fk(scene.tool_pose)[0])[0])
    for name, f in scene.fixtures.items():
        if name != "table":
            pts.append(f.body().mesh(f.pose[None])[0])
    joints, _, _ = scene.arm
    pts += [joints, scene.robot_base[None] + np.array([[-0.1, -0.1, -0.06], [0.1, 0.1, 0.0]])]
    top = _bounds(pts, (0, 1), 0.06)
    side = _bounds(pts, (0, 2), 0.06)
    return {"top": top, "side": [top[0], side[1]]}


def closeup_limits(scene: Scene, half_size: float, center: str) -> dict[str, list]:
    obj_c = scene.object_body.com(scene.object_body.fk(scene.object_pose))[0]
    work = np.mean([scene.work_point(t) for t in scene.tools], axis=0)
    c = {"tool": work, "object": obj_c, "between": 0.5 * (work + obj_c)}[center]
    h = half_size
    return {"top": [(c[0] - h, c[0] + h), (c[1] - h, c[1] + h)],
            "side": [(c[0] - h, c[0] + h), (max(c[2] - h, -0.06), max(c[2] - h, -0.06) + 2 * h)]}


def draw_scene(scene: Scene, cfg: VLMConfig) -> bytes:
    """The task's image as PNG bytes (deterministic for the same geometry and matplotlib version)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = scene.spec
    text = cfg.task(spec.name)
    sl = scene_limits(scene)
    cl = closeup_limits(scene, text.closeup.half_size, text.closeup.center)
    width = sl["top"][0][1] - sl["top"][0][0]
    ratios = [(sl["top"][1][1] - sl["top"][1][0]) / width, (sl["side"][1][1] - sl["side"][1][0]) / width, 1.0, 1.0]
    w_px, h_px = cfg.image_px
    fig, axes = plt.subplots(4, len(scene.tools), figsize=(w_px / cfg.image_dpi, h_px / cfg.image_dpi),
                             dpi=cfg.image_dpi, gridspec_kw={"height_ratios": ratios}, layout="constrained",
                             squeeze=False)
    rows = [("top", sl["top"], "scene from above"), ("side", sl["side"], "scene from the side"),
            ("top", cl["top"], "close-up from above"), ("side", cl["side"], "close-up from the side")]
    for j, tool in enumerate(scene.tools):
        for i, (kind, limits, what) in enumerate(rows):
            ax = axes[i, j]
            _draw_panel(ax, scene, tool, _View(kind), limits, labels=True)
            title = f"candidate {j + 1}: {tool} ({cfg.display('tools', tool)})" if i == 0 else what
            ax.set_title(title if i else f"{title}\n{what}", fontsize=9 if i == 0 else 8,
                         fontweight="bold" if i == 0 else "normal")
    robot = cfg.display("robots", spec.robot)
    fig.suptitle(f"{spec.name}: {spec.object} ({cfg.display('objects', spec.object)}, orange), tools in blue, "
                 f"{robot} in grey (arm at rest, dotted: outer bound of its hand's reach)"
                 + ("; red X: where the robot holds the tool" if scene.holds_tool else "")
                 + ("; green: goal" if scene.goal else "") + ". World frame, metres; table top at z = 0.",
                 fontsize=9, wrap=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=cfg.image_dpi, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def image_legend(scene: Scene, cfg: VLMConfig) -> str:
    """What the image shows, for the prompt (the same facts as its titles)."""
    spec = scene.spec
    lines = [
        f"The image has one column per candidate tool ({', '.join(scene.tools)}, left to right), each showing "
        "the same scene with that tool at the task's nominal tool pose (one tool is in the scene at a time).",
        "Rows: (1) the scene from above (x right, y up), (2) the scene from the side (x right, z up, seen from "
        "-y), (3) a close-up of tool and object from above, (4) the close-up from the side. Every panel has "
        "axes in metres (world frame, table top at z = 0) and a scale bar.",
        f"Colours: the {spec.object} in orange, the tool in blue, the table beige"
        + (", the fixed " + " and ".join(n for n in scene.fixtures if n != "table") + " grey" if len(scene.fixtures) > 1 else "")
        + f", the robot dark grey (its base, and its arm as a line through its joints in its rest pose); the "
        "dotted circle bounds where the robot's hand can reach (an outer bound, not a guarantee).",
    ]
    if scene.holds_tool:
        lines.append("The red X marks where the robot holds the tool in the drawn pose.")
    if "region" in scene.goal:
        lines.append("The dashed green rectangle is the goal region of the object's centre.")
    if "target" in scene.goal:
        lines.append("The green star is the planner's target of the object's centre of mass.")
    return " ".join(lines)
