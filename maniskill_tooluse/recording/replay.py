"""Read a run's ``.rrd`` file back and say what went wrong.

:func:`read_recording` turns the file into plain numpy data (:class:`Recording`): events, scalar series,
per-entity pose series, static meshes, trajectories and forces, following the conventions of
:mod:`maniskill_tooluse.recording.recorder`. It reads with ``rerun.chunk.RrdReader(path).stream()`` and
each chunk's pyarrow record batch (rerun-sdk 0.41 has no ``rerun.dataframe.load_recording``).

A file whose writer died mid-write (killed, out of disk) can end in a partial message; rerun then
refuses the whole file, so the reader falls back to the longest prefix of complete messages and says
how many bytes it dropped. A file without rerun's footer was never closed: the process was killed or
crashed natively (a normal interpreter exit, even through an exception, writes the footer).

:func:`analyse` condenses a recording into a JSON-able dict (tool choice, success, escape step, lowest
robustness, disturbance statistics, stage timings, errors, a list of problems and a verdict);
:func:`format_report` prints it.
"""
from __future__ import annotations

import json
import math
import os
import re
import struct
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .recorder import FORCE_SCALE_M_PER_N

#: Default escape distance (m) for the ``object/tool_distance`` fallback; a run can set its own with
#: ``run_started`` data ``escape_distance``, the CLI with ``--escape-distance``.
DEFAULT_ESCAPE_DISTANCE_M = 0.15
_ROW_ID = "rerun.controls.RowId"
_NON_STEP_INDEXES = ("log_time", "sim_time")


class RecordingError(Exception):
    """The file is missing or is not a readable rerun recording."""


@dataclass
class Event:
    kind: str
    message: str
    step: int | None
    data: dict
    level: str
    text: str
    time: float | None = None   # wall clock, Unix seconds


@dataclass
class StaticMesh:
    path: str                   # entity path, e.g. "world/tool/handle"
    vertices: np.ndarray        # (n, 3) metres, in the entity's frame (link frame for body links)
    triangles: np.ndarray       # (m, 3) vertex indices
    color: tuple | None = None  # RGBA 0..255


@dataclass
class Recording:
    path: Path
    run_id: str | None = None
    app_id: str | None = None
    file_bytes: int = 0
    closed_cleanly: bool | None = None      # None when the framing could not be checked
    truncated_bytes: int = 0                # bytes dropped from a partial last message
    damage: str | None = None               # what is wrong with the file's end (Framing.problem)
    properties: dict = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    scalars: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)   # name -> (steps, values)
    scalar_timelines: dict[str, str] = field(default_factory=dict)                     # name -> timeline
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)     # path -> (steps, (N,4,4))
    sim_times: tuple[np.ndarray, np.ndarray] = field(
        default_factory=lambda: (np.zeros(0, np.int64), np.zeros(0)))                  # (steps, seconds)
    meshes: list[StaticMesh] = field(default_factory=list)
    trajectories: dict[str, list[tuple[int | None, np.ndarray]]] = field(default_factory=dict)
    forces: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)  # (steps, points, N)

    def events_of(self, kind: str) -> list[Event]:
        return [e for e in self.events if e.kind == kind]

    def sim_time_of(self, step: int | None) -> float | None:
        steps, secs = self.sim_times
        if step is None or not len(steps):
            return None
        i = np.searchsorted(steps, step)
        return float(secs[i]) if i < len(steps) and steps[i] == step else None


# --- file framing -------------------------------------------------------------------------------
#: rerun 0.41's footer after the end-of-stream message: (manifest offset u64, manifest length u64,
#: checksum u32, b"RRF2FOOT", version u32), 32 bytes, little-endian.
FOOTER_BYTES = 32
FOOTER_MAGIC = b"RRF2FOOT"


@dataclass
class Framing:
    """What the message framing of an ``.rrd`` says, read from headers alone (seeks, cheap).

    ``closed``: True when the file ends with the end-of-stream message and the footer that points
    back at it, exactly; False when it does not (never closed, or cut short); None when the file is not
    framed like a recording at all. ``prefix``: length of the prefix made of complete messages.
    ``problem``: what is wrong with the file's end, in words (None if nothing)."""
    closed: bool | None
    prefix: int
    problem: str | None = None
    tail_bytes: int = 0          # bytes after the last complete message (a partial one, or a cut footer)


def _scan_frames(path: Path) -> Framing:
    """The RRD layout (0.41): a 12-byte header ``RRF2`` + version + options, then messages each prefixed by
    (kind u64, length u64) little-endian; kind 0 is the end-of-stream message rerun writes on close,
    followed by the 32-byte footer (:data:`FOOTER_BYTES`). A file is whole only if its last message is
    that end-of-stream message and its length is exactly the footer's end."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        if size < 12 or fh.read(4) != b"RRF2":
            return Framing(None, 0, "not a rerun recording (no RRF2 header)")
        off = 12
        while off + 16 <= size:
            fh.seek(off)
            kind, length = struct.unpack("<QQ", fh.read(16))
            if kind > 16 or off + 16 + length > size:   # a partial (or garbled) last message
                return Framing(False, off, f"the last message is cut short ({size - off} of {16 + length} bytes)"
                               if kind <= 16 else "garbled bytes after the last complete message", size - off)
            if kind == 0:
                end = off + 16 + length
                fh.seek(end)
                footer = fh.read(FOOTER_BYTES)
                if len(footer) < FOOTER_BYTES:
                    return Framing(False, off, f"the file ends {len(footer)} bytes into rerun's {FOOTER_BYTES}-byte "
                                   "footer: its last bytes are missing", size - off)
                f_off, f_len = struct.unpack("<QQ", footer[:16])
                if footer[20:28] != FOOTER_MAGIC or (f_off, f_len) != (off + 16, length):
                    return Framing(False, off, "the footer after the end-of-stream message is damaged", size - off)
                if size > end + FOOTER_BYTES:
                    return Framing(False, off, f"{size - end - FOOTER_BYTES} bytes follow the footer (a second writer, "
                                   "or data appended to a closed recording)", size - off)
                return Framing(True, off)
            off += 16 + length
        if off < size:
            return Framing(False, off, f"the file ends {size - off} bytes into a message header", size - off)
        return Framing(False, off, None)


def _store_ids(reader) -> tuple[str | None, str | None]:
    """(application id, recording id) of the first recording store."""
    stores = reader.recordings()
    if not stores:
        return None, None
    return getattr(stores[0], "application_id", None), getattr(stores[0], "recording_id", None)


def _open_chunks(path: Path) -> tuple[list, Framing, int, tuple]:
    from rerun.chunk import RrdReader

    fr = _scan_frames(path)
    if fr.closed is None:
        raise RecordingError(f"{path}: not a readable rerun recording ({fr.problem})")
    prefix = fr.prefix
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # "no footer/manifest": reported as closed_cleanly instead
        try:
            reader = RrdReader(path)
            return reader.stream().to_chunks(), fr, 0, _store_ids(reader)
        except (RuntimeError, ValueError, OSError) as exc:
            first_error = exc
        size = path.stat().st_size
        if prefix <= 12 or prefix >= size:
            raise RecordingError(f"{path}: not a readable rerun recording ({' '.join(str(first_error).split())})") from None
        # Recover the complete messages before a partial tail.
        fd, tmp = tempfile.mkstemp(suffix=".rrd")
        try:
            with os.fdopen(fd, "wb") as out, open(path, "rb") as src:
                out.write(src.read(prefix))
            reader = RrdReader(tmp)
            return reader.stream().to_chunks(), fr, size - prefix, _store_ids(reader)
        except (RuntimeError, ValueError, OSError) as exc:
            raise RecordingError(f"{path}: not a readable rerun recording ({first_error}; "
                                 f"reading the first {prefix} bytes failed too: {exc})") from None
        finally:
            os.unlink(tmp)


# --- arrow helpers ------------------------------------------------------------------------------
def _row_keys(batch: pa.RecordBatch) -> np.ndarray:
    """(N, 2) uint64 (time, counter) of the rows' RowIds: lexicographic order = logging order."""
    col = batch.column(_ROW_ID)
    raw = np.frombuffer(col.buffers()[1], dtype=np.uint8)[col.offset * 16:(col.offset + len(col)) * 16]
    return raw.reshape(-1, 16).copy().view(">u8").astype(np.uint64)


def _first_per_row(col: pa.Array, width: int) -> np.ndarray:
    """(N, width) float array of the first instance of a list column per row (NaN where missing)."""
    n = len(col)
    if n and col.null_count == 0 and pc.all(pc.equal(pc.list_value_length(col), 1)).as_py():
        inner = col.flatten()
        if pa.types.is_fixed_size_list(inner.type):
            inner = inner.flatten()
        return inner.to_numpy(zero_copy_only=False).astype(float).reshape(n, width)
    out = np.full((n, width), np.nan)
    for i, v in enumerate(col.to_pylist()):
        if v:
            out[i] = np.asarray(v[0], float).ravel()[:width]
    return out


def _full_rows(col: pa.Array, width: int) -> np.ndarray:
    """(N, width) float array of a list column holding ``width`` plain values per row (NaN where not)."""
    n = len(col)
    if n and col.null_count == 0 and pc.all(pc.equal(pc.list_value_length(col), width)).as_py():
        return col.flatten().to_numpy(zero_copy_only=False).astype(float).reshape(n, width)
    out = np.full((n, width), np.nan)
    for i, v in enumerate(col.to_pylist()):
        if v is not None and len(v) == width:
            out[i] = v
    return out


def _first_values(col: pa.Array) -> list:
    """Python value of the first instance per row (None where missing)."""
    return [v[0] if v else None for v in col.to_pylist()]


def _step_index(batch: pa.RecordBatch, names: list[str]) -> tuple[str | None, np.ndarray | None]:
    """The chunk's step-like timeline (``step`` preferred) and its values."""
    tl = [t for t in names if t not in _NON_STEP_INDEXES]
    if not tl:
        return None, None
    name = "step" if "step" in tl else tl[0]
    return name, batch.column(name).to_numpy(zero_copy_only=False).astype(np.int64)


def _seconds(col: pa.Array) -> np.ndarray:
    """duration[ns] or timestamp[ns] column to float seconds."""
    return pc.cast(col, pa.int64()).to_numpy(zero_copy_only=False).astype(float) * 1e-9


class _Series:
    """Rows of one entity collected over chunks; finalised sorted by (step, logging order), one row per
    step (the last logged wins, as the viewer shows it)."""

    def __init__(self):
        self.steps, self.keys, self.values = [], [], []

    def add(self, steps, keys, values):
        self.steps.append(steps)
        self.keys.append(keys)
        self.values.append(values)

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        steps = np.concatenate(self.steps)
        keys = np.concatenate(self.keys)
        vals = np.concatenate(self.values)
        order = np.lexsort((keys[:, 1], keys[:, 0], steps))
        steps, vals = steps[order], vals[order]
        last = np.append(steps[1:] != steps[:-1], True)
        return steps[last], vals[last]


# --- reading ------------------------------------------------------------------------------------
def read_recording(path: str | os.PathLike) -> Recording:
    """Read a ``.rrd`` written by :class:`~maniskill_tooluse.recording.recorder.Recorder`.
    Raises :class:`RecordingError` for a missing or unreadable file."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    chunks, framing, dropped, (app_id, recording_id) = _open_chunks(path)
    rec = Recording(path=path, app_id=app_id, run_id=recording_id, file_bytes=path.stat().st_size,
                    closed_cleanly=framing.closed, truncated_bytes=dropped, damage=framing.problem)
    scalars: dict[str, _Series] = {}
    poses: dict[str, _Series] = {}
    forces: dict[str, _Series] = {}
    sim = _Series()
    events: list[tuple[tuple, Event]] = []
    meshes: dict[str, tuple[tuple, StaticMesh]] = {}
    trajs: dict[str, list[tuple[tuple, int | None, np.ndarray]]] = {}
    for chunk in chunks:
        entity = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        names = set(batch.schema.names)
        if not batch.num_rows:
            continue
        keys = _row_keys(batch)
        tl, steps = _step_index(batch, chunk.timeline_names)
        if entity.startswith("__properties"):
            if entity != "__properties":
                rec.properties[entity.split("/", 1)[-1]] = {
                    n: _first_values(batch.column(n))[-1] for n in batch.schema.names if n != _ROW_ID}
            continue
        if steps is not None and tl == "step" and "sim_time" in names:
            sim.add(steps, keys, _seconds(batch.column("sim_time")))
        if "Scalars:scalars" in names:
            vals = _first_per_row(batch.column("Scalars:scalars"), 1)[:, 0]
            if steps is None:   # logged without any timeline (not by our Recorder): use row order
                tl, steps = "row", np.arange(len(vals), dtype=np.int64)
            scalars.setdefault(entity, _Series()).add(steps, keys, vals)
            rec.scalar_timelines[entity] = tl
        if "Transform3D:translation" in names or "Transform3D:mat3x3" in names or "Transform3D:quaternion" in names:
            if steps is not None:
                poses.setdefault(entity, _Series()).add(steps, keys, _transforms(batch))
        if "TextLog:text" in names:
            for k, ev in zip(keys, _events(batch, steps if tl == "step" else None)):
                events.append((tuple(k), ev))
        if "Mesh3D:vertex_positions" in names:
            i = int(np.lexsort((keys[:, 1], keys[:, 0]))[-1])
            m = _mesh(batch, i, entity)
            if entity not in meshes or meshes[entity][0] < tuple(keys[i]):
                meshes[entity] = (tuple(keys[i]), m)
        if "LineStrips3D:strips" in names:
            for j, strips in enumerate(batch.column("LineStrips3D:strips").to_pylist()):
                if strips:
                    pts = np.asarray(strips[0], dtype=float).reshape(-1, 3)
                    trajs.setdefault(entity.removeprefix("world/paths/"), []).append(
                        (tuple(keys[j]), None if steps is None else int(steps[j]), pts))
        if "Arrows3D:vectors" in names and steps is not None:
            vec = _first_per_row(batch.column("Arrows3D:vectors"), 3)
            # force_N (exact newtons) is a 3-value batch per row; older/foreign arrows only have the
            # display vector, scaled by FORCE_SCALE_M_PER_N.
            f = _full_rows(batch.column("force_N"), 3) if "force_N" in names else vec / FORCE_SCALE_M_PER_N
            o = _first_per_row(batch.column("Arrows3D:origins"), 3) if "Arrows3D:origins" in names \
                else np.zeros_like(vec)
            forces.setdefault(entity.removeprefix("world/forces/"), _Series()).add(
                steps, keys, np.concatenate([o, f], axis=1))
    rec.scalars = {k: s.finish() for k, s in sorted(scalars.items())}
    rec.poses = {k: s.finish() for k, s in sorted(poses.items())}
    for name, s in sorted(forces.items()):
        st, v = s.finish()
        rec.forces[name] = (st, v[:, :3], v[:, 3:])
    if sim.steps:
        rec.sim_times = sim.finish()
    rec.events = [e for _, e in sorted(events, key=lambda t: t[0])]
    rec.meshes = [m for _, (_, m) in sorted(meshes.items())]
    rec.trajectories = {k: [(s, p) for _, s, p in sorted(v, key=lambda t: t[0])] for k, v in sorted(trajs.items())}
    rec.run_id = rec.properties.get("recorder", {}).get("run_id", rec.run_id)
    return rec


def _transforms(batch: pa.RecordBatch) -> np.ndarray:
    """(N, 4, 4) poses from Transform3D columns (translation, mat3x3 column-major, or quaternion xyzw)."""
    n = batch.num_rows
    T = np.tile(np.eye(4), (n, 1, 1))
    names = batch.schema.names
    if "Transform3D:translation" in names:
        t = _first_per_row(batch.column("Transform3D:translation"), 3)
        ok = ~np.isnan(t).any(axis=1)
        T[ok, :3, 3] = t[ok]
    if "Transform3D:mat3x3" in names:
        m = _first_per_row(batch.column("Transform3D:mat3x3"), 9)
        ok = ~np.isnan(m).any(axis=1)
        T[ok, :3, :3] = m[ok].reshape(-1, 3, 3).transpose(0, 2, 1)
    elif "Transform3D:quaternion" in names:
        from scipy.spatial.transform import Rotation

        q = _first_per_row(batch.column("Transform3D:quaternion"), 4)
        ok = ~np.isnan(q).any(axis=1)
        if ok.any():
            T[ok, :3, :3] = Rotation.from_quat(q[ok]).as_matrix()
    return T


def _events(batch: pa.RecordBatch, steps: np.ndarray | None) -> list[Event]:
    names = batch.schema.names
    texts = _first_values(batch.column("TextLog:text"))
    n = len(texts)
    get = (lambda c: _first_values(batch.column(c)) if c in names else [None] * n)
    levels, kinds, msgs, datas = get("TextLog:level"), get("event_kind"), get("event_message"), get("event_data")
    times = _seconds(batch.column("log_time")) if "log_time" in names else [None] * n
    out = []
    for i in range(n):
        text = texts[i] or ""
        kind, msg = kinds[i], msgs[i]
        if kind is None:   # a plain TextLog (not written by Recorder.event): parse "kind: message"
            head, sep, rest = text.partition(": ")
            kind, msg = (head, rest) if sep and " " not in head else ("log", text)
        try:
            data = json.loads(datas[i]) if datas[i] else {}
        except json.JSONDecodeError:
            data = {"raw": datas[i]}
        out.append(Event(kind=kind, message=msg or "", step=None if steps is None else int(steps[i]),
                         data=data if isinstance(data, dict) else {"value": data},
                         level=levels[i] or "INFO", text=text,
                         time=None if times[i] is None else float(times[i])))
    return out


def _mesh(batch: pa.RecordBatch, i: int, entity: str) -> StaticMesh:
    row = batch.slice(i, 1)
    v = np.asarray(row.column("Mesh3D:vertex_positions").to_pylist()[0], dtype=float).reshape(-1, 3)
    if "Mesh3D:triangle_indices" in row.schema.names and row.column("Mesh3D:triangle_indices")[0].is_valid:
        f = np.asarray(row.column("Mesh3D:triangle_indices").to_pylist()[0], dtype=np.int64).reshape(-1, 3)
    else:
        f = np.arange(len(v), dtype=np.int64).reshape(-1, 3)
    color = None
    for col in ("Mesh3D:albedo_factor", "Mesh3D:vertex_colors"):
        if col in row.schema.names and row.column(col)[0].is_valid:
            c = row.column(col).to_pylist()[0]
            if c:
                u = int(c[0])
                color = ((u >> 24) & 255, (u >> 16) & 255, (u >> 8) & 255, u & 255)
                break
    return StaticMesh(entity, v, f, color)


# --- analysis -----------------------------------------------------------------------------------
def _f(x):
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else float(x)


def _escape(rec: Recording, escape_distance: float) -> dict | None:
    ev = rec.events_of("object_escaped")
    if ev:
        e = ev[0]
        step = e.data.get("step", e.step)
        return {"step": None if step is None else int(step), "source": "event", "message": e.message}
    if "object/escaped" in rec.scalars:
        steps, vals = rec.scalars["object/escaped"]
        hit = np.nonzero(vals >= 0.5)[0]
        if len(hit):
            return {"step": int(steps[hit[0]]), "source": "object/escaped", "message": ""}
    if "object/tool_distance" in rec.scalars:
        steps, d = rec.scalars["object/tool_distance"]
        near = np.nonzero(d <= 0.5 * escape_distance)[0]
        if len(near):
            far = np.nonzero((d > escape_distance) & (np.arange(len(d)) > near[0]))[0]
            if len(far):
                return {"step": int(steps[far[0]]), "source": "object/tool_distance",
                        "message": f"distance {d[far[0]]:.3f} m > {escape_distance:.3f} m "
                                   f"(was {d[near[0]]:.3f} m at step {int(steps[near[0]])})"}
    return None


def analyse(rec: Recording, escape_distance: float | None = None) -> dict:
    """Condense a recording into a JSON-able report dict (see the module docstring).

    The escape step comes from the first ``object_escaped`` event, else the first step where the
    ``object/escaped`` scalar is 1, else the first step where ``object/tool_distance`` exceeds
    ``escape_distance`` (m; argument > ``run_started`` data ``escape_distance`` > 0.15 m) after having been
    within half of it."""
    started = rec.events_of("run_started")
    start = started[0].data if started else {}
    if escape_distance is None:
        escape_distance = float(start.get("escape_distance", DEFAULT_ESCAPE_DISTANCE_M))
    out: dict = {"run_id": rec.run_id, "path": str(rec.path), "file_bytes": rec.file_bytes,
                 "closed_cleanly": rec.closed_cleanly, "truncated_bytes": rec.truncated_bytes,
                 "task": start.get("task")}
    out["started_stage"], out["stage"] = _stages(rec)   # the stage reached, not the one it started in
    problems: list[str] = []

    # Tool choice: the last tool_selected event wins.
    sel = rec.events_of("tool_selected")
    out["tool"] = ({"chosen": sel[-1].data.get("tool"), "values": sel[-1].data.get("values", {}),
                    "feasible": sel[-1].data.get("feasible", {})} if sel else
                   {"chosen": start.get("tool"), "values": {}, "feasible": {}})

    # Steps seen on the step timeline (poses first, else every step-indexed series).
    step_sets = [s for s, _ in rec.poses.values()] or \
                [s for n, (s, _) in rec.scalars.items() if rec.scalar_timelines.get(n) == "step"]
    all_steps = np.unique(np.concatenate(step_sets)) if step_sets else np.zeros(0, np.int64)
    out["steps"] = {"count": int(len(all_steps)), "first": int(all_steps[0]) if len(all_steps) else None,
                    "last": int(all_steps[-1]) if len(all_steps) else None}

    esc = _escape(rec, escape_distance)
    if esc is not None:
        esc["sim_time"] = rec.sim_time_of(esc["step"])
        esc["escape_distance_m"] = escape_distance
    out["escape"] = esc

    succ = rec.events_of("success")
    out["success"] = {"value": succ[-1].data.get("value"), "step": succ[-1].step} if succ else None

    # Robustness series: minimum and where it happened.
    rob = {}
    for name, (steps, vals) in rec.scalars.items():
        if name.startswith("robustness/") and len(vals):
            i = int(np.nanargmin(vals)) if not np.isnan(vals).all() else 0
            rob[name] = {"min": _f(vals[i]), "min_step": int(steps[i]), "first": _f(vals[0]), "last": _f(vals[-1]),
                         "count": int(len(vals)), "timeline": rec.scalar_timelines.get(name)}
    out["robustness"] = rob
    key = "robustness/unified" if "robustness/unified" in rob else next(
        (n for n in rob if n != "robustness/status"), None)
    out["lowest_robustness"] = ({"name": key, "value": rob[key]["min"], "step": rob[key]["min_step"]}
                                if key else None)

    # Disturbances: force arrows, and the force_norm scalar.
    dist = {}
    for name, (steps, _, f) in rec.forces.items():
        nrm = np.linalg.norm(f, axis=1)
        i = int(np.nanargmax(nrm))
        dist[name] = {"count": int(len(nrm)), "max_N": _f(nrm[i]), "max_step": int(steps[i]),
                      "mean_N": _f(np.nanmean(nrm)), "first_step": int(steps[0]), "last_step": int(steps[-1])}
        if esc is not None and esc["step"] is not None:
            before = np.nonzero(steps <= esc["step"])[0]
            dist[name]["at_escape_N"] = _f(nrm[before[-1]]) if len(before) else None
    if "disturbance/force_norm" in rec.scalars:
        steps, nrm = rec.scalars["disturbance/force_norm"]
        i = int(np.nanargmax(nrm))
        dist["disturbance/force_norm"] = {"count": int(len(nrm)), "max_N": _f(nrm[i]), "max_step": int(steps[i]),
                                          "mean_N": _f(np.nanmean(nrm)), "first_step": int(steps[0]),
                                          "last_step": int(steps[-1])}
        if esc is not None and esc["step"] is not None:
            before = np.nonzero(steps <= esc["step"])[0]
            dist["disturbance/force_norm"]["at_escape_N"] = _f(nrm[before[-1]]) if len(before) else None
    out["disturbance"] = dist

    # Wall time per stage.
    fin = rec.events_of("run_finished")
    secs = {}
    if fin:
        d = fin[-1].data
        src = d.get("seconds") if isinstance(d.get("seconds"), dict) else d
        secs = {k: float(v) for k, v in src.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    out["wall_time_s"] = secs
    times = [e.time for e in rec.events if e.time is not None]
    out["event_span_s"] = (max(times) - min(times)) if len(times) >= 2 else None
    out["finished"] = {"status": fin[-1].data.get("status"), "step": fin[-1].step} if fin else None

    errs = [e for e in rec.events if e.kind == "error" or e.level in ("ERROR", "CRITICAL")]
    warns = [e for e in rec.events if e.level == "WARN" and e not in errs]
    brief = (lambda e: {"kind": e.kind, "message": e.message, "step": e.step, "level": e.level,
                        "data": {k: v for k, v in e.data.items() if k != "traceback"}})
    out["errors"] = [brief(e) for e in errs]
    out["warnings"] = [brief(e) for e in warns]
    counts: dict[str, int] = {}
    for e in rec.events:
        counts[e.kind] = counts.get(e.kind, 0) + 1
    out["event_counts"] = counts
    out["series"] = {"scalars": sorted(rec.scalars), "poses": len(rec.poses), "meshes": len(rec.meshes),
                     "trajectories": sorted(rec.trajectories), "forces": sorted(rec.forces)}

    # Integrity before any verdict: a file whose end is missing or damaged holds less than the run
    # wrote, whatever its events say.
    integrity = None
    if rec.truncated_bytes:
        integrity = f"the file ends in a partial message ({rec.truncated_bytes} bytes dropped): the writer died mid-write"
    elif rec.damage:
        integrity = rec.damage
    elif rec.closed_cleanly is False:
        integrity = "the recording was never closed: the process was killed or crashed natively"
    out["integrity"] = {"ok": integrity is None, "problem": integrity}

    # What went wrong, most fundamental first.
    if integrity is not None:
        problems.append(integrity)
    if not fin:
        problems.append("no run_finished event: the run did not finish")
    for e in errs:
        problems.append(f"error{'' if e.step is None else f' at step {e.step}'}: {e.message or e.kind}")
    if esc is not None:
        where = "at an unknown step" if esc["step"] is None else f"at step {esc['step']}"
        if esc.get("sim_time") is not None:
            where += f" (sim {esc['sim_time']:.3f} s)"
        forces_at = [f"{n} {d['at_escape_N']:.1f} N" for n, d in dist.items() if d.get("at_escape_N") is not None]
        problems.append(f"object escaped {where}, found via {esc['source']}"
                        + (f"; force then: {', '.join(forces_at)}" if forces_at else ""))
    for e in rec.events_of("execution_stopped"):
        d = e.data
        what = "refused before any motion" if d.get("refused") else "stopped"
        problems.append(f"execution {what}{'' if e.step is None else f' at step {e.step}'}: {d.get('reason') or e.message}"
                        + (f"; suction {d['suction']}" if d.get("suction") else ""))
    if out["success"] is not None and not out["success"]["value"]:
        problems.append("task not successful (success = %s)" % out["success"]["value"])
    elif out["success"] is None and out["stage"] in ("execution", "evaluation"):
        problems.append("no success event")
    out["problems"] = problems
    out["first_failure"] = first_failure(rec, out)

    # "truncated": the run finished but its file lost its end; "crashed": it never finished.
    if not fin or (rec.closed_cleanly is False and not rec.damage and not rec.truncated_bytes):
        verdict = "crashed"
    elif integrity is not None:
        verdict = "truncated"
    elif errs:
        verdict = "error"
    elif esc is not None or (out["success"] is not None and not out["success"]["value"]) or out["first_failure"]:
        verdict = "failed"
    elif out["success"] is not None:
        verdict = "success"
    else:
        verdict = "finished"
    out["verdict"] = verdict
    return out


# --- the first failure --------------------------------------------------------------------------
#: An object that moved less than this (m) over an execution was never moved by the tool.
STILL_OBJECT_M = 0.005
_SAMPLE = re.compile(r"\bsample (\d+)")


def _stages(rec: Recording) -> tuple[str | None, str | None]:
    """(stage the run started as, furthest stage it reached): plan → execution (evaluation runs stay
    evaluation), from the events it logged."""
    started = rec.events_of("run_started")
    first = started[0].data.get("stage") if started else None
    kinds = {e.kind for e in rec.events}
    reached = first
    if kinds & {"tool_selected", "keyframe", "plan_ready"} and first in (None, "plan"):
        reached = "plan"
    if "execution_started" in kinds and reached != "evaluation":
        reached = "execution"
    return first, reached


def _stage_at(rec: Recording, event: Event) -> str | None:
    """The stage a run was in when ``event`` was logged."""
    first = None
    stage = None
    for e in rec.events:
        if e.kind == "run_started" and first is None:
            first = stage = e.data.get("stage")
        elif e.kind in ("tool_selected", "keyframe", "plan_ready") and stage in (None, "plan"):
            stage = "plan"
        elif e.kind == "execution_started" and stage != "evaluation":
            stage = "execution"
        if e is event:
            break
    return stage


def _track(rec: Recording, prefix: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps, (N, 3) mean link position, m, world) of a body logged under ``world/<prefix>/``."""
    paths = [p for p in rec.poses if p.startswith(f"world/{prefix}/")]
    if not paths:
        return None
    steps = rec.poses[paths[0]][0]
    same = [p for p in paths if np.array_equal(rec.poses[p][0], steps)]
    return steps, np.mean([rec.poses[p][1][:, :3, 3] for p in same], axis=0)


def _at_or_before(series: tuple[np.ndarray, np.ndarray] | None, step: int | None):
    if series is None or step is None:
        return None
    steps, vals = series
    k = np.nonzero(steps <= step)[0]
    return None if not len(k) else float(vals[k[-1]])


def _round(x, nd=4):
    return None if x is None else float(f"{x:.{nd}g}")


def _stopped_kind(reason: str) -> str:
    r = reason.lower()
    if r.startswith("tracking"):
        return "a tracking error"
    if "diverged" in r:
        return "the simulation diverged"
    if r.startswith("start"):
        return "the plan starts away from where the robot is"
    if "controller" in r or "error code" in r or "fault" in r:
        return "a controller fault"
    if "reach" in r or "ik" in r.split() or "joint" in r or "limit" in r:
        return "the robot cannot follow the plan"
    if "stop" in r:
        return "a stop"
    return "an execution stop"


def first_failure(rec: Recording, a: dict) -> dict | None:
    """The first thing that went wrong in a run, from what its recording holds: {stage, step, what,
    evidence} (and ``then``: what it led to). In pipeline order: an error; no feasible keyframe
    (planning); a plan executed although none of the candidates passed the planner's execution check;
    execution stopped (a tracking error, the robot unable to follow, a controller fault, a diverged
    simulation); the object leaving the tool (step, force, robustness then); the task failing without
    an escape (the object never moved by the tool, or moved but short of the goal). None for a
    successful run."""
    ff = _outcome_failure(rec, a)
    if ff is None or ff["stage"] == "plan" or ff["what"].startswith("error"):
        return ff
    ready = rec.events_of("plan_ready")
    if ready and ready[-1].data.get("check_passed") == -1:
        d = ready[-1].data
        ev = {k: d[k] for k in ("check_tried", "cost", "goal") if k in d}
        return {"stage": "plan", "step": None,
                "what": f"no candidate plan passed the execution check ({d.get('check_tried', '?')} tried); "
                        "the best was executed", "evidence": ev, "then": ff}
    return ff


def _outcome_failure(rec: Recording, a: dict) -> dict | None:
    evidence: dict = {}
    errs = [e for e in rec.events if e.kind == "error" or e.level in ("ERROR", "CRITICAL")]
    if errs:
        e = errs[0]
        evidence = {k: v for k, v in e.data.items() if k != "traceback"}
        return {"stage": _stage_at(rec, e), "step": e.step, "what": f"error: {e.message or e.kind}",
                "evidence": evidence}

    succ = rec.events_of("success")
    if succ and succ[-1].data.get("value") is True and a.get("escape") is None:
        return None
    sel = rec.events_of("tool_selected")
    if sel:
        d = sel[-1].data
        feasible, values = d.get("feasible") or {}, d.get("values") or {}
        chosen = d.get("tool")
        if feasible and not any(feasible.values()):
            return {"stage": "plan", "step": None, "what": "no candidate tool has a feasible keyframe",
                    "evidence": {"values": values, "feasible": feasible}}
        if chosen is not None and feasible.get(chosen) is False:
            ev = {"value": values.get(chosen), "feasible": feasible}
            for k in ("settled", "unsettled"):
                if isinstance(d.get(k), dict) and chosen in d[k]:
                    ev[k] = d[k][chosen]
            return {"stage": "plan", "step": None, "what": f"the chosen tool {chosen}'s keyframe is infeasible",
                    "evidence": ev}
    kinds = {e.kind for e in rec.events}
    first, reached = _stages(rec)
    if reached == "plan" and "plan_ready" not in kinds and not succ:
        return {"stage": "plan", "step": None, "what": "planning ended without a plan", "evidence": {}}

    replans = [{"attempt": e.data.get("attempt"), "reason": e.data.get("reason", e.message)}
               for e in rec.events_of("replan")]
    sd = succ[-1].data if succ else {}
    if sd.get("stopped") and sd.get("reason"):
        reason = str(sd["reason"])
        m = _SAMPLE.search(reason)
        ev = {"reason": reason}
        if replans:
            ev["earlier_attempts"] = replans
        return {"stage": "execution", "step": int(m.group(1)) if m else succ[-1].step,
                "what": f"execution stopped by {_stopped_kind(reason)}", "evidence": ev}

    obj = _track(rec, "object")
    dist_series = rec.scalars.get("object/tool_distance")
    rob_name = (a.get("lowest_robustness") or {}).get("name")
    esc = a.get("escape")
    if esc is not None:
        k = esc["step"]
        ev = {"source": esc["source"]}
        if esc.get("message"):
            ev["message"] = esc["message"]
        if esc.get("sim_time") is not None:
            ev["sim_time_s"] = _round(esc["sim_time"])
        forces = {n: dd["at_escape_N"] for n, dd in a.get("disturbance", {}).items() if dd.get("at_escape_N") is not None}
        if forces:   # the disturbance's norm when logged, else the first force arrow's
            name = "disturbance/force_norm" if "disturbance/force_norm" in forces else next(iter(forces))
            ev["force_at_escape_N"] = _round(forces[name])
        if k is not None and rob_name in rec.scalars:
            steps, vals = rec.scalars[rob_name]
            before = np.nonzero(steps <= k)[0]
            if len(before):
                i = before[np.nanargmin(vals[before])] if not np.isnan(vals[before]).all() else before[-1]
                ev["lowest_robustness_before"] = {"value": _round(vals[i]), "step": int(steps[i])}
        d = _at_or_before(dist_series, k)
        if d is not None:
            ev["tool_distance_m"] = _round(d)
        where = "at an unknown step" if k is None else f"at step {k}"
        return {"stage": reached or "execution", "step": k, "what": f"the object left the tool {where}",
                "evidence": ev}

    failed = (a.get("success") is not None and not a["success"]["value"]) or \
        (a.get("success") is None and reached in ("execution", "evaluation") and "run_finished" in kinds)
    if not failed:
        return None
    ev = {}
    if replans:
        ev["earlier_attempts"] = replans
    if dist_series is not None and len(dist_series[1]):
        i = int(np.nanargmin(dist_series[1]))
        ev["closest_tool_distance_m"] = _round(float(dist_series[1][i]))
        ev["closest_at_step"] = int(dist_series[0][i])
        ev["final_tool_distance_m"] = _round(float(dist_series[1][-1]))
    if rob_name in rec.scalars:
        ev["held_steps"] = int(len(rec.scalars[rob_name][0]))   # run.py logs robustness only while held
    if obj is not None and len(obj[0]) >= 2:
        steps, c = obj
        moved = float(np.linalg.norm(c[-1] - c[0]))
        rise = c[:, 2] - c[0, 2]
        top = int(np.argmax(rise))
        ev.update(object_moved_m=_round(moved), highest_rise_m=_round(float(rise[top])), highest_at_step=int(steps[top]),
                  final_position_m=[_round(float(x)) for x in c[-1]])
        if moved < STILL_OBJECT_M and float(np.ptp(c, axis=0).max()) < STILL_OBJECT_M:
            return {"stage": "execution", "step": None,
                    "what": f"the tool never moved the object (it moved {moved * 1e3:.1f} mm in {len(steps)} steps)",
                    "evidence": ev}
        return {"stage": reached or "execution", "step": int(steps[-1]),
                "what": (f"the task's goal was not reached: the object moved {moved * 100:.1f} cm and rose at most "
                         f"{max(0.0, float(rise[top])) * 100:.1f} cm (step {int(steps[top])})"),
                "evidence": ev}
    return {"stage": reached or "execution", "step": None, "what": "the task's goal was not reached", "evidence": ev}


def _evidence(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_evidence(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_evidence(x) for x in v) + "]"
    return str(v)


def _num(x, unit="", nd=3):
    return "-" if x is None else f"{x:.{nd}g}{unit}"


def format_report(a: dict) -> str:
    """A human-readable report of :func:`analyse`'s dict."""
    lines = []
    integ = a.get("integrity") or {"ok": bool(a["closed_cleanly"]), "problem": None}
    state = "closed cleanly" if integ["ok"] else ("DAMAGED" if a["closed_cleanly"] is None else "NOT closed cleanly")
    lines.append(f"run {a['run_id'] or '?'}   {a['path']}  ({a['file_bytes'] / 1e6:.2f} MB, {state})")
    if integ.get("problem"):
        lines.append(f"file: {integ['problem']}")
    lines.append(f"verdict: {a['verdict'].upper()}")
    ff = a.get("first_failure")
    if ff:
        where = ", ".join(x for x in (ff.get("stage"), None if ff.get("step") is None else f"step {ff['step']}") if x)
        lines.append(f"first failure: {ff['what']}" + (f"  [{where}]" if where else ""))
        if ff.get("evidence"):
            lines.append("  evidence: " + "; ".join(f"{k} {_evidence(v)}" for k, v in ff["evidence"].items()))
        then = ff.get("then")
        if then:
            where = ", ".join(x for x in (then.get("stage"), None if then.get("step") is None else f"step {then['step']}") if x)
            lines.append(f"  then: {then['what']}" + (f"  [{where}]" if where else ""))
            if then.get("evidence"):
                lines.append("  evidence: " + "; ".join(f"{k} {_evidence(v)}" for k, v in then["evidence"].items()))
    if a["task"] or a["stage"]:
        started = a.get("started_stage")
        lines.append(f"task: {a['task'] or '?'}   stage: {a['stage'] or '?'}"
                     + (f" (started as {started})" if started and started != a["stage"] else ""))
    tool = a["tool"]
    if tool["chosen"] or tool["values"]:
        vals = []
        for name, v in sorted(tool["values"].items(), key=lambda kv: -(kv[1] if isinstance(kv[1], (int, float)) else 0)):
            mark = "*" if name == tool["chosen"] else ""
            feas = tool["feasible"].get(name)
            vals.append(f"{name}{mark} {v:.4g}" if isinstance(v, (int, float)) else f"{name}{mark} {v}")
            if feas is False:
                vals[-1] += " (infeasible)"
        lines.append(f"tool: {tool['chosen'] or '?'}" + (f"   values: {', '.join(vals)}" if vals else ""))
    s = a["success"]
    lines.append("success: " + ("-" if s is None else f"{s['value']}" + ("" if s["step"] is None else f" (step {s['step']})")))
    e = a["escape"]
    if e is None:
        lines.append("object escaped: no")
    else:
        st = "?" if e["step"] is None else e["step"]
        lines.append(f"object escaped: step {st}" + ("" if e.get("sim_time") is None else f" (sim {e['sim_time']:.3f} s)")
                     + f", via {e['source']}" + (f" — {e['message']}" if e["message"] else ""))
    st = a["steps"]
    lines.append(f"steps: {st['count']}" + ("" if st["first"] is None else f" ({st['first']}..{st['last']})"))
    for name, r in a["robustness"].items():
        lines.append(f"{name}: lowest {_num(r['min'])} at {r['timeline'] or 'step'} {r['min_step']}"
                     f"  (first {_num(r['first'])}, last {_num(r['last'])}, {r['count']} values)")
    for name, d in a["disturbance"].items():
        lines.append(f"disturbance {name}: {d['count']} steps ({d['first_step']}..{d['last_step']}), "
                     f"max {_num(d['max_N'], ' N')} at step {d['max_step']}, mean {_num(d['mean_N'], ' N')}"
                     + ("" if d.get("at_escape_N") is None else f", at escape {_num(d['at_escape_N'], ' N')}"))
    if a["wall_time_s"]:
        lines.append("wall time: " + ", ".join(f"{k} {v:.2f} s" for k, v in a["wall_time_s"].items()))
    if a["errors"]:
        lines.append("errors:")
        lines += [f"  [{x['level']}] {x['kind']}{'' if x['step'] is None else ' @' + str(x['step'])}: {x['message']}"
                  for x in a["errors"]]
    if a["warnings"]:
        lines.append(f"warnings: {len(a['warnings'])}")
        lines += [f"  {x['kind']}: {x['message']}" for x in a["warnings"][:10]]
    lines.append("what went wrong:" + (" nothing found" if not a["problems"] else ""))
    lines += [f"  - {p}" for p in a["problems"]]
    return "\n".join(lines)
