"""The synthetic camera draws what OpenCV's camera model says it should: the board's corners where
``cv2.projectPoints`` of the configured truth puts them (pinhole, distortion, pose), deterministic per
seed, the table where the table is."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from maniskill_tooluse.perception.board import Board
from maniskill_tooluse.perception.synthetic import SyntheticCamera, SyntheticScene, look_at

from perception_helpers import board_centre, truth


@pytest.fixture(scope="module")
def scene():
    return SyntheticScene(board=Board())


@pytest.mark.parametrize("tilt,roll", [(0.0, 0.0), (30.0, 0.7), (20.0, -2.0)])
def test_detected_corners_sit_where_opencvs_model_of_the_truth_projects_them(scene, tilt, roll):
    cam = SyntheticCamera(scene, seed=1)
    c = board_centre(scene)
    t = np.radians(tilt)
    T = look_at(c + 0.33 * np.array([np.sin(t), 0.0, np.cos(t)]), c, up=(1, 0, 0), roll=roll)
    img = cam.render(T)
    det = scene.board.detect(img)
    assert det.count >= 30      # of the 8x6 board's 35 inner corners
    cfg = scene.config
    Tcb = np.linalg.inv(T) @ scene.board_in_world()
    rvec = cv2.Rodrigues(Tcb[:3, :3])[0]
    px, _ = cv2.projectPoints(det.object_points, rvec, Tcb[:3, 3], cfg.K, cfg.dist)
    err = np.linalg.norm(px.reshape(-1, 2) - det.corners, axis=1)
    assert err.max() < 0.25 and err.mean() < 0.1, err


def test_the_lens_is_opencvs_distortion_model(scene):
    """A corner near the image's edge lands where the distorted model puts it, not the pinhole: the
    distortion is tens of pixels there, the agreement a fraction of one."""
    cfg = scene.config
    cam = SyntheticCamera(scene, seed=0)
    c = board_centre(scene)
    # the board off to one side of the view, so its corners reach toward the image's edge
    T = look_at(c + np.array([0.0, 0.0, 0.30]), c + np.array([0.0, 0.09, 0.0]), up=(1, 0, 0))
    det = scene.board.detect(cam.render(T))
    assert det.count >= 20
    Tcb = np.linalg.inv(T) @ scene.board_in_world()
    rvec = cv2.Rodrigues(Tcb[:3, :3])[0]
    dist, _ = cv2.projectPoints(det.object_points, rvec, Tcb[:3, 3], cfg.K, cfg.dist)
    pin, _ = cv2.projectPoints(det.object_points, rvec, Tcb[:3, 3], cfg.K, np.zeros(5))
    off_model = np.linalg.norm(pin.reshape(-1, 2) - det.corners, axis=1).max()
    on_model = np.linalg.norm(dist.reshape(-1, 2) - det.corners, axis=1).max()
    assert off_model > 5.0 and on_model < 0.3, (off_model, on_model)


def test_images_are_deterministic_per_seed_and_noisy(scene):
    c = board_centre(scene)
    T = look_at(c + np.array([0.02, 0.0, 0.35]), c, up=(1, 0, 0))
    a = SyntheticCamera(scene, seed=5).render(T)
    b = SyntheticCamera(scene, seed=5).render(T)
    d = SyntheticCamera(scene, seed=6).render(T)
    assert a.shape == (480, 848, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    diff = a.astype(float) - d.astype(float)
    # two noise draws of sigma 2.5 grey levels differ by sqrt(2) * 2.5 per pixel (before clipping and blur)
    assert 2.0 < diff.std() < 4.5


def test_what_lies_outside_the_table_is_the_floor():
    cfg = truth(noise=0.0, blur=0.0)
    cam = SyntheticCamera(SyntheticScene(cfg), seed=0)
    # looking straight down at a point off the table's far end (x > 0.30 m): the floor's colour
    img = cam.render(look_at((0.45, 0.0, 0.3), (0.45, 0.0, 0.0), up=(1, 0, 0)))
    centre = img[230:250, 414:434].reshape(-1, 3).mean(axis=0)
    assert np.abs(centre - [40, 40, 45]).max() < 3
    img = cam.render(look_at((0.0, 0.0, 0.3), (0.0, 0.0, 0.0), up=(1, 0, 0)))
    table = img[230:250, 414:434].reshape(-1, 3).mean(axis=0)
    assert np.abs(table - cfg.table_colour).max() < 25      # the wood, lit from above
