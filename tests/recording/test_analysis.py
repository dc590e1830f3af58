"""Failure analysis on recordings with a known story: escape step (event and fallbacks), lowest
robustness, tool choice, timings, errors, crashed and truncated files."""
from __future__ import annotations

import shutil

import numpy as np
import pytest
from recording_helpers import chain_body, random_poses

from maniskill_tooluse.recording import Recorder, analyse, format_report, read_recording


def _episode(r: Recorder, n=200, escape_at=None, distance=None, escaped_flag=None, rng=None):
    """An episode whose robustness dips to its minimum 0.05 at step 123 and a push growing 0.1 N/step."""
    body = chain_body(4, "roll")
    P = random_poses(rng or np.random.default_rng(0), (n, 4))
    r.body("object", body, P[0])
    for s in range(n):
        r.poses("object", body, P[s], s, sim_time=0.01 * s)
        r.scalar("robustness/unified", 0.05 + abs(s - 123) * 0.01, s)
        r.force("push", [0, 0, 0.05], [0.1 * s, 0, 0], s)
        if distance is not None:
            r.scalar("object/tool_distance", distance(s), s)
        if escaped_flag is not None:
            r.scalar("object/escaped", float(s >= escaped_flag), s)
    if escape_at is not None:
        r.event("object_escaped", "fell off", step=escape_at)


def test_escape_from_event_and_summary(tmp_path):
    with Recorder("a1", logs_dir=tmp_path) as r:
        r.event("run_started", task="ScissorsHanging", stage="evaluation")
        r.event("tool_selected", tool="treble_hook",
                values={"coat_hook": 0.2, "treble_hook": 0.9, "slatwall_hook": 0.5})
        with r.stage("execute"):
            _episode(r, escape_at=150)
        r.event("success", value=False, step=199)
        r.event("run_finished", seconds={"plan": 1.5, "execute": 2.25})
    a = analyse(read_recording(tmp_path / "a1.rrd"))
    assert a["escape"]["step"] == 150 and a["escape"]["source"] == "event"
    assert a["escape"]["sim_time"] == pytest.approx(1.5)
    assert a["lowest_robustness"] == {"name": "robustness/unified", "value": pytest.approx(0.05), "step": 123}
    assert a["tool"]["chosen"] == "treble_hook" and a["tool"]["values"]["coat_hook"] == 0.2
    assert a["success"]["value"] is False and a["verdict"] == "failed"
    assert a["steps"] == {"count": 200, "first": 0, "last": 199}
    d = a["disturbance"]["push"]
    assert d["max_N"] == pytest.approx(19.9) and d["max_step"] == 199 and d["at_escape_N"] == pytest.approx(15.0)
    assert a["wall_time_s"] == {"plan": 1.5, "execute": 2.25}
    assert a["errors"] == [] and a["closed_cleanly"] is True
    text = format_report(a)
    assert "step 150" in text and "treble_hook*" in text and "lowest 0.05 at step 123" in text


def test_escape_from_the_escaped_flag(tmp_path):
    with Recorder("a2", logs_dir=tmp_path) as r:
        _episode(r, escaped_flag=77)
    a = analyse(read_recording(tmp_path / "a2.rrd"))
    assert (a["escape"]["step"], a["escape"]["source"]) == (77, "object/escaped")


def test_escape_from_the_tool_distance(tmp_path):
    # far at the start (object not yet caught), close while carried, far from step 140 on
    dist = (lambda s: 0.5 if s < 20 else (0.03 if s < 140 else 0.03 + 0.01 * (s - 139)))
    with Recorder("a3", logs_dir=tmp_path) as r:
        r.event("run_started", task="TapePulling", stage="execution", escape_distance=0.1)
        _episode(r, distance=dist)
    rec = read_recording(tmp_path / "a3.rrd")
    a = analyse(rec)   # escape_distance 0.1 from run_started: first d > 0.1 after the near phase
    first = next(s for s in range(20, 200) if dist(s) > 0.1)
    assert (a["escape"]["step"], a["escape"]["source"]) == (first, "object/tool_distance")
    assert analyse(rec, escape_distance=0.2)["escape"]["step"] == next(s for s in range(20, 200) if dist(s) > 0.2)
    assert "no success event" in " ".join(a["problems"])


def test_no_escape_success(tmp_path):
    with Recorder("a4", logs_dir=tmp_path) as r:
        _episode(r, distance=lambda s: 0.02, escaped_flag=10**6)
        r.event("success", value=True, step=199)
    a = analyse(read_recording(tmp_path / "a4.rrd"))
    assert a["escape"] is None and a["verdict"] == "success" and a["problems"] == []


def test_crashed_and_truncated_runs(tmp_path):
    r = Recorder("live", logs_dir=tmp_path)
    r.event("run_started", task="FishScooping", stage="execution")
    _episode(r, n=100)
    r.event("error", "PhysX blew up", step=99)
    r.flush()
    # A copy taken now is what a killed process leaves behind: no run_finished, no footer.
    shutil.copy(r.path, tmp_path / "killed.rrd")
    r.close()
    rec = read_recording(tmp_path / "killed.rrd")
    assert rec.closed_cleanly is False and rec.truncated_bytes == 0
    a = analyse(rec)
    assert a["verdict"] == "crashed" and a["errors"][0]["message"] == "PhysX blew up"
    assert any("never closed" in p for p in a["problems"]) and any("did not finish" in p for p in a["problems"])
    assert a["lowest_robustness"]["step"] == 99   # the dip at 123 was never reached
    # Cut into the last message: the complete messages before it are still read.
    data = (tmp_path / "killed.rrd").read_bytes()
    (tmp_path / "cut.rrd").write_bytes(data[:-50])
    cut = read_recording(tmp_path / "cut.rrd")
    assert cut.truncated_bytes > 0 and cut.events_of("run_started")
    assert "partial message" in " ".join(analyse(cut)["problems"])
