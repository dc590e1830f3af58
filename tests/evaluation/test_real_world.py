"""``tooluse-eval --real-world``: its hand-eye errors are what they say, bad arguments are one line, and
(slow) a tiny study writes the report with the command, the success rates beside the paper's and the
plot."""
from __future__ import annotations

import json

import numpy as np
import pytest

from maniskill_tooluse.evaluation.cli import main as eval_main
from maniskill_tooluse.evaluation.real_world import _sweep_levels, hand_eye_error

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_hand_eye_errors_have_the_drawn_spread_or_the_fixed_magnitude():
    import cv2

    rng = np.random.default_rng(0)
    sp, sr = np.array([1e-3, 2e-3, 0.5e-3]), np.radians([0.1, 0.2, 0.05])
    d = np.stack([hand_eye_error(rng, sp, sr) for _ in range(4000)])
    np.testing.assert_allclose(d[:, :3, 3].std(axis=0), sp, rtol=0.06)
    rv = np.stack([cv2.Rodrigues(x[:3, :3])[0].ravel() for x in d])
    np.testing.assert_allclose(rv.std(axis=0), sr, rtol=0.06)
    for _ in range(20):
        x = hand_eye_error(rng, sp, sr, magnitude=(np.radians(1.5), 6e-3))
        assert np.linalg.norm(x[:3, 3]) == pytest.approx(6e-3)
        assert np.linalg.norm(cv2.Rodrigues(x[:3, :3])[0]) == pytest.approx(np.radians(1.5))


def test_sweep_levels_parse():
    lv = _sweep_levels("0.5deg:2mm, 2deg:8mm")
    assert lv == [(pytest.approx(np.radians(0.5)), pytest.approx(2e-3)), (pytest.approx(np.radians(2)), pytest.approx(8e-3))]


@pytest.mark.parametrize("argv,needle", [
    (["--task", "TapePulling", "--real-world"], "--real-world is the paper's ScissorsHanging experiment"),
    (["--task", "ScissorsHanging", "--real-world", "--rig", "xarm7_suction"], "runs in simulation"),
    (["--task", "ScissorsHanging", "--real-world", "--runs", "2", "--sweep-runs", "3"], "--sweep-runs 3 is more than --runs 2"),
    (["--task", "ScissorsHanging", "--real-world", "--sweep", "1deg"], "--sweep must be levels such as 0.5deg:2mm"),
    (["--task", "ScissorsHanging", "--real-world", "--methods", "mee,vibes"], "unknown method 'vibes'"),
])
def test_bad_arguments_are_one_line(argv, needle, capsys, tmp_path):
    try:
        code = eval_main(argv + ["--out", str(tmp_path)])
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err and needle in err, err


@pytest.mark.slow
def test_a_tiny_study_writes_the_report(tmp_path, capsys):
    code = eval_main(["--task", "ScissorsHanging", "--real-world", "--methods", "norob", "--runs", "1", "--sweep-runs", "1",
                      "--sweep", "2deg:8mm", "--budget-scale", "0.3", "--out", str(tmp_path), "--no-progress"])
    assert code == 0, capsys.readouterr()
    d = tmp_path / "ScissorsHanging"
    text = (d / "real_world.md").read_text()
    assert "tooluse-eval --real-world --task ScissorsHanging" in text
    assert "| NoRob |" in text and "Paper (real rig, Table III)" in text and "real_world.png" in text
    assert (d / "real_world.png").stat().st_size > 10_000
    runs = json.loads((d / "real_world.json").read_text())["runs"]
    assert [r["level"] for r in runs] == ["base", "L0"]
    base, big = runs
    assert base["pose_error_mm"] < 2.0 and big["pose_error_mm"] > 5.0
    assert big["delta_rotation_deg"] == pytest.approx(2.0)


def test_the_reports_intervals_and_test_match_their_textbook_values():
    """Wilson's interval: 0 of 20 reaches z²/(n+z²) and 10 of 20 is 0.299–0.701; Fisher's exact test of the
    tea-tasting table (3 of 4 against 1 of 4) is 34/70 two-sided, a table against itself 1."""
    from maniskill_tooluse.evaluation.real_world_report import _fisher, _wilson

    lo, hi = _wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(1.96 ** 2 / (20 + 1.96 ** 2))
    assert _wilson(10, 20) == (pytest.approx(0.2993, abs=1e-4), pytest.approx(0.7007, abs=1e-4))
    assert _fisher(3, 4, 1, 4) == pytest.approx(34 / 70)
    assert _fisher(10, 20, 10, 20) == pytest.approx(1.0)
    assert _fisher(0, 5, 5, 5) == pytest.approx(2 / 252)   # the two most extreme tables of C(10,5)


def test_a_sweep_level_other_than_the_defaults_is_named_by_its_size():
    """Parts of the sweep are filed by level: the default levels by their index (the committed parts'
    names), any other level by its size, so a sweep with other levels cannot reuse another level's runs."""
    from maniskill_tooluse.evaluation.real_world import DEFAULT_SWEEP, _level_label, _sweep_levels

    default = _sweep_levels(DEFAULT_SWEEP)
    assert [_level_label(i, lv) for i, lv in enumerate(default)] == [f"L{i}" for i in range(len(default))]
    assert _level_label(0, _sweep_levels("0.3deg:1mm")[0]) == "L0.3deg-1mm"
    assert _level_label(1, default[0]) == "L0.1deg-0.5mm"      # a default level at another place in the list
