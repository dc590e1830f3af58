"""Eye-in-hand calibration (``tooluse-calibrate hand-eye``): where the camera sits on the flange.

Input: views of the ChArUco board lying still on the table, each with the flange's pose in the robot's
base frame at that moment (a capture, :mod:`.capture`), and the camera's intrinsics. Each view gives the
board's pose in the camera (``solvePnP``: IPPE for planar targets, then Levenberg–Marquardt); with the
flange poses these feed ``cv2.calibrateHandEye`` with each of its five methods (Tsai, Park, Horaud,
Andreff, Daniilidis), ``method=`` passed by keyword (positionally it lands in an output slot and Tsai
runs whatever was asked).

The board does not move, so every view predicts the same board pose in the base frame,
``B_i = F_i · X · C_i`` (F flange in base, X camera in flange, C board in camera). Residuals of each
method: the spread of the B_i (position mm, rotation deg, RMS about their mean) and the reprojection
error (px RMS) of every corner predicted through the mean board pose, ``X⁻¹ · F_i⁻¹ · B̄``. Then a
refinement (``refined``) starts from the best method and moves X and B together to minimize that
reprojection error over all views (scipy's least squares). The chosen result is the one that best
predicts views it was not made from (leave-one-out reprojection error); its uncertainty is the spread of the chosen estimator over views resampled
with replacement (a bootstrap), one standard deviation per axis.

Frames: X maps camera points to flange points (OpenCV's ``cam2gripper``); metres, radians.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml

from ..geometry.transforms import invert, make_pose, matrix_to_quat
from .board import Detection
from .camera import Intrinsics
from .intrinsics import CalibrationError, atomic_write

METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
REFINED = "refined"


def rvec(R: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(R, float))[0].reshape(3)


def from_rvec(r, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(r, float).reshape(3))[0]
    T[:3, 3] = np.asarray(t, float).reshape(3)
    return T


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of the rotation from a to b (3x3 or 4x4)."""
    R = a[:3, :3].T @ b[:3, :3]
    return float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)))


def mean_pose(poses: np.ndarray) -> np.ndarray:
    """The mean of rigid poses (N, 4, 4): mean position, chordal mean rotation."""
    U, _, Vt = np.linalg.svd(poses[:, :3, :3].sum(axis=0))
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, poses[:, :3, 3].mean(axis=0)
    return T


@dataclass
class BoardView:
    """A view used for the hand-eye: its name, the flange in the base frame, the board in the camera,
    the detection and the PnP reprojection error (px RMS)."""

    name: str
    flange_in_base: np.ndarray
    board_in_camera: np.ndarray
    detection: Detection
    pnp_error_px: float


def board_pose(det: Detection, intr: Intrinsics) -> tuple[np.ndarray, float]:
    """The board's pose in the camera (4x4) from its detected corners, and the reprojection RMS (px)."""
    obj = det.object_points.astype(np.float64)
    img = det.corners.astype(np.float64).reshape(-1, 1, 2)
    ok, r, t = cv2.solvePnP(obj, img, intr.K, intr.dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, r, t = cv2.solvePnP(obj, img, intr.K, intr.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError("solvePnP failed on a view")
    r, t = cv2.solvePnPRefineLM(obj, img, intr.K, intr.dist, r, t)
    proj, _ = cv2.projectPoints(obj, r, t, intr.K, intr.dist)
    err = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - det.corners) ** 2, axis=1))))
    return from_rvec(r, t), err


def check_rotations(flange: np.ndarray, min_angle: float = np.radians(5), min_axis_angle: float = np.radians(15)) -> None:
    """CalibrationError unless the flange turns between views about at least two non-parallel axes
    (hand-eye is not determined otherwise)."""
    axes = []
    n = len(flange)
    for i in range(n):
        for j in range(i + 1, n):
            r = rvec(flange[i, :3, :3].T @ flange[j, :3, :3])
            a = np.linalg.norm(r)
            if a >= min_angle:
                axes.append(r / a)
    if not axes:
        raise CalibrationError(f"the flange turns by less than {np.degrees(min_angle):.0f} deg between every two of the "
                               f"{n} views; hand-eye needs views at different orientations (tilt the camera)")
    A = np.array(axes)
    cos = np.abs(A @ A.T)
    if cos.min() > np.cos(min_axis_angle):
        raise CalibrationError(f"the flange turns about one axis only between the {n} views; hand-eye needs rotations "
                               "about two non-parallel axes (tilt the camera both ways)")


@dataclass
class MethodResult:
    name: str
    X: np.ndarray
    """Camera in flange (4x4)."""
    board_in_base: np.ndarray
    spread_mm: float
    spread_deg: float
    reprojection_px: float
    holdout_px: float = float("nan")
    """Leave-one-out: each view's corners predicted from the calibration of the other views (px RMS)."""


@dataclass
class HandEyeResult:
    methods: dict[str, MethodResult]
    chosen: str
    views: list[BoardView]
    rejected: list[tuple[str, str]]
    uncertainty: dict = field(default_factory=dict)
    """``position`` (3,) m and ``rotation`` (3,) rad: one standard deviation per axis (flange frame): the
    larger of the bootstrap's (``bootstrap_position``, ``bootstrap_rotation``) and the board's spread over
    the views per axis."""

    @property
    def X(self) -> np.ndarray:
        return self.methods[self.chosen].X

    def disagreement(self) -> dict[str, tuple[float, float]]:
        """Each method's distance from the chosen result: (position m, rotation rad)."""
        ref = self.X
        return {n: (float(np.linalg.norm(m.X[:3, 3] - ref[:3, 3])), angle_between(m.X, ref)) for n, m in self.methods.items()}

    def max_disagreement(self) -> tuple[float, float]:
        names = [n for n in self.methods if n != REFINED]
        pos = max(float(np.linalg.norm(self.methods[a].X[:3, 3] - self.methods[b].X[:3, 3])) for a in names for b in names)
        rot = max(angle_between(self.methods[a].X, self.methods[b].X) for a in names for b in names)
        return pos, rot


def _residuals(name, X, views: list[BoardView], intr: Intrinsics) -> MethodResult:
    B = np.stack([v.flange_in_base @ X @ v.board_in_camera for v in views])
    Bm = mean_pose(B)
    spread_mm = float(np.sqrt(np.mean(np.sum((B[:, :3, 3] - Bm[:3, 3]) ** 2, axis=1)))) * 1e3
    spread_deg = float(np.degrees(np.sqrt(np.mean([angle_between(b, Bm) ** 2 for b in B]))))
    return MethodResult(name, X, Bm, spread_mm, spread_deg, reprojection_error(X, Bm, views, intr))


def reprojection_error(X, B, views, intr: Intrinsics) -> float:
    """RMS (px) of every corner predicted through board pose ``B`` (base frame) and hand-eye ``X``."""
    sq, n = 0.0, 0
    for v in views:
        C = invert(X) @ invert(v.flange_in_base) @ B
        px = intr.project(v.detection.object_points @ C[:3, :3].T + C[:3, 3])
        sq += float(np.sum((px - v.detection.corners) ** 2))
        n += len(px)
    return float(np.sqrt(sq / max(n, 1)))


def solve_method(method: str, views: list[BoardView]) -> np.ndarray:
    """X (camera in flange, 4x4) by one of ``cv2.calibrateHandEye``'s methods."""
    Rg = [v.flange_in_base[:3, :3] for v in views]
    tg = [v.flange_in_base[:3, 3].reshape(3, 1) for v in views]
    Rc = [v.board_in_camera[:3, :3] for v in views]
    tc = [v.board_in_camera[:3, 3].reshape(3, 1) for v in views]
    R, t = cv2.calibrateHandEye(Rg, tg, Rc, tc, method=METHODS[method])
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, np.asarray(t).reshape(3)
    return X


def refine(X0: np.ndarray, B0: np.ndarray, views: list[BoardView], intr: Intrinsics) -> np.ndarray:
    """X minimizing every corner's reprojection error over all views, the board's pose in the base
    frame free too (Levenberg–Marquardt from X0, B0)."""
    from scipy.optimize import least_squares

    obj = [v.detection.object_points for v in views]
    img = [v.detection.corners for v in views]
    Finv = [invert(v.flange_in_base) for v in views]

    def unpack(p):
        return from_rvec(p[:3], p[3:6]), from_rvec(p[6:9], p[9:12])

    def res(p):
        X, B = unpack(p)
        Xi = invert(X)
        out = []
        for o, im, fi in zip(obj, img, Finv):
            C = Xi @ fi @ B
            px, _ = cv2.projectPoints(o, rvec(C[:3, :3]), C[:3, 3], intr.K, intr.dist)
            out.append((px.reshape(-1, 2) - im).ravel())
        return np.concatenate(out)

    p0 = np.concatenate([rvec(X0[:3, :3]), X0[:3, 3], rvec(B0[:3, :3]), B0[:3, 3]])
    sol = least_squares(res, p0, method="lm", xtol=1e-12, ftol=1e-12, max_nfev=200)
    return unpack(sol.x)[0]


def _estimate(method: str, views, intr) -> np.ndarray:
    if method != REFINED:
        return solve_method(method, views)
    best = min((_residuals(m, solve_method(m, views), views, intr) for m in METHODS), key=lambda r: r.reprojection_px)
    return refine(best.X, best.board_in_base, views, intr)


def holdout_error(method: str, views: list[BoardView], intr: Intrinsics) -> float:
    """RMS (px) over the views of each one's corners predicted by ``method`` calibrated on the others."""
    sq, n = 0.0, 0
    for i in range(len(views)):
        rest = views[:i] + views[i + 1:]
        try:
            X = _estimate(method, rest, intr)
        except cv2.error:
            return float("inf")
        B = mean_pose(np.stack([v.flange_in_base @ X @ v.board_in_camera for v in rest]))
        e = reprojection_error(X, B, [views[i]], intr)
        sq += e * e * views[i].detection.count
        n += views[i].detection.count
    return float(np.sqrt(sq / max(n, 1)))


def calibrate_hand_eye(views: list[BoardView], intr: Intrinsics, *, rejected=(), min_views: int = 8,
                       method: str = "auto", bootstrap: int = 50, seed: int = 0) -> HandEyeResult:
    """Hand-eye from board views (see the module docstring). ``method``: ``auto`` (the lowest
    leave-one-out reprojection error among the five and the refinement) or one of them."""
    if len(views) < min_views:
        raise CalibrationError(f"too few views with the board for the hand-eye: {len(views)}, at least {min_views} "
                               "needed" + (f" ({len(rejected)} rejected: {rejected[0][0]}: {rejected[0][1]}, …)" if rejected else ""))
    if method != "auto" and method not in METHODS and method != REFINED:
        raise ValueError(f"unknown hand-eye method {method!r}; allowed: auto, {', '.join(METHODS)}, {REFINED}")
    flange = np.stack([v.flange_in_base for v in views])
    check_rotations(flange)
    results = {}
    for m in METHODS:
        X = solve_method(m, views)
        if not np.isfinite(X).all():
            continue
        results[m] = _residuals(m, X, views, intr)
    if not results:
        raise CalibrationError("every cv2.calibrateHandEye method failed on these views")
    best = min(results.values(), key=lambda r: r.reprojection_px)
    results[REFINED] = _residuals(REFINED, refine(best.X, best.board_in_base, views, intr), views, intr)
    for name, r in results.items():
        r.holdout_px = holdout_error(name, views, intr)
    # chosen by how well it predicts views it was not made from: the refinement fits every corner, and
    # with a flange that reports its pose a little off it can fit that error too
    chosen = min(results, key=lambda n: results[n].holdout_px) if method == "auto" else method
    out = HandEyeResult(results, chosen, list(views), list(rejected))
    if bootstrap > 0:
        rng = np.random.default_rng(seed)
        Xc = out.X
        dp, dr = [], []
        for _ in range(bootstrap):
            idx = rng.integers(0, len(views), len(views))
            sub = [views[i] for i in idx]
            try:
                check_rotations(np.stack([v.flange_in_base for v in sub]))
                Xb = _estimate(chosen, sub, intr)
            except (CalibrationError, cv2.error):
                continue
            dp.append(Xb[:3, 3] - Xc[:3, 3])
            dr.append(rvec(Xc[:3, :3].T @ Xb[:3, :3]))
        if len(dp) >= 5:
            out.uncertainty = {"bootstrap_position": np.std(dp, axis=0), "bootstrap_rotation": np.std(dr, axis=0),
                               "samples": len(dp)}
    # The bootstrap sees how the views disagree, not what they share (the intrinsics' error, a flange
    # model error): the board's spread over the views, per axis, is kept as a floor (it is what one
    # view's world-frame measurement is off by, which is what a pose estimate from one view sees).
    m = out.methods[chosen]
    floor_p = np.full(3, m.spread_mm * 1e-3 / np.sqrt(3))
    floor_r = np.full(3, np.radians(m.spread_deg) / np.sqrt(3))
    out.uncertainty["position"] = np.maximum(out.uncertainty.get("bootstrap_position", 0.0), floor_p)
    out.uncertainty["rotation"] = np.maximum(out.uncertainty.get("bootstrap_rotation", 0.0), floor_r)
    return out


def views_from_capture(capture: dict, intr: Intrinsics, board, min_corners: int = 8) -> tuple[list[BoardView], list]:
    """Board views of a loaded capture (:func:`.capture.load_capture`): each image detected and its
    board pose solved; views without a usable board are returned as (name, reason)."""
    from .camera import read_image

    views, rejected = [], []
    for v in capture["views"]:
        img = read_image(v["path"])
        if (img.shape[1], img.shape[0]) != intr.size:
            raise CalibrationError(f"{v['path']}: {img.shape[1]}x{img.shape[0]} px, the camera calibration is for "
                                   f"{intr.width}x{intr.height} px (mismatched image sizes)")
        det = board.detect(img)
        if det.count < min_corners or board.collinear(det):
            rejected.append((v["image"], "no board found" if det.count == 0 else f"too few corners ({det.count})"))
            continue
        C, err = board_pose(det, intr)
        views.append(BoardView(v["image"], v["flange_in_base"], C, det, err))
    return views, rejected


# --- the file ---------------------------------------------------------------------------------------
def _pose_dict(T: np.ndarray) -> dict:
    return {"p": [f"{x * 1e3:.5f} mm" for x in T[:3, 3]], "q_wxyz": [round(float(x), 10) for x in matrix_to_quat(T[:3, :3])]}


def write_hand_eye_yaml(result: HandEyeResult, path: str | Path, prov: dict) -> Path:
    dis = result.disagreement()
    methods = {}
    for n, m in result.methods.items():
        methods[n] = {"flange_to_camera": _pose_dict(m.X), "reprojection_px": round(m.reprojection_px, 4),
                      "holdout_reprojection_px": round(m.holdout_px, 4),
                      "board_spread": {"position": f"{m.spread_mm:.4f} mm", "rotation": f"{m.spread_deg:.4f} deg"},
                      "from_chosen": {"position": f"{dis[n][0] * 1e3:.4f} mm", "rotation": f"{np.degrees(dis[n][1]):.4f} deg"}}
    u = result.uncertainty
    mp, mr = result.max_disagreement()
    data = {
        "method": result.chosen,
        "flange_to_camera": _pose_dict(result.X),
        "uncertainty": {"position": [f"{x * 1e3:.4f} mm" for x in u["position"]],
                        "rotation": [f"{np.degrees(x):.5f} deg" for x in u["rotation"]],
                        **({"bootstrap_position": [f"{x * 1e3:.4f} mm" for x in u["bootstrap_position"]],
                            "bootstrap_rotation": [f"{np.degrees(x):.5f} deg" for x in u["bootstrap_rotation"]],
                            "bootstrap_samples": int(u["samples"])} if "samples" in u else {})},
        "board_in_base": _pose_dict(result.methods[result.chosen].board_in_base),
        "disagreement_of_the_five": {"position": f"{mp * 1e3:.4f} mm", "rotation": f"{np.degrees(mr):.4f} deg"},
        "methods": methods,
        "views": [{"image": v.name, "corners": v.detection.count, "pnp_error_px": round(v.pnp_error_px, 4)}
                  for v in result.views],
        "rejected": [{"image": n, "reason": r} for n, r in result.rejected],
        "provenance": prov,
    }
    header = ("# The in-hand camera on the flange (tooluse-calibrate hand-eye): flange_to_camera maps camera points\n"
              "# (OpenCV optical frame) to flange points. Every cv2.calibrateHandEye method, its residuals and its\n"
              "# distance from the chosen one; uncertainty: one standard deviation per axis (flange frame): the larger of\n"
              "# a bootstrap over the views and the board pose's spread over the views (per axis).\n")
    return atomic_write(path, header + yaml.safe_dump(data, sort_keys=False, width=120))


@dataclass(frozen=True, eq=False)
class HandEye:
    """A loaded ``hand_eye.yaml``: ``X`` camera in flange; ``sigma_position`` (3,) m and
    ``sigma_rotation`` (3,) rad (zeros when the file has no uncertainty); ``board_in_base``."""

    file: str
    method: str
    X: np.ndarray
    sigma_position: np.ndarray
    sigma_rotation: np.ndarray
    board_in_base: np.ndarray | None


def _read_pose(node) -> np.ndarray:
    from ..execution.rig import _quantities

    p = _quantities(node, "p", "length", 3)
    q = node.req("q_wxyz", "vec", length=4)
    node.done()
    if abs(np.linalg.norm(q) - 1) > 1e-4:
        raise node.error("q_wxyz", f"{q} is not a unit quaternion")
    return make_pose(p, q)


def load_hand_eye(path: str | Path) -> HandEye:
    from typing import Any

    from ..config import load_yaml
    from ..execution.rig import _quantities

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no hand-eye calibration here (tooluse-calibrate hand-eye writes it)")
    c = load_yaml(p)
    method = c.req("method", str, choices=(*METHODS, REFINED))
    X = _read_pose(c.node("flange_to_camera"))
    sp = sr = np.zeros(3)
    u = c.node("uncertainty", optional=True) if c.data.get("uncertainty") is not None else None
    if u is None:
        c.opt("uncertainty", None, Any)
    else:
        sp = np.array(_quantities(u, "position", "length", 3))
        sr = np.array(_quantities(u, "rotation", "angle", 3))
        for k in ("bootstrap_position", "bootstrap_rotation", "bootstrap_samples"):
            u.opt(k, None, Any)
        u.done()
    B = _read_pose(c.node("board_in_base")) if "board_in_base" in c else None
    for k in ("disagreement_of_the_five", "methods", "views", "rejected", "provenance"):
        c.opt(k, None, Any)
    c.done()
    return HandEye(str(p), method, X, sp, sr, B)
