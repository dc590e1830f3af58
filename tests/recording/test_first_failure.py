"""Replay names the first thing that went wrong, with the step and the evidence the recording holds
(issue 23, item 8), and the stage a run reached rather than the one it started in. Each recording here
is written by hand with a known story, in the conventions tooluse-run follows."""
from __future__ import annotations

import numpy as np
import pytest
from recording_helpers import chain_body

from maniskill_tooluse.recording import Recorder, analyse, format_report, read_recording


def _planned(r: Recorder, feasible=None, check_passed=1):
    r.event("run_started", task="FishScooping", stage="plan", method="mee", seed=0)
    feasible = feasible or {"shovel": True, "fish_slice": True}
    r.event("tool_selected", "shovel", tool="shovel", values={t: 0.01 for t in feasible}, feasible=feasible)
    r.event("keyframe", "shovel", tool="shovel", robustness=0.01)
    r.event("plan_ready", "101 samples", n_waypoints=101, check_tried=5, check_passed=check_passed, cost=0.2)


def _execute(r: Recorder, n=100, motion=None, distance=0.03, push=None):
    """Object poses (a 4-link chain; ``motion(step) -> (x, y, z)`` of every link), tool distances and, with
    ``push(step) -> newtons``, a disturbance per step."""
    body = chain_body(4, "fish")
    motion = motion or (lambda s: (0.5, 0.0, 0.01))
    r.event("execution_started", control="robot")
    for s in range(n):
        poses = np.tile(np.eye(4), (4, 1, 1))
        poses[:, :3, 3] = motion(s)
        r.poses("object", body, poses, s, sim_time=0.01 * s)
        r.scalar("object/tool_distance", distance(s) if callable(distance) else distance, s)
        if push is not None:
            r.force("disturbance", [0.5, 0, 0.02], [push(s), 0, 0], s)
            r.scalar("disturbance/force_norm", push(s), s)


def _analysed(tmp_path, name="run"):
    a = analyse(read_recording(tmp_path / f"{name}.rrd"))
    return a, a["first_failure"], format_report(a)


def test_a_successful_run_has_no_failure_and_reports_the_stage_it_reached(tmp_path):
    with Recorder("run", logs_dir=tmp_path) as r:
        _planned(r)
        _execute(r)
        r.event("success", "True", value=True, stopped=False, reason="")
    a, ff, text = _analysed(tmp_path)
    assert ff is None and a["verdict"] == "success"
    assert (a["stage"], a["started_stage"]) == ("execution", "plan")   # not "stage: plan" for a run that executed
    assert "stage: execution (started as plan)" in text


def test_the_object_leaving_the_tool_is_named_with_its_step_force_and_robustness(tmp_path):
    with Recorder("run", logs_dir=tmp_path) as r:
        _planned(r)
        _execute(r, push=lambda s: 0.1 * s, distance=lambda s: 0.03 if s < 57 else 0.5)
        for s in range(57):
            r.scalar("robustness/unified", 0.02 - 0.0003 * abs(s - 40), s)
        r.event("object_escaped", step=57, reason="left the tool's escape region")
        r.event("success", "False", value=False, stopped=False, reason="")
    a, ff, text = _analysed(tmp_path)
    assert a["verdict"] == "failed"
    assert (ff["stage"], ff["step"]) == ("execution", 57) and "left the tool" in ff["what"]
    ev = ff["evidence"]
    assert ev["force_at_escape_N"] == pytest.approx(5.7)
    assert ev["lowest_robustness_before"]["step"] in (0, 56)   # the series' lowest before the escape
    assert ev["tool_distance_m"] == pytest.approx(0.5)
    assert ev["sim_time_s"] == pytest.approx(0.57)
    assert "first failure: the object left the tool at step 57" in text


def test_a_tracking_error_stops_execution_at_its_sample(tmp_path):
    reason = "tracking: at sample 42 (t = 0.42 s) the tcp is 12.0 mm / 0.010 rad from its target"
    with Recorder("run", logs_dir=tmp_path) as r:
        _planned(r)
        _execute(r, n=43)
        r.event("success", "False", value=False, stopped=True, reason=reason)
    _, ff, _ = _analysed(tmp_path)
    assert ff["step"] == 42 and "tracking error" in ff["what"] and ff["evidence"]["reason"] == reason


def test_a_fish_the_shovel_never_reached(tmp_path):
    """The issue's FishScooping run that never lifted the fish: "task not successful" said nothing. The
    object never moved: the tool never got to it, and the closest it came is the evidence."""
    with Recorder("run", logs_dir=tmp_path) as r:
        _planned(r)
        _execute(r, distance=lambda s: 0.30 - 0.001 * min(s, 60))
        r.event("success", "False", value=False, stopped=False, reason="")
    a, ff, _ = _analysed(tmp_path)
    assert "never moved the object" in ff["what"]
    assert ff["evidence"]["closest_tool_distance_m"] == pytest.approx(0.24)
    assert ff["evidence"]["closest_at_step"] == 60
    assert ff["evidence"]["object_moved_m"] == pytest.approx(0.0)


def test_a_fish_pushed_along_the_table_but_never_lifted(tmp_path):
    with Recorder("run", logs_dir=tmp_path) as r:
        _planned(r)
        _execute(r, motion=lambda s: (0.5 - 0.001 * s, 0.0, 0.01))
        r.event("success", "False", value=False, stopped=False, reason="")
    _, ff, _ = _analysed(tmp_path)
    assert "goal was not reached" in ff["what"] and "moved 9.9 cm" in ff["what"] and "rose at most 0.0 cm" in ff["what"]
    assert ff["evidence"]["final_position_m"] == pytest.approx([0.401, 0.0, 0.01])


def test_no_feasible_keyframe_is_a_planning_failure(tmp_path):
    with Recorder("run", logs_dir=tmp_path) as r:
        _planned(r, feasible={"shovel": False, "fish_slice": False})
        r.event("success", "False", value=False)
    _, ff, _ = _analysed(tmp_path)
    assert ff["stage"] == "plan" and "no candidate tool has a feasible keyframe" in ff["what"]
    assert ff["evidence"]["feasible"] == {"shovel": False, "fish_slice": False}


def test_a_plan_that_failed_its_check_comes_before_what_it_led_to(tmp_path):
    with Recorder("run", logs_dir=tmp_path) as r:
        _planned(r, check_passed=-1)
        _execute(r, n=30)
        r.event("object_escaped", step=20)
        r.event("success", "False", value=False, stopped=False, reason="")
    _, ff, text = _analysed(tmp_path)
    assert ff["stage"] == "plan" and "no candidate plan passed the execution check (5 tried)" in ff["what"]
    assert ff["then"]["step"] == 20 and "left the tool" in ff["then"]["what"]
    assert "then: the object left the tool at step 20" in text


def test_an_error_during_execution_is_the_first_failure_whatever_follows(tmp_path):
    with Recorder("run", logs_dir=tmp_path) as r:
        _planned(r)
        _execute(r, n=10)
        r.event("error", "controller error 31: collision current", step=9, code=31)
        r.event("object_escaped", step=9)
    a, ff, _ = _analysed(tmp_path)
    assert a["verdict"] == "error"
    assert (ff["stage"], ff["step"]) == ("execution", 9) and "controller error 31" in ff["what"]
    assert ff["evidence"] == {"code": 31}
