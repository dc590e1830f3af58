"""The escape problem of one object–tool pair in one task, composed from separate parts.

* C-space: :class:`~.cspace.ObjectCSpace` from the task's ``object_space`` and the object's Body;
* validity / clearance: a collision checker over the exact convex pieces the simulator uses, against
  the tool and the scene's fixtures that the task's ``escape.fixtures`` names (the table, the fish's
  block, the hooks' wall: :mod:`maniskill_tooluse.tasks.fixtures`), so that a cage closed by a fixture
  counts. The clearance (PCC) is the distance to the tool and those fixtures alike: partial caging
  dilates the whole cage;
* energy: the task's field (:class:`maniskill_tooluse.tasks.energy.EnergyField`);
* escaped region: the object's centre of mass ``below`` metres under the tool's lowest point, or
  ``beyond`` metres (horizontally) from the tool's work frame (task ``escape`` section);
* sampling bounds: the tool's world bounding box grown by the object's radius, down to the escape depth;
  where a fixture under the tool (the table) leaves no room to fall that deep, out to ``beyond``
  horizontally instead, so that the region the object can escape to lies in the box. The box also
  holds the escape over the tool's highest point with a margin: the object can pass over the tool, and
  down beside it, with its nearest point at least its own depth (:meth:`EscapeProblem.pass_depth`, at
  least 5 mm) clear of the tool's bounding box. So the box reaches at least depth + margin beyond the
  tool on every side. For a ball that is further than the old bound, the tool's box grown by the radius,
  which a ball fills exactly (a BIT* that samples only in the box could never lift a ball over a rim, nor
  lower it beside the wall); an elongated object (the fish, the scissors, the tape roll) lying flat
  passes well inside the old bound, and its box is unchanged.

The tool's configuration is fixed per query with :meth:`EscapeProblem.set_tool`; everything is in the
world frame (metres, radians, joules).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..geometry.pieces import Body
from ..geometry.transforms import euler_to_quat, make_pose, matrix_to_quat, transform_points
from ..tasks.energy import EnergyField
from ..tasks.fixtures import escape_fixtures
from ..tasks.spec import TaskSpec
from .search.bottleneck import CostField
from .cspace import Box, ObjectCSpace


#: The least clearance (m) over the tool's highest point that the sampling box leaves an object passing over it.
TOP_MARGIN = 5e-3


def _pass_depth(obj: Body, directions: int = 4000) -> float:
    """min over unit directions d of max over the object's core points c (relative to its root, joints
    at rest) of c·d + core radius: the object's least extent below its root over orientations. The
    directions tried are a Fibonacci lattice and the facet normals of the core points' hull (where the
    minimum lies for boxes and hulls; for spheres and capsules the support function is smooth and the
    lattice comes within a fraction of a percent). An upper bound either way."""
    from scipy.spatial import ConvexHull, QhullError

    from ..geometry.pieces import _fibonacci_sphere

    rest = obj.fk(np.eye(4))[0]
    pts, rad = [], []
    for li, piece in obj.pieces:
        pts.append(transform_points(rest[li], piece.core_points))
        rad.append(np.full(len(piece.core_points), piece.core_radius))
    pts, rad = np.concatenate(pts), np.concatenate(rad)
    d = _fibonacci_sphere(directions)
    try:
        d = np.concatenate([d, ConvexHull(pts).equations[:, :3]])
    except (QhullError, ValueError):   # fewer than 4 points, or flat: the lattice alone
        pass
    return float(max((pts @ d.T + rad[:, None]).max(axis=0).min(), 0.0))


class EscapeProblem:
    """``fixtures``: the obstacles besides the tool, as (Body, world pose) pairs; by default the task's
    (``escape.fixtures``). A given ``checker`` must already hold the fixtures it should see;
    ``fixtures`` then only shapes the sampling box."""

    def __init__(self, spec: TaskSpec, obj: Body, tool: Body, checker=None,
                 fixtures: Sequence[tuple[Body, np.ndarray]] | None = None):
        self.spec, self.obj, self.tool = spec, obj, tool
        os_ = spec.object_space
        self.space = ObjectCSpace(obj, os_.base, os_.z, os_.joint_bounds)
        self.energy_field = EnergyField(spec.energy, obj)
        if fixtures is None:
            fixtures = [(f.body(), f.pose) for f in escape_fixtures(spec)]
        self.fixtures = [(b, np.asarray(p, float)) for b, p in fixtures]
        if checker is None:
            from .collision.numba_checker import CollisionChecker

            checker = CollisionChecker(obj, tool, self.fixtures)
        self.checker = checker
        # the fixtures' world boxes (low, high corners), for the sampling box
        self._fixture_boxes = []
        for body, pose in self.fixtures:
            pts = transform_points(pose, np.concatenate([p.mesh[0] for _, p in body.pieces]))
            self._fixture_boxes.append((pts.min(axis=0), pts.max(axis=0)))
        self._tool_vs_fixtures = None   # built on first use (tool_penetrates_fixtures)
        obj_pts = np.concatenate([p.mesh[0] for _, p in obj.pieces])
        # how high a lying object's centre of mass sits at least: half its thinnest extent
        self._thin = 0.5 * float((obj_pts.max(axis=0) - obj_pts.min(axis=0)).min())
        verts = np.concatenate([p.mesh[0] for _, p in tool.pieces])
        self._tool_points = verts
        self._pass_depth = _pass_depth(obj)
        self.work_local = tool.info.get("frames", {}).get("work", np.eye(4))
        self.set_tool(np.zeros(len(spec.tool_space.variables)))

    # --- tool configuration -----------------------------------------------------------------
    def set_tool(self, values: np.ndarray) -> None:
        """Fix the tool's configuration (the task's tool_space variables, world frame)."""
        self.tool_values = np.asarray(values, float).reshape(-1)
        self.tool_pose = self.spec.tool_space.pose(self.tool_values[None])[0]
        self.work_pose = self.tool_pose @ self.work_local
        pts = transform_points(self.tool_pose, self._tool_points)
        self.tool_low, self.tool_high = pts.min(axis=0), pts.max(axis=0)

    def tool_penetrates_fixtures(self, tolerance: float = 0.0) -> bool:
        """Whether the tool, where :meth:`set_tool` put it, overlaps a fixture by more than ``tolerance``
        (m; 0: any overlap): a blade through the table is no configuration of the task."""
        if not self.fixtures:
            return False
        if self._tool_vs_fixtures is None:
            from .collision.numba_checker import CollisionChecker

            # the tool as the moving body, the first fixture as the checker's "tool", the rest as obstacles
            (first, pose0), rest = self.fixtures[0], self.fixtures[1:]
            self._tool_vs_fixtures = (CollisionChecker(self.tool, first, rest), pose0)
        checker, pose0 = self._tool_vs_fixtures
        d = checker.distance(self.tool.fk(self.tool_pose), pose0)[0]
        return bool(d < -tolerance) if tolerance > 0 else bool(checker.collides(self.tool.fk(self.tool_pose), pose0)[0])

    # --- fields -----------------------------------------------------------------------------
    def _energy_from(self, com: np.ndarray, states: np.ndarray) -> np.ndarray:
        """The task's energy (J) from the centre of mass (B, 3) and the states' joint angles: the
        formula of :class:`EnergyField` (``tests/robustness/test_search_speed.py`` checks they agree),
        evaluated on the centre of mass that the compiled FK already computed."""
        f = self.energy_field
        e = f.mass * f.spec.gravity * com[:, 2]
        if f.spec.pull_force:
            e = e + com[:, :2] @ f.pull
        if self.space.dof and f.stiffness.any():
            j = self.space.joints(states)
            e = e + 0.5 * (j * j) @ f.stiffness
        return e

    def energy(self, states: np.ndarray) -> np.ndarray:
        s = np.atleast_2d(states)
        return self._energy_from(self.space.link_poses_com(s)[1], s)

    def collides(self, states: np.ndarray, margin: float = 0.0) -> np.ndarray:
        return self.checker.collides(self.space.link_poses(np.atleast_2d(states)), self.tool_pose, margin)

    def clearance(self, states: np.ndarray) -> np.ndarray:
        return self.checker.distance(self.space.link_poses(np.atleast_2d(states)), self.tool_pose)

    def mee_cost(self, states: np.ndarray) -> np.ndarray:
        """Energy (J) where collision-free, inf in collision; one FK pass for both."""
        s = np.atleast_2d(states)
        poses, com = self.space.link_poses_com(s)
        e = self._energy_from(com, s)
        e[self.checker.collides(poses, self.tool_pose)] = np.inf
        return e

    def escaped(self, states: np.ndarray) -> np.ndarray:
        s = np.atleast_2d(states)
        com = self.space.link_poses_com(s)[1]
        out = np.zeros(len(s), bool)
        esc = self.spec.escape
        if esc.below is not None:
            out |= com[:, 2] < self.tool_low[2] - esc.below
        if esc.beyond is not None:
            out |= np.linalg.norm(com[:, :2] - self.work_pose[:2, 3], axis=1) > esc.beyond
        return out

    def mee_field(self) -> CostField:
        """Energy where collision-free, inf in collision; the energy alone is the cheap lower bound."""
        return CostField(self.mee_cost, self.energy, self.clearance,
                         free=lambda s, m: ~self.collides(s, m), exact_lower=True, walkable=True)

    def clearance_field(self, settle_tol: float | None = None) -> CostField:
        """Minus the clearance (metres) where collision-free: a minimax path on it maximizes the
        smallest clearance along the escape. For a partial-caging label give ``settle_tol``: an escape
        that keeps the start's clearance less that tolerance settles the label (no partial cage), so
        walks are tried and may go that close. Without it (the largest clearance itself is wanted,
        as for an insertion path) there are no walks and no settling."""
        def cost(states):
            d = self.clearance(states)
            return np.where(d > 0, -d, np.inf)
        return CostField(cost, None, self.clearance, walkable=settle_tol is not None, start_slack=settle_tol or 0.0)

    def floor_blocks_fall(self) -> bool:
        """Whether a fixture under the tool (its top above the escape depth, its footprint under the
        tool's) leaves the object no room to fall ``below`` under the tool: the escape is then sideways,
        ``beyond`` away."""
        esc = self.spec.escape
        if esc.below is None:
            return False
        depth = self.tool_low[2] - esc.below
        mid = 0.5 * (self.tool_low[:2] + self.tool_high[:2])
        return any(hi[2] + self._thin >= depth and (lo[:2] <= mid).all() and (mid <= hi[:2]).all()
                   for lo, hi in self._fixture_boxes)

    def pass_depth(self) -> float:
        """How little the object's root can sit above the object's lowest point (m): the least, over
        orientations (joints at rest), of the object's extent below its root. A ball: its radius; an
        object lying flat: about half its thickness. The root passes over the tool's highest point at
        that height above it."""
        return self._pass_depth

    def search_box(self) -> Box:
        """Root-position sampling bounds (world) that contain the tool's neighbourhood and the escape
        boundary, the escape over the tool's top included (see the module's docstring)."""
        h = self._pass_depth
        grow = max(self.space.radius, h + max(h, TOP_MARGIN))
        low, high = self.tool_low - grow, self.tool_high + grow
        esc = self.spec.escape
        if esc.below is not None:
            low[2] = min(low[2], self.tool_low[2] - esc.below - self.space.radius)
        if esc.beyond is not None and (self.space.base == "se2" or self.floor_blocks_fall()):
            c = self.work_pose[:3, 3]
            low[:2] = np.minimum(low[:2], c[:2] - esc.beyond - 0.02)
            high[:2] = np.maximum(high[:2], c[:2] + esc.beyond + 0.02)
        return Box(low, high)

    # --- start sampling ---------------------------------------------------------------------
    def sample_tool_values(self, n: int, rng: np.random.Generator, within: dict | None = None) -> np.ndarray:
        """Tool variables drawn uniformly in the task's bounds (or, for the variables ``within`` names,
        in its ``(low, high)``)."""
        v = self.spec.tool_space.variables
        if not v:
            return np.zeros((n, 0))
        within = within or {}
        lo, hi = zip(*(within.get(x.name, (x.low, x.high)) for x in v))
        return rng.uniform(lo, hi, (n, len(v)))

    def sample_object_states(self, n: int, rng: np.random.Generator, within: dict | None = None) -> np.ndarray:
        """Object states drawn in the task's object_space bounds (or, for the offsets ``within`` names,
        in its ``(low, high)``) around the current tool's work frame (collision not checked)."""
        os_ = self.spec.object_space
        offs = {k: np.zeros(n) for k in ("x", "y", "z", "roll", "pitch", "yaw")}
        within = within or {}
        for var in os_.bounds:
            offs[var.name] = rng.uniform(*within.get(var.name, (var.low, var.high)), n)
        q = euler_to_quat(offs["roll"], offs["pitch"], offs["yaw"])
        offset = make_pose(np.stack([offs["x"], offs["y"], offs["z"]], 1), q)
        if os_.base == "se2":
            # Planar: only the work frame's position and heading matter; z is fixed in the world.
            w = self.work_pose
            yaw_w = np.arctan2(w[1, 0], w[0, 0])
            c, s = np.cos(yaw_w), np.sin(yaw_w)
            x = w[0, 3] + c * offs["x"] - s * offs["y"]
            y = w[1, 3] + s * offs["x"] + c * offs["y"]
            root = np.stack([x, y, (offs["yaw"] + yaw_w + np.pi) % (2 * np.pi) - np.pi], 1)
        else:
            poses = self.work_pose @ offset @ os_.nominal
            root = np.concatenate([poses[:, :3, 3], matrix_to_quat(poses[:, :3, :3])], 1)
        if self.space.dof:
            jb = self.space.joint_bounds
            lo, hi = jb[:, 0], jb[:, 1]
            if os_.joint_sample is not None:
                lo, hi = np.maximum(lo, os_.joint_sample[0]), np.minimum(hi, os_.joint_sample[1])
            joints = rng.uniform(lo, hi, (n, self.space.dof))
            return np.concatenate([root, joints], 1)
        return root
