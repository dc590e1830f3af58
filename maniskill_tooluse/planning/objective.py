"""The keyframe objective of one task: robustness of the candidate configuration under the chosen
method, and the violation of its constraints.

* robustness: the unified metric Q̊ of Eq. (5) (``mee``) or (6) (``pcc``) from the tool's trained
  network, batched per tool; ``norob`` scores every configuration 0 (any feasible one will do);
* g ≤ 0: the object's clearance to the tool must be at least ``margin`` (metres), and it must not
  penetrate the scene's fixtures (table, block, wall) by more than ``contact_tolerance`` — resting on
  the table is allowed — with the same convex pieces and checker as the labels;
* the tool itself must not overlap the fixtures its task's escape problem counts (``escape.fixtures``,
  for tasks whose tool moves: a blade through the table), as the labels' tools never do
  (``robustness/labels/dataset.py`` draws them again); a fixed penalty per overlapping candidate;
* c ≤ 0: the robot must reach the pose it has to hold (a ``reach`` callable per tool returning a
  violation ≥ 0, e.g. :class:`maniskill_tooluse.tasks.reach.ReachChecker`);
* anchor: optionally the object's root must stay within ``tolerance`` of where it lies along some
  world axes (FishScooping: the fish is scooped where it lies against the block);
* support: with the object pinned where it lies, its offset from the tool's work frame must lie in the
  task's ``object_space`` bounds — the region the labels, hence the network, cover (outside it the
  network's answer is an extrapolation).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..robustness.collision.numba_checker import CollisionChecker

METHODS = ("mee", "pcc", "norob")
#: Every method a command accepts: the planner's, and ``vlm``, where a vision-language model chooses the tool
#: and the planner plans it as ``norob`` (:mod:`.vlm`). The planner itself accepts only :data:`METHODS`.
ALL_METHODS = (*METHODS, "vlm")
#: Violation (in the constraint's metres) of a candidate whose tool overlaps a fixture.
TOOL_OVERLAP_PENALTY = 0.01
#: The constraints a keyframe candidate can violate, as :attr:`KeyframeObjective.last_parts` names them:
#: the object too close to the tool, the object in a fixture, the tool in a fixture, out of the robot's
#: reach, the object's offset outside the labels' support, the object away from its anchor.
CONSTRAINTS = ("collision", "fixtures", "tool_overlap", "reach", "support", "anchor")


@dataclass
class Anchor:
    axes: tuple[int, ...]
    position: np.ndarray
    tolerance: np.ndarray | float     # metres, one per axis or one for all


class KeyframeObjective:
    """``objective(tool_idx, tool_values, obj_states) -> (score (P,), violation (P,))`` for a task. The
    violation is the sum of the constraints' (:data:`CONSTRAINTS`); each call leaves them apart in
    :attr:`last_parts` ({constraint: (P,)}), so that an infeasible keyframe can say what rejected it."""

    def __init__(self, spec, tools: list[str], method: str, space, obj_body, tool_bodies: dict,
                 fixtures=(), models: dict | None = None, reach: dict[str, Callable] | None = None,
                 margin: float = 1e-3, anchor: Anchor | None = None, contact_tolerance: float = 5e-4,
                 support: bool = False, tool_fixtures=()):
        """``tool_fixtures``: (name, Body, world pose) of the fixtures the tool must not overlap."""
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; allowed: {', '.join(METHODS)}")
        if method != "norob" and (models is None or any(t not in models for t in tools)):
            missing = [t for t in tools if models is None or t not in models]
            raise ValueError(f"method {method!r} needs a trained model for every tool; missing: {', '.join(missing)}")
        self.spec, self.tools, self.method, self.space = spec, list(tools), method, space
        self.models = models or {}
        self.reach = reach or {}
        self.margin, self.anchor, self.contact_tolerance = margin, anchor, contact_tolerance
        self.support = support
        self.work = {t: np.asarray(tool_bodies[t].info["frames"]["work"], float) for t in self.tools}
        self.checkers = [CollisionChecker(obj_body, tool_bodies[t]) for t in self.tools]
        fixtures = list(fixtures)
        self.fixtures = None
        if fixtures:
            # One checker for all fixtures: the first as its "tool" (at its pose), the rest as obstacles.
            (_, first, pose0), rest = fixtures[0], fixtures[1:]
            self.fixtures = (CollisionChecker(obj_body, first, [(b, p) for _, b, p in rest]), pose0)
        self.tool_fixtures = None
        tool_fixtures = list(tool_fixtures)
        if tool_fixtures and spec.tool_space.variables:
            (_, first, pose0), rest = tool_fixtures[0], tool_fixtures[1:]
            self.tool_bodies = {t: tool_bodies[t] for t in self.tools}
            self.tool_fixtures = ([CollisionChecker(tool_bodies[t], first, [(b, p) for _, b, p in rest])
                                   for t in self.tools], pose0)

    def __call__(self, idx: np.ndarray, tool_values: np.ndarray, obj_states: np.ndarray,
                 margin: float | None = None):
        """``margin`` overrides the clearance asked from the tool (a settled object rests on it: 0)."""
        margin = self.margin if margin is None else margin
        n = len(idx)
        score = np.zeros(n)
        parts = {c: np.zeros(n) for c in CONSTRAINTS}
        self.last_parts = parts
        link_poses = self.space.link_poses(obj_states)
        if self.fixtures is not None:
            checker, pose0 = self.fixtures
            parts["fixtures"] = np.maximum(0.0, -self.contact_tolerance - checker.distance(link_poses, pose0))
        for i, tool in enumerate(self.tools):
            sel = np.flatnonzero(idx == i)
            if len(sel) == 0:
                continue
            tv = tool_values[sel]
            pose = self.spec.tool_space.pose(tv if tv.shape[1] else np.zeros((len(sel), 0)))
            d = self.checkers[i].distance(link_poses[sel], pose)
            parts["collision"][sel] = np.maximum(0.0, margin - d)
            if self.tool_fixtures is not None:
                checkers, pose0 = self.tool_fixtures
                tool_links = self.tool_bodies[tool].fk(pose)
                parts["tool_overlap"][sel] = TOOL_OVERLAP_PENALTY * checkers[i].collides(tool_links, pose0)
            if tool in self.reach:
                parts["reach"][sel] = np.asarray(self.reach[tool](tv, obj_states[sel]), float)
            if self.support:
                parts["support"][sel] = self._outside_support(pose @ self.work[tool], obj_states[sel])
            if self.method != "norob":
                score[sel] = self.models[tool](tv, obj_states[sel]).unified
        if self.anchor is not None:
            root = self.space.root_poses(obj_states)[:, :3, 3]
            off = np.abs(root[:, list(self.anchor.axes)] - self.anchor.position[list(self.anchor.axes)])
            parts["anchor"] = np.maximum(0.0, off - self.anchor.tolerance).sum(axis=1)
        # the total in the order the constraints were once added one by one (bit-identical sums)
        viol = (parts["fixtures"] + parts["collision"] + parts["tool_overlap"] + parts["reach"] + parts["support"]
                + parts["anchor"])
        return score, viol

    def _outside_support(self, work_poses: np.ndarray, obj_states: np.ndarray) -> np.ndarray:
        from ..robustness.offsets import offsets_from_states

        off = offsets_from_states(self.space, self.spec.object_space.nominal, work_poses, obj_states)
        out = np.zeros(len(obj_states))
        for v in self.spec.object_space.bounds:
            x = off[v.name]
            if v.name in ("roll", "pitch", "yaw") and v.high - v.low >= 2 * np.pi - 1e-6:
                continue
            out += np.maximum(0.0, v.low - x) + np.maximum(0.0, x - v.high)
        return out
