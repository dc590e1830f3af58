"""The pose of an object lying on the table from one in-hand view at a known flange pose.

The object is known by its geometry: the same convex pieces the simulator and the labeller use
(:class:`TableObjectModel`), lying on the table on one of its ``sides`` (the scissors: blade A up or
blade B up). The estimate is its (x, y, yaw) on the table plane (world frame; the root link's origin and
the heading of its x axis) and the side that is up, with a confidence.

1. **Segmentation**: the table is what most of the image shows; a pixel whose colour (CIE Lab) differs
   from the local table colour (a wide median of the image) by more than ``threshold`` robust standard
   deviations is the object's; small specks are removed, gaps closed, and the connected blob whose area
   is closest to the object's expected area is kept.
2. **Initial guesses**: the blob's pixels are cast onto the table plane (through the lens model and the
   camera's pose), and their centroid and principal axis are matched to the model's footprint for every
   side and both headings along the axis.
3. **Silhouette fit**: from each guess, (x, y, yaw) are moved (Nelder–Mead) until the model's silhouette
   — its pieces projected through the same camera, lens distortion included — overlaps the blob best
   (squared difference of the two, each softened by a pixel's blur).
4. **The answer**: the best hypothesis; ``confidence`` is the overlap (intersection over union) of its
   silhouette with the blob. Sides whose silhouettes coincide (a mirror-symmetric object: the model's
   scissors, whose two halves are mirror images, occupy the same space lying on either blade) cannot be
   told apart and need not be: the estimate is given on the first such side (``side_observable`` False).
   :class:`ObjectNotFound` is raised when no blob of the object's size is seen, or when the best overlap is
   below ``min_iou`` (another object, the object partly out of view, or opened).

Frames: the camera's pose is its OpenCV optical frame in the world; metres, radians.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np
from scipy.optimize import minimize

from ..geometry.pieces import Body
from ..geometry.transforms import invert, make_pose, rot_x, transform_points
from .camera import Intrinsics


class ObjectNotFound(ValueError):
    """The object is not in the view (or does not match its model); one line for the user."""


def _rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


@dataclass(frozen=True, eq=False)
class TableObjectModel:
    """A body lying on the table: ``sides`` maps a side's name to the root's rotation (4x4) before the
    yaw (root pose = Tr(x, y, table + rest height) · Rz(yaw) · side); ``joints`` its joint angles (rad)."""

    name: str
    body: Body
    sides: dict
    joints: np.ndarray | None = None

    def rest_height(self, side: str) -> float:
        """Root height above the table at which the body, on ``side``, touches it (m)."""
        lp = self.body.fk(self.sides[side], None if self.joints is None else self.joints[None])[0]
        low = min(float((transform_points(lp[i], p.core_points)[:, 2] - p.core_radius).min()) for i, p in self.body.pieces)
        return -low

    def root_pose(self, x: float, y: float, yaw: float, side: str, table_z: float = 0.0) -> np.ndarray:
        return make_pose((x, y, table_z + self.rest_height(side))) @ _rz(yaw) @ self.sides[side]

    def link_poses(self, root: np.ndarray) -> np.ndarray:
        return self.body.fk(root, None if self.joints is None else self.joints[None])[0]

    @cached_property
    def _points(self) -> dict:
        """side -> list of (piece name, (n, 3) points) at x = y = yaw = 0 on a table at z = 0."""
        out = {}
        for side in self.sides:
            lp = self.link_poses(self.root_pose(0.0, 0.0, 0.0, side))
            out[side] = [(p.name, transform_points(lp[li], p.mesh[0])) for li, p in self.body.pieces]
        return out

    def points(self, side: str) -> list:
        return self._points[side]

    @cached_property
    def heights(self) -> dict:
        """side -> height (m) of the body's middle above the table (where its blob is cast)."""
        return {s: 0.5 * float(np.concatenate([p for _, p in self._points[s]])[:, 2].max()) for s in self.sides}

    def footprint(self, side: str, res: float = 5e-4):
        """Top-down silhouette of ``side`` at x = y = yaw = 0: (mask uint8, origin (2,) m of pixel (0, 0)
        centre, res m/px)."""
        pts = self._points[side]
        allp = np.concatenate([p for _, p in pts])[:, :2]
        lo = allp.min(axis=0) - 4 * res
        hi = allp.max(axis=0) + 4 * res
        w, h = (np.ceil((hi - lo) / res)).astype(int) + 1
        mask = np.zeros((h, w), np.uint8)
        for _, p in pts:
            px = np.round((p[:, :2] - lo) / res * 16).astype(np.int32)
            hull = cv2.convexHull(px)
            cv2.fillConvexPoly(mask, hull, 255, lineType=cv2.LINE_8, shift=4)
        return mask, lo, res

    @cached_property
    def moments(self) -> dict:
        """side -> (centroid (2,) m, major-axis angle rad, area m²) of its footprint (x = y = yaw = 0)."""
        out = {}
        for side in self.sides:
            mask, lo, res = self.footprint(side)
            ys, xs = np.nonzero(mask)
            pts = np.column_stack([xs, ys]) * res + lo
            c = pts.mean(axis=0)
            out[side] = (c, _axis_angle(pts - c), len(xs) * res * res)
        return out

    @cached_property
    def equivalent_sides(self) -> dict:
        """side -> the first side whose footprint coincides with it (IoU ≥ 0.97 after the best planar
        motion), itself when none does."""
        names = list(self.sides)
        out = {}
        for i, s in enumerate(names):
            out[s] = s
            for r in names[:i]:
                if out[r] == r and _footprint_iou(self, r, s) >= 0.97:
                    out[s] = r
                    break
        return out


def _axis_angle(d: np.ndarray) -> float:
    cov = d.T @ d / max(len(d), 1)
    w, v = np.linalg.eigh(cov)
    a = v[:, np.argmax(w)]
    return float(np.arctan2(a[1], a[0]))


def _footprint_iou(model: TableObjectModel, a: str, b: str) -> float:
    """Best overlap of side b's footprint moved onto side a's (by their moments, both headings)."""
    ma, lo_a, res = model.footprint(a)
    ca, aa, _ = model.moments[a]
    cb, ab, _ = model.moments[b]
    best = 0.0
    for flip in (0.0, np.pi):
        yaw = wrap(aa - ab + flip)
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s], [s, c]])
        t = ca - R @ cb
        mb = np.zeros_like(ma)
        for _, p in model.points(b):
            q = p[:, :2] @ R.T + t
            px = np.round((q - lo_a) / res * 16).astype(np.int32)
            cv2.fillConvexPoly(mb, cv2.convexHull(px), 255, lineType=cv2.LINE_8, shift=4)
        inter = np.count_nonzero((ma > 0) & (mb > 0))
        union = np.count_nonzero((ma > 0) | (mb > 0))
        best = max(best, inter / max(union, 1))
    return best


def scissors_model(joints=None) -> TableObjectModel:
    """The task's scissors (``configs/objects/scissors.yaml``) lying closed on either blade: ``a_up``
    (blade A up, as the task places them) or ``b_up`` (turned over about their long axis)."""
    from ..geometry.registry import load_object

    body = load_object("scissors")
    return TableObjectModel("scissors", body, {"a_up": np.eye(4), "b_up": rot_x(np.pi)},
                            None if joints is None else np.asarray(joints, float))


@dataclass
class PoseEstimate:
    """The estimate (see the module docstring): world (x, y) m and ``yaw`` rad of the root, ``side``,
    the root ``pose`` 4x4 (lying at rest on the table), ``confidence`` (0–1, the silhouette overlap)."""

    x: float
    y: float
    yaw: float
    side: str
    pose: np.ndarray
    confidence: float
    side_observable: bool
    side_margin: float
    """Overlap of the best side minus the best other observable side's (0 when unobservable)."""
    hypotheses: list = field(default_factory=list)
    area_px: int = 0
    notes: list = field(default_factory=list)
    seconds: float = 0.0

    def describe(self) -> str:
        side = self.side + ("" if self.side_observable else " (sides indistinguishable: mirror-symmetric)")
        return (f"x {self.x * 1e3:.1f} mm, y {self.y * 1e3:.1f} mm, yaw {np.degrees(self.yaw):.2f} deg, {side}, "
                f"confidence {self.confidence:.3f}" + (f" ({'; '.join(self.notes)})" if self.notes else ""))


# --- segmentation ---------------------------------------------------------------------------------
def foreground_mask(image: np.ndarray, threshold: float = 5.0, window: int = 31) -> np.ndarray:
    """Pixels (uint8 0/255) whose Lab colour differs from the local table colour by more than
    ``threshold`` robust standard deviations (see the module docstring)."""
    lab = cv2.cvtColor(image, cv2.COLOR_BGR2LAB)
    h, w = lab.shape[:2]
    small = cv2.resize(lab, (max(1, w // 4), max(1, h // 4)), interpolation=cv2.INTER_AREA)
    bg = np.stack([cv2.medianBlur(np.ascontiguousarray(small[..., k]), window) for k in range(3)], axis=-1)
    bg = cv2.resize(bg, (w, h), interpolation=cv2.INTER_LINEAR).astype(np.float32)
    diff = lab.astype(np.float32) - bg
    med = np.median(diff.reshape(-1, 3), axis=0)
    sigma = np.maximum(1.4826 * np.median(np.abs(diff.reshape(-1, 3) - med), axis=0), 1.0)
    d = np.sqrt((((diff - med) / sigma) ** 2).sum(axis=2))
    mask = (d > threshold).astype(np.uint8) * 255
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    return cv2.morphologyEx(mask, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))


def cast_to_plane(px: np.ndarray, intr: Intrinsics, camera_in_world: np.ndarray, z: float) -> np.ndarray:
    """World points (N, 2) where the rays of pixels ``px`` (N, 2) meet the plane at height ``z``."""
    und = cv2.undistortPoints(px.reshape(-1, 1, 2).astype(np.float64), intr.K, intr.dist).reshape(-1, 2)
    rays = np.column_stack([und, np.ones(len(und))]) @ camera_in_world[:3, :3].T
    eye = camera_in_world[:3, 3]
    t = (z - eye[2]) / rays[:, 2]
    return (eye[None] + t[:, None] * rays)[:, :2]


# --- the estimator --------------------------------------------------------------------------------
class SilhouetteRenderer:
    """The model's silhouette in a region of the image (``roi`` x0, y0, w, h), at ``ss`` × resolution
    averaged down: a float image of coverage 0–1."""

    def __init__(self, model: TableObjectModel, intr: Intrinsics, camera_in_world: np.ndarray, roi, ss: int = 2):
        self.model, self.intr, self.ss = model, intr, ss
        self.roi = roi
        T = invert(camera_in_world)
        self.rvec = cv2.Rodrigues(T[:3, :3])[0]
        self.tvec = T[:3, 3].copy()

    def __call__(self, x, y, yaw, side) -> np.ndarray:
        x0, y0, w, h = self.roi
        ss = self.ss
        c, s = np.cos(yaw), np.sin(yaw)
        canvas = np.zeros((h * ss, w * ss), np.uint8)
        pieces = self.model.points(side)
        allp = np.concatenate([p for _, p in pieces])
        world = np.column_stack([c * allp[:, 0] - s * allp[:, 1] + x, s * allp[:, 0] + c * allp[:, 1] + y, allp[:, 2]])
        px, _ = cv2.projectPoints(world, self.rvec, self.tvec, self.intr.K, self.intr.dist)
        # canvas pixel centres: 1x pixel u averages canvas pixels ss·u … ss·u + ss − 1
        px = ((px.reshape(-1, 2) - [x0, y0]) * ss + (ss - 1) / 2.0) * 16
        k = 0
        for _, p in pieces:
            q = np.round(px[k:k + len(p)]).astype(np.int32)
            k += len(p)
            cv2.fillConvexPoly(canvas, cv2.convexHull(q), 255, lineType=cv2.LINE_8, shift=4)
        small = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA) if ss > 1 else canvas
        return small.astype(np.float32) / 255.0


def _fit_blob(model, intr, camera_in_world, table_z, blob, box, margin_px) -> dict:
    """Fit ``model``'s silhouette to one blob (steps 2 and 3 of the module docstring): the best hypothesis
    and all of them (side, parameters x mm, y mm, yaw deg, cost, iou)."""
    x, y, w, h = box
    H, W = blob.shape
    x0, y0 = max(0, x - margin_px), max(0, y - margin_px)
    x1, y1 = min(W, x + w + margin_px), min(H, y + h + margin_px)
    roi = (int(x0), int(y0), int(x1 - x0), int(y1 - y0))
    obs = blob[y0:y1, x0:x1].astype(np.float32)
    obs_soft = cv2.GaussianBlur(obs, (0, 0), 0.7)
    render = SilhouetteRenderer(model, intr, camera_in_world, roi)
    ys, xs = np.nonzero(blob)
    step = max(1, len(xs) // 4000)
    pix = np.column_stack([xs[::step], ys[::step]]).astype(np.float64)

    def cost(p, side):
        m = cv2.GaussianBlur(render(p[0] * 1e-3, p[1] * 1e-3, np.radians(p[2]), side), (0, 0), 0.7)
        return float(np.mean((m - obs_soft) ** 2))

    def iou(p, side):
        m = render(p[0] * 1e-3, p[1] * 1e-3, np.radians(p[2]), side) >= 0.5
        return float(np.count_nonzero(m & (obs > 0)) / max(np.count_nonzero(m | (obs > 0)), 1))

    # initial guesses: the blob on the table plane, matched to each side's footprint moments
    guesses = []
    for side in model.sides:
        if model.equivalent_sides[side] != side:
            continue   # same silhouette as an earlier side: fitting it again cannot tell them apart
        world = cast_to_plane(pix, intr, camera_in_world, table_z + model.heights[side])
        cw = world.mean(axis=0)
        theta = _axis_angle(world - cw)
        c_m, a_m, _ = model.moments[side]
        for flip in (0.0, np.pi):
            yaw = wrap(theta - a_m + flip)
            xy = cw - _rz(yaw)[:2, :2] @ c_m
            p = np.array([xy[0] * 1e3, xy[1] * 1e3, np.degrees(yaw)])
            guesses.append((cost(p, side), side, p))
    guesses.sort(key=lambda g: g[0])
    hyps = []
    for _, side, p in guesses[:3]:
        sim = np.vstack([p, p + [3.0, 0, 0], p + [0, 3.0, 0], p + [0, 0, 3.0]])   # 3 mm, 3 mm, 3 deg
        res = minimize(cost, p, args=(side,), method="Nelder-Mead",
                       options={"initial_simplex": sim, "xatol": 0.01, "fatol": 1e-9, "maxiter": 400})
        hyps.append({"side": side, "params": res.x, "cost": float(res.fun), "iou": iou(res.x, side)})
    hyps.sort(key=lambda hh: -hh["iou"])
    return {"best": hyps[0], "hypotheses": hyps}


def estimate_pose(image: np.ndarray, intr: Intrinsics, camera_in_world: np.ndarray, model: TableObjectModel,
                  table_z: float = 0.0, *, threshold: float = 5.0, min_iou: float = 0.75, margin_px: int = 20,
                  mask: np.ndarray | None = None, max_blobs: int = 3) -> PoseEstimate:
    """The pose of ``model`` lying on the table (height ``table_z``) in ``image`` seen by a camera with
    intrinsics ``intr`` at ``camera_in_world`` (see the module docstring). ``mask``: a foreground mask to
    use instead of the segmentation (tests). ObjectNotFound when it is not seen."""
    t0 = time.perf_counter()
    if (image.shape[1], image.shape[0]) != intr.size:
        raise ValueError(f"the image is {image.shape[1]}x{image.shape[0]} px, the camera calibration is for "
                         f"{intr.width}x{intr.height} px")
    fg = foreground_mask(image, threshold) if mask is None else (mask > 0).astype(np.uint8) * 255
    depth = float(camera_in_world[2, 3] - table_z)
    if depth <= 0.02:
        raise ObjectNotFound(f"the camera is {depth * 1e3:.0f} mm above the table: no view of the table")
    f = 0.5 * (intr.fx + intr.fy)
    side0 = next(iter(model.sides))
    expected = model.moments[side0][2] * (f / depth) ** 2
    n, labels, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA] if n > 1 else np.zeros(0, int)
    notes = []
    if len(areas) == 0 or areas.max() < 0.25 * expected:
        biggest = int(areas.max()) if len(areas) else 0
        raise ObjectNotFound(f"no {model.name} in the view: the largest thing on the table covers {biggest} px, the "
                             f"{model.name} would cover about {expected:.0f} px from {depth * 1e2:.0f} cm")
    cand = sorted((i for i in range(len(areas)) if areas[i] >= 0.25 * expected),
                  key=lambda i: abs(np.log(areas[i] / expected)))[:max_blobs]
    fits = [_fit_blob(model, intr, camera_in_world, table_z, labels == i + 1, stats[i + 1, :4], margin_px) for i in cand]
    k = int(np.argmax([f["best"]["iou"] for f in fits]))
    fit, pick = fits[k], cand[k]
    others = [i for i in range(len(areas)) if i != pick and areas[i] >= 0.25 * expected]
    if others:
        notes.append(f"{len(others)} other object(s) in view ignored")
    x, y, w, h = stats[pick + 1, :4]
    H, W = fg.shape
    if x <= 1 or y <= 1 or x + w >= W - 1 or y + h >= H - 1:
        notes.append("touches the image border (partly out of view?)")
    area = int(areas[pick])
    best, hyps = fit["best"], fit["hypotheses"]
    observable = [s for s in model.sides if model.equivalent_sides[s] == s]
    side_obs = len(observable) > 1
    other = [hh["iou"] for hh in hyps if hh["side"] != best["side"]]
    margin = best["iou"] - max(other) if (side_obs and other) else 0.0
    if best["iou"] < min_iou:
        raise ObjectNotFound(f"nothing in view matches the {model.name} model's silhouette (best overlap "
                             f"{best['iou']:.2f} < {min_iou:.2f}, {len(cand)} object(s) of its size tried): another "
                             f"object, the {model.name} partly out of view, or opened")
    px, py, pyaw = best["params"]
    xw, yw, yaw = px * 1e-3, py * 1e-3, wrap(np.radians(pyaw))
    return PoseEstimate(xw, yw, yaw, best["side"], model.root_pose(xw, yw, yaw, best["side"], table_z), best["iou"],
                        side_obs, margin, [{"side": hh["side"], "x_mm": float(hh["params"][0]),
                                            "y_mm": float(hh["params"][1]), "yaw_deg": float(hh["params"][2]),
                                            "iou": hh["iou"]} for hh in hyps],
                        area, notes, time.perf_counter() - t0)
