"""The scissors' pose from one in-hand view, against where the test put them: within 2 mm and 1° (the
fast test a dozen placements with the true camera; the slow one 100 placements with a camera calibrated
from synthetic board views, acceptance 1), which side is up, and the failure cases named."""
from __future__ import annotations

import numpy as np
import pytest

from maniskill_tooluse.execution.rig import load_rig
from maniskill_tooluse.geometry.pieces import Body, Link, box
from maniskill_tooluse.geometry.transforms import invert, make_pose
from maniskill_tooluse.perception.object_pose import (ObjectNotFound, TableObjectModel, _rz, estimate_pose,
                                                      scissors_model, wrap)
from maniskill_tooluse.geometry.transforms import rot_x
from maniskill_tooluse.perception.synthetic import SceneBody, SyntheticCamera, SyntheticScene

from perception_helpers import board_views, flange_poses


@pytest.fixture(scope="module")
def bench():
    rig = load_rig("sim_rig")
    model = scissors_model()
    scene = SyntheticScene()
    cam = SyntheticCamera(scene, seed=2)
    T = rig.camera.look @ invert(rig.tcp_offset) @ cam.config.mount      # the true camera at the look pose
    return rig, model, scene, cam, T


def _placements(model, centre_xy, n, seed, spread=(0.10, 0.06)):
    """Random (x, y, yaw) of the root with the scissors' middle within ``spread`` of ``centre_xy`` (the
    view's centre on the table), any yaw: the scissors wholly in view."""
    rng = np.random.default_rng(seed)
    c_m = model.moments["a_up"][0]
    out = []
    for _ in range(n):
        yaw = rng.uniform(-np.pi, np.pi)
        mid = np.asarray(centre_xy) + rng.uniform(-1, 1, 2) * spread
        x, y = mid - _rz(yaw)[:2, :2] @ c_m
        out.append((float(x), float(y), float(yaw)))
    return out


def _errors(est, x, y, yaw):
    return np.hypot(est.x - x, est.y - y), abs(np.degrees(wrap(est.yaw - yaw)))


def test_a_dozen_random_placements_within_2_mm_and_1_degree(bench):
    rig, model, scene, cam, T = bench
    for x, y, yaw in _placements(model, T[:2, 3], 12, seed=5):
        scene.bodies = [SceneBody(model.body, model.link_poses(model.root_pose(x, y, yaw, "a_up")))]
        est = estimate_pose(cam.render(T), cam.intrinsics, T, model)
        dp, dy = _errors(est, x, y, yaw)
        assert dp < 2e-3 and dy < 1.0, (x, y, yaw, dp, dy)
        assert est.side == "a_up" and est.confidence > 0.85
        assert est.pose[2, 3] == pytest.approx(model.rest_height("a_up"))


@pytest.mark.slow
def test_100_random_placements_with_a_calibrated_camera(bench, capsys):
    """Intrinsics and hand-eye calibrated from 16 synthetic board views (not the truth), the flange a few
    centimetres around the look pose, 100 placements anywhere in view at any yaw: at least 95 within
    2 mm and 1°; the others are named."""
    from maniskill_tooluse.perception.hand_eye import BoardView, board_pose, calibrate_hand_eye
    from maniskill_tooluse.perception.intrinsics import calibrate_intrinsics

    rig, model, scene, cam, _ = bench
    bcam, bscene, images, cams = board_views(16, seed=21)
    intr = calibrate_intrinsics(images, bscene.board, min_views=15)
    views = []
    for (n, _), F in zip(images, flange_poses(cams, bcam.config.mount)):
        C, err = board_pose(intr.detections[n], intr.intrinsics)
        views.append(BoardView(n, F, C, intr.detections[n], err))
    X = calibrate_hand_eye(views, intr.intrinsics, bootstrap=0).X
    rng = np.random.default_rng(9)
    good, failures, errs = 0, [], []
    flange0 = rig.camera.look @ invert(rig.tcp_offset)
    for k, (x, y, yaw) in enumerate(_placements(model, (flange0 @ cam.config.mount)[:2, 3], 100, seed=13)):
        F = make_pose(np.r_[rng.uniform(-0.02, 0.02, 2), rng.uniform(-0.02, 0.02)]) @ flange0
        scene.bodies = [SceneBody(model.body, model.link_poses(model.root_pose(x, y, yaw, "a_up")))]
        img = cam.render(F @ cam.config.mount)           # the truth renders
        try:
            est = estimate_pose(img, intr.intrinsics, F @ X, model)   # the calibration estimates
        except ObjectNotFound as e:
            failures.append((k, f"not found: {e}"))
            continue
        dp, dy = _errors(est, x, y, yaw)
        errs.append((dp * 1e3, dy))
        if dp < 2e-3 and dy < 1.0:
            good += 1
        else:
            failures.append((k, f"off by {dp * 1e3:.2f} mm, {dy:.2f} deg ({'; '.join(est.notes) or 'no note'})"))
    with capsys.disabled():
        e = np.array(errs)
        print(f"\n{good}/100 within 2 mm and 1 deg (median {np.median(e[:, 0]):.2f} mm, {np.median(e[:, 1]):.3f} deg; "
              f"max {e[:, 0].max():.2f} mm, {e[:, 1].max():.3f} deg); failures: {failures or 'none'}")
    assert good >= 95, failures


def test_no_scissors_is_an_error_naming_what_is_seen(bench):
    rig, model, scene, cam, T = bench
    scene.bodies = []
    with pytest.raises(ObjectNotFound, match=r"no scissors in the view: the largest thing on the table covers \d+ px"):
        estimate_pose(cam.render(T), cam.intrinsics, T, model)


def _box(half, name="box"):
    return Body(name, [Link("b", [box(half, name=name)], 0.1)])


def test_failure_cases_are_named(bench):
    """Another object instead of the scissors, opened scissors, scissors half out of view: each is an
    ObjectNotFound saying why; a second object beside the scissors is ignored and noted."""
    rig, model, scene, cam, T = bench
    cx, cy = T[:2, 3]
    bx = _box((0.03, 0.02, 0.015))
    scene.bodies = [SceneBody(bx, bx.fk(make_pose((cx, cy, 0.015)))[0])]
    with pytest.raises(ObjectNotFound, match="nothing in view matches the scissors model's silhouette"):
        estimate_pose(cam.render(T), cam.intrinsics, T, model)
    root = model.root_pose(cx - 0.06, cy, 0.2, "a_up")
    scene.bodies = [SceneBody(model.body, model.body.fk(root, np.array([[np.radians(25)]]))[0])]
    with pytest.raises(ObjectNotFound, match="or opened"):
        estimate_pose(cam.render(T), cam.intrinsics, T, model)
    far = model.root_pose(cx + 0.23, cy, 0.0, "a_up")          # most of the blade beyond the image's edge
    scene.bodies = [SceneBody(model.body, model.link_poses(far))]
    with pytest.raises(ObjectNotFound, match="partly out of view"):
        estimate_pose(cam.render(T), cam.intrinsics, T, model)
    scene.bodies = [SceneBody(model.body, model.link_poses(root)),
                    SceneBody(bx, bx.fk(make_pose((cx, cy + 0.10, 0.015)))[0])]
    est = estimate_pose(cam.render(T), cam.intrinsics, T, model)
    assert "1 other object(s) in view ignored" in est.notes
    assert _errors(est, root[0, 3], root[1, 3], 0.2)[0] < 2e-3


def test_which_side_is_up(bench):
    """An L-shaped body lying on its back is the mirrored L: the estimate names the side. The task's
    scissors are mirror images of themselves (their two halves are): lying on blade B they occupy what
    lying on blade A does, so the estimate is given blade A up, at the pose that occupies the same space."""
    rig, model, scene, cam, T = bench
    cx, cy = T[:2, 3]
    L = Body("ell", [Link("l", [box((0.05, 0.01, 0.005), p=(0.05, 0, 0.005), name="long"),
                                box((0.01, 0.025, 0.005), p=(0.01, 0.035, 0.005), name="foot")], 0.1)])
    ell = TableObjectModel("ell", L, {"up": np.eye(4), "down": rot_x(np.pi)})
    assert ell.equivalent_sides == {"up": "up", "down": "down"}
    for side, yaw in (("up", 0.4), ("down", -1.1), ("down", 2.5)):
        root = ell.root_pose(cx - 0.03, cy + 0.01, yaw, side)
        scene.bodies = [SceneBody(L, ell.link_poses(root))]
        est = estimate_pose(cam.render(T), cam.intrinsics, T, ell)
        assert est.side == side and est.side_observable and est.side_margin > 0.1
        assert _errors(est, root[0, 3], root[1, 3], yaw)[0] < 2e-3
    assert model.equivalent_sides == {"a_up": "a_up", "b_up": "a_up"}
    flipped = model.root_pose(cx - 0.05, cy, 0.3, "b_up")
    scene.bodies = [SceneBody(model.body, model.link_poses(flipped))]
    est = estimate_pose(cam.render(T), cam.intrinsics, T, model)
    assert est.side == "a_up" and not est.side_observable
    # the same space: every piece of the estimate's scissors where a piece of the placed ones is
    a = np.concatenate([p for _, p in _world_points(model, est.pose)])
    b = np.concatenate([p for _, p in _world_points(model, flipped)])
    d = np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=2).min(axis=1)
    assert np.percentile(d, 99) < 2e-3


def _world_points(model, root):
    lp = model.link_poses(root)
    from maniskill_tooluse.geometry.transforms import transform_points

    return [(p.name, transform_points(lp[i], p.mesh[0])) for i, p in model.body.pieces]


def test_a_wrong_image_size_is_refused(bench):
    rig, model, scene, cam, T = bench
    with pytest.raises(ValueError, match="the image is 640x480 px, the camera calibration is for 848x480 px"):
        estimate_pose(np.zeros((480, 640, 3), np.uint8), cam.intrinsics, T, model)
