"""The paper's disturbance protocol (§VII, Implementation Details), as seeded force sequences; the
readings and the grid of ``docs/protocol.md``.

At each of the plan's steps one push acts on the object:

* ``rim`` (TapePulling): at one of ``rim_points`` equally spaced points of the roll's outer rim (4: +x,
  +y, -x, -y — right, top, left, bottom seen from above), at the roll's mid-height, pointing radially
  outward from its axis;
* ``planar_com`` (FishScooping): at the centre of mass, in a uniformly random direction of the world
  x-y plane, plus an upward gravity compensation of a fraction of m g drawn uniformly in
  ``compensation`` once per episode (acting for the whole episode).

A push's size is a **reading**: its magnitude (a multiple of the object's weight m g; the paper's is 1)
and its duration: ``physics_step`` (one physics substep), ``control_period`` (one control period of the
executor, the primary reading), ``plan_step`` (the whole plan step) or a number of seconds (rounded to
whole substeps, :func:`push_substeps`). The compensation is a fraction of the weight whatever the
magnitude.

Sequences are drawn from ``default_rng([seed, episode])`` in the same order whatever the reading, so
that every method, plan and grid point faces the same directions, points and compensation (paired).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

KINDS = ("rim", "planar_com")
DURATIONS = ("physics_step", "control_period", "plan_step")
DURATION_TEXT = {
    "plan_step": "each plan step's push for the whole step (its duration rounded to whole control periods)",
    "physics_step": "each plan step's push for one physics substep at the step's start",
    "control_period": "each plan step's push for one control period at the step's start",
}
"""How long each plan step's push acts, in words (reports)."""
DURATION_SHORT = {"plan_step": "push for a whole plan step", "physics_step": "push for one physics step",
                  "control_period": "push for one control period"}
PULSES = DURATIONS   # the earlier names (``--pulses``)
PULSE_TEXT = DURATION_TEXT
ALLOWED_TEXT = ", ".join(DURATIONS) + ", or a time such as '10 ms'"


def parse_duration(value) -> str | float:
    """A named duration (:data:`DURATIONS`) or a positive time in seconds (a number, or '<n> ms' /
    '<n> s'). ValueError names the allowed values."""
    from ..config import parse_quantity

    if isinstance(value, str) and value.strip() in DURATIONS:
        return value.strip()
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f"duration {value!r} unknown; allowed: {ALLOWED_TEXT}")
    try:
        t = parse_quantity(value, "time")
    except ValueError:
        raise ValueError(f"duration {value!r} unknown; allowed: {ALLOWED_TEXT}") from None
    if not 0 < t <= 1.0:
        raise ValueError(f"duration {value!r} must lie in (0, 1 s]; allowed: {ALLOWED_TEXT}")
    return t


def duration_label(d: str | float) -> str:
    """``control_period`` or ``10 ms``."""
    return d if isinstance(d, str) else f"{d * 1e3:g} ms"


def duration_text(d: str | float) -> str:
    return DURATION_TEXT[d] if isinstance(d, str) else f"each plan step's push for {duration_label(d)} at the step's start"


def duration_short(d: str | float) -> str:
    return DURATION_SHORT[d] if isinstance(d, str) else f"push for {duration_label(d)}"


def push_substeps(duration: str | float, sim_freq: float, control_freq: float) -> int | None:
    """Physics substeps one push lasts: 1 (``physics_step``), sim_freq / control_freq
    (``control_period``), None for ``plan_step`` (the whole plan step, in control periods), and for a
    time τ: ``max(1, ⌊τ · sim_freq + ½⌋)`` (rounded half up: at 500 Hz 5 ms → 3 substeps)."""
    if duration == "physics_step":
        return 1
    if duration == "control_period":
        return max(1, int(round(sim_freq / control_freq)))
    if duration == "plan_step":
        return None
    return max(1, int(math.floor(float(duration) * sim_freq + 0.5)))


@dataclass(frozen=True)
class Reading:
    """One point of the protocol: push duration and magnitude (× the object's weight)."""
    duration: str | float = "control_period"
    magnitude: float = 1.0

    @property
    def key(self) -> str:
        """A file-name-safe id, e.g. ``control_period-x1`` or ``10ms-x0.5``."""
        return f"{duration_label(self.duration).replace(' ', '')}-x{self.magnitude:g}"

    @property
    def label(self) -> str:
        return f"{duration_label(self.duration)}, {self.magnitude:g} × weight"

    def to_json(self) -> dict:
        return {"duration": self.duration, "magnitude": self.magnitude, "key": self.key}


@dataclass
class SweepGrid:
    """The task's ``disturbance.sweep``: magnitudes (× weight) × durations."""
    magnitudes: tuple = (0.25, 0.5, 1.0, 1.5, 2.0)
    durations: tuple = DURATIONS

    def readings(self) -> list[Reading]:
        return [Reading(d, m) for d in self.durations for m in self.magnitudes]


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


def _read_duration(node) -> str | float:
    if "pulse" in node:
        raise node.error("pulse", "was renamed to 'duration' (allowed: " + ALLOWED_TEXT + ")")
    raw = node.opt("duration", "control_period", Any)
    try:
        return parse_duration(raw)
    except ValueError as e:
        raise node.error("duration", str(e)) from None


def _read_sweep(node) -> SweepGrid | None:
    sw = node.node("sweep", optional=True)
    if sw is None:
        return None
    mags = sw.req("magnitudes", "vec", min=0)
    if not mags or any(m <= 0 for m in mags):
        raise sw.error("magnitudes", f"expected positive multiples of the weight, got {mags}")
    raw = sw.data.get("durations")
    sw._read.add("durations")
    if not isinstance(raw, list) or not raw:
        raise sw.error("durations", f"expected a list of durations ({ALLOWED_TEXT}), got {raw!r}")
    durs = []
    for v in raw:
        try:
            durs.append(parse_duration(v))
        except ValueError as e:
            raise sw.error("durations", str(e)) from None
    if len(set(durs)) != len(durs) or len(set(mags)) != len(mags):
        raise sw.error("durations" if len(set(durs)) != len(durs) else "magnitudes", "lists a value twice")
    sw.done()
    return SweepGrid(tuple(float(m) for m in mags), tuple(durs))


class DisturbanceProtocol:
    """The force sequences of a task (module docstring). ``duration`` and ``magnitude`` (× weight) are
    the reading :meth:`episode` draws for; :meth:`at` gives the same protocol at another reading."""

    def __init__(self, kind: str, weight: float, *, rim_radius: float = 0.0, rim_points: int = 4,
                 compensation: tuple[float, float] | None = None, duration: str | float = "control_period",
                 magnitude: float = 1.0, sweep: SweepGrid | None = None, pulse: str | None = None):
        if kind not in KINDS:
            raise ValueError(f"disturbance kind {kind!r} unknown; allowed: {', '.join(KINDS)}")
        if weight <= 0:
            raise ValueError(f"the object's weight must be positive, got {weight}")
        self.kind, self.weight = kind, float(weight)
        self.rim_radius, self.rim_points = float(rim_radius), int(rim_points)
        self.compensation = compensation
        self.duration = parse_duration(pulse if pulse is not None else duration)
        if not magnitude >= 0:
            raise ValueError(f"the push magnitude must be 0 or more (× weight), got {magnitude}")
        self.magnitude = float(magnitude)
        self.sweep = sweep

    # the earlier name of ``duration``
    @property
    def pulse(self):
        return self.duration

    @pulse.setter
    def pulse(self, value):
        self.duration = parse_duration(value)

    @property
    def reading(self) -> Reading:
        return Reading(self.duration, self.magnitude)

    def at(self, reading: Reading) -> "DisturbanceProtocol":
        """This protocol at ``reading`` (same kind, points, compensation range)."""
        out = DisturbanceProtocol.__new__(DisturbanceProtocol)
        out.__dict__.update(self.__dict__)
        out.duration = parse_duration(reading.duration)
        out.magnitude = float(reading.magnitude)
        return out

    @classmethod
    def for_task(cls, spec, obj_body) -> "DisturbanceProtocol":
        """From the task's ``disturbance`` section and the object's body (its mass; the rim radius of a
        ``rim`` protocol is the body's largest horizontal extent from its axis)."""
        node = spec.section("disturbance")
        kind = node.req("kind", str, choices=KINDS)
        node.req("magnitude", str, choices=("weight",))
        weight = obj_body.mass * spec.energy.gravity
        duration = _read_duration(node)
        sweep = _read_sweep(node)
        if kind == "rim":
            pts = np.concatenate([p.mesh[0] for _, p in obj_body.pieces])
            radius = float(np.linalg.norm(pts[:, :2], axis=1).max())
            out = cls(kind, weight, rim_radius=radius, rim_points=node.opt("rim_points", 4, int, min=1),
                      duration=duration, sweep=sweep)
        else:
            lo, hi = node.range("compensation")
            if not 0 <= lo <= hi <= 1:
                raise node.error("compensation", f"fractions of the weight in [0, 1], got [{lo}, {hi}]")
            out = cls(kind, weight, compensation=(lo, hi), duration=duration, sweep=sweep)
        node.done()
        return out

    def episode(self, seed: int, episode: int, steps: int) -> EpisodeForces:
        """Episode ``episode``'s pushes (one per plan step, ``steps`` of them) at this reading's
        magnitude. The draws do not depend on the reading (paired)."""
        rng = np.random.default_rng([int(seed), int(episode)])
        mags = np.full(steps, self.magnitude * self.weight)
        if self.kind == "rim":
            k = rng.integers(0, self.rim_points, steps)
            ang = 2 * np.pi * k / self.rim_points
            radial = np.stack([np.cos(ang), np.sin(ang), np.zeros(steps)], 1)
            return EpisodeForces(self.rim_radius * radial, radial, mags, np.zeros(3))
        ang = rng.uniform(-np.pi, np.pi, steps)
        dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros(steps)], 1)
        frac = rng.uniform(*self.compensation)
        # a fraction of the weight, not of the push: the sweeps scale the push only
        return EpisodeForces(None, dirs, mags, np.array([0.0, 0.0, frac * self.weight]))


def configured_protocol(spec) -> DisturbanceProtocol:
    """The task's protocol at its configured reading (``disturbance.duration``, magnitude 1)."""
    from ..geometry.registry import load_object

    return DisturbanceProtocol.for_task(spec, load_object(spec.object))


def configured_pulse(spec) -> str | float:
    """The task's ``disturbance.duration`` (default ``control_period``)."""
    return configured_protocol(spec).duration
