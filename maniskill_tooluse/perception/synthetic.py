"""The synthetic camera: the test bench of the calibration and the pose estimation (SAPIEN cannot
render on this machine, so the scene is drawn with OpenCV).

A pinhole camera with OpenCV's lens distortion (k1 k2 p1 p2 k3) looks at a :class:`SyntheticScene`:

* the **table**: the plane z = 0 with a procedural wood texture (its colour, contrast and grain from the
  config, drawn once from its seed), mapped into the image by its homography;
* the **printed ChArUco board** on its white sheet, lying on the table (``board`` pose), by its
  homography; the board image is drawn at 0.25 mm per pixel so the camera never sees its pixels;
* **bodies** made of the same convex pieces the simulator and the labeller use
  (:mod:`maniskill_tooluse.geometry.pieces`): every piece's front faces, flat-shaded (ambient plus
  Lambert from the config's light), drawn lowest piece first — right for bodies lying on the table
  seen from above, which is what the in-hand camera sees before a pick.

The image is drawn ideal (undistorted) at ``supersample`` × the resolution on a canvas padded to hold
every ray of the distorted image, averaged down, then resampled through the lens: each output pixel
takes the ideal image at its undistorted position (``cv2.undistortPoints``, iterated to 1e-12), so the
distortion is OpenCV's model exactly. Then the lens blur (Gaussian) and sensor noise (Gaussian per
channel, seeded) are added and the result quantized to 8 bits.

Frames: the camera's pose is the OpenCV optical frame in the world (z forward, x right, y down);
metres. The board frame is OpenCV's (see :mod:`.board`); :meth:`SyntheticScene.board_in_world` is
its truth.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import cv2
import numpy as np

from ..geometry.pieces import Body
from ..geometry.transforms import invert, make_pose, rot_x, transform_points
from .board import Board
from .camera import Camera, Frame, Intrinsics
from .config import SyntheticCameraConfig, load_synthetic_camera

BOARD_PX_PER_M = 4000.0
"""Resolution of the board's printed image (0.25 mm per pixel)."""
FLOOR_BGR = (40, 40, 45)


@dataclass
class SceneBody:
    """A body in the scene at ``link_poses`` (L, 4, 4) world; ``colour(piece_name)`` -> BGR."""

    body: Body
    link_poses: np.ndarray
    colour: Callable[[str], np.ndarray] | None = None


class SyntheticScene:
    """The table, the board (``board=None``: no board) and the bodies the synthetic camera sees
    (``bodies``: a list of :class:`SceneBody`, or a callable returning it at each frame, e.g. from a
    simulator's state)."""

    def __init__(self, config: SyntheticCameraConfig | None = None, *, board: Board | None = None,
                 board_pose: np.ndarray | None = None, bodies=None):
        self.config = config or load_synthetic_camera()
        self.board = board
        self.sheet_pose = np.asarray(self.config.board_pose if board_pose is None else board_pose, float)
        self.bodies = bodies if callable(bodies) else list(bodies or [])
        self._table = None
        self._sheet = None

    def current_bodies(self) -> list[SceneBody]:
        return list(self.bodies()) if callable(self.bodies) else list(self.bodies)

    # --- the board -----------------------------------------------------------------------------
    def _sheet_image(self):
        """(sheet image BGR, board offset (x0, y0) px on it, px per metre)."""
        if self._sheet is None:
            c, b = self.config, self.board
            ppm = round(b.config.square_length * BOARD_PX_PER_M) / b.config.square_length
            board_img = b.image(ppm)
            sw, sh = b.config.sheet
            W, H = int(round(sw * ppm)), int(round(sh * ppm))
            x0, y0 = (W - board_img.shape[1]) // 2, (H - board_img.shape[0]) // 2
            grey = np.full((H, W), 255, np.uint8)
            grey[y0:y0 + board_img.shape[0], x0:x0 + board_img.shape[1]] = board_img
            # the printer's white is the paper's colour, its black a dark grey
            g = grey.astype(np.float32)[..., None] / 255.0
            img = g * c.paper[None, None] + (1 - g) * np.array([28.0, 28.0, 30.0])[None, None]
            self._sheet = (img.astype(np.float32), (x0, y0), ppm)
        return self._sheet

    def board_in_world(self) -> np.ndarray:
        """World pose of the board's frame (OpenCV's: origin at the first chessboard corner's outer
        corner, z into the board, i.e. down into the table)."""
        if self.board is None:
            raise ValueError("this scene has no board")
        _, (x0, y0), ppm = self._sheet_image()
        sw, sh = self.board.config.sheet
        off = make_pose((x0 / ppm - sw / 2, y0 / ppm - sh / 2, 0.0))
        return self.sheet_pose @ rot_x(np.pi) @ off

    # --- the table -----------------------------------------------------------------------------
    def table_texture(self) -> np.ndarray:
        """The table's texture (BGR float32), one pixel per ``table.resolution`` metres; row i, column j
        is the point (x_min + (j + ½) res, y_min + (i + ½) res)."""
        if self._table is None:
            c = self.config
            res = c.table_resolution
            nx = int(np.ceil((c.table_extent[0, 1] - c.table_extent[0, 0]) / res))
            ny = int(np.ceil((c.table_extent[1, 1] - c.table_extent[1, 0]) / res))
            rng = np.random.default_rng(c.table_seed)
            g = c.table_grain / res
            # wood: fine isotropic speckle plus long grain streaks along x
            speck = cv2.GaussianBlur(rng.standard_normal((ny, nx)).astype(np.float32), (0, 0), max(g / 2, 0.5))
            streak = cv2.GaussianBlur(rng.standard_normal((ny, nx)).astype(np.float32), (0, 0), sigmaX=8 * g, sigmaY=g / 2)
            tex = speck / (speck.std() + 1e-9) * 0.5 + streak / (streak.std() + 1e-9)
            tex = tex / (tex.std() + 1e-9) * c.table_contrast
            img = c.table_colour[None, None].astype(np.float32) + tex[..., None] * np.array([0.8, 0.95, 1.1], np.float32)
            self._table = np.clip(img, 0, 255).astype(np.float32)
        return self._table

    def shade(self, normal: np.ndarray) -> np.ndarray:
        """Light factor (...,) of surfaces with world normals (..., 3)."""
        c = self.config
        lam = np.clip(-(np.asarray(normal) @ c.light), 0.0, None)
        return c.ambient + (1.0 - c.ambient) * lam


class SyntheticCamera(Camera):
    """The synthetic camera (see the module docstring). ``pose``: the camera's world pose (4x4), or a
    callable returning it at each :meth:`read` (e.g. from a rig's measured joints); ``scene``: what it
    sees; ``seed``: its noise; ``clock``: a callable giving the frames' timestamps (default: frame
    index / 30 Hz)."""

    name = "synthetic"

    def __init__(self, scene: SyntheticScene | None = None, pose=None, *, config: SyntheticCameraConfig | None = None,
                 seed: int = 0, clock: Callable[[], float] | None = None, fps: float = 30.0):
        self.config = config or (scene.config if scene is not None else load_synthetic_camera())
        self.scene = scene or SyntheticScene(self.config)
        self.pose = pose
        self.rng = np.random.default_rng(seed)
        self.clock = clock
        self.fps = fps
        self._n = 0
        c = self.config
        self.intrinsics = Intrinsics(c.K.copy(), c.dist.copy(), c.width, c.height)

    # --- the lens ------------------------------------------------------------------------------
    def _lens(self):
        c = self.config
        return _lens_maps(c.K.tobytes(), c.dist.tobytes(), c.width, c.height)

    def read(self) -> Frame:
        pose = self.pose() if callable(self.pose) else self.pose
        if pose is None:
            raise ValueError("the synthetic camera has no pose to render from")
        img = self.render(np.asarray(pose, float))
        t = self.clock() if self.clock is not None else self._n / self.fps
        f = Frame(img, float(t), self.intrinsics, self._n, "synthetic")
        self._n += 1
        return f

    def ideal_camera(self) -> tuple[np.ndarray, int, tuple[int, int]]:
        """(K of the padded, supersampled canvas, padding px at 1x, canvas size (w, h))."""
        c = self.config
        _, _, pad = self._lens()
        s = c.supersample
        K = c.K.copy()
        K[0, 2] += pad
        K[1, 2] += pad
        Ks = K.copy()
        Ks[:2] *= s
        Ks[0, 2] += (s - 1) / 2.0   # canvas pixel centres: 1x pixel x averages canvas pixels s·x … s·x + s − 1
        Ks[1, 2] += (s - 1) / 2.0
        return Ks, pad, ((c.width + 2 * pad) * s, (c.height + 2 * pad) * s)

    def render(self, camera_in_world: np.ndarray) -> np.ndarray:
        """The image (H, W, 3) BGR uint8 the camera at ``camera_in_world`` sees."""
        c, scene = self.config, self.scene
        Ks, pad, (cw, ch) = self.ideal_camera()
        T_cw = invert(camera_in_world)
        canvas = self._draw_table(Ks, T_cw, (cw, ch))
        if scene.board is not None:
            self._draw_sheet(canvas, Ks, T_cw, (cw, ch))
        for sb in sorted(scene.current_bodies(), key=lambda b: float(b.link_poses[:, 2, 3].mean())):
            self._draw_body(canvas, Ks, T_cw, camera_in_world, sb)
        s = c.supersample
        ideal = cv2.resize(canvas, (cw // s, ch // s), interpolation=cv2.INTER_AREA) if s > 1 else canvas
        mx, my, _ = self._lens()
        img = cv2.remap(ideal, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        if c.blur > 0:
            img = cv2.GaussianBlur(img, (0, 0), c.blur)
        if c.noise > 0:
            img = img + self.rng.normal(0.0, c.noise, img.shape).astype(np.float32)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    # --- drawing -------------------------------------------------------------------------------
    def _plane_homography(self, Ks, T_cw, plane_in_world, src_to_plane):
        """Homography from a source image's pixels to the canvas for a plane (its z = 0) at
        ``plane_in_world``; ``src_to_plane`` 3x3 maps source pixels (x, y, 1) to plane (X, Y, 1)."""
        T = T_cw @ plane_in_world
        H = Ks @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]]) @ src_to_plane
        return H / H[2, 2]

    def _draw_table(self, Ks, T_cw, size) -> np.ndarray:
        c, scene = self.config, self.scene
        tex = scene.table_texture() * float(scene.shade(np.array([0.0, 0.0, 1.0])))
        res = c.table_resolution
        A = np.array([[res, 0, c.table_extent[0, 0] + res / 2], [0, res, c.table_extent[1, 0] + res / 2], [0, 0, 1]])
        H = self._plane_homography(Ks, T_cw, np.eye(4), A)
        return cv2.warpPerspective(tex, H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                   borderValue=FLOOR_BGR)

    def _draw_sheet(self, canvas, Ks, T_cw, size) -> None:
        scene = self.scene
        img, _, ppm = scene._sheet_image()
        sw, sh = scene.board.config.sheet
        # sheet pixel (j, i) -> sheet-centre frame (x right, y up when lying face up): rows run toward -y
        A = np.array([[1 / ppm, 0, 0.5 / ppm - sw / 2], [0, -1 / ppm, sh / 2 - 0.5 / ppm], [0, 0, 1]])
        H = self._plane_homography(Ks, T_cw, scene.sheet_pose, A)
        shaded = img * float(scene.shade(scene.sheet_pose[:3, 2]))
        warped = cv2.warpPerspective(shaded, H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        cover = cv2.warpPerspective(np.ones(img.shape[:2], np.float32), H, size, flags=cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_CONSTANT)[..., None]
        canvas *= 1.0 - cover
        canvas += warped * (cover > 0)   # warped is already weighted by the coverage at the sheet's edge

    def _draw_body(self, canvas, Ks, T_cw, T_wc, sb: SceneBody) -> None:
        eye = T_wc[:3, 3]
        colour = sb.colour or self.config.colour
        pieces = []
        for li, piece in sb.body.pieces:
            v, f = piece.mesh
            vw = transform_points(sb.link_poses[li], v)
            pieces.append((float(vw[:, 2].mean()), piece.name, vw, f))
        shift = 4
        for _, name, vw, f in sorted(pieces, key=lambda p: p[0]):
            vc = transform_points(T_cw, vw)
            if (vc[:, 2] <= 1e-3).any():
                continue   # behind (or at) the camera: not in this picture
            px = vc @ Ks.T
            px = px[:, :2] / px[:, 2:3]
            tri = vw[f]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-15
            front = np.einsum("ij,ij->i", n, eye[None] - tri.mean(axis=1)) > 0
            base = np.asarray(colour(name), np.float64)
            light = self.scene.shade(n)
            fixed = np.round(px * (1 << shift)).astype(np.int32)
            for k in np.flatnonzero(front):
                cv2.fillConvexPoly(canvas, fixed[f[k]], (base * light[k]).tolist(), lineType=cv2.LINE_8, shift=shift)


@lru_cache(maxsize=8)
def _lens_maps(K_bytes: bytes, dist_bytes: bytes, width: int, height: int):
    """(map_x, map_y, pad): for every pixel of the distorted image, where it lies in the ideal image
    padded by ``pad`` px on every side (float32 maps for ``cv2.remap``)."""
    K = np.frombuffer(K_bytes, dtype=float).reshape(3, 3)
    dist = np.frombuffer(dist_bytes, dtype=float)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    und = cv2.undistortPoints(pts, K, dist, R=None, P=K, criteria=crit).reshape(-1, 2)
    # the inverse must be OpenCV's forward model exactly: check it on a sample
    idx = np.linspace(0, len(und) - 1, 2000).astype(int)
    nrm = np.column_stack([(und[idx] - K[:2, 2]) / np.diag(K)[:2], np.ones(len(idx))])
    back, _ = cv2.projectPoints(nrm, np.zeros(3), np.zeros(3), K, dist)
    err = float(np.abs(back.reshape(-1, 2) - pts.reshape(-1, 2)[idx]).max())
    if err > 1e-3:
        raise ValueError(f"the lens distortion cannot be inverted over the image (residual {err:.3g} px); "
                         "the distortion coefficients are too strong for this image size")
    lo = und.min(axis=0)
    hi = und.max(axis=0) - np.array([width - 1, height - 1])
    pad = int(np.ceil(max(0.0, -lo.min(), hi.max()))) + 2
    mx = (und[:, 0] + pad).reshape(height, width).astype(np.float32)
    my = (und[:, 1] + pad).reshape(height, width).astype(np.float32)
    return mx, my, pad


def look_at(eye, target, up=(0.0, 0.0, 1.0), roll: float = 0.0) -> np.ndarray:
    """The optical frame (OpenCV: z forward, x right, y down) at ``eye`` looking at ``target`` (world,
    m), image "up" toward ``up`` as far as possible, then turned by ``roll`` (rad) about the view axis."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    u = np.asarray(up, float)
    if abs(float(z @ u)) > 0.999:
        u = np.array([1.0, 0.0, 0.0])
    x = np.cross(z, u)   # right (image up = -y ≈ up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    c, s = np.cos(roll), np.sin(roll)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    T[:3, :3] = T[:3, :3] @ Rz
    return T


def wall_clock() -> float:
    return time.monotonic()
