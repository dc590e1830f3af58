"""Intrinsics from ChArUco views of the synthetic camera: within 0.5 % of the configured focal lengths
from at least 15 views (acceptance 1), views without a usable board rejected with their reason."""
from __future__ import annotations

import numpy as np
import pytest

from maniskill_tooluse.perception.board import Board
from maniskill_tooluse.perception.intrinsics import CalibrationError, calibrate_intrinsics, load_intrinsics, write_camera_yaml
from maniskill_tooluse.perception.synthetic import look_at

from perception_helpers import board_centre, board_views


@pytest.fixture(scope="module")
def views():
    return board_views(16, seed=3)


def test_focal_lengths_within_half_a_percent_of_the_truth_from_16_views(views, tmp_path):
    cam, scene, images, _ = views
    res = calibrate_intrinsics(images, scene.board, min_views=15)
    K, truth = res.intrinsics.K, cam.config.K
    assert len(res.used) >= 15
    assert abs(K[0, 0] / truth[0, 0] - 1) < 0.005 and abs(K[1, 1] / truth[1, 1] - 1) < 0.005, (K, truth)
    assert np.abs(K[:2, 2] - truth[:2, 2]).max() < 3.0        # principal point within 3 px
    assert res.rms_px < 0.3
    assert all(v.error_px is not None and v.error_px < 0.3 for v in res.used)
    # the file round-trips
    p = write_camera_yaml(res, tmp_path / "camera.yaml", {"command": "test"})
    back = load_intrinsics(p)
    np.testing.assert_allclose(back.K, K, atol=1e-5)
    np.testing.assert_allclose(back.dist, res.intrinsics.dist, atol=1e-7)
    assert (back.width, back.height) == (848, 480)


def test_views_without_a_usable_board_are_rejected_with_the_reason(views):
    cam, scene, images, _ = views
    c = board_centre(scene)
    away = cam.render(look_at(c + np.array([0.30, 0.0, 0.3]), c + np.array([0.45, 0.0, 0.0]), up=(1, 0, 0)))
    # the board at the image's edge: a few markers, too few corners
    edge = None
    for dy in np.linspace(0.10, 0.30, 21):
        img = cam.render(look_at(c + np.array([0.0, dy, 0.25]), c + np.array([0.0, dy, 0.0]), up=(1, 0, 0)))
        n = scene.board.detect(img).count
        if 0 < n < 8:
            edge = img
            break
    assert edge is not None
    res = calibrate_intrinsics(images + [("away.png", away), ("edge.png", edge)], scene.board, min_views=15)
    why = {v.name: v.rejected for v in res.rejected}
    assert why["away.png"] == "no board found"
    assert why["edge.png"].startswith("too few corners")
    assert len(res.used) == 16


def test_too_few_views_and_no_board_are_errors(views):
    cam, scene, images, _ = views
    with pytest.raises(CalibrationError, match=r"too few views: 3 usable of 3 .* at least 10 needed"):
        calibrate_intrinsics(images[:3], scene.board, min_views=10)
    table = cam.render(look_at((0.1, -0.2, 0.3), (0.1, -0.2, 0.0), up=(1, 0, 0)))
    with pytest.raises(CalibrationError, match="no ChArUco board found in any of the 2 images"):
        calibrate_intrinsics([("a.png", table), ("b.png", table)], scene.board)


def test_a_board_of_the_other_pattern_is_named(views):
    """An 8x6 board (even rows) generated with OpenCV's legacy pattern is not found as the current one;
    the message says to pass --legacy."""
    from maniskill_tooluse.perception.synthetic import SyntheticCamera, SyntheticScene

    legacy = Board(legacy=True)
    scene = SyntheticScene(board=legacy)
    cam = SyntheticCamera(scene, seed=0)
    c = board_centre(scene)
    img = cam.render(look_at(c + np.array([0.0, 0.0, 0.33]), c, up=(1, 0, 0)))
    assert legacy.detect(img).count == legacy.n_corners
    current = Board()
    assert current.detect(img).count < current.n_corners
    with pytest.raises(CalibrationError, match="legacy pattern: pass --legacy"):
        calibrate_intrinsics([("a.png", img)] * 3, current, min_views=3)
