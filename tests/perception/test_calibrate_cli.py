"""``tooluse-calibrate`` and ``--pose-source camera`` refuse bad input in one clear line on stderr, exit
code 2, no traceback (acceptance 2): no board in any image, too few views, a corrupt image, a capture
without robot poses, mismatched image sizes, a missing calibration file."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from maniskill_tooluse.perception.cli import main as calibrate
from maniskill_tooluse.perception.synthetic import look_at

from perception_helpers import board_views

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def images():
    cam, scene, imgs, poses = board_views(4, seed=2)
    table = cam.render(look_at((0.1, -0.2, 0.3), (0.1, -0.2, 0.0), up=(1, 0, 0)))
    return cam, imgs, table


def _write(folder: Path, items):
    folder.mkdir(parents=True, exist_ok=True)
    for name, img in items:
        cv2.imwrite(str(folder / name), img)
    return folder


def _one_line(capsys, code, *needles):
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("tooluse-calibrate") and ": error: " in err or err.startswith("tooluse-run: error: "), err
    for n in needles:
        assert n in err, (n, err)
    return err


def test_no_board_in_any_image(images, tmp_path, capsys):
    _, _, table = images
    d = _write(tmp_path / "imgs", [(f"t{k}.png", table) for k in range(3)])
    code = calibrate(["camera", "--images", str(d), "--out", str(tmp_path / "camera.yaml")])
    _one_line(capsys, code, "no ChArUco board found in any of the 3 images", str(d))
    assert not (tmp_path / "camera.yaml").exists()


def test_too_few_views(images, tmp_path, capsys):
    _, imgs, _ = images
    d = _write(tmp_path / "imgs", imgs[:3])
    code = calibrate(["camera", "--images", str(d), "--out", str(tmp_path / "camera.yaml")])
    _one_line(capsys, code, "too few views: 3 usable of 3", "at least 10 needed")


def test_a_corrupt_image(images, tmp_path, capsys):
    _, imgs, _ = images
    d = _write(tmp_path / "imgs", imgs[:2])
    (d / "view_009.png").write_bytes(b"\x89PNG\r\n\x1a\n" + os.urandom(200))
    code = calibrate(["camera", "--images", str(d), "--out", str(tmp_path / "camera.yaml")])
    _one_line(capsys, code, "view_009.png: cannot be read as an image")


def test_mismatched_image_sizes(images, tmp_path, capsys):
    _, imgs, _ = images
    small = cv2.resize(imgs[1][1], (640, 480))
    d = _write(tmp_path / "imgs", [imgs[0], ("view_001.png", small)])
    code = calibrate(["camera", "--images", str(d), "--out", str(tmp_path / "camera.yaml")])
    _one_line(capsys, code, "the images differ in size", "848x480", "640x480")


def test_a_capture_without_robot_poses(images, tmp_path, capsys):
    cam, imgs, _ = images
    d = _write(tmp_path / "cap", imgs)
    from maniskill_tooluse.perception.intrinsics import IntrinsicsResult, write_camera_yaml

    write_camera_yaml(IntrinsicsResult(cam.intrinsics, 0.1, {}, [], False), tmp_path / "camera.yaml", {})
    code = calibrate(["hand-eye", "--capture", str(d), "--camera", str(tmp_path / "camera.yaml"),
                      "--out", str(tmp_path / "he.yaml")])
    _one_line(capsys, code, "no robot poses", "capture.yaml is missing")


def test_a_capture_at_another_resolution_than_the_calibration(images, tmp_path, capsys):
    """The capture's images and camera.yaml disagree about the size (mismatched image sizes)."""
    import yaml

    from maniskill_tooluse.perception.camera import Intrinsics
    from maniskill_tooluse.perception.intrinsics import IntrinsicsResult, write_camera_yaml

    cam, imgs, _ = images
    d = _write(tmp_path / "cap", imgs)
    pose = {"p": ["0 mm", "0 mm", "400 mm"], "q_wxyz": [0.0, 1.0, 0.0, 0.0]}
    (d / "capture.yaml").write_text(yaml.safe_dump({"views": [{"image": n, "timestamp": "0 s", "flange_in_base": pose}
                                                             for n, _ in imgs]}))
    other = Intrinsics(cam.intrinsics.K, cam.intrinsics.dist, 1280, 720)
    write_camera_yaml(IntrinsicsResult(other, 0.1, {}, [], False), tmp_path / "camera.yaml", {})
    code = calibrate(["hand-eye", "--capture", str(d), "--camera", str(tmp_path / "camera.yaml"),
                      "--out", str(tmp_path / "he.yaml")])
    _one_line(capsys, code, "848x480 px, the camera calibration is for 1280x720 px")


def test_a_missing_calibration_for_the_camera_pose_source(tmp_path, monkeypatch, capsys):
    from maniskill_tooluse.run import main as run_main

    monkeypatch.setenv("TOOLUSE_CALIBRATION_DIR", str(tmp_path / "nothing"))
    code = run_main(["--task", "ScissorsHanging", "--backend", "xarm", "--rig", "sim_rig", "--pose-source", "camera",
                     "--no-progress", "--logs-dir", str(tmp_path)])
    _one_line(capsys, code, "--pose-source camera needs the camera calibration of rig sim_rig",
              "camera.yaml is missing", "tooluse-calibrate camera --rig sim_rig")


def test_other_bad_arguments(tmp_path, capsys):
    for argv, needle in ((["capture", "--rig", "lab_b"], "unknown rig 'lab_b'"),
                         (["camera"], "give --rig (its capture) or --images DIR"),
                         (["camera", "--images", str(tmp_path)], "--images needs --out"),
                         (["board", "--out", str(tmp_path / "b.pdf")], "written as a PNG"),
                         (["capture", "--rig", "sim_rig", "--views", "2"], "--views must be at least 3"),
                         (["hand-eye", "--rig", "sim_rig", "--method", "magic"], "--method")):
        try:
            code = calibrate(argv)
        except SystemExit as e:      # argparse's own errors (the argument layer's one line)
            code = e.code
        _one_line(capsys, code, needle)


def test_the_command_in_a_fresh_process(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONWARNINGS="ignore")
    p = subprocess.run([sys.executable, "-m", "maniskill_tooluse.perception.cli", "camera", "--images", str(tmp_path),
                        "--out", str(tmp_path / "c.yaml")], capture_output=True, text=True, env=env, timeout=120, cwd=ROOT)
    assert p.returncode == 2 and p.stderr.strip().count("\n") == 0 and "Traceback" not in p.stderr
    assert "no images" in p.stderr
    out = tmp_path / "board.png"
    p = subprocess.run([sys.executable, "-m", "maniskill_tooluse.perception.cli", "board", "--out", str(out), "--dpi", "150"],
                       capture_output=True, text=True, env=env, timeout=120, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    img = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    # A4 landscape at 150 dpi, the board's 200 mm x 150 mm in its middle
    assert img.shape == (1240, 1754)
    from maniskill_tooluse.perception.board import Board

    det = Board().detect(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    assert det.count == 35
    spacing = np.linalg.norm(np.diff(det.corners[:7], axis=0), axis=1)
    assert np.allclose(spacing, 25e-3 / 0.0254 * 150, rtol=0.01)     # 25 mm squares at 150 dpi
