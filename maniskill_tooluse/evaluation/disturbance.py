"""The paper's disturbance protocol (§VII, Implementation Details), as seeded force sequences.

At each of the plan's steps one force acts on the object, for the whole step (``pulse: plan_step``) or
for one physics substep at its start (``pulse: physics_step``):

* ``rim`` (TapePulling): magnitude = the object's weight m g, applied at one of ``rim_points`` equally
  spaced points of the roll's outer rim (4: +x, +y, -x, -y — right, top, left, bottom seen from above),
  at the roll's mid-height, pointing radially outward from its axis;
* ``planar_com`` (FishScooping): magnitude m g at the centre of mass, in a uniformly random direction of
  the world x-y plane, plus an upward gravity compensation of a fraction of m g drawn uniformly in
  ``compensation`` once per episode.

Sequences are drawn from ``default_rng([seed, episode])`` so that every method faces the same
disturbances (a paired comparison).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("rim", "planar_com")
PULSES = ("plan_step", "physics_step")
PULSE_TEXT = {
    "plan_step": "each plan step's force for the whole step (its duration rounded to whole 10 ms control periods)",
    "physics_step": "each plan step's force for one physics step (2 ms) at the step's start",
}
"""How long each plan step's force acts, in words (reports)."""


@dataclass
class EpisodeForces:
    """Per step: point (S, 3) in the object's root frame (``rim``) or None for the centre of mass,
    force direction (S, 3) world frame, magnitude (S,) newtons, plus the constant compensation (3,) N."""

    local_points: np.ndarray | None
    directions: np.ndarray
    magnitudes: np.ndarray
    compensation: np.ndarray

    def world(self, step: int, root_pose: np.ndarray, com: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(force (3,) N, application point (3,) m) in the world at ``step``."""
        if self.local_points is None:
            point = np.asarray(com, float)
            d = self.directions[step]
        else:
            point = root_pose[:3, :3] @ self.local_points[step] + root_pose[:3, 3]
            # Radially outward from the roll's axis, horizontal: the local radial direction turned into
            # the world.
            d = root_pose[:3, :3] @ self.directions[step]
        return self.magnitudes[step] * d, point


def _read_pulse(node) -> str:
    return node.opt("pulse", "plan_step", str, choices=PULSES)


def configured_pulse(spec) -> str:
    """The task's ``disturbance.pulse`` (default ``plan_step``)."""
    return _read_pulse(spec.section("disturbance"))


class DisturbanceProtocol:
    def __init__(self, kind: str, weight: float, *, rim_radius: float = 0.0, rim_points: int = 4,
                 compensation: tuple[float, float] | None = None, pulse: str = "plan_step"):
        if kind not in KINDS:
            raise ValueError(f"disturbance kind {kind!r} unknown; allowed: {', '.join(KINDS)}")
        if pulse not in PULSES:
            raise ValueError(f"disturbance pulse {pulse!r} unknown; allowed: {', '.join(PULSES)}")
        # How long each step's force acts: the whole plan step (default), or one physics substep at the
        # start of the plan step (the reading in which "a force at every step" is one simulator step).
        self.pulse = pulse
        if weight <= 0:
            raise ValueError(f"the object's weight must be positive, got {weight}")
        self.kind, self.weight = kind, float(weight)
        self.rim_radius, self.rim_points = float(rim_radius), int(rim_points)
        self.compensation = compensation

    @classmethod
    def for_task(cls, spec, obj_body) -> "DisturbanceProtocol":
        """From the task's ``disturbance`` section and the object's body (its mass; the rim radius of a
        ``rim`` protocol is the body's largest horizontal extent from its axis)."""
        node = spec.section("disturbance")
        kind = node.req("kind", str, choices=KINDS)
        node.req("magnitude", str, choices=("weight",))
        weight = obj_body.mass * spec.energy.gravity
        pulse = _read_pulse(node)
        if kind == "rim":
            pts = np.concatenate([p.mesh[0] for _, p in obj_body.pieces])
            radius = float(np.linalg.norm(pts[:, :2], axis=1).max())
            out = cls(kind, weight, rim_radius=radius, rim_points=node.opt("rim_points", 4, int, min=1), pulse=pulse)
        else:
            lo, hi = node.range("compensation")
            if not 0 <= lo <= hi <= 1:
                raise node.error("compensation", f"fractions of the weight in [0, 1], got [{lo}, {hi}]")
            out = cls(kind, weight, compensation=(lo, hi), pulse=pulse)
        node.done()
        return out

    def episode(self, seed: int, episode: int, steps: int) -> EpisodeForces:
        rng = np.random.default_rng([int(seed), int(episode)])
        mags = np.full(steps, self.weight)
        if self.kind == "rim":
            k = rng.integers(0, self.rim_points, steps)
            ang = 2 * np.pi * k / self.rim_points
            radial = np.stack([np.cos(ang), np.sin(ang), np.zeros(steps)], 1)
            return EpisodeForces(self.rim_radius * radial, radial, mags, np.zeros(3))
        ang = rng.uniform(-np.pi, np.pi, steps)
        dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros(steps)], 1)
        frac = rng.uniform(*self.compensation)
        return EpisodeForces(None, dirs, mags, np.array([0.0, 0.0, frac * self.weight]))
