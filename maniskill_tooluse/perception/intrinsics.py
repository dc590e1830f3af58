"""Camera intrinsics from ChArUco views (``tooluse-calibrate camera``), and their file.

Every view is detected (:meth:`.board.Board.detect`); a view is rejected, with its reason, when no board
is found in it, when it has fewer than ``min_corners`` corners or only collinear ones, and — after a first
calibration — when its reprojection error is far above the others' (a blurred or mis-detected view).
``cv2.calibrateCameraExtended`` then fits OpenCV's pinhole model with k1 k2 p1 p2 k3 and reports the
per-view reprojection errors and the standard deviations of the intrinsics.

The result goes to ``calibration/<rig>/camera.yaml`` (:func:`write_camera_yaml`), with its provenance:
the command, the images, the board, the OpenCV version, the git commit and the time.
"""
from __future__ import annotations

import datetime
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from ..config import REPO_ROOT, ConfigError, load_yaml
from .board import Board, Detection
from .camera import CameraError, Intrinsics

DIST_NAMES = ("k1", "k2", "p1", "p2", "k3")


class CalibrationError(ValueError):
    """The calibration cannot be made from this input (no board, too few views, …): one line for the user."""


@dataclass
class ViewReport:
    """One view: its ``name``, corners found, its reprojection error (px RMS) when used, or why it
    was rejected."""

    name: str
    corners: int
    markers: int
    error_px: float | None = None
    rejected: str = ""


@dataclass
class IntrinsicsResult:
    intrinsics: Intrinsics
    rms_px: float
    std: dict
    """One standard deviation of fx, fy, cx, cy (px) and k1 … k3."""
    views: list[ViewReport]
    legacy_pattern: bool
    detections: dict = field(default_factory=dict)
    """name -> :class:`~.board.Detection` of the views used."""

    @property
    def used(self) -> list[ViewReport]:
        return [v for v in self.views if not v.rejected]

    @property
    def rejected(self) -> list[ViewReport]:
        return [v for v in self.views if v.rejected]


def check_sizes(images: list[tuple[str, np.ndarray]]) -> tuple[int, int]:
    """The images' common (width, height); CalibrationError naming two that differ."""
    if not images:
        raise CalibrationError("no images to calibrate from")
    n0, im0 = images[0]
    size = (im0.shape[1], im0.shape[0])
    for n, im in images[1:]:
        if (im.shape[1], im.shape[0]) != size:
            raise CalibrationError(f"the images differ in size: {n0} is {size[0]}x{size[1]} px, {n} is "
                                   f"{im.shape[1]}x{im.shape[0]} px (one camera, one resolution per calibration)")
    return size


def other_pattern_hint(board: Board, images) -> str:
    """'; the images show it with the legacy pattern: pass --legacy' when the board's other pattern
    (OpenCV's before 4.6, or the current one) finds clearly more corners in the first images, else ''."""
    other = Board(board.config, legacy=not board.legacy)
    sample = images[:5]
    if sum(other.detect(im).count for _, im in sample) > max(8, 2 * sum(board.detect(im).count for _, im in sample)):
        flag = "--legacy" if not board.legacy else "no --legacy"
        return f"; the images show it with the {'legacy' if not board.legacy else 'current'} pattern: pass {flag}"
    return ""


def no_board_message(board: Board, images, where: str) -> str:
    c = board.config
    msg = (f"no ChArUco board found in any of the {len(images)} images of {where} (the board of {c.file}: "
           f"{c.squares[0]}x{c.squares[1]} squares of {c.square_length * 1e3:g} mm, {c.dictionary})")
    return msg + (other_pattern_hint(board, images) or "; is it the board that was printed, in view and in focus?")


def detect_views(images, board: Board, min_corners: int) -> tuple[list[ViewReport], dict]:
    views, dets = [], {}
    for name, img in images:
        d = board.detect(img)
        v = ViewReport(name, d.count, d.markers)
        if d.markers == 0 and d.count == 0:
            v.rejected = "no board found"
        elif d.count < min_corners:
            v.rejected = f"too few corners ({d.count} < {min_corners})"
        elif board.collinear(d):
            v.rejected = "the corners found lie on one line"
        else:
            dets[name] = d
        views.append(v)
    return views, dets


def calibrate_intrinsics(images: list[tuple[str, np.ndarray]], board: Board, *, min_views: int = 10,
                         min_corners: int = 8, outlier_factor: float = 3.0, where: str = "the input") -> IntrinsicsResult:
    """Intrinsics from ``images`` ((name, BGR image) pairs) of ``board``. CalibrationError when no board
    is found in any image, when fewer than ``min_views`` views are usable, or when the sizes differ."""
    size = check_sizes(images)
    views, dets = detect_views(images, board, min_corners)
    if not dets and all(v.rejected == "no board found" for v in views):
        raise CalibrationError(no_board_message(board, images, where))
    by_name = {v.name: v for v in views}

    def fit(names):
        obj = [dets[n].object_points.astype(np.float32) for n in names]
        img = [dets[n].corners.astype(np.float32).reshape(-1, 1, 2) for n in names]
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
        return cv2.calibrateCameraExtended(obj, img, size, None, None, criteria=crit)

    for _ in range(3):
        names = [n for n in dets if not by_name[n].rejected]
        if len(names) < min_views:
            reasons = {}
            for v in views:
                if v.rejected:
                    key = v.rejected.split(" (")[0]
                    reasons[key] = reasons.get(key, 0) + 1
            why = "; ".join(f"{k}: {c}" for k, c in reasons.items()) or "none rejected"
            hint = other_pattern_hint(board, images) or "; capture more views with the whole board in sight"
            raise CalibrationError(f"too few views: {len(names)} usable of {len(images)} in {where}, at least "
                                   f"{min_views} needed ({why}){hint}")
        rms, K, dist, rvecs, tvecs, std_in, _, per_view = fit(names)
        per_view = np.asarray(per_view).reshape(-1)
        med = float(np.median(per_view))
        limit = max(outlier_factor * med, 0.5)
        bad = [n for n, e in zip(names, per_view) if e > limit]
        for n, e in zip(names, per_view):
            by_name[n].error_px = float(e)
        if not bad:
            break
        for n in bad:
            by_name[n].rejected = f"reprojection error {by_name[n].error_px:.2f} px (> {limit:.2f} px, {outlier_factor:g}x the median)"
            by_name[n].error_px = None
    std = np.asarray(std_in).reshape(-1)
    names_std = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
    intr = Intrinsics(np.asarray(K, float), np.asarray(dist, float).reshape(-1)[:5], size[0], size[1])
    return IntrinsicsResult(intr, float(rms), {k: float(s) for k, s in zip(names_std, std)}, views, board.legacy,
                            {n: dets[n] for n in names})


# --- files ----------------------------------------------------------------------------------------
def git_commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(REPO_ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def rel(p) -> str:
    """``p`` relative to the repository when it lies inside it (files written there stay portable)."""
    try:
        return str(Path(p).resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(p)


def provenance(command: str, **extra) -> dict:
    return {"command": command, "created": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
            "git_commit": git_commit(), "opencv": cv2.__version__, **extra}


def board_provenance(board: Board) -> dict:
    c = board.config
    return {"file": rel(c.file), "squares": list(c.squares), "square_length": f"{c.square_length * 1e3:g} mm",
            "marker_length": f"{c.marker_length * 1e3:g} mm", "dictionary": c.dictionary,
            "legacy_pattern": board.legacy}


def _r(x, n=6):
    return float(round(float(x), n))


def write_camera_yaml(result: IntrinsicsResult, path: str | Path, prov: dict) -> Path:
    """``camera.yaml``: the intrinsics (px), their uncertainty, every view's error or rejection, and the
    provenance. Written atomically."""
    i = result.intrinsics
    data = {
        "image_size": [i.width, i.height],
        "camera_matrix": {"fx": _r(i.K[0, 0]), "fy": _r(i.K[1, 1]), "cx": _r(i.K[0, 2]), "cy": _r(i.K[1, 2])},
        "distortion": {n: _r(v, 8) for n, v in zip(DIST_NAMES, i.dist)},
        "uncertainty": {k: _r(v, 6) for k, v in result.std.items()},
        "rms_reprojection_error": _r(result.rms_px, 4),
        "views": [{"image": v.name, "corners": v.corners, "error_px": _r(v.error_px, 4)} for v in result.used],
        "rejected": [{"image": v.name, "corners": v.corners, "reason": v.rejected} for v in result.rejected],
        "provenance": prov,
    }
    header = ("# The in-hand camera's intrinsics (tooluse-calibrate camera): OpenCV's pinhole model with k1 k2 p1 p2 k3.\n"
              "# camera_matrix, uncertainty (one standard deviation) and errors in px; views used and rejected.\n")
    return atomic_write(path, header + yaml.safe_dump(data, sort_keys=False, width=120))


def atomic_write(path: str | Path, text: str) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.tmp")
    tmp.write_text(text)
    tmp.replace(p)
    return p


def load_intrinsics(path: str | Path) -> Intrinsics:
    """``camera.yaml`` as :class:`~.camera.Intrinsics`; ConfigError naming the file and key."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no camera calibration here (tooluse-calibrate camera writes it)")
    c = load_yaml(p)
    size = c.req("image_size", "vec", length=2, min=1)
    m = c.node("camera_matrix")
    fx, fy, cx, cy = (m.req(k, float) for k in ("fx", "fy", "cx", "cy"))
    m.done()
    d = c.node("distortion")
    dist = np.array([d.req(k, float) for k in DIST_NAMES])
    d.done()
    for k in ("uncertainty", "rms_reprojection_error", "views", "rejected", "provenance"):
        c.opt(k, None, Any)   # reported, not needed to use the calibration
    c.done()
    if fx <= 0 or fy <= 0:
        raise ConfigError(p, "camera_matrix", "focal lengths must be positive")
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return Intrinsics(K, dist, int(size[0]), int(size[1]))


def load_images(paths) -> list[tuple[str, np.ndarray]]:
    """(name, BGR image) of each path; CameraError naming a file that cannot be read."""
    from .camera import read_image

    out = []
    for p in paths:
        out.append((Path(p).name, read_image(p)))
    return out


__all__ = ["CalibrationError", "IntrinsicsResult", "ViewReport", "calibrate_intrinsics", "write_camera_yaml",
           "load_intrinsics", "load_images", "check_sizes", "CameraError", "Detection"]
