"""The camera interface: frames with timestamps and intrinsics, from three backends.

* :class:`FolderCamera` replays a recorded capture (a folder of images, in name order, with the
  capture's ``capture.yaml`` timestamps when there is one);
* :class:`~.synthetic.SyntheticCamera` renders a scene (the test bench: SAPIEN cannot render here);
* :class:`RealSenseCamera` reads an Intel RealSense's colour stream through ``pyrealsense2``, imported
  only when the camera is opened; a missing library or device is one clear :class:`CameraError`.

A :class:`Frame` holds the image (BGR, uint8, as OpenCV uses it), its timestamp (s; the device's
clock, the capture's, or the synthetic camera's) and the :class:`Intrinsics` the backend knows
(a RealSense's factory calibration, the synthetic camera's truth, or none for a folder).
Every backend is a context manager: ``with camera: frame = camera.read()``.
"""
from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


class CameraError(ValueError):
    """The camera cannot deliver: a library or device is missing, an image cannot be read, sizes do
    not match. The message is one line for the user."""


@dataclass(frozen=True, eq=False)
class Intrinsics:
    """A pinhole camera with OpenCV's distortion model: ``K`` 3x3 (px), ``dist`` (k1, k2, p1, p2, k3),
    image ``width`` × ``height`` (px)."""

    K: np.ndarray
    dist: np.ndarray
    width: int
    height: int

    @property
    def size(self) -> tuple[int, int]:
        return self.width, self.height

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(N, 2) pixels of points (N, 3) in the camera frame (OpenCV's: z forward), with distortion."""
        import cv2

        pts = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        px, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.dist)
        return px.reshape(-1, 2)


@dataclass
class Frame:
    """One image (``image`` (H, W, 3) BGR uint8), its ``timestamp`` (s), the ``intrinsics`` the backend
    knows (or None), ``index`` (0, 1, … per camera) and ``source`` (a file, a device, ``synthetic``)."""

    image: np.ndarray
    timestamp: float
    intrinsics: Intrinsics | None
    index: int
    source: str

    @property
    def size(self) -> tuple[int, int]:
        return int(self.image.shape[1]), int(self.image.shape[0])


class Camera(ABC):
    """A camera backend (see the module docstring)."""

    name = "camera"

    def open(self) -> None:
        """Start the device (idempotent)."""

    @abstractmethod
    def read(self) -> Frame:
        """The next frame (CameraError when there is none)."""

    def close(self) -> None:
        """Stop the device (idempotent)."""

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def read_image(path: str | Path) -> np.ndarray:
    """An image file as BGR uint8; CameraError naming the file when it is missing or not an image."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise CameraError(f"{p}: no such image")
    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if img is None or img.size == 0:
        raise CameraError(f"{p}: cannot be read as an image (corrupt or not an image file)")
    return img


def image_files(folder: str | Path) -> list[Path]:
    d = Path(folder)
    if not d.is_dir():
        raise CameraError(f"{d}: no such folder")
    return sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())


class FolderCamera(Camera):
    """Replays the images of ``folder`` in name order (one per :meth:`read`; CameraError after the last).
    Timestamps: the capture's ``capture.yaml`` where it names the file, else the file's modification
    time. ``intrinsics``: attached to every frame (e.g. ``calibration/<rig>/camera.yaml``'s)."""

    name = "folder"

    def __init__(self, folder: str | Path, intrinsics: Intrinsics | None = None):
        self.folder = Path(folder)
        self.files = image_files(self.folder)
        if not self.files:
            raise CameraError(f"{self.folder}: no images ({', '.join(IMAGE_SUFFIXES)}) in this folder")
        self.intrinsics = intrinsics
        self._times = self._capture_times()
        self._next = 0

    def _capture_times(self) -> dict:
        from .capture_index import CAPTURE_FILE, load_capture_index

        if not (self.folder / CAPTURE_FILE).is_file():
            return {}
        try:
            return {v["image"]: v["timestamp"] for v in load_capture_index(self.folder)["views"]}
        except (ValueError, KeyError):
            return {}

    def __len__(self) -> int:
        return len(self.files)

    def read(self) -> Frame:
        if self._next >= len(self.files):
            raise CameraError(f"{self.folder}: no more images (all {len(self.files)} were read)")
        p = self.files[self._next]
        img = read_image(p)
        if self.intrinsics is not None and (img.shape[1], img.shape[0]) != self.intrinsics.size:
            raise CameraError(f"{p}: {img.shape[1]}x{img.shape[0]} px, the intrinsics are for "
                              f"{self.intrinsics.width}x{self.intrinsics.height} px")
        t = self._times.get(p.name, p.stat().st_mtime)
        frame = Frame(img, float(t), self.intrinsics, self._next, str(p))
        self._next += 1
        return frame


class RealSenseCamera(Camera):
    """An Intel RealSense's colour stream (``width`` × ``height`` at ``fps``, BGR) through
    ``pyrealsense2``; ``serial``: the device's serial number or ``any``. Frames carry the device's
    factory intrinsics (its ``brown_conrady`` coefficients as OpenCV's k1 k2 p1 p2 k3) and its
    timestamp (s). The library is imported when the camera is opened."""

    name = "realsense"

    def __init__(self, serial: str = "any", width: int = 848, height: int = 480, fps: float = 30.0,
                 warmup_frames: int = 15, timeout: float = 2.0):
        self.serial, self.width, self.height, self.fps = str(serial), int(width), int(height), float(fps)
        self.warmup_frames, self.timeout = int(warmup_frames), float(timeout)
        self._rs = None
        self._pipe = None
        self._intr: Intrinsics | None = None
        self._n = 0

    @staticmethod
    def _import():
        try:
            import pyrealsense2 as rs
        except ImportError as e:
            raise CameraError(f"the RealSense backend needs pyrealsense2 ({e}); install it with `pip install "
                              "pyrealsense2` (it also needs the system's libusb-1.0-0), or replay recorded images "
                              "with camera.kind folder") from None
        return rs

    def open(self) -> None:
        if self._pipe is not None:
            return
        rs = self._import()
        ctx = rs.context()
        devices = list(ctx.query_devices())
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        if not devices:
            raise CameraError("no RealSense camera found (check the USB 3 cable; rs-enumerate-devices lists them)")
        if self.serial != "any" and self.serial not in serials:
            raise CameraError(f"no RealSense camera with serial {self.serial} (found {', '.join(serials)}); "
                              "set camera.serial in the rig file")
        cfg = rs.config()
        if self.serial != "any":
            cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.color, self.width, self.height, rs.format.bgr8, int(round(self.fps)))
        pipe = rs.pipeline(ctx)
        try:
            profile = pipe.start(cfg)
        except RuntimeError as e:
            raise CameraError(f"the RealSense camera refused the colour stream {self.width}x{self.height} at "
                              f"{self.fps:g} Hz ({e})") from None
        self._rs, self._pipe = rs, pipe
        vs = profile.get_stream(rs.stream.color).as_video_stream_profile()
        i = vs.get_intrinsics()
        K = np.array([[i.fx, 0.0, i.ppx], [0.0, i.fy, i.ppy], [0.0, 0.0, 1.0]])
        c = list(i.coeffs) + [0.0] * 5
        self._intr = Intrinsics(K, np.array([c[0], c[1], c[2], c[3], c[4]], dtype=float), int(i.width), int(i.height))
        for _ in range(self.warmup_frames):   # auto exposure settles over the first frames
            pipe.wait_for_frames(int(self.timeout * 1000))

    def read(self) -> Frame:
        self.open()
        try:
            frames = self._pipe.wait_for_frames(int(self.timeout * 1000))
        except RuntimeError as e:
            raise CameraError(f"the RealSense camera sent no frame within {self.timeout:g} s ({e})") from None
        color = frames.get_color_frame()
        if not color:
            raise CameraError("the RealSense camera sent a frame set without a colour image")
        img = np.asanyarray(color.get_data()).copy()
        frame = Frame(img, float(color.get_timestamp()) / 1000.0, self._intr, self._n, f"realsense:{self.serial}")
        self._n += 1
        return frame

    def close(self) -> None:
        if self._pipe is not None:
            try:
                self._pipe.stop()
            finally:
                self._pipe = None


class StillCamera(Camera):
    """Frames from images already in memory (tests, and a single image given on the command line)."""

    name = "still"

    def __init__(self, images, intrinsics: Intrinsics | None = None, source: str = "memory"):
        self.images = list(images)
        self.intrinsics = intrinsics
        self.source = source
        self._next = 0

    def read(self) -> Frame:
        if self._next >= len(self.images):
            raise CameraError(f"{self.source}: no more images")
        img = self.images[self._next]
        f = Frame(img, time.monotonic(), self.intrinsics, self._next, self.source)
        self._next += 1
        return f
