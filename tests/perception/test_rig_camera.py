"""The rig file's camera section (units, ranges, one clear line naming the key), the camera a rig gets,
and the camera pose source: a missing calibration refused before bring-up; on the sim-backed rig the
pick goes where the camera saw the scissors (slow)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from maniskill_tooluse.config import ConfigError
from maniskill_tooluse.execution.rig import load_rig

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _rig(tmp_path, edit):
    data = yaml.safe_load((ROOT / "hardware" / "sim_rig.yaml").read_text())
    edit(data["camera"])
    p = tmp_path / "rig.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


def test_the_shipped_rigs_describe_the_same_camera_in_si_units():
    a, b = load_rig("xarm7_suction").camera, load_rig("sim_rig").camera
    assert a.kind == "realsense" and (a.width, a.height, a.fps) == (848, 480, 30.0)
    np.testing.assert_allclose(a.mount[:3, 3], [0.065, 0.0, 0.020])
    assert a.look[2, 2] == pytest.approx(-1.0)                     # looking down
    np.testing.assert_allclose(a.keep_out, b.keep_out)
    np.testing.assert_allclose(a.keep_out[0], [[0.15, 0.30], [-0.10, 0.10], [0.28, 0.52]])


@pytest.mark.parametrize("edit,message", [
    (lambda c: c.__setitem__("kind", "kinect"), "key 'camera.kind': 'kinect' is not allowed; allowed: realsense, folder"),
    (lambda c: c.__setitem__("fps", 30), "key 'camera.fps': 30 has no unit"),
    (lambda c: c["look"].__setitem__("rpy", ["0 deg", "0 deg", "0 deg"]), "key 'camera.look': the TCP must point down"),
    (lambda c: c["keep_out"][0].__setitem__("x", ["300 mm", "150 mm"]), "key 'camera.keep_out[0]'"),
    (lambda c: c.__setitem__("kind", "folder"), "key 'camera.folder': is missing"),
    (lambda c: c.__setitem__("zoom", 2), "key 'camera.zoom': is not a known key here"),
])
def test_a_bad_camera_section_names_the_key(tmp_path, edit, message):
    with pytest.raises(ConfigError) as e:
        load_rig(_rig(tmp_path, edit))
    assert message in str(e.value)


def test_the_camera_pose_source_is_refused_without_a_calibration(tmp_path, monkeypatch):
    from maniskill_tooluse.perception.pose_source import check_calibration

    monkeypatch.setenv("TOOLUSE_CALIBRATION_DIR", str(tmp_path))
    with pytest.raises(FileNotFoundError, match=r"calibration/?.*sim_rig/camera.yaml is missing|sim_rig/camera.yaml is missing"):
        check_calibration(load_rig("sim_rig"))
    (tmp_path / "sim_rig").mkdir()
    (tmp_path / "sim_rig" / "camera.yaml").write_text("x: 1\n")
    with pytest.raises(FileNotFoundError, match="hand_eye.yaml is missing .*tooluse-calibrate hand-eye --rig sim_rig"):
        check_calibration(load_rig("sim_rig"))
    data = yaml.safe_load((ROOT / "hardware" / "sim_rig.yaml").read_text())
    data.pop("camera")
    p = tmp_path / "nocam.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match="has no camera section"):
        check_calibration(load_rig(str(p)))


@pytest.mark.slow
def test_tooluse_run_picks_the_scissors_where_the_camera_saw_them(tmp_path, capsys):
    """The committed calibration of sim_rig, the synthetic camera on the fake: the estimate is within
    2 mm and 1° of the simulator's truth, and the run (NoRob, a quick budget) hangs the scissors."""
    import re

    from maniskill_tooluse.run import main as run_main

    code = run_main(["--task", "ScissorsHanging", "--backend", "xarm", "--rig", "sim_rig", "--pose-source", "camera",
                     "--method", "norob", "--budget-scale", "0.3", "--workers", "1", "--no-progress", "--seed", "0",
                     "--logs-dir", str(tmp_path), "--run-id", "cam"])
    out = capsys.readouterr().out
    assert code == 0, out
    m = re.search(r"off the simulator's truth by ([0-9.]+) mm, ([0-9.]+) deg", out)
    assert m and float(m.group(1)) < 2.0 and float(m.group(2)) < 1.0, out
    assert "success     True" in out


@pytest.mark.slow
def test_check_and_pose_on_the_sim_backed_rig(capsys):
    """``tooluse-calibrate check`` predicts new views of the board from the committed calibration (the
    synthetic board lies where the capture saw it) and ``pose`` finds the seed's scissors where the
    simulator has them."""
    import re

    from maniskill_tooluse.perception.cli import main as calibrate

    assert calibrate(["check", "--rig", "sim_rig", "--views", "2"]) == 0
    out = capsys.readouterr().out
    worst = float(re.search(r"check       worst ([0-9.]+) px", out).group(1))
    assert worst < 0.5, out
    assert calibrate(["pose", "--rig", "sim_rig", "--seed", "4"]) == 0
    out = capsys.readouterr().out
    m = re.search(r"off by ([0-9.]+) mm, ([0-9.]+) deg", out)
    assert m and float(m.group(1)) < 2.0 and float(m.group(2)) < 1.0, out


def test_a_dry_run_of_a_real_rig_does_not_look(tmp_path, monkeypatch, capsys):
    """A dry run moves nothing, so a real rig's camera cannot be brought to its look pose: refused in one
    line (the dry run's sim-backed copy of the rig must not stand in for the real camera)."""
    from maniskill_tooluse.execution import xarm
    from maniskill_tooluse.perception.pose_source import camera_placer

    cal = tmp_path / "xarm7_suction"
    cal.mkdir()
    for f in ("camera.yaml", "hand_eye.yaml"):
        (cal / f).write_text("x: 1\n")
    monkeypatch.setenv("TOOLUSE_CALIBRATION_DIR", str(tmp_path))
    import dataclasses

    rig = dataclasses.replace(load_rig("xarm7_suction"), controller_kind="sim_fake")
    ex = xarm.XArmExecutor(rig)
    with pytest.raises(ValueError, match="which a dry run never does"):
        camera_placer(None, ex, dry_run=True)
