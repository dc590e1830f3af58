"""Time-parameterized trajectories of one commanded frame: what the planner hands to an executor.

A :class:`TimedTrajectory` is a list of world poses (4x4, metres) of the *commanded frame* at times in
seconds from 0, plus timed suction events. The commanded frame is

* ``"tool"``: the tool frame of a hand-held tool (TapePulling, FishScooping; the Panda's hand follows
  ``tool pose · grasp``);
* ``"tcp"``: the suction cup's TCP (ScissorsHanging; z axis = approach direction, out of the cup).

Between samples, positions are interpolated linearly and rotations by slerp (:meth:`sample`,
:meth:`resample`). Optional ``joints`` are arm joint angles (radians, the robot's arm joint order)
already solved for the poses; they are interpolated linearly.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry.transforms import make_pose, matrix_to_quat, slerp

FRAMES = ("tool", "tcp")
EVENTS = ("suction_on", "suction_off")

_ROT_TOL = 1e-4
"""Largest |RᵀR − I| entry accepted for a pose's rotation block (float32 round trips stay far below)."""


@dataclass
class TimedTrajectory:
    """Poses of the commanded frame over time (see the module docstring).

    ``times`` (T,): seconds, starting at 0, strictly increasing. ``poses`` (T, 4, 4): world poses of the
    commanded frame. ``frame``: ``"tool"`` or ``"tcp"``. ``joints`` (T, n) or None: arm joint angles
    (rad) for the poses, if already solved. ``events``: ``(time s, name)`` pairs, names
    ``"suction_on"``/``"suction_off"``, times within [0, duration]; an executor applies an event at the
    first sample at or after its time, before moving on from that sample.

    The constructor validates everything and raises ``ValueError`` naming the field.
    """

    times: np.ndarray
    poses: np.ndarray
    frame: str = "tool"
    joints: np.ndarray | None = None
    events: list = field(default_factory=list)

    def __post_init__(self):
        self.times = np.array(self.times, dtype=float)
        self.poses = np.array(self.poses, dtype=float)
        if self.joints is not None:
            self.joints = np.array(self.joints, dtype=float)
        self.events = [(float(t), str(n)) for t, n in self.events] if self.events is not None else []
        self.validate()

    # ------------------------------------------------------------------------------------------ #
    def validate(self) -> None:
        """Check shapes, finiteness, monotonic times, rigid poses, frame and events."""
        t, p = self.times, self.poses
        if t.ndim != 1 or len(t) < 1:
            raise ValueError(f"TimedTrajectory.times must have shape (T,) with T >= 1, got {t.shape}")
        if not np.isfinite(t).all():
            bad = np.flatnonzero(~np.isfinite(t)).tolist()
            raise ValueError(f"TimedTrajectory.times has non-finite values at {bad}")
        if abs(t[0]) > 1e-9:
            raise ValueError(f"TimedTrajectory.times must start at 0 s, starts at {t[0]:g} s")
        bad = np.flatnonzero(np.diff(t) <= 0)
        if len(bad):
            i = int(bad[0])
            raise ValueError(f"TimedTrajectory.times must be strictly increasing: times[{i}] = {t[i]:g} s, "
                             f"times[{i + 1}] = {t[i + 1]:g} s")
        if p.shape != (len(t), 4, 4):
            raise ValueError(f"TimedTrajectory.poses must have shape ({len(t)}, 4, 4) to match times, got {p.shape}")
        if not np.isfinite(p).all():
            i = int(np.flatnonzero(~np.isfinite(p).reshape(len(t), -1).all(axis=1))[0])
            raise ValueError(f"TimedTrajectory.poses[{i}] has non-finite values")
        if not np.allclose(p[:, 3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
            i = int(np.flatnonzero(~np.isclose(p[:, 3], [0.0, 0.0, 0.0, 1.0], atol=1e-9).all(axis=1))[0])
            raise ValueError(f"TimedTrajectory.poses[{i}] bottom row must be [0, 0, 0, 1], got {p[i, 3].tolist()}")
        r = p[:, :3, :3]
        ortho = np.abs(np.einsum("nji,njk->nik", r, r) - np.eye(3)).reshape(len(t), -1).max(axis=1)
        det = np.linalg.det(r)
        bad = np.flatnonzero((ortho > _ROT_TOL) | (det <= 0))
        if len(bad):
            i = int(bad[0])
            raise ValueError(f"TimedTrajectory.poses[{i}] rotation is not a proper rotation "
                             f"(|RᵀR − I| = {ortho[i]:.2g}, det = {det[i]:.3g})")
        if self.frame not in FRAMES:
            raise ValueError(f"TimedTrajectory.frame {self.frame!r} unknown; allowed: {', '.join(FRAMES)}")
        if self.joints is not None:
            j = self.joints
            if j.ndim != 2 or j.shape[0] != len(t):
                raise ValueError(f"TimedTrajectory.joints must have shape ({len(t)}, n), got {j.shape}")
            if not np.isfinite(j).all():
                raise ValueError("TimedTrajectory.joints has non-finite values")
        for te, name in self.events:
            if name not in EVENTS:
                raise ValueError(f"TimedTrajectory.events: unknown event {name!r}; allowed: {', '.join(EVENTS)}")
            if not np.isfinite(te) or te < -1e-9 or te > t[-1] + 1e-9:
                raise ValueError(f"TimedTrajectory.events: {name!r} at {te:g} s is outside [0, {t[-1]:g}] s")
        self.events.sort(key=lambda e: e[0])

    # ------------------------------------------------------------------------------------------ #
    @property
    def duration(self) -> float:
        """Time of the last sample (s)."""
        return float(self.times[-1])

    def __len__(self) -> int:
        return len(self.times)

    @property
    def positions(self) -> np.ndarray:
        """(T, 3) world positions of the commanded frame (m)."""
        return self.poses[:, :3, 3]

    def sample(self, times) -> tuple[np.ndarray, np.ndarray | None]:
        """Poses (n, 4, 4) and joints (n, k) or None at ``times`` (n,) s: positions and joints linear,
        rotations slerp between the neighbouring samples; times outside [0, duration] hold the end
        sample."""
        ts = np.clip(np.asarray(times, dtype=float).reshape(-1), 0.0, self.duration)
        if len(self.times) == 1:
            poses = np.repeat(self.poses, len(ts), axis=0)
            joints = None if self.joints is None else np.repeat(self.joints, len(ts), axis=0)
            return poses, joints
        i = np.clip(np.searchsorted(self.times, ts, side="right") - 1, 0, len(self.times) - 2)
        s = (ts - self.times[i]) / (self.times[i + 1] - self.times[i])
        p = self.poses[i, :3, 3] + s[:, None] * (self.poses[i + 1, :3, 3] - self.poses[i, :3, 3])
        q = matrix_to_quat(self.poses[:, :3, :3])
        poses = make_pose(p, slerp(q[i], q[i + 1], s))
        joints = None
        if self.joints is not None:
            joints = self.joints[i] + s[:, None] * (self.joints[i + 1] - self.joints[i])
        return poses, joints

    def resample(self, dt: float) -> "TimedTrajectory":
        """The trajectory at times 0, dt, 2 dt, …, ceil(duration / dt) · dt (s): a duration that is not a
        multiple of ``dt`` is rounded up, the last pose held. Events keep their times."""
        dt = float(dt)
        if not dt > 0 or not np.isfinite(dt):
            raise ValueError(f"resample: dt must be a positive number of seconds, got {dt}")
        n = int(np.ceil(self.duration / dt - 1e-9))
        times = np.arange(n + 1) * dt
        poses, joints = self.sample(times)
        return TimedTrajectory(times, poses, self.frame, joints, list(self.events))

    def stretched(self, factors) -> "TimedTrajectory":
        """The same poses with interval i lasting ``factors[i]`` times as long (factors (T-1,) >= 1);
        event times move with the path (mapped through the new clock)."""
        f = np.asarray(factors, dtype=float).reshape(-1)
        if len(f) != len(self.times) - 1 or not (f > 0).all():
            raise ValueError(f"stretched: need {len(self.times) - 1} positive factors, got {f.shape}")
        times = np.concatenate([[0.0], np.cumsum(np.diff(self.times) * f)])
        events = [(float(np.interp(t, self.times, times)), n) for t, n in self.events]
        return TimedTrajectory(times, self.poses, self.frame, self.joints, events)

    def on_grid(self, dt: float, tol: float = 1e-9) -> bool:
        """Whether the samples are exactly 0, dt, 2 dt, … (s)."""
        return bool(np.allclose(self.times, np.arange(len(self.times)) * dt, rtol=0.0, atol=tol))

    # ------------------------------------------------------------------------------------------ #
    @classmethod
    def through_keyframes(cls, poses, durations, dt: float = 0.01, frame: str = "tool", events=()) -> "TimedTrajectory":
        """Rest-to-rest motion through keyframe poses (K, 4, 4), segment i taking ``durations[i]`` s
        (rounded to whole ``dt``): along each segment the fraction s = 3u² − 2u³ of elapsed time u
        (zero velocity at every keyframe), position linear in s, rotation slerp in s; sampled every ``dt``.
        For scripted motions and tests; the planner's trajectories come from VP-STO."""
        poses = np.asarray(poses, dtype=float)
        durations = np.asarray(durations, dtype=float).reshape(-1)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) < 2:
            raise ValueError(f"through_keyframes: poses must have shape (K >= 2, 4, 4), got {poses.shape}")
        if len(durations) != len(poses) - 1 or not (durations > 0).all():
            raise ValueError(f"through_keyframes: need {len(poses) - 1} positive durations, got {durations.tolist()}")
        times, out = [0.0], [poses[0]]
        t0 = 0.0
        for i, d in enumerate(durations):
            n = max(1, int(round(d / dt)))
            u = np.arange(1, n + 1) / n
            s = u * u * (3.0 - 2.0 * u)
            seg = cls(np.array([0.0, 1.0]), poses[i:i + 2], frame)
            out.extend(seg.sample(s)[0])
            times.extend(t0 + np.arange(1, n + 1) * dt)
            t0 += n * dt
        return cls(np.array(times), np.array(out), frame, None, list(events))

    @classmethod
    def from_tool_values(cls, spec, times, values, events=(), joints=None) -> "TimedTrajectory":
        """A ``"tool"`` trajectory from the task's tool-space variables ``values`` (T, k) (metres/radians,
        order of ``spec.tool_space.names``) at ``times`` (T,) s, through ``spec.tool_space.pose``."""
        names = spec.tool_space.names
        if not names:
            raise ValueError(f"{spec.name}: the tool has no configuration variables (it is fixed); "
                             "give the commanded poses directly, e.g. TCP poses with frame='tcp'")
        values = np.asarray(values, dtype=float)
        if values.ndim == 1 and len(names) == 1:
            values = values[:, None]
        if values.ndim != 2 or values.shape[1] != len(names):
            raise ValueError(f"{spec.name}: tool values must have shape (T, {len(names)}) "
                             f"({', '.join(names)}), got {values.shape}")
        n_times = len(np.asarray(times).reshape(-1))
        if n_times != len(values):
            raise ValueError(f"{spec.name}: {len(values)} tool configurations but {n_times} times")
        return cls(times, spec.tool_space.pose(values), "tool", joints, list(events))
