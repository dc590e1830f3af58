"""The camera backends: a folder replays a capture in order with its timestamps; the RealSense backend
imports pyrealsense2 only when opened and says clearly what is missing (the library, the device); with
a stand-in for the library it delivers BGR frames with the device's intrinsics and timestamps."""
from __future__ import annotations

import sys
import types

import cv2
import numpy as np
import pytest
import yaml

from maniskill_tooluse.perception.camera import CameraError, FolderCamera, Intrinsics, RealSenseCamera


def test_a_folder_replays_its_images_in_order_with_the_captures_timestamps(tmp_path):
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"view_{k:03d}.png"), np.full((48, 64, 3), 40 * k, np.uint8))
    (tmp_path / "capture.yaml").write_text(yaml.safe_dump({"views": [
        {"image": f"view_{k:03d}.png", "timestamp": f"{1.5 + k} s",
         "flange_in_base": {"p": ["0 mm", "0 mm", "0 mm"], "q_wxyz": [1, 0, 0, 0]}} for k in range(3)]}))
    intr = Intrinsics(np.array([[50.0, 0, 32], [0, 50, 24], [0, 0, 1]]), np.zeros(5), 64, 48)
    with FolderCamera(tmp_path, intr) as cam:
        frames = [cam.read() for _ in range(3)]
        with pytest.raises(CameraError, match="no more images"):
            cam.read()
    assert [f.timestamp for f in frames] == [1.5, 2.5, 3.5]
    assert [int(f.image[0, 0, 0]) for f in frames] == [0, 40, 80]
    assert all(f.intrinsics is intr and f.size == (64, 48) for f in frames)


def test_a_folder_names_a_corrupt_image_and_a_size_the_intrinsics_do_not_fit(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((48, 64, 3), np.uint8))
    (tmp_path / "b.png").write_bytes(b"not an image")
    cam = FolderCamera(tmp_path, Intrinsics(np.eye(3), np.zeros(5), 640, 480))
    with pytest.raises(CameraError, match="a.png: 64x48 px, the intrinsics are for 640x480 px"):
        cam.read()
    cam = FolderCamera(tmp_path)
    cam.read()
    with pytest.raises(CameraError, match="b.png: cannot be read as an image"):
        cam.read()
    (tmp_path / "empty").mkdir()
    with pytest.raises(CameraError, match="no images"):
        FolderCamera(tmp_path / "empty")


def test_realsense_without_the_library_is_one_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)      # importing it raises ImportError
    cam = RealSenseCamera()                                    # constructing imports nothing
    with pytest.raises(CameraError, match="the RealSense backend needs pyrealsense2 .*pip install pyrealsense2"):
        cam.open()


def _fake_rs(devices):
    rs = types.ModuleType("pyrealsense2")

    class Info:
        serial_number = "serial"

    class Device:
        def __init__(self, serial):
            self.serial = serial

        def get_info(self, what):
            return self.serial

    class Context:
        def query_devices(self):
            return [Device(s) for s in devices]

    class Config:
        def enable_device(self, s):
            self.serial = s

        def enable_stream(self, *a):
            self.stream = a

    class Intr:
        fx, fy, ppx, ppy, width, height = 615.0, 614.0, 424.0, 240.0, 848, 480
        coeffs = [0.01, -0.02, 0.0, 0.0, 0.003]

    class Profile:
        def get_stream(self, s):
            return self

        def as_video_stream_profile(self):
            return self

        def get_intrinsics(self):
            return Intr()

    class ColorFrame:
        def __init__(self, t):
            self.t = t

        def __bool__(self):
            return True

        def get_data(self):
            return np.full((480, 848, 3), 7, np.uint8)

        def get_timestamp(self):
            return self.t

    class Frames:
        def __init__(self, t):
            self.t = t

        def get_color_frame(self):
            return ColorFrame(self.t)

    class Pipeline:
        def __init__(self, ctx):
            self.n = 0
            self.stopped = False

        def start(self, cfg):
            return Profile()

        def wait_for_frames(self, timeout_ms):
            self.n += 1
            return Frames(1000.0 + 33.3 * self.n)

        def stop(self):
            self.stopped = True

    rs.context, rs.config, rs.pipeline = Context, Config, Pipeline
    rs.camera_info = Info
    rs.stream = types.SimpleNamespace(color="color")
    rs.format = types.SimpleNamespace(bgr8="bgr8")
    return rs


def test_realsense_without_a_device_or_with_another_serial(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", _fake_rs([]))
    with pytest.raises(CameraError, match="no RealSense camera found"):
        RealSenseCamera().open()
    monkeypatch.setitem(sys.modules, "pyrealsense2", _fake_rs(["123"]))
    with pytest.raises(CameraError, match="no RealSense camera with serial 999 \\(found 123\\)"):
        RealSenseCamera("999").open()


def test_realsense_frames_carry_the_devices_intrinsics_and_clock(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", _fake_rs(["123"]))
    with RealSenseCamera("123", warmup_frames=2) as cam:
        f1, f2 = cam.read(), cam.read()
    assert f1.image.shape == (480, 848, 3) and f1.source == "realsense:123"
    assert f1.intrinsics.fx == 615.0 and f1.intrinsics.K[1, 2] == 240.0
    np.testing.assert_allclose(f1.intrinsics.dist, [0.01, -0.02, 0.0, 0.0, 0.003])
    assert f2.timestamp - f1.timestamp == pytest.approx(0.0333)
