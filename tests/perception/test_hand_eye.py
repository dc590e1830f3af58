"""Eye-in-hand calibration against the synthetic camera's true mount: within 1 mm and 0.2° with
realistic detection noise (a noisier, blurrier camera than the default and a robot that reports its
flange 0.1 mm / 0.02° off), every one of OpenCV's five methods reported (acceptance 1)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from maniskill_tooluse.perception.hand_eye import (METHODS, BoardView, CalibrationError, angle_between, board_pose,
                                                   calibrate_hand_eye, load_hand_eye, solve_method, write_hand_eye_yaml)
from maniskill_tooluse.perception.intrinsics import calibrate_intrinsics

from perception_helpers import board_views, flange_poses, truth


def _perturb(T, rng, pos, rot):
    d = np.eye(4)
    d[:3, :3] = cv2.Rodrigues(rng.normal(0, rot, 3))[0]
    d[:3, 3] = rng.normal(0, pos, 3)
    return T @ d


@pytest.fixture(scope="module")
def calibrated():
    cfg = truth(noise=6.0, blur=1.0)          # a dim, slightly soft image: corners ~0.1 px noisy
    cam, scene, images, cams = board_views(16, seed=11, config=cfg)
    res = calibrate_intrinsics(images, scene.board, min_views=15)
    rng = np.random.default_rng(4)
    flange = [_perturb(F, rng, 0.1e-3, np.radians(0.02)) for F in flange_poses(cams, cfg.mount)]
    views = []
    for (name, _), F in zip(images, flange):
        det = res.detections[name]
        C, err = board_pose(det, res.intrinsics)
        views.append(BoardView(name, F, C, det, err))
    return cfg, res, views, calibrate_hand_eye(views, res.intrinsics, bootstrap=20)


def test_the_chosen_hand_eye_is_within_a_millimetre_and_a_fifth_of_a_degree(calibrated, capsys):
    cfg, res, _, he = calibrated
    with capsys.disabled():   # the numbers of acceptance 1 in the log (pytest -s)
        print(f"\nintrinsics fx {100 * (res.intrinsics.K[0, 0] / cfg.K[0, 0] - 1):+.3f} %, fy "
              f"{100 * (res.intrinsics.K[1, 1] / cfg.K[1, 1] - 1):+.3f} %")
        for n, m in he.methods.items():
            print(f"{n:11s} {1e3 * np.linalg.norm(m.X[:3, 3] - cfg.mount[:3, 3]):.3f} mm "
                  f"{np.degrees(angle_between(m.X, cfg.mount)):.4f} deg  reprojection {m.reprojection_px:.3f} px, "
                  f"held out {m.holdout_px:.3f} px" + ("  (chosen)" if n == he.chosen else ""))
    dp = np.linalg.norm(he.X[:3, 3] - cfg.mount[:3, 3])
    dr = np.degrees(angle_between(he.X, cfg.mount))
    assert dp < 1e-3 and dr < 0.2, (he.chosen, dp, dr)


def test_every_method_is_reported_with_its_residuals_and_distance(calibrated):
    cfg, _, _, he = calibrated
    assert set(METHODS) <= set(he.methods)
    dis = he.disagreement()
    for name, m in he.methods.items():
        assert np.isfinite(m.X).all() and m.reprojection_px < 1.0 and m.spread_mm < 2.0
        assert dis[name][0] < 2e-3
        # each of the five, not only the chosen one, lands near the truth here
        assert np.linalg.norm(m.X[:3, 3] - cfg.mount[:3, 3]) < 2e-3, name
    # chosen by how well each predicts the views it was not made from (leave-one-out)
    assert he.chosen == min(he.methods, key=lambda n: he.methods[n].holdout_px)
    assert all(np.isfinite(m.holdout_px) and m.holdout_px >= m.reprojection_px * 0.9 for m in he.methods.values())
    assert set(he.uncertainty) >= {"position", "rotation"} and (he.uncertainty["position"] > 0).all()


def test_method_reaches_opencv_by_keyword(calibrated):
    """Passed positionally, ``method`` lands in an output slot and Tsai runs for every method: the five
    answers would then be identical. They are not."""
    _, _, views, _ = calibrated
    xs = [solve_method(m, views) for m in METHODS]
    assert max(np.abs(a - xs[0]).max() for a in xs[1:]) > 1e-7


def test_the_file_round_trips(calibrated, tmp_path):
    _, _, _, he = calibrated
    p = write_hand_eye_yaml(he, tmp_path / "hand_eye.yaml", {"command": "test"})
    back = load_hand_eye(p)
    np.testing.assert_allclose(back.X, he.X, atol=2e-8)
    np.testing.assert_allclose(back.sigma_position, he.uncertainty["position"], rtol=1e-3, atol=1e-9)
    assert back.method == he.chosen and back.board_in_base is not None
    text = p.read_text()
    for m in METHODS:
        assert f"  {m}:" in text


def test_views_turning_about_one_axis_only_are_refused(calibrated):
    _, _, views, _ = calibrated
    base = views[0]
    same_axis = []
    for k, a in enumerate(np.radians(np.linspace(-30, 30, 8))):
        R = np.eye(4)
        R[:3, :3] = cv2.Rodrigues(np.array([0.0, 0.0, a]))[0]
        same_axis.append(BoardView(f"v{k}", base.flange_in_base @ R, base.board_in_camera, base.detection, 0.0))
    with pytest.raises(CalibrationError, match="about one axis only"):
        calibrate_hand_eye(same_axis, calibrated[1].intrinsics)
    with pytest.raises(CalibrationError, match="too few views with the board for the hand-eye: 2"):
        calibrate_hand_eye(views[:2], calibrated[1].intrinsics)

