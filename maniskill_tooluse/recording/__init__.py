"""Recording stage: every run writes ``logs/<run-id>.rrd`` with rerun; ``tooluse-replay`` reads it back.

Writing: :class:`Recorder` (conventions for entity paths, scalar names and event kinds are in
:mod:`maniskill_tooluse.recording.recorder`). Reading and failure analysis: :func:`read_recording`,
:func:`analyse`, :func:`format_report` in :mod:`maniskill_tooluse.recording.replay`.
"""
_NAMES = {
    "EVENT_KINDS": "recorder", "FORCE_SCALE_M_PER_N": "recorder", "LEVELS": "recorder", "SCALAR_NAMES": "recorder",
    "Recorder": "recorder", "default_run_id": "recorder", "link_paths": "recorder", "check_run_id": "recorder",
    "Event": "replay", "Recording": "replay", "RecordingError": "replay", "StaticMesh": "replay", "analyse": "replay",
    "format_report": "replay", "read_recording": "replay",
}
__all__ = list(_NAMES)


def __getattr__(name):
    # Imported on first use: rerun and pyarrow take ~1.5 s, which `tooluse-replay --escape-distance nan`
    # (refused by its parser) should not pay.
    if name in _NAMES:
        import importlib

        return getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
