"""The ChArUco board: OpenCV's board object from its config, its printable sheet, and detection.

Detection is OpenCV 5's pipeline (``aruco.calibrateCameraCharuco``, ``interpolateCornersCharuco`` and
``estimatePoseCharucoBoard`` are gone): ``CharucoDetector.detectBoard`` finds the markers and
interpolates the chessboard corners with sub-pixel refinement, ``board.matchImagePoints`` pairs each
corner with its point on the board. The board frame is OpenCV's: origin at the outer corner of the
first square, x along the columns, y along the rows, z into the board (a board lying face up on the
table has its z pointing down into the table).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .config import BoardConfig, load_board


@dataclass
class Detection:
    """The board in one image: ``corners`` (N, 2) px and their ``ids`` (N,) (chessboard corner indices),
    ``object_points`` (N, 3) m on the board, ``markers`` the number of ArUco markers seen."""

    corners: np.ndarray
    ids: np.ndarray
    object_points: np.ndarray
    markers: int
    image_size: tuple[int, int] = (0, 0)
    """(width, height) px."""
    notes: list = field(default_factory=list)

    @property
    def count(self) -> int:
        return len(self.ids)


class Board:
    """A ChArUco board (``config``: :class:`~.config.BoardConfig`, default ``configs/perception/charuco.yaml``)."""

    def __init__(self, config: BoardConfig | None = None, *, legacy: bool | None = None):
        self.config = config or load_board()
        c = self.config
        self.dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, c.dictionary))
        self.board = cv2.aruco.CharucoBoard(tuple(c.squares), c.square_length, c.marker_length, self.dictionary)
        self.legacy = c.legacy_pattern if legacy is None else bool(legacy)
        self.board.setLegacyPattern(self.legacy)
        params = cv2.aruco.DetectorParameters()
        # sub-pixel marker corners make the interpolated chessboard corners' starting guesses better
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self.detector = cv2.aruco.CharucoDetector(self.board, cv2.aruco.CharucoParameters(), params)

    @property
    def corner_points(self) -> np.ndarray:
        """(M, 3) every chessboard corner on the board (m, board frame)."""
        return np.asarray(self.board.getChessboardCorners(), dtype=float).reshape(-1, 3)

    @property
    def n_corners(self) -> int:
        return len(self.corner_points)

    @property
    def size(self) -> tuple[float, float]:
        return self.config.size

    def image(self, px_per_m: float, margin_px: int = 0) -> np.ndarray:
        """The board's face (uint8 grey) at ``px_per_m`` pixels per metre, its chessboard area exactly
        ``squares × square_length`` wide (plus ``margin_px`` of white on every side)."""
        w, h = self.size
        size = (int(round(w * px_per_m)) + 2 * margin_px, int(round(h * px_per_m)) + 2 * margin_px)
        return self.board.generateImage(size, marginSize=margin_px, borderBits=1)

    def sheet(self, dpi: float = 300.0) -> np.ndarray:
        """The printable page at ``dpi``: the board centred on the config's sheet (white around it)."""
        px_per_m = dpi / 0.0254
        sw, sh = self.config.sheet
        page = np.full((int(round(sh * px_per_m)), int(round(sw * px_per_m))), 255, np.uint8)
        img = self.image(px_per_m)
        y0, x0 = (page.shape[0] - img.shape[0]) // 2, (page.shape[1] - img.shape[1]) // 2
        page[y0:y0 + img.shape[0], x0:x0 + img.shape[1]] = img
        return page

    def detect(self, image: np.ndarray) -> Detection:
        """The board's corners in ``image`` (BGR or grey, uint8); a :class:`Detection` with zero corners
        when the board is not seen."""
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        cc, ci, mc, mi = self.detector.detectBoard(grey)
        size = (grey.shape[1], grey.shape[0])
        markers = 0 if mi is None else len(np.asarray(mi).reshape(-1))
        if cc is None or ci is None or len(np.asarray(ci).reshape(-1)) == 0:
            return Detection(np.zeros((0, 2)), np.zeros(0, int), np.zeros((0, 3)), markers, size)
        cc = np.asarray(cc, dtype=np.float32).reshape(-1, 1, 2)
        ci = np.asarray(ci, dtype=np.int32).reshape(-1, 1)
        obj, img = self.board.matchImagePoints(cc, ci)
        return Detection(np.asarray(img, float).reshape(-1, 2), ci.reshape(-1).astype(int),
                         np.asarray(obj, float).reshape(-1, 3), markers, size)

    def collinear(self, det: Detection) -> bool:
        """Whether the detected corners lie on one line (no pose or calibration can use them)."""
        if det.count < 4:
            return True
        return bool(self.board.checkCharucoCornersCollinear(det.ids.reshape(-1, 1).astype(np.int32)))
