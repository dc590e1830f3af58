"""Write one run (plan, execution, evaluation, labelling job) to ``logs/<run-id>.rrd`` with rerun.

A :class:`Recorder` owns a rerun ``RecordingStream`` whose only sink is a file (no viewer, no network).
Open the file later with ``rerun logs/<run-id>.rrd`` to watch it, or with ``tooluse-replay`` (see
:mod:`maniskill_tooluse.recording.replay`) to get a report of what went wrong.

API (all positions metres in the world frame, poses 4x4, forces newtons)::

    with Recorder(run_id=None, logs_dir="logs") as rec:      # rec.path = logs/<run_id>.rrd
        rec.event("run_started", task="TapePulling", stage="evaluation", tool="umbrella")
        rec.body("tool", tool_body, link_poses)                # meshes once, in each link's frame
        rec.static_mesh("table", vertices, triangles)
        rec.trajectory("plan/tcp", points)                     # (N, 3) line strip
        with rec.stage("execute"):                             # wall time -> run_finished
            for step in range(n):
                rec.poses("object", obj_body, link_poses, step, sim_time=step * dt)
                rec.scalar("robustness/unified", value, step)
                rec.force("disturbance", point, force, step)
        rec.event("success", value=True)
    # leaving the block logs run_finished {seconds, status} (and an error event on an exception)

``poses_series`` logs a whole rollout at once; ``flush`` forces buffered poses to disk. Cost (2 shared, busy cores): ~25 µs
per link pose, ~0.1 ms per scalar, ~0.3 ms per force or event; 1000 steps of a 10-link body ≈ 0.25 s
and 1 MB. Create the Recorder in the process that logs (rerun streams do not survive a fork).

Conventions (every stage follows them, the replay analysis relies on them)
===========================================================================

Time lines
    ``step``      sequence: the control step of an execution/evaluation episode (0, 1, 2, ...).
    ``sim_time``  duration in seconds of simulated time, attached to a step when :meth:`Recorder.poses`
                  was given ``sim_time`` for that step (later calls at the same step inherit it).
    ``iteration`` sequence: optimizer iterations (CMA-ES generations of keyframe optimisation, VP-STO).
    ``log_time``  wall clock, added by rerun to every row.

Entity paths (all positions in metres, world frame: table top at z = 0, robot base at x = -0.615 m)
    ``world/<name>/<link>``  one entity per link of a :class:`~maniskill_tooluse.geometry.pieces.Body`:
                             a static ``Mesh3D`` of the link's pieces in the LINK frame plus a
                             ``Transform3D`` per step = the link's world pose. ``<name>`` is e.g.
                             ``object``, ``tool``, ``robot``; ``<link>`` the link's name (characters other
                             than letters, digits, ``_ - .`` become ``_``).
    ``world/<name>``         a static mesh in the world frame (:meth:`Recorder.static_mesh`: table, wall).
    ``world/paths/<name>``   a line strip (:meth:`Recorder.trajectory`): ``plan/tcp``, ``executed/tcp`` ...
    ``world/forces/<name>``  an arrow per step (:meth:`Recorder.force`), drawn at
                             :data:`FORCE_SCALE_M_PER_N` metres per newton (10 N -> 10 cm); the exact
                             force in newtons is stored beside it as component ``force_N``.
    ``events``               ``TextLog`` rows (:meth:`Recorder.event`).
    ``<scalar name>``        ``Scalars`` (:meth:`Recorder.scalar`), names below.

Scalar names (:data:`SCALAR_NAMES`)
    ``robustness/unified``      the learned unified robustness of the current state (higher = more robust)
    ``robustness/status``       cage status q_c (1 = completely caged, 0 = an escape path exists)
    ``object/tool_distance``    distance (m) from the object's centre of mass to the tool's work frame
    ``object/escaped``          0/1, 1 once the object has left the tool (task's escape region)
    ``disturbance/force_norm``  norm (N) of the disturbance force applied at this step
    ``execution/tracking_error``  distance (m) of the measured commanded frame from its command at this step
    ``execution/suction``       0/1, the suction as commanded at this step
    ``optimizer/<stage>/best``  best cost of an optimizer iteration (timeline ``iteration``);
    ``optimizer/<stage>/mean``  mean cost of the population; ``<stage>`` = ``keyframe``, ``vpsto``, ...
    Other names are allowed (segments of letters, digits, ``_ - .``), except under ``world`` / ``events``.

Event kinds (:data:`EVENT_KINDS`; ``data`` is any JSON-serialisable mapping, numpy values are converted)
    ``run_started``        {task, stage ("plan"|"execution"|"evaluation"|"labelling"), tool?, seed?,
                            escape_distance? (m, used by the replay analysis)}
    ``tool_selected``      {tool: chosen name, values: {tool: robustness value}, feasible?: {tool: bool},
                            rejected?: {infeasible tool: what rejected its best keyframe candidates}}
    ``keyframe_infeasible`` {rejected: {tool: {rejected: {constraint: count}, of, reason}}}: no tool had a
                            feasible keyframe (level ERROR; the run stops)
    ``keyframe``           {tool, s_tool: [...], robustness: value, ...}
    ``plan_ready``         {n_waypoints?, duration_s?, cost?, ...}
    ``execution_started``  {}
    ``suction_on`` / ``suction_off``  {}
    ``execution_stopped``  {reason, refused (nothing was sent), suction (its state after the stop), set_state_4?}
    ``rig_connected``      {bringup: [[step, code], ...], envelope_readback, controller} (xArm backend)
    ``rig_trajectory``     {ik, start_gap_rad, approach_s, planned_s, executed_s, slowdown} (xArm backend)
    ``envelope``           {ok, reason, samples, period_s, checks: {quantity: {value, limit, unit, sample}}}
    ``object_escaped``     {step: control step at which the object left the tool, reason?}
    ``success``            {value: bool or float (the task's ``evaluate()["success"]``)}
    ``run_finished``       {seconds: {stage: wall seconds}, status: "ok"|"error"}
    ``error``              {exception?: type name, traceback?: text}; logged at level ERROR
    Other kinds are allowed (lower_snake_case).

How an event is stored: one row on ``events`` with ``TextLog`` (text ``"<kind>: <message>"``, followed by
the compact JSON of ``data`` when there is any, so the viewer shows it) plus three string components
``event_kind``, ``event_message`` and ``event_data`` (the JSON of ``data``), which the reader uses.
An event logged without a step has no ``step`` time (it lives on ``log_time`` only).

A recording also carries the property ``recorder`` (``run_id``, ``format_version``,
``force_scale_m_per_N``).
"""
from __future__ import annotations

import json
import operator
import re
import secrets
import time
import traceback
import zlib
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import rerun as rr

from ..datasets.files import OutputLock, json_default
from ..geometry.pieces import Body

FORMAT_VERSION = 1
#: Display scale of force arrows: metres of arrow per newton of force.
FORCE_SCALE_M_PER_N = 0.01
#: Pose buffering of :meth:`Recorder.poses`: written after this many steps or wall seconds.
POSE_BUFFER_STEPS = 50
POSE_BUFFER_SECONDS = 1.0
#: Radius (m) of trajectory lines and force arrows in the viewer.
LINE_RADIUS_M = 0.003

EVENT_KINDS = {
    "run_started": "a run begins: task, stage, tool?, seed?, escape_distance?",
    "tool_selected": "tool chosen: tool, values {tool: robustness}, feasible? {tool: bool}, rejected? {tool: reason}",
    "keyframe_infeasible": "no tool had a feasible keyframe: rejected {tool: {rejected, of, reason}}",
    "keyframe": "a keyframe (tool pose) was chosen: tool, s_tool, robustness",
    "plan_ready": "the manipulation plan is ready: n_waypoints?, duration_s?, cost?",
    "execution_started": "execution of the plan begins",
    "suction_on": "the suction cup grips",
    "suction_off": "the suction cup releases",
    "execution_stopped": "execution ended early: reason, refused, suction",
    "rig_connected": "xArm backend brought up: bringup, envelope_readback",
    "rig_trajectory": "the joint trajectory sent to the rig: slowdown, approach",
    "envelope": "the software envelope's verdict on every sample: ok, reason, checks",
    "object_escaped": "the object left the tool: step",
    "success": "task outcome: value",
    "run_finished": "the run ends: seconds {stage: s}, status",
    "error": "something failed: exception?, traceback?",
}

SCALAR_NAMES = {
    "robustness/unified": "learned unified robustness (higher = more robust)",
    "robustness/status": "cage status q_c, 1 = completely caged",
    "object/tool_distance": "object COM to tool work frame distance, m",
    "object/escaped": "0/1, 1 once the object left the tool",
    "disturbance/force_norm": "disturbance force norm, N",
    "execution/tracking_error": "measured vs commanded frame position, m",
    "execution/suction": "0/1 suction commanded",
    "optimizer/<stage>/best": "best cost per iteration (timeline 'iteration')",
    "optimizer/<stage>/mean": "mean population cost per iteration (timeline 'iteration')",
}

LEVELS = ("CRITICAL", "ERROR", "WARN", "INFO", "DEBUG", "TRACE")
_LEVEL_ALIASES = {"WARNING": "WARN", "FATAL": "CRITICAL"}
_NAME = re.compile(r"^[A-Za-z0-9_.\-]+(/[A-Za-z0-9_.\-]+)*$")
_KIND = re.compile(r"^[a-z][a-z0-9_]*$")
_RUN_ID = re.compile(r"^[A-Za-z0-9_.\-]+$")
_RESERVED = ("world", "events", "__properties")
# Distinct, readable colours for bodies without an explicit one (picked by a hash of the name).
_PALETTE = ((228, 26, 28), (55, 126, 184), (77, 175, 74), (152, 78, 163), (255, 127, 0),
            (166, 86, 40), (247, 129, 191), (153, 153, 153), (0, 170, 170), (200, 200, 50))


def default_run_id() -> str:
    """``YYYYmmdd-HHMMSS-<6 hex>``: sortable by start time and unique across parallel runs."""
    return f"{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(3)}"


def sanitize(segment: str) -> str:
    """One entity-path segment: characters other than letters, digits, ``_ - .`` become ``_``."""
    out = re.sub(r"[^A-Za-z0-9_.\-]", "_", str(segment))
    return out or "_"


def link_paths(name: str, body: Body) -> list[str]:
    """Entity paths ``world/<name>/<link>`` of a body's links (duplicate link names get ``_<index>``)."""
    base = "world/" + "/".join(sanitize(s) for s in str(name).split("/") if s)
    seen: set[str] = set()
    out = []
    for i, link in enumerate(body.links):
        seg = sanitize(link.name or f"link{i}")
        if seg in seen:
            seg = f"{seg}_{i}"
        seen.add(seg)
        out.append(f"{base}/{seg}")
    return out


def _rgba(color, name: str) -> np.ndarray:
    """RGBA uint8 (4,) from None (palette by name), 3/4 ints in 0..255 or 3/4 floats in 0..1."""
    if color is None:
        c = _PALETTE[zlib.crc32(name.encode()) % len(_PALETTE)]
        return np.array([*c, 255], dtype=np.uint8)
    c = np.asarray(color, dtype=float).ravel()
    if c.size not in (3, 4):
        raise ValueError(f"color {color!r}: expected 3 or 4 values (RGB[A], 0..255 or 0..1)")
    if c.max() <= 1.0 and not np.issubdtype(np.asarray(color).dtype, np.integer):
        c = c * 255.0
    if c.size == 3:
        c = np.append(c, 255.0)
    return np.clip(np.round(c), 0, 255).astype(np.uint8)


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals so the viewer can shade the mesh."""
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(norm > 0, norm, 1.0)


def _step(step, what: str) -> int:
    try:
        return operator.index(step)
    except TypeError:
        raise TypeError(f"{what}: step must be an integer, got {step!r}") from None


def _check_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(f"{what} name {name!r}: use '/'-separated segments of letters, digits, '_', '-', '.'")
    return name


def _poses(link_poses, n_links: int, what: str) -> np.ndarray:
    p = np.asarray(link_poses, dtype=float)
    if p.shape == (4, 4) and n_links == 1:
        p = p[None]
    if p.shape != (n_links, 4, 4):
        raise ValueError(f"{what}: link_poses must have shape ({n_links}, 4, 4), got {p.shape}")
    return p


def check_run_id(run_id: str, logs_dir: str | Path = "logs") -> Path:
    """Refuse, before any work, a run id that :class:`Recorder` (``replace=False``) would refuse: one not
    made of letters, digits, ``_ - .``, one another process is recording (OutputLocked, naming its pid)
    or one that already has a recording (FileExistsError). Returns the recording's path. The Recorder
    checks again when it opens the file; this lets a command fail before it plans."""
    from ..datasets.files import OutputLock

    if not _RUN_ID.match(str(run_id)):
        raise ValueError(f"run_id {run_id!r}: use letters, digits, '_', '-', '.' only")
    path = Path(logs_dir) / f"{run_id}.rrd"
    with OutputLock(path, "recording"):
        if path.exists():
            raise FileExistsError(f"run id {run_id!r} already has a recording at {path}; "
                                  "choose another run id (or move that file away)")
    return path


class Recorder:
    """Write one run to ``<logs_dir>/<run_id>.rrd`` (see the module docstring for the conventions).

    ``run_id`` defaults to :func:`default_run_id`. One writer per recording: the recorder holds the
    file's :class:`~maniskill_tooluse.datasets.files.OutputLock` until :meth:`close`, and a second
    recorder of the same run id (in any process) is refused with an
    :class:`~maniskill_tooluse.datasets.files.OutputLocked` naming the holder's pid (two writers of
    one file would interleave their messages into a file nobody can read). A finished recording of
    the same id is replaced when ``replace`` (the default), else refused with a FileExistsError, so a
    run id names one run. Use as a context manager, or call :meth:`close`: closing logs
    ``run_finished`` (with the stage timings of :meth:`stage`) unless the caller already did, then
    flushes the file. Leaving the ``with`` block through an exception first logs an ``error`` event
    with the traceback. Not thread-safe: log from one thread.
    """

    def __init__(self, run_id: str | None = None, logs_dir: str | Path = "logs", app_id: str = "maniskill_tooluse",
                 replace: bool = True):
        self.run_id = default_run_id() if run_id is None else str(run_id)
        if not _RUN_ID.match(self.run_id):
            raise ValueError(f"run_id {self.run_id!r}: use letters, digits, '_', '-', '.' only")
        self.path = Path(logs_dir) / f"{self.run_id}.rrd"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = OutputLock(self.path, "recording").acquire()
        if self.path.exists():
            if not replace:
                self._lock.release()
                raise FileExistsError(f"run id {self.run_id!r} already has a recording at {self.path}; "
                                      "choose another run id (or move that file away)")
            self.path.unlink()   # a reader holding the old file keeps reading the old file
        self.stage_seconds: dict[str, float] = {}
        self._closed = False
        self._finished = False
        self._n_errors = 0
        self._current: dict[str, int] = {}   # last step given per timeline (used when step is None)
        self._sim_time: tuple[int, float] | None = None   # (step, seconds) of the latest known step
        self._pose_buf: dict[str, dict] = {}   # body name -> buffered poses (see poses())
        self._styled: set[str] = set()         # force entities whose static style was logged
        self._rec = rr.RecordingStream(app_id, recording_id=self.run_id)
        self._rec.set_sinks(rr.FileSink(str(self.path)))
        self._rec.send_recording_name(self.run_id)
        self._rec.send_property("recorder", rr.AnyValues(
            run_id=self.run_id, format_version=FORMAT_VERSION, force_scale_m_per_N=FORCE_SCALE_M_PER_N))

    # --- time context -----------------------------------------------------------------------
    def _at(self, step: int | None, timeline: str = "step") -> None:
        """Set the rerun time context for the next rows: only ``timeline`` (and ``sim_time`` when known)."""
        if self._closed:
            raise RuntimeError(f"recorder {self.run_id} is closed")
        self._rec.reset_time()
        if step is None:
            return
        self._current[timeline] = step
        self._rec.set_time(timeline, sequence=step)
        if timeline == "step" and self._sim_time is not None and self._sim_time[0] == step:
            self._rec.set_time("sim_time", duration=self._sim_time[1])

    def _step_or_current(self, step, timeline: str, what: str) -> int:
        return self._current.get(timeline, 0) if step is None else _step(step, what)

    # --- geometry ---------------------------------------------------------------------------
    def body(self, name: str, body: Body, link_poses=None, color=None) -> list[str]:
        """Log a body's meshes once: entity ``world/<name>/<link>`` per link, holding that link's pieces'
        triangles in the LINK frame (metres), so later steps only log transforms.

        ``link_poses`` (L, 4, 4) world poses set the initial transforms (at the current step, 0 before
        any step); the rest pose at the origin (``body.fk(eye)``) when omitted. ``color``: RGB(A) in
        0..255 or 0..1, a palette colour picked by name when omitted. Returns the entity paths."""
        _check_name(name, "body")
        paths = link_paths(name, body)
        rgba = _rgba(color, name)
        self._at(None)
        for path, link in zip(paths, body.links):
            verts, tris, n = [], [], 0
            for piece in link.pieces:
                v, f = piece.mesh
                verts.append(v)
                tris.append(f + n)
                n += len(v)
            v, f = np.concatenate(verts), np.concatenate(tris)
            self._rec.log(path, rr.Mesh3D(vertex_positions=v.astype(np.float32), triangle_indices=f.astype(np.uint32),
                                          vertex_normals=_vertex_normals(v, f).astype(np.float32),
                                          albedo_factor=rgba), static=True)
        if link_poses is None:
            link_poses = body.fk(np.eye(4))[0]
        self.poses(name, body, link_poses, self._current.get("step", 0))
        return paths

    def static_mesh(self, name: str, vertices, triangles, color=None) -> str:
        """Log a fixed mesh in the world frame (metres) at ``world/<name>``: the table, a wall.
        ``vertices`` (n, 3), ``triangles`` (m, 3) vertex indices. Returns the entity path."""
        _check_name(name, "mesh")
        v = np.asarray(vertices, dtype=float).reshape(-1, 3)
        f = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"static_mesh {name!r}: triangle indices must lie in [0, {len(v)})")
        path = f"world/{name}"
        self._at(None)
        self._rec.log(path, rr.Mesh3D(vertex_positions=v.astype(np.float32), triangle_indices=f.astype(np.uint32),
                                      vertex_normals=_vertex_normals(v, f).astype(np.float32),
                                      albedo_factor=_rgba(color, name)), static=True)
        return path

    def scene(self, object_body: Body, tool_body: Body, tool_pose, fixtures=()) -> None:
        """Log a task's scene once: the object (at its rest pose) and the tool (``tool_pose``, 4x4 world)
        as bodies ``object`` and ``tool``, and each fixture (``fixtures``: (name, body, world pose) as
        an env's ``fixture_bodies()`` gives them) as a static mesh."""
        self.body("object", object_body)
        self.body("tool", tool_body, np.asarray(tool_pose)[None])
        for name, body, pose in fixtures:
            v, f = body.mesh(pose[None])
            self.static_mesh(name, v, f)

    # --- per-step data ----------------------------------------------------------------------
    def poses(self, name: str, body: Body, link_poses, step: int, sim_time: float | None = None) -> None:
        """Log the world pose (L, 4, 4) of every link of ``body`` at control ``step`` (and simulated time
        ``sim_time`` in seconds, remembered for other rows at the same step).

        Poses are buffered per body and written in columns every :data:`POSE_BUFFER_STEPS` steps or
        :data:`POSE_BUFFER_SECONDS` of wall time (and on :meth:`close`): one ``log`` per link and step
        costs ~0.1 ms, too slow for 10 links at 1000 steps. A process killed with SIGKILL loses at most
        that buffer of poses; scalars and events are written at once."""
        step = _step(step, f"poses({name!r})")
        paths = link_paths(_check_name(name, "body"), body)
        p = _poses(link_poses, len(paths), f"poses({name!r})")
        if self._closed:
            raise RuntimeError(f"recorder {self.run_id} is closed")
        if sim_time is not None:
            self._sim_time = (step, float(sim_time))
        self._current["step"] = step
        buf = self._pose_buf.get(name)
        if buf is not None and (buf["paths"] != paths or (sim_time is None) != (buf["sim"][0] is None)):
            self._flush_poses(name)
            buf = None
        if buf is None:
            buf = self._pose_buf[name] = {"paths": paths, "steps": [], "sim": [], "poses": [],
                                          "t0": time.monotonic()}
        buf["steps"].append(step)
        buf["sim"].append(None if sim_time is None else float(sim_time))
        buf["poses"].append(p)
        if len(buf["steps"]) >= POSE_BUFFER_STEPS or time.monotonic() - buf["t0"] > POSE_BUFFER_SECONDS:
            self._flush_poses(name)

    def poses_series(self, name: str, body: Body, link_poses, steps, sim_times=None) -> None:
        """Log many steps at once, e.g. after a rollout: ``link_poses`` (T, L, 4, 4) world poses at
        control ``steps`` (T,) integers, ``sim_times`` (T,) seconds or None."""
        paths = link_paths(_check_name(name, "body"), body)
        p = np.asarray(link_poses, dtype=float)
        steps = np.asarray(steps)
        if steps.ndim != 1 or not np.issubdtype(steps.dtype, np.integer):
            raise TypeError(f"poses_series({name!r}): steps must be a 1-D integer array, got {steps.dtype} {steps.shape}")
        if p.shape != (len(steps), len(paths), 4, 4):
            raise ValueError(f"poses_series({name!r}): link_poses must have shape "
                             f"({len(steps)}, {len(paths)}, 4, 4), got {p.shape}")
        st = None if sim_times is None else np.asarray(sim_times, dtype=float).reshape(len(steps))
        if self._closed:
            raise RuntimeError(f"recorder {self.run_id} is closed")
        if name in self._pose_buf:
            self._flush_poses(name)
        if len(steps):
            self._current["step"] = int(steps[-1])
            if st is not None:
                self._sim_time = (int(steps[-1]), float(st[-1]))
            self._send_poses(paths, p, steps, st)

    def _flush_poses(self, name: str | None = None) -> None:
        for key in ([name] if name is not None else list(self._pose_buf)):
            buf = self._pose_buf.pop(key, None)
            if buf and buf["steps"]:
                sims = None if buf["sim"][0] is None else np.array(buf["sim"])
                self._send_poses(buf["paths"], np.stack(buf["poses"]), np.array(buf["steps"]), sims)

    def _send_poses(self, paths, p: np.ndarray, steps: np.ndarray, sim_times: np.ndarray | None) -> None:
        indexes = [rr.TimeColumn("step", sequence=np.asarray(steps, dtype=np.int64))]
        if sim_times is not None:
            indexes.append(rr.TimeColumn("sim_time", duration=sim_times))
        for li, path in enumerate(paths):
            # A flat row-major 9-vector per row: rerun converts it ~50x faster than a batch of 3x3
            # arrays (it stores matrices column-major either way).
            rot = np.ascontiguousarray(p[:, li, :3, :3]).reshape(-1, 9).astype(np.float32)
            cols = rr.Transform3D.columns(translation=p[:, li, :3, 3].astype(np.float32), mat3x3=rot)
            self._rec.send_columns(path, indexes=indexes, columns=cols)

    def trajectory(self, name: str, points, step: int | None = None, color=None) -> str:
        """Log a path (N, 3) in the world frame (metres) as a line strip at ``world/paths/<name>``.
        Without ``step`` it is static (shown at all times; a later static call replaces it); with
        ``step`` it belongs to that step (keep one name either static or timed). Returns the path."""
        _check_name(name, "trajectory")
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        path = f"world/paths/{name}"
        strip = rr.LineStrips3D([pts.astype(np.float32)], radii=LINE_RADIUS_M, colors=_rgba(color, name))
        if step is None:
            self._at(None)
            self._rec.log(path, strip, static=True)
        else:
            self._at(_step(step, f"trajectory({name!r})"))
            self._rec.log(path, strip)
        return path

    def scalar(self, name: str, value: float, step: int | None = None, *, timeline: str = "step") -> None:
        """Log a number on ``timeline`` (``step`` or ``iteration``, see the module docstring for names).
        Without ``step``: the last step given on that timeline by any call (0 if none yet)."""
        _check_name(name, "scalar")
        if name.split("/")[0] in _RESERVED:
            raise ValueError(f"scalar name {name!r}: top-level {', '.join(_RESERVED)} are reserved")
        if not _KIND.match(timeline) or timeline in ("log_time", "sim_time"):
            raise ValueError(f"timeline {timeline!r}: use a lower_snake_case name such as 'step' or 'iteration'")
        self._at(self._step_or_current(step, timeline, f"scalar({name!r})"), timeline)
        self._rec.log(name, rr.Scalars(float(value)))

    def force(self, name: str, point, force, step: int) -> str:
        """Log a force (3,) in newtons acting at ``point`` (3,) (world frame, metres) at ``step``, drawn as
        an arrow of :data:`FORCE_SCALE_M_PER_N` m/N at ``world/forces/<name>``. Returns the path."""
        _check_name(name, "force")
        p = np.asarray(point, dtype=float).reshape(3)
        f = np.asarray(force, dtype=float).reshape(3)
        path = f"world/forces/{name}"
        step = _step(step, f"force({name!r})")
        if path not in self._styled:
            # Style once as static components: per-step rows then carry only origin and vector, which
            # makes a force ~3x cheaper to log (the viewer merges static and timed components).
            self._at(None)
            self._rec.log(path, rr.Arrows3D.from_fields(radii=[LINE_RADIUS_M], colors=[(230, 30, 30, 255)]), static=True)
            self._styled.add(path)
        self._at(step)
        self._rec.log(path, rr.Arrows3D.from_fields(origins=p[None].astype(np.float32),
                                                    vectors=(f * FORCE_SCALE_M_PER_N)[None].astype(np.float32)),
                      rr.AnyValues(force_N=f))
        return path

    # --- events -----------------------------------------------------------------------------
    def event(self, kind: str, message: str = "", step: int | None = None, level: str | None = None, **data) -> None:
        """Log an event on entity ``events`` (kinds and data in the module docstring). ``level``: one of
        :data:`LEVELS` (default ERROR for ``error``, INFO otherwise). ``data`` must be JSON-serialisable
        (numpy values are converted; other objects are stored as their ``str``)."""
        if not isinstance(kind, str) or not _KIND.match(kind):
            raise ValueError(f"event kind {kind!r}: use lower_snake_case, e.g. {', '.join(list(EVENT_KINDS)[:4])}")
        if level is None:
            level = "ERROR" if kind == "error" else "INFO"
        level = _LEVEL_ALIASES.get(str(level).upper(), str(level).upper())
        if level not in LEVELS:
            raise ValueError(f"event level {level!r} unknown; allowed: {', '.join(LEVELS)}")
        payload = json.dumps(data, default=json_default, sort_keys=True) if data else ""
        text = f"{kind}: {message}" if message else kind
        if payload:
            text += "  " + (payload if len(payload) <= 500 else payload[:497] + "...")
        if kind == "error" or level in ("ERROR", "CRITICAL"):
            self._n_errors += 1
        if kind == "run_finished":
            self._finished = True
        self._at(None if step is None else _step(step, f"event({kind!r})"))
        self._rec.log("events", rr.TextLog(text, level=level),
                      rr.AnyValues(event_kind=kind, event_message=str(message), event_data=payload or "{}"))

    @contextmanager
    def stage(self, name: str):
        """Time a stage of the run (wall seconds, summed over repeats); reported by ``run_finished``."""
        t0 = time.perf_counter()
        try:
            yield self
        finally:
            self.stage_seconds[name] = self.stage_seconds.get(name, 0.0) + time.perf_counter() - t0

    # --- end of the run ---------------------------------------------------------------------
    def flush(self) -> None:
        """Write buffered poses and push everything to the file now."""
        if not self._closed:
            self._flush_poses()
            self._rec.flush()

    def close(self) -> None:
        """Log ``run_finished`` unless already logged, flush and close the file. Idempotent."""
        if self._closed:
            return
        self._flush_poses()
        if not self._finished:
            self.event("run_finished", seconds=dict(self.stage_seconds),
                       status="error" if self._n_errors else "ok")
        self._closed = True
        self._rec.flush()
        self._rec.disconnect()
        self._lock.release()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is not None and not self._closed:
            self.event("error", f"{exc_type.__name__}: {exc}", exception=exc_type.__name__,
                       traceback="".join(traceback.format_exception(exc_type, exc, tb))[-4000:])
        self.close()

    def __repr__(self) -> str:
        return f"Recorder({self.run_id!r}, path={str(self.path)!r}{', closed' if self._closed else ''})"
