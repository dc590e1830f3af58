"""Shared makers for the perception tests: the synthetic camera's truth is the independent answer every
test measures against (its config's intrinsics, distortion and mount, the board and the bodies where the
test put them)."""
from __future__ import annotations

import dataclasses

import numpy as np

from maniskill_tooluse.geometry.transforms import invert
from maniskill_tooluse.perception.board import Board
from maniskill_tooluse.perception.config import load_synthetic_camera
from maniskill_tooluse.perception.synthetic import SyntheticCamera, SyntheticScene, look_at


def truth(**changes):
    """The synthetic camera's config, with fields replaced (e.g. noise=6.0)."""
    return dataclasses.replace(load_synthetic_camera(), **changes)


def board_centre(scene) -> np.ndarray:
    b = scene.board_in_world()
    w, h = scene.board.size
    return b[:3, :3] @ np.array([w / 2, h / 2, 0.0]) + b[:3, 3]


def board_views(n: int, *, seed: int = 0, config=None, min_corners: int = 30, tilt_deg: float = 35.0):
    """``n`` views of the board lying on the table: (camera, scene, [(name, image)], [camera_in_world]),
    each from a camera on a cap above the board (0.28–0.42 m, tilted up to ``tilt_deg``, turned about
    its axis) with at least ``min_corners`` corners detected."""
    cfg = config or load_synthetic_camera()
    board = Board()
    scene = SyntheticScene(cfg, board=board)
    cam = SyntheticCamera(scene, seed=seed)
    c = board_centre(scene)
    rng = np.random.default_rng(seed)
    images, poses = [], []
    while len(images) < n:
        d = rng.uniform(0.28, 0.42)
        th = np.radians(tilt_deg) * np.sqrt(rng.uniform())
        ph = rng.uniform(0, 2 * np.pi)
        eye = c + d * np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
        T = look_at(eye, c + np.r_[rng.uniform(-0.04, 0.04, 2), 0.0], up=(1, 0, 0), roll=rng.uniform(-1.0, 1.0))
        img = cam.render(T)
        if board.detect(img).count < min_corners:
            continue
        images.append((f"view_{len(images):03d}.png", img))
        poses.append(T)
    return cam, scene, images, poses


def flange_poses(camera_poses, mount) -> list[np.ndarray]:
    """Flange poses (world = base here) that put a camera mounted at ``mount`` at ``camera_poses``."""
    return [T @ invert(mount) for T in camera_poses]
