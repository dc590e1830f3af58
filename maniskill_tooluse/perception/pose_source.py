"""The in-hand camera as the xArm backend's pose source (``tooluse-run --pose-source camera``).

Before planning, the arm moves to the rig file's look pose (``camera.look``, a TCP pose above the table,
through a joint move checked against the envelope), one frame is taken, and the scissors' pose is
estimated from it (:mod:`.object_pose`) with the rig's calibration: ``calibration/<rig>/camera.yaml``
(intrinsics) and ``hand_eye.yaml`` (the camera on the flange). The camera's pose is the flange's, by
forward kinematics of the measured joints, times the hand-eye. The planner then plans from the
estimate; the pick goes where the estimate says the scissors are.

On a sim-backed rig the camera is the synthetic one on the simulated flange and the simulator keeps the
scissors where they really are, so an estimate that is off shows as a pick that is off; the estimate's
error against the simulator's truth is reported beside it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.transforms import make_pose
from .object_pose import PoseEstimate, estimate_pose, scissors_model, wrap
from .rig_camera import CAMERA_FILE, HAND_EYE_FILE, calibration_dir, flange_in_world, open_camera


def calibration_files(rig):
    d = calibration_dir(rig)
    return d / CAMERA_FILE, d / HAND_EYE_FILE


def check_calibration(rig) -> None:
    """FileNotFoundError (one line) unless the rig has a camera and both calibration files."""
    if rig.camera is None:
        raise ValueError(f"--pose-source camera: {rig.file} has no camera section (camera.kind, mount, look, board)")
    for p, cmd in zip(calibration_files(rig), ("camera", "hand-eye")):
        if not p.is_file():
            raise FileNotFoundError(f"--pose-source camera needs the camera calibration of rig {rig.name}: {p} is missing "
                                    f"(tooluse-calibrate {cmd} --rig {rig.name} writes it; calibration/README.md)")


@dataclass
class CameraLook:
    """One look: the estimate, the camera's world pose it was made with, the frame, the joints."""

    estimate: PoseEstimate
    camera_in_world: np.ndarray
    image: np.ndarray
    joints: np.ndarray
    truth: np.ndarray | None = None
    """The simulator's root pose of the object (sim-backed rigs)."""

    def error(self) -> tuple[float, float] | None:
        """(position m, yaw rad) of the estimate against the simulator's truth."""
        if self.truth is None:
            return None
        e = self.estimate
        yaw_t = float(np.arctan2(self.truth[1, 0], self.truth[0, 0]))
        return float(np.hypot(e.x - self.truth[0, 3], e.y - self.truth[1, 3])), abs(wrap(e.yaw - yaw_t))


def look_joints(ex) -> np.ndarray:
    """IK of the rig's look pose (inside its joint ranges); ValueError when it cannot be reached."""
    rig = ex.rig
    ok, v, q = ex.reach.check_poses(rig.camera.look[None])
    lo, hi = rig.joint_ranges[:, 0], rig.joint_ranges[:, 1]
    if not ok[0] or ((q[0] < lo - 1e-9) | (q[0] > hi + 1e-9)).any():
        raise ValueError(f"{rig.file}: camera.look cannot be reached inside the rig's joint ranges (miss {v[0] * 1e3:.1f} mm)")
    return q[0]


def look(ex, camera, intrinsics, hand_eye, model=None, *, move: bool = True, **kw) -> CameraLook:
    """Move to the look pose (``move``), take a frame and estimate the object's pose; ``hand_eye``: the
    camera in the flange (4x4)."""
    from .capture import SimMoveCheck, move_to

    if move:
        # on a real rig the move runs in the simulator first; a sim-backed rig is the simulator already
        check = None if ex.rig.is_fake else SimMoveCheck(ex.rig)
        try:
            move_to(ex, look_joints(ex), sim_check=check)
        finally:
            if check is not None:
                check.close()
    model = model or scissors_model()
    frame = camera.read()
    q = ex.measured_joints()
    T = flange_in_world(ex, q) @ hand_eye
    est = estimate_pose(frame.image, intrinsics, T, model, ex.rig.table_height, **kw)
    truth = None
    fake = getattr(ex.api, "sim_truth", None)
    if fake is not None:
        truth = np.asarray(fake()["object_pose"], float)
    return CameraLook(est, T, frame.image, q, truth)


def camera_placer(spec, ex, *, dry_run: bool = False, seed: int = 0):
    """``(place_object(env), description)`` for :func:`maniskill_tooluse.run._placer`: the object where
    the camera sees it (see the module docstring)."""
    from .hand_eye import load_hand_eye
    from .intrinsics import load_intrinsics

    from ..execution.rig import load_rig

    rig = ex.rig
    check_calibration(rig)
    # a dry run of a real rig runs on a sim-backed copy of it (ex.rig): the file says what the rig is
    if dry_run and load_rig(rig.file).controller_kind == "xarm":
        raise ValueError("--pose-source camera moves the arm to its look pose, which a dry run never does; give the "
                         "pose with --object-pose X,Y,YAW for a dry run")
    cam_file, he_file = calibration_files(rig)
    intr = load_intrinsics(cam_file)
    he = load_hand_eye(he_file)
    camera = open_camera(rig, ex, intrinsics=intr, seed=seed)
    with camera:
        seen = look(ex, camera, intr, he.X)
    est = seen.estimate
    if est.side != "a_up":
        raise ValueError(f"the camera sees the scissors lying on blade B ({est.describe()}); the planner's grasp is on "
                         "blade A's top face: turn them over")
    desc = f"camera ({calibration_dir(rig)}): {est.describe()}"
    err = seen.error()
    if err is not None:
        desc += f"; off the simulator's truth by {err[0] * 1e3:.2f} mm, {np.degrees(err[1]):.2f} deg"

    def place(env):
        root = make_pose((est.x, est.y, env._rest_height()), (np.cos(est.yaw / 2), 0.0, 0.0, np.sin(est.yaw / 2)))
        env.set_object_state(root, None)
        return root

    place.look = seen
    return place, desc
