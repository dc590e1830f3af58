"""The perception configs, typed once when loaded: the printed ChArUco board (``configs/perception/
charuco.yaml``) and the synthetic camera's truth (``configs/perception/synthetic_camera.yaml``).

Lengths and angles carry their units (``25 mm``, ``4 deg``); pixel quantities (focal lengths, image
sizes, blur) and grey levels are plain numbers. A wrong unit, a value out of range or an unknown key is
refused with the file and the key (:class:`~maniskill_tooluse.config.ConfigError`). Values are SI after
loading (metres, radians).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import ConfigNode, config_dir, load_yaml
from ..execution.rig import _pose, _quantities, _quantity

#: The ArUco dictionaries a board may use (cv2.aruco's predefined ones with 4x4 to 7x7 bits).
DICTIONARIES = tuple(f"DICT_{n}X{n}_{k}" for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)) + ("DICT_ARUCO_ORIGINAL",)


def perception_dir() -> Path:
    return config_dir() / "perception"


@dataclass(frozen=True)
class BoardConfig:
    """A ChArUco board: ``squares`` (columns, rows), square and marker side (m), the ArUco dictionary,
    OpenCV's legacy pattern (boards generated before OpenCV 4.6 with an even row count), and the printed
    sheet (m)."""

    file: str
    squares: tuple[int, int]
    square_length: float
    marker_length: float
    dictionary: str
    legacy_pattern: bool
    sheet: tuple[float, float]

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) of the chessboard area (m)."""
        return self.squares[0] * self.square_length, self.squares[1] * self.square_length


def load_board(path: str | Path | None = None) -> BoardConfig:
    """``configs/perception/charuco.yaml`` (or ``path``), validated."""
    path = Path(path) if path is not None else perception_dir() / "charuco.yaml"
    c = load_yaml(path)
    squares = c.req("squares", "vec", length=2)
    if any(s != int(s) or s < 2 or s > 40 for s in squares):
        raise c.error("squares", f"expected two whole numbers from 2 to 40 (columns, rows), got {c.data['squares']!r}")
    sx, sy = int(squares[0]), int(squares[1])
    square = _quantity(c, "square_length", "length", minimum=1e-3, maximum=0.5)
    marker = _quantity(c, "marker_length", "length", minimum=5e-4, maximum=0.5)
    if marker >= square:
        raise c.error("marker_length", f"{marker * 1e3:g} mm must be smaller than square_length ({square * 1e3:g} mm)")
    dictionary = c.req("dictionary", str, choices=DICTIONARIES)
    n_markers = (sx * sy) // 2
    size = int(dictionary.rsplit("_", 1)[1]) if dictionary != "DICT_ARUCO_ORIGINAL" else 1024
    if n_markers > size:
        raise c.error("dictionary", f"{dictionary} has {size} markers, the {sx}x{sy} board needs {n_markers}")
    legacy = c.req("legacy_pattern", bool)
    sheet = c.node("sheet")
    sw = _quantity(sheet, "width", "length", minimum=0.01, maximum=2.0)
    sh = _quantity(sheet, "height", "length", minimum=0.01, maximum=2.0)
    sheet.done()
    if sx * square > sw or sy * square > sh:
        raise c.error("sheet", f"the board ({sx * square * 1e3:g} x {sy * square * 1e3:g} mm) does not fit on the "
                               f"sheet ({sw * 1e3:g} x {sh * 1e3:g} mm)")
    c.done()
    return BoardConfig(str(path), (sx, sy), square, marker, dictionary, legacy, (sw, sh))


@dataclass(frozen=True, eq=False)
class SyntheticCameraConfig:
    """The synthetic camera's truth (see :mod:`.synthetic`). ``K`` 3x3 px, ``dist`` (5,) OpenCV's
    k1 k2 p1 p2 k3; ``mount`` flange -> camera (4x4, m); colours BGR 0-255."""

    file: str
    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    mount: np.ndarray
    supersample: int
    blur: float
    noise: float
    light: np.ndarray
    ambient: float
    table_colour: np.ndarray
    table_contrast: float
    table_grain: float
    table_resolution: float
    table_extent: np.ndarray
    """(2, 2) world [[x_min, x_max], [y_min, y_max]] (m)."""
    table_seed: int
    board_pose: np.ndarray
    """World pose of the board's origin (its first chessboard corner's outer corner, OpenCV's board frame)."""
    paper: np.ndarray
    colours: dict

    def colour(self, piece_name: str) -> np.ndarray:
        for prefix, c in self.colours.items():
            if prefix != "default" and piece_name.startswith(prefix):
                return c
        return self.colours["default"]


def _bgr(node: ConfigNode, key: str) -> np.ndarray:
    v = node.req(key, "vec", length=3, min=0, max=255)
    return np.array(v, dtype=float)


def load_synthetic_camera(path: str | Path | None = None) -> SyntheticCameraConfig:
    """``configs/perception/synthetic_camera.yaml`` (or ``path``), validated."""
    path = Path(path) if path is not None else perception_dir() / "synthetic_camera.yaml"
    c = load_yaml(path)
    im = c.node("image")
    w, h = im.req("width", int, min=16, max=4096), im.req("height", int, min=16, max=4096)
    im.done()
    k = c.node("intrinsics")
    fx, fy = k.req("fx", float, min=1.0), k.req("fy", float, min=1.0)
    cx, cy = k.req("cx", float, min=0.0, max=w), k.req("cy", float, min=0.0, max=h)
    k.done()
    d = c.node("distortion")
    dist = np.array([d.req(n, float, min=-2.0, max=2.0) for n in ("k1", "k2", "p1", "p2", "k3")])
    d.done()
    mount = _pose(c.node("mount"))
    ss = c.req("supersample", int, min=1, max=4)
    blur = c.req("blur", float, min=0.0, max=10.0)
    noise = c.req("noise", float, min=0.0, max=50.0)
    lt = c.node("light")
    light = np.array(lt.req("direction", "vec", length=3))
    if np.linalg.norm(light) < 1e-9 or light[2] >= 0:
        raise lt.error("direction", f"{light.tolist()} must point down at the table (negative z)")
    ambient = lt.req("ambient", float, min=0.0, max=1.0)
    lt.done()
    t = c.node("table")
    colour = _bgr(t, "colour")
    contrast = t.req("contrast", float, min=0.0, max=100.0)
    grain = _quantity(t, "grain", "length", minimum=1e-4, maximum=0.1)
    res = _quantity(t, "resolution", "length", minimum=2e-4, maximum=0.01)
    ext = t.node("extent")
    extent = np.array([_quantities(ext, "x", "length", 2), _quantities(ext, "y", "length", 2)])
    ext.done()
    if np.any(extent[:, 1] <= extent[:, 0]):
        raise t.error("extent", "each range must have its lower bound below the upper one")
    seed = t.req("seed", int, min=0)
    t.done()
    board = _pose(c.node("board"))
    paper = _bgr(c, "paper")
    col = c.node("colours")
    colours = {key: _bgr(col, key) for key in col.keys()}
    if "default" not in colours:
        raise col.error("default", "is missing (the colour of pieces no prefix names)")
    col.done()
    c.done()
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return SyntheticCameraConfig(str(path), w, h, K, dist, mount, ss, blur, noise, light / np.linalg.norm(light),
                                 ambient, colour, contrast, grain, res, extent, seed, board, paper, colours)
