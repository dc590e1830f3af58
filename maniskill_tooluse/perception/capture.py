"""The calibration capture (``tooluse-calibrate capture``): the rig moves the in-hand camera through a
checked set of poses around the ChArUco board lying on the table, and at each one saves the image and
the flange's pose.

**Planning the views** (:func:`plan_views`): candidate camera poses on a cap above the board's centre
(``camera.board`` in the rig file) — distances, tilts from the vertical, azimuths, turns about the view
axis and aim points drawn from a seed — each kept only if

* the whole board is in the image with a margin (the rig file's nominal mount and the camera's nominal
  intrinsics: a RealSense's factory values, or a calibration already made);
* the TCP it needs (camera · mount⁻¹ · TCP offset) is inside the rig's workspace box less its margin and
  above the table by ``min_height``;
* the arm reaches it inside the rig's joint ranges (the executor's IK);

and then the views are chosen greedily for diversity (each new one as far in rotation from those already
chosen as possible: hand-eye needs turns about several axes) and ordered to keep joint travel short.

**Moving** (:func:`joint_move`): a rest-to-rest joint-space move at the rig's approach speed, slowed to its
caps, plus a short hold to settle; each move is checked against the rig's software envelope before it is
sent (a move that fails is skipped with the reason; nothing is sent for it), and run by the executor
(:class:`~maniskill_tooluse.execution.xarm.XArmExecutor`: a real controller or the sim-backed fake).

**Saving**: ``view_NNN.png`` and ``capture.yaml`` (per view: the image, the frame's timestamp, the measured
joints and the flange's pose in the robot's base frame, forward kinematics of the measured joints — the
same model the backend drives with). ``capture.yaml`` is rewritten after every view, so an interrupted
capture keeps what it has.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml

from ..geometry.transforms import invert, matrix_to_quat
from ..motion import TimedTrajectory
from ..planning.arm_path import fit_to_limits
from .camera import Intrinsics, image_files
from .capture_index import CAPTURE_FILE, load_capture_index  # noqa: F401  (part of the capture API)
from .intrinsics import CalibrationError, atomic_write
from .synthetic import look_at

LINK_MARGIN = 0.06
"""m: the wrist's joints, the camera and the TCP keep this far inside the workspace box and outside the
keep-out boxes during the camera's moves (the xArm7's wrist links are ≈ 5 cm in radius)."""


class MoveError(RuntimeError):
    """A move of the rig was refused by the envelope or stopped (the reason is the executor's)."""


class MoveRefused(MoveError):
    """The envelope refused a move before anything was sent."""


@dataclass
class PlannedView:
    camera_in_world: np.ndarray
    """Nominal (the rig file's mount)."""
    tcp_in_world: np.ndarray
    joints: np.ndarray


@dataclass
class ViewPlan:
    views: list[PlannedView]
    rejected: dict = field(default_factory=dict)
    """reason -> number of candidates rejected for it."""
    candidates: int = 0
    wanted: int = 0
    """Views to capture; the plan holds a few more, for moves that are refused."""


def board_corners_world(board, board_in_world: np.ndarray) -> np.ndarray:
    """(4, 3) the board's outer chessboard corners in the world (board_in_world: the rig file's
    ``camera.board``, the sheet lying face up, x along the columns; see :mod:`.synthetic`)."""
    w, h = board.size
    pts = np.array([[-w / 2, -h / 2, 0], [w / 2, -h / 2, 0], [w / 2, h / 2, 0], [-w / 2, h / 2, 0]])
    return pts @ board_in_world[:3, :3].T + board_in_world[:3, 3]


def plan_views(ex, intr: Intrinsics, board, n: int = 20, *, seed: int = 0, distance=(0.28, 0.42),
               max_tilt: float = np.radians(35), max_roll: float = np.radians(60), aim: float = 0.03,
               margin_px: float = 15.0, min_height: float = 0.12, candidates: int = 600,
               link_margin: float = LINK_MARGIN, max_joint_travel: float = np.radians(100), spare: int = 5) -> ViewPlan:
    """``n`` checked views around the rig's board, and up to ``spare`` more for moves refused later (see
    the module docstring); ``ex`` an xArm executor (its rig, IK and workspace). Angles rad, lengths m."""
    rig = ex.rig
    cam = rig.camera
    if cam is None:
        raise ValueError(f"{rig.file}: the rig has no camera section (camera.mount, camera.board, …)")
    centre = cam.board[:3, 3]
    corners = board_corners_world(board, cam.board)
    rng = np.random.default_rng(seed)
    box = rig.shrunk_box()
    mount_inv, tcp = invert(cam.mount), rig.tcp_offset
    plan = ViewPlan([], {}, candidates)

    def reject(why):
        plan.rejected[why] = plan.rejected.get(why, 0) + 1

    cands = []
    for _ in range(candidates):
        d = rng.uniform(*distance)
        tilt = max_tilt * np.sqrt(rng.uniform())
        az = rng.uniform(0, 2 * np.pi)
        eye = centre + d * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
        target = centre + np.r_[rng.uniform(-aim, aim, 2), 0.0]
        # image "up" toward the robot's base, then a random turn about the view axis
        T_cam = look_at(eye, target, up=np.r_[rig.base_in_world[:2, 3] - centre[:2], 0.0], roll=rng.uniform(-max_roll, max_roll))
        pc = (corners - T_cam[:3, 3]) @ T_cam[:3, :3]
        if (pc[:, 2] <= 0.05).any():
            reject("board behind the camera")
            continue
        px = intr.project(pc)
        if (px[:, 0] < margin_px).any() or (px[:, 1] < margin_px).any() or (px[:, 0] > intr.width - margin_px).any() \
                or (px[:, 1] > intr.height - margin_px).any():
            reject("board not wholly in the image")
            continue
        T_tcp = T_cam @ mount_inv @ tcp
        p = T_tcp[:3, 3]
        if (p < box[:, 0]).any() or (p > box[:, 1]).any():
            reject("TCP outside the workspace box")
            continue
        if p[2] < rig.table_height + min_height or T_cam[2, 3] < rig.table_height + min_height:
            reject(f"closer than {min_height * 1e2:g} cm to the table")
            continue
        cands.append((T_cam, T_tcp))
    if cands:
        rest = ex.reach.kin.rest
        ok, _, q = ex.reach.check_poses(np.stack([c[1] for c in cands]), seeds=np.repeat(rest[None], len(cands), 0))
        lo, hi = rig.joint_ranges[:, 0], rig.joint_ranges[:, 1]
        inside = ((q >= lo - 1e-9) & (q <= hi + 1e-9)).all(axis=1)
        clear = arm_inside(ex, q, link_margin)
        # an IK solution on another branch (the arm folded over) is a long swing from every other view
        near = (np.abs(q - rest)[:, :-1] <= max_joint_travel).all(axis=1)
        good = []
        for (T_cam, T_tcp), o, i, c, nr, qq in zip(cands, ok, inside, clear, near, q):
            if not o:
                reject("out of the arm's reach")
            elif not i:
                reject("outside the rig's joint ranges")
            elif not nr:
                reject("on another IK branch")
            elif not c:
                reject("the wrist leaves the workspace box or enters a keep-out box")
            else:
                good.append(PlannedView(T_cam, T_tcp, qq))
    else:
        good = []
    wanted, n = n, min(len(good), n + spare)
    if len(good) < wanted:
        raise CalibrationError(f"only {len(good)} of {candidates} candidate views around the board at "
                               f"{np.round(centre * 1e3).tolist()} mm (camera.board in {rig.file}) pass the checks, "
                               f"{wanted} wanted; rejected: " + ", ".join(f"{k} {v}" for k, v in plan.rejected.items()))
    # greedy diversity in rotation (and a little in position), starting from the most upright view
    R = np.stack([v.camera_in_world[:3, :3] for v in good])
    P = np.stack([v.camera_in_world[:3, 3] for v in good])
    chosen = [int(np.argmax(-R[:, 2, 2]))]   # the view axis closest to straight down
    while len(chosen) < n:
        best, best_d = None, -1.0
        for i in range(len(good)):
            if i in chosen:
                continue
            d = min(_rot_dist(R[i], R[j]) + 2.0 * np.linalg.norm(P[i] - P[j]) for j in chosen)
            if d > best_d:
                best, best_d = i, d
        chosen.append(best)
    # order: nearest in joints from the arm's present joints, then from each view
    q_now = ex.measured_joints() if ex.is_connected else ex.reach.kin.rest
    order, left, cur = [], list(chosen), q_now
    while left:
        k = min(left, key=lambda i: float(np.abs(good[i].joints - cur).max()))
        order.append(k)
        left.remove(k)
        cur = good[k].joints
    plan.views = [good[i] for i in order]
    plan.wanted = wanted
    return plan


def arm_inside(ex, q: np.ndarray, margin: float) -> np.ndarray:
    """(N,) whether the arm at joints ``q`` (N, n) keeps its wrist (joints 5-7 and the flange), the camera
    and the TCP inside the rig's workspace box and out of its ``camera.keep_out`` boxes, ``margin`` (a
    link's radius) away from every face. The envelope checks the TCP alone; a wrist turned toward the wall
    reaches past the box the TCP keeps to (the shoulder and elbow stand outside it by design)."""
    rig = ex.rig
    q = np.atleast_2d(np.asarray(q, float))
    t, origins = _joint_origins(ex.reach.kin, q)
    base = rig.base_in_world
    o = np.einsum("ij,njk->nik", base[:3, :3], origins[:, :, 4:]) + base[:3, 3][None, :, None]   # (N, 3, k) world
    tcp = np.einsum("ij,njk->nik", base, t)                                                   # (N, 4, 4) world
    pts = [o, tcp[:, :3, 3][:, :, None]]
    if rig.camera is not None:
        cam = tcp @ invert(rig.tcp_offset) @ rig.camera.mount
        pts.append(cam[:, :3, 3][:, :, None])
    p = np.concatenate(pts, axis=2)
    lo, hi = rig.workspace[:, 0] + margin, rig.workspace[:, 1] - margin
    ok = ((p >= lo[None, :, None]) & (p <= hi[None, :, None])).all(axis=(1, 2))
    for box in (rig.camera.keep_out if rig.camera is not None else []):
        inside = ((p >= box[:, 0][None, :, None] - margin) & (p <= box[:, 1][None, :, None] + margin)).all(axis=1)
        ok &= ~inside.any(axis=1)
    return ok


def _joint_origins(kin, q):
    t, _ = kin.fk_batch(q, jacobian=True)
    # fk_batch's Jacobian is built from the joint origins; recompute them the same way
    nb = len(q)
    tt = np.broadcast_to(kin.chain_first, (nb, 4, 4))
    rx = np.zeros((nb, 4, 4))
    rx[:, 0, 0] = rx[:, 3, 3] = 1.0
    origins = []
    for k in range(kin.n):
        origins.append(tt[:, :3, 3])
        c, s = np.cos(q[:, k]), np.sin(q[:, k])
        rx[:, 1, 1], rx[:, 1, 2], rx[:, 2, 1], rx[:, 2, 2] = c, -s, s, c
        tt = tt @ rx @ kin.chain_steps[k]
    origins.append(tt[:, :3, 3])
    return t, np.stack(origins, axis=2)


def _rot_dist(a, b) -> float:
    return float(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)))


def joint_move(ex, q_goal: np.ndarray, hold: float = 0.3) -> TimedTrajectory:
    """A rest-to-rest joint move of executor ``ex`` from its measured joints to ``q_goal`` (rad) at the
    rig's approach speed, slowed to its caps, then ``hold`` s at the goal (TCP frame, on the control grid)."""
    rig, dt = ex.rig, ex.dt
    q0 = ex.measured_joints()
    q, poses = ex.arm.joint_lead(q0, np.asarray(q_goal, float), dt, rig.approach_speed)
    m = max(1, int(round(hold / dt)))
    q = np.concatenate([q, np.repeat(q[-1:], m, axis=0)])
    poses = np.concatenate([poses, np.repeat(poses[-1:], m, axis=0)])
    traj = TimedTrajectory(np.arange(len(q)) * dt, poses, "tcp", q)
    lim = rig.limits
    fitted, _, _ = fit_to_limits(traj, q, dt, joint_speed=lim.joint_speed, joint_acc=lim.joint_acc,
                                 tcp_speed=lim.tcp_speed, tcp_acc=lim.tcp_acc,
                                 positions_of=lambda qq: ex.arm.world_poses(qq)[:, :3, 3])
    return fitted


class SimMoveCheck:
    """Every move run first in the simulator (the task's scene with the hooks and the wall, the rig's
    envelope, the arm placed where the real one stands): a move that stops there (the arm running into
    the wall or a hook stops tracking) is refused before it is sent. The scene is built on first use."""

    def __init__(self, rig, seed: int = 0):
        self.rig, self.seed = rig, seed
        self._ex = None

    def __call__(self, traj: TimedTrajectory, q_start: np.ndarray) -> str:
        if self._ex is None:
            import dataclasses

            from ..execution.xarm import XArmExecutor
            from ..execution.xarm_fake import SimXArmAPI

            sim_rig = dataclasses.replace(self.rig, controller_kind="sim_fake")
            self._ex = XArmExecutor(sim_rig, api=SimXArmAPI(sim_rig, seed=self.seed), seed=self.seed)
            self._ex.connect()
        self._ex.api.place_arm(q_start)
        result = self._ex.execute(traj)
        if result.stopped:
            why = result.reason
            self._ex.close()      # a stopped controller stays stopped: the next check builds a fresh one
            self._ex = None
            return why
        return ""

    def close(self) -> None:
        if self._ex is not None:
            self._ex.close()
            self._ex = None


def move_to(ex, q_goal: np.ndarray, hold: float = 0.3, link_margin: float = None, sim_check: SimMoveCheck | None = None) -> None:
    """Move ``ex`` to ``q_goal``; MoveError with the envelope's or the executor's reason when the move
    is refused or stopped. Nothing is sent for a move that is refused: by the envelope, because the arm's
    wrist would leave the workspace box (:func:`arm_inside`), or because it stopped in the simulator
    first (``sim_check``)."""
    link_margin = LINK_MARGIN if link_margin is None else link_margin
    q_now = ex.measured_joints()
    traj = joint_move(ex, q_goal, hold)
    report, _, why = ex.check(traj, q_now)
    if why or not report.ok:
        raise MoveRefused(f"move refused by the envelope: {why or report.reason()}")
    inside = arm_inside(ex, traj.joints[::5], link_margin)
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0]) * 5
        raise MoveRefused(f"move refused: at sample {k} (t = {traj.times[k]:.2f} s) the arm's wrist would come within "
                          f"{link_margin * 1e2:g} cm of the workspace box's faces or into a keep-out box ({ex.rig.file}: "
                          "workspace, camera.keep_out)")
    if sim_check is not None:
        why = sim_check(traj, q_now)
        if why:
            raise MoveRefused(f"move refused: in the simulator first, it stopped ({why})")
    result = ex.execute(traj)
    if result.stopped:
        raise MoveError(f"the move stopped: {result.reason}")


def flange_in_base(ex, q: np.ndarray) -> np.ndarray:
    """The flange's pose in the robot's base frame for arm joints ``q`` (forward kinematics to the TCP,
    then the TCP offset undone)."""
    return ex.reach.kin.fk(np.asarray(q, float)) @ invert(ex.rig.tcp_offset)


def _pose_record(T: np.ndarray) -> dict:
    return {"p": [f"{x * 1e3:.5f} mm" for x in T[:3, 3]], "q_wxyz": [round(float(x), 10) for x in matrix_to_quat(T[:3, :3])]}


def run_capture(ex, camera, plan: ViewPlan, out_dir: str | Path, board=None, *, prov: dict | None = None,
                log=print, sim_check: bool = True) -> dict:
    """Move through ``plan``'s views, saving ``view_NNN.png`` and ``capture.yaml`` in ``out_dir``; returns
    the capture index. A view whose move is refused (the envelope, the wrist's box, or — ``sim_check`` —
    a stop in the simulator first) is tried again through the most upright view, else skipped with the
    reason; a move that stops on the rig ends the capture (MoveError)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from .intrinsics import rel

    index = {"rig": rel(ex.rig.file), "camera": getattr(camera, "name", "camera"),
             "frame": "flange_in_base: the flange in the robot's base frame (forward kinematics of the measured joints)",
             "views": [], "skipped": [], "provenance": prov or {}}
    # the most upright view is the hub: a move the checks refuse goes through it instead
    hub = min(plan.views, key=lambda v: v.camera_in_world[2, 2]).joints
    check = SimMoveCheck(ex.rig) if sim_check else None
    try:
        return _capture_views(ex, camera, plan, out, board, index, hub, check, log)
    finally:
        if check is not None:
            check.close()


def _capture_views(ex, camera, plan, out, board, index, hub, check, log) -> dict:
    for k, v in enumerate(plan.views):
        if plan.wanted and len(index["views"]) >= plan.wanted:
            break
        try:
            try:
                move_to(ex, v.joints, sim_check=check)
            except MoveRefused:
                move_to(ex, hub, sim_check=check)
                move_to(ex, v.joints, sim_check=check)
        except MoveRefused as e:   # nothing was sent for it: the next view may be reachable from here
            index["skipped"].append({"view": k, "reason": str(e)})
            log(f"view {k:3d}: skipped ({e})")
            continue
        frame = camera.read()
        q = ex.measured_joints()
        name = f"view_{k:03d}.png"
        if not cv2.imwrite(str(out / name), frame.image):
            raise OSError(f"{out / name}: could not write the image")
        rec = {"image": name, "timestamp": f"{frame.timestamp:.6f} s", "joints": [f"{x:.8f} rad" for x in q],
               "flange_in_base": _pose_record(flange_in_base(ex, q))}
        if board is not None:
            rec["corners"] = int(board.detect(frame.image).count)
        index["views"].append(rec)
        log(f"view {k:3d}: {name}" + (f", {rec['corners']} board corners" if board is not None else ""))
        atomic_write(out / CAPTURE_FILE, _header() + yaml.safe_dump(index, sort_keys=False, width=120))
    atomic_write(out / CAPTURE_FILE, _header() + yaml.safe_dump(index, sort_keys=False, width=120))
    return index


def _header() -> str:
    return ("# A calibration capture (tooluse-calibrate capture): per view the image, its timestamp, the measured\n"
            "# joints and the flange's pose in the robot's base frame (p in mm, q a wxyz unit quaternion).\n")


def load_capture(folder: str | Path) -> dict:
    """A capture folder: its images with their flange poses (``views``: image, path, timestamp,
    joints, flange_in_base). CalibrationError when it has no robot poses (no ``capture.yaml``, or images
    it does not list), or lists an image that is not there."""
    d = Path(folder)
    files = image_files(d)
    if not (d / CAPTURE_FILE).is_file():
        raise CalibrationError(f"{d}: no robot poses: {CAPTURE_FILE} is missing ({len(files)} images but no flange "
                               "pose for any; tooluse-calibrate capture writes it beside the images, and hand-eye "
                               "needs both)")
    idx = load_capture_index(d)
    listed = {v["image"] for v in idx["views"]}
    unlisted = [f.name for f in files if f.name not in listed]
    if unlisted:
        raise CalibrationError(f"{d}: no robot pose for {unlisted[0]}" + (f" and {len(unlisted) - 1} more images"
                               if len(unlisted) > 1 else "") + f" ({CAPTURE_FILE} does not list them)")
    for v in idx["views"]:
        v["path"] = d / v["image"]
        if not v["path"].is_file():
            raise CalibrationError(f"{d / CAPTURE_FILE} lists {v['image']}, which is not in {d}")
    if not idx["views"]:
        raise CalibrationError(f"{d / CAPTURE_FILE}: no views")
    return idx
