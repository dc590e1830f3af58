"""``tooluse-replay``: reports, --latest, --json, and clear errors (exit 2, no traceback)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

from maniskill_tooluse.recording import Recorder
from maniskill_tooluse.recording.cli import main


def _run(tmp_path, run_id, escape_step):
    with Recorder(run_id, logs_dir=tmp_path) as r:
        r.event("run_started", task="TapePulling", stage="evaluation")
        for s in range(10):
            r.scalar("robustness/unified", 1.0 - s / 10, s)
        r.event("object_escaped", step=escape_step)
    return tmp_path / f"{run_id}.rrd"


def test_report_and_json(tmp_path, capsys):
    path = _run(tmp_path, "one", 4)
    assert main([str(path)]) == 0
    out = capsys.readouterr().out
    assert "verdict: FAILED" in out and "object escaped: step 4" in out
    assert main([str(path), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert a["escape"]["step"] == 4 and a["lowest_robustness"]["step"] == 9


def test_latest_picks_the_newest(tmp_path, capsys):
    old = _run(tmp_path, "old", 3)
    new = _run(tmp_path, "new", 6)
    os.utime(old, (1e9, 1e9))
    assert main(["--latest", "--logs-dir", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["run_id"] == "new"
    assert main(["--latest", "--logs-dir", str(tmp_path / "empty")]) == 2
    assert "no .rrd recordings" in capsys.readouterr().err
    assert new.exists()


def test_missing_and_garbage_files_fail_clearly(tmp_path, capsys):
    assert main([str(tmp_path / "nope.rrd")]) == 2
    err = capsys.readouterr().err
    assert "no such file" in err and "Traceback" not in err
    garbage = tmp_path / "garbage.rrd"
    garbage.write_bytes(os.urandom(3000))
    empty = tmp_path / "empty.rrd"
    empty.write_bytes(b"")
    for f in (garbage, empty):
        assert main([str(f)]) == 2
        err = capsys.readouterr().err
        assert "not a readable rerun recording" in err and "Traceback" not in err
    # The installed command (a fresh process): one line on stderr, exit code 2.
    p = subprocess.run([sys.executable, "-m", "maniskill_tooluse.recording.cli", str(garbage)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr and p.stdout == ""
    assert p.stderr.strip().count("\n") == 0
