"""Recording stage: every run writes ``logs/<run-id>.rrd`` with rerun; ``tooluse-replay`` reads it back.

Writing: :class:`Recorder` (conventions for entity paths, scalar names and event kinds are in
:mod:`maniskill_tooluse.recording.recorder`). Reading and failure analysis: :func:`read_recording`,
:func:`analyse`, :func:`format_report` in :mod:`maniskill_tooluse.recording.replay`.
"""
from .recorder import (EVENT_KINDS, FORCE_SCALE_M_PER_N, LEVELS, SCALAR_NAMES, NullRecorder, Recorder,
                       default_run_id, link_paths)
from .replay import Event, Recording, RecordingError, StaticMesh, analyse, format_report, read_recording

__all__ = ["EVENT_KINDS", "FORCE_SCALE_M_PER_N", "LEVELS", "SCALAR_NAMES", "NullRecorder", "Recorder",
           "default_run_id", "link_paths", "Event", "Recording", "RecordingError", "StaticMesh", "analyse",
           "format_report", "read_recording"]
