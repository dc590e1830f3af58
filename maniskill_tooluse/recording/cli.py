"""``tooluse-replay``: report what happened in a recorded run.

    tooluse-replay logs/<run-id>.rrd [--json] [--escape-distance 0.15]
    tooluse-replay --latest [--logs-dir logs] [--json]

Prints the report of :func:`maniskill_tooluse.recording.replay.analyse` (``--json``: the dict as JSON).
Exit codes: 0 report printed (a damaged or cut-short file is reported, verdict TRUNCATED or CRASHED), 2
a bad argument, or the file is missing or not a readable recording (a one-line message on stderr, no
traceback).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from ..cli.args import Parser, real, requires
from ..config import user_error


def latest_recording(logs_dir: str | Path) -> Path:
    """The most recently modified ``*.rrd`` in ``logs_dir``."""
    from .replay import RecordingError

    d = Path(logs_dir)
    if not d.is_dir():
        raise RecordingError(f"{d}: no .rrd recordings found (no such folder)")
    files = sorted(d.glob("*.rrd"), key=lambda p: p.stat().st_mtime)
    if not files:
        raise RecordingError(f"{d}: no .rrd recordings found")
    return files[-1]


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="tooluse-replay", description="Read a run's rerun recording and report what went wrong.")
    ap.add_argument("path", nargs="?", help="recording file, e.g. logs/<run-id>.rrd")
    ap.add_argument("--latest", action="store_true", help="use the newest .rrd in --logs-dir")
    ap.add_argument("--logs-dir", help="directory searched by --latest (default: logs)")
    ap.add_argument("--json", action="store_true", help="print the analysis as JSON")
    ap.add_argument("--escape-distance", type=real(0.0, 10.0, low_open=True, unit="m"), default=None,
                    help="object-tool distance (m) counted as an escape when no event/flag says so "
                         "(default: the run's own, else 0.15)")
    requires(ap, argv, "--logs-dir", "--latest")

    @ap.check
    def _one_recording(a):
        return "give a recording path or --latest (not both)" if bool(a.path) == bool(a.latest) else None

    try:
        a = ap.parse_args(argv)
    except SystemExit as e:   # a bad argument (printed in one line) or --help
        return int(e.code or 0)
    from .replay import RecordingError, analyse, format_report, read_recording

    try:
        path = latest_recording(a.logs_dir or "logs") if a.latest else Path(a.path)
        if path.is_dir():
            raise RecordingError(f"{path} is a folder; give a .rrd file (or --latest --logs-dir {path})")
        report = analyse(read_recording(path), escape_distance=a.escape_distance)
    except RecordingError as exc:
        return user_error("tooluse-replay", exc)
    except OSError as exc:   # unreadable (permissions, I/O)
        return user_error("tooluse-replay", RecordingError(f"{a.path or a.logs_dir}: cannot be read ({exc.strerror or exc})"))
    try:
        print(json.dumps(report, indent=2, default=str) if a.json else format_report(report), flush=True)
    except BrokenPipeError:   # `tooluse-replay ... | head`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())   # no second error at exit
    return 0


if __name__ == "__main__":
    sys.exit(main())
