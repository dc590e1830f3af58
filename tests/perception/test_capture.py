"""The calibration capture: every planned view passes its checks (the board wholly in the image, the TCP
in the workspace box, the joints in the rig's ranges, the wrist clear of the keep-out boxes), and — slow
— the sim-backed fake is moved through them, the images and flange poses saved, and the camera and
hand-eye calibrated from that capture land on the synthetic camera's truth."""
from __future__ import annotations

import numpy as np
import pytest

from maniskill_tooluse.execution.rig import load_rig
from maniskill_tooluse.execution.xarm import XArmExecutor
from maniskill_tooluse.geometry.transforms import invert
from maniskill_tooluse.perception.board import Board
from maniskill_tooluse.perception.capture import arm_inside, board_corners_world, load_capture, plan_views
from maniskill_tooluse.perception.synthetic import SyntheticCamera

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_every_planned_view_passes_its_checks():
    rig = load_rig("sim_rig")
    ex = XArmExecutor(rig)          # not connected: planning only needs the rig, the IK and the box
    board = Board()
    intr = SyntheticCamera().intrinsics
    plan = plan_views(ex, intr, board, 12, seed=4)
    assert plan.wanted == 12 and len(plan.views) >= 12
    box = rig.shrunk_box()
    corners = board_corners_world(board, rig.camera.board)
    for v in plan.views:
        # the camera the rig file's nominal mount implies sees the whole board
        cam = v.tcp_in_world @ invert(rig.tcp_offset) @ rig.camera.mount
        np.testing.assert_allclose(cam, v.camera_in_world, atol=1e-9)
        pc = (corners - cam[:3, 3]) @ cam[:3, :3]
        px = intr.project(pc)
        assert (px > 0).all() and (px[:, 0] < intr.width).all() and (px[:, 1] < intr.height).all()
        # the joints reach the TCP, inside the rig's ranges
        tcp = rig.base_in_world @ ex.reach.kin.fk(v.joints)
        assert np.linalg.norm(tcp[:3, 3] - v.tcp_in_world[:3, 3]) < 5e-3
        assert (v.joints >= rig.joint_ranges[:, 0]).all() and (v.joints <= rig.joint_ranges[:, 1]).all()
        assert (tcp[:3, 3] >= box[:, 0]).all() and (tcp[:3, 3] <= box[:, 1]).all()
    assert arm_inside(ex, np.stack([v.joints for v in plan.views]), 0.06).all()
    # the views turn the camera about several axes (hand-eye needs that)
    R = np.stack([v.camera_in_world[:3, :3] for v in plan.views])
    tilt = np.degrees(np.arccos(np.clip(-R[:, 2, 2], -1, 1)))
    assert tilt.max() > 20 and np.ptp(np.arctan2(R[:, 1, 0], R[:, 0, 0])) > 1.0


@pytest.mark.slow
def test_a_capture_on_the_sim_backed_fake_calibrates_to_the_truth(tmp_path):
    from maniskill_tooluse.perception.cli import main as calibrate
    from maniskill_tooluse.perception.config import load_synthetic_camera
    from maniskill_tooluse.perception.hand_eye import angle_between, load_hand_eye
    from maniskill_tooluse.perception.intrinsics import load_intrinsics

    cap = tmp_path / "capture"
    assert calibrate(["capture", "--rig", "sim_rig", "--views", "15", "--seed", "3", "--out", str(cap)]) == 0
    c = load_capture(cap)
    assert len(c["views"]) == 15
    ts = [v["timestamp"] for v in c["views"]]
    assert all(b > a for a, b in zip(ts, ts[1:]))              # the fake's clock runs on
    rig = load_rig("sim_rig")
    ex = XArmExecutor(rig)
    for v in c["views"]:                                        # flange pose = FK of the joints recorded
        np.testing.assert_allclose(v["flange_in_base"], ex.reach.kin.fk(v["joints"]) @ invert(rig.tcp_offset), atol=1e-6)
    assert calibrate(["camera", "--images", str(cap), "--out", str(tmp_path / "camera.yaml")]) == 0
    assert calibrate(["hand-eye", "--capture", str(cap), "--camera", str(tmp_path / "camera.yaml"),
                      "--out", str(tmp_path / "hand_eye.yaml")]) == 0
    truth = load_synthetic_camera()
    K = load_intrinsics(tmp_path / "camera.yaml").K
    assert abs(K[0, 0] / truth.K[0, 0] - 1) < 0.005 and abs(K[1, 1] / truth.K[1, 1] - 1) < 0.005
    he = load_hand_eye(tmp_path / "hand_eye.yaml")
    assert np.linalg.norm(he.X[:3, 3] - truth.mount[:3, 3]) < 1e-3
    assert np.degrees(angle_between(he.X, truth.mount)) < 0.2
