"""A rig's in-hand camera and its calibration files.

``calibration/<rig>/`` (or ``$TOOLUSE_CALIBRATION_DIR/<rig>/``) holds a rig's ``camera.yaml``
(intrinsics), ``hand_eye.yaml`` (the camera on the flange) and ``capture/`` (the views they were made
from). :func:`open_camera` gives the camera a rig file describes: its RealSense, a folder of images, or —
for a rig whose controller is the sim-backed fake — the synthetic camera, mounted on the simulated
flange where ``configs/perception/synthetic_camera.yaml`` puts it and seeing the simulator's scene (the
table, the scissors where the simulator has them, and the ChArUco board when asked for).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..config import REPO_ROOT
from ..geometry.transforms import invert
from .camera import Camera, FolderCamera, RealSenseCamera

CAMERA_FILE = "camera.yaml"
HAND_EYE_FILE = "hand_eye.yaml"
CAPTURE_DIR = "capture"


def calibration_root() -> Path:
    return Path(os.environ.get("TOOLUSE_CALIBRATION_DIR", REPO_ROOT / "calibration"))


def calibration_dir(rig) -> Path:
    """``calibration/<rig name>/`` (the rig file's stem)."""
    return calibration_root() / rig.name


def flange_in_world(ex, q: np.ndarray | None = None) -> np.ndarray:
    """World pose of the flange of executor ``ex`` at joints ``q`` (default: the measured ones)."""
    q = ex.measured_joints() if q is None else np.asarray(q, float)
    return ex.rig.base_in_world @ ex.reach.kin.fk(q) @ invert(ex.rig.tcp_offset)


def synthetic_camera_for(ex, *, board=None, seed: int = 0, config=None):
    """The synthetic camera on the sim-backed fake behind executor ``ex``: its pose follows the fake's
    measured joints (the flange by forward kinematics, then the synthetic camera's true mount), and it
    sees the fake's scissors where the simulator has them (and ``board``, on the table where the
    synthetic config lays it)."""
    from .synthetic import SceneBody, SyntheticCamera, SyntheticScene, load_synthetic_camera

    cfg = config or load_synthetic_camera()
    api = ex.api
    env = getattr(api, "env", None)
    if env is None:
        raise ValueError(f"{ex.rig.file}: the synthetic camera needs the sim-backed fake's scene")
    body = env.object_body   # the simulator's own pieces of the object

    def bodies():
        return [SceneBody(body, np.asarray(env.object_link_poses(), float))]

    scene = SyntheticScene(cfg, board=board, bodies=bodies)
    clock = getattr(api, "clock", None)
    return SyntheticCamera(scene, pose=lambda: flange_in_world(ex) @ cfg.mount, seed=seed,
                           clock=(clock.now if clock is not None else None))


def open_camera(rig, ex=None, *, board=None, seed: int = 0, intrinsics=None) -> Camera:
    """The rig's camera (see the module docstring); ``ex`` the executor (needed for a sim-backed rig)."""
    if rig.camera is None:
        raise ValueError(f"{rig.file}: the rig has no camera section (the in-hand camera: kind, mount, look, board)")
    if rig.is_fake:
        if ex is None:
            raise ValueError(f"{rig.file}: a sim-backed rig's camera is the synthetic one on the fake arm")
        return synthetic_camera_for(ex, board=board, seed=seed)
    cam = rig.camera
    if cam.kind == "realsense":
        return RealSenseCamera(cam.serial, cam.width, cam.height, cam.fps)
    folder = Path(cam.folder)
    return FolderCamera(folder if folder.is_absolute() else REPO_ROOT / folder, intrinsics)
