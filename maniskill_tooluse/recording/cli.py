"""``tooluse-replay``: report what happened in a recorded run.

    tooluse-replay logs/<run-id>.rrd [--json] [--escape-distance 0.15]
    tooluse-replay --latest [--logs-dir logs] [--json]

Prints the report of :func:`maniskill_tooluse.recording.replay.analyse` (``--json``: the dict as JSON).
Exit codes: 0 report printed, 2 the file is missing or not a readable recording (a one-line message on
stderr, no traceback).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .replay import RecordingError, analyse, format_report, read_recording


def latest_recording(logs_dir: str | Path) -> Path:
    """The most recently modified ``*.rrd`` in ``logs_dir``."""
    d = Path(logs_dir)
    files = sorted(d.glob("*.rrd"), key=lambda p: p.stat().st_mtime) if d.is_dir() else []
    if not files:
        raise RecordingError(f"{d}: no .rrd recordings found")
    return files[-1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tooluse-replay",
                                 description="Read a run's rerun recording and report what went wrong.")
    ap.add_argument("path", nargs="?", help="recording file, e.g. logs/<run-id>.rrd")
    ap.add_argument("--latest", action="store_true", help="use the newest .rrd in --logs-dir")
    ap.add_argument("--logs-dir", default="logs", help="directory searched by --latest (default: logs)")
    ap.add_argument("--json", action="store_true", help="print the analysis as JSON")
    ap.add_argument("--escape-distance", type=float, default=None,
                    help="object-tool distance (m) counted as an escape when no event/flag says so "
                         "(default: the run's own, else 0.15)")
    a = ap.parse_args(argv)
    if bool(a.path) == bool(a.latest):
        ap.error("give a recording path or --latest (not both)")
    try:
        path = latest_recording(a.logs_dir) if a.latest else Path(a.path)
        report = analyse(read_recording(path), escape_distance=a.escape_distance)
    except RecordingError as exc:
        print(f"tooluse-replay: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report, indent=2, default=str) if a.json else format_report(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
