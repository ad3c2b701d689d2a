"""Calibration boards: chessboard and ChArUco, their 3D corner points and their detection.

Board frame: the board is the plane ``z = 0``; the corner with id ``k`` of a chessboard with
``cols x rows`` *inner* corners sits at ``((k % cols) * square, (k // cols) * square, 0)``
(x along a row, y down the columns), the order in which OpenCV's chessboard detectors return
the corners. A ChArUco board is given by its number of *squares* ``cols x rows`` (OpenCV's
``CharucoBoard`` size); its ``(cols-1) x (rows-1)`` inner corners carry OpenCV's ids and
positions (``CharucoBoard.getChessboardCorners``), and a partial view keeps the ids it saw.

Detection (:func:`detect_board`) never raises for an image without a board; it returns a
:class:`BoardDetection` with ``found == False`` and the reason.

- Chessboard, ``detector="sb"``: ``cv2.findChessboardCornersSB``; when it fails,
  the classic ``cv2.findChessboardCorners`` refined by ``cv2.cornerSubPix``.
  ``detector="classic"`` (default): the classic detector first, SB as the fallback (on the
  real OpenCV, SouthEastleo and Barry-Liang sets it gives 25-35 % lower RMS than SB and is
  about 10x faster).
  The ``cornerSubPix`` half window is a third of the smallest spacing between neighbouring
  corners in that view (clamped to 2..15 px), so the window never reaches the next corner.
- ChArUco: ``cv2.aruco.CharucoDetector`` (markers, then corner interpolation and sub-pixel
  refinement inside OpenCV); at least ``min_corners`` corners that are not all on one line.

OpenCV's two chessboard detectors may start a board from different corners in two images
of the same board (seen on the OpenCV set: SB and classic disagree on pairs 01 and 05), so
:func:`align_pair` re-reads the right view's grid to agree with the left one's, including
the quarter turns of a square grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cgavs.errors import ConfigError

#: Board types :func:`detect_board` knows.
BOARD_TYPES = ("chessboard", "charuco")
#: Chessboard detector orders.
DETECTORS = ("sb", "classic")


@dataclass(frozen=True)
class BoardSpec:
    """A calibration board.

    ``kind``: ``"chessboard"`` (``cols x rows`` inner corners) or ``"charuco"`` (``cols x rows``
    squares). ``square``: side of a square in metres (sets the unit of the calibration).
    ``marker``: ChArUco marker side (metres); ``dictionary``: an OpenCV ArUco dictionary name
    such as ``DICT_4X4_50`` (``4x4_50`` is accepted too); ``legacy``: OpenCV's pre-4.6
    ChArUco layout (boards with an even number of rows made by old OpenCV versions).
    ``detector``: chessboard detector order.
    """

    kind: str = "chessboard"
    cols: int = 9
    rows: int = 6
    square: float = 1.0
    marker: float | None = None
    dictionary: str = "DICT_4X4_50"
    legacy: bool = False
    detector: str = "classic"
    min_corners: int = 6

    def __post_init__(self) -> None:
        name = str(self.dictionary).upper()  # accept "5x5_100" and "dict_5x5_100" as DICT_5X5_100
        object.__setattr__(self, "dictionary", name if name.startswith("DICT_") else "DICT_" + name)
        check_board(self)

    @property
    def n_corners(self) -> int:
        """Number of corners a full view of the board has."""
        if self.kind == "chessboard":
            return self.cols * self.rows
        return (self.cols - 1) * (self.rows - 1)

    def object_points(self, ids: np.ndarray | None = None) -> np.ndarray:
        """Board-frame coordinates ``(N, 3)`` (metres) of the corners ``ids`` (default: all)."""
        ids = np.arange(self.n_corners) if ids is None else np.asarray(ids, dtype=int)
        if self.kind == "chessboard":
            per_row = self.cols
        else:
            per_row = self.cols - 1
        pts = np.zeros((ids.size, 3))
        pts[:, 0] = (ids % per_row) * self.square
        pts[:, 1] = (ids // per_row) * self.square
        if self.kind == "charuco":
            # OpenCV's ChArUco corners start one square in from the board's outer corner.
            pts[:, :2] += self.square
        return pts

    def to_dict(self) -> dict:
        """The ``board`` mapping written into the calibration file."""
        out: dict = {"type": self.kind, "cols": self.cols, "rows": self.rows,
                     "square": float(self.square)}
        if self.kind == "chessboard":
            out["counts"] = "inner corners"
            out["detector"] = self.detector
        else:
            out.update(counts="squares", marker=float(self.marker), dictionary=self.dictionary,
                       legacy=self.legacy)
        return out


def check_board(spec: BoardSpec, path: str | None = None) -> None:
    """Raise :class:`ConfigError` for an impossible board."""
    if spec.kind not in BOARD_TYPES:
        raise ConfigError(path, "board", f"unknown board type {spec.kind!r} (known: "
                          + ", ".join(BOARD_TYPES) + ")")
    low = 3
    if spec.cols < low or spec.rows < low:
        raise ConfigError(path, "cols/rows", f"a {spec.kind} needs at least {low}x{low}, "
                          f"got {spec.cols}x{spec.rows}")
    if not spec.square > 0:
        raise ConfigError(path, "square", f"must be > 0, got {spec.square}")
    if spec.detector not in DETECTORS:
        raise ConfigError(path, "detector", f"unknown detector {spec.detector!r} (known: "
                          + ", ".join(DETECTORS) + ")")
    if spec.min_corners < 4:
        raise ConfigError(path, "min_corners", f"must be >= 4, got {spec.min_corners}")
    if spec.kind == "charuco":
        if spec.marker is None or not 0 < spec.marker < spec.square:
            raise ConfigError(path, "marker", "a ChArUco board needs a marker size with "
                              f"0 < marker < square, got {spec.marker}")
        if not hasattr(cv2.aruco, spec.dictionary) or not spec.dictionary.startswith("DICT_"):
            raise ConfigError(path, "dictionary", f"unknown ArUco dictionary {spec.dictionary!r}"
                              " (e.g. DICT_4X4_50, DICT_5X5_100, DICT_6X6_250)")
        n_markers = (spec.cols * spec.rows) // 2
        dict_size = cv2.aruco.getPredefinedDictionary(
            getattr(cv2.aruco, spec.dictionary)).bytesList.shape[0]
        if n_markers > dict_size:
            raise ConfigError(path, "dictionary", f"{spec.dictionary} has {dict_size} markers, "
                              f"a {spec.cols}x{spec.rows} board needs {n_markers}")


@dataclass(frozen=True)
class BoardDetection:
    """Corners found in one image.

    ``corners`` ``(N, 2)`` pixel coordinates (OpenCV: pixel centres at integers), ``ids``
    ``(N,)`` corner ids (see :meth:`BoardSpec.object_points`), ``method`` the detector that
    succeeded (``sb``, ``classic``, ``charuco``) or ``none``; ``reason`` says why not found.
    """

    corners: np.ndarray
    ids: np.ndarray
    method: str
    image_size: tuple[int, int]
    reason: str = ""

    @property
    def found(self) -> bool:
        return self.corners.shape[0] > 0

    @property
    def n(self) -> int:
        return int(self.corners.shape[0])


#: images smaller than this (either side) have no board: OpenCV's chessboard search fails an
#: assertion below 16 px
MIN_IMAGE_PX = 16


def _none(size: tuple[int, int], reason: str) -> BoardDetection:
    return BoardDetection(np.zeros((0, 2)), np.zeros(0, dtype=int), "none", size, reason)


def to_grey(image: np.ndarray) -> np.ndarray:
    """uint8 grey image from grey, BGR or BGRA input."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        img = cv2.cvtColor(img, code)
    if img.ndim != 2:
        raise ValueError(f"expected a grey or BGR image, got shape {img.shape}")
    if img.dtype != np.uint8:
        if np.issubdtype(img.dtype, np.integer):
            img = (img.astype(np.float64) * (255.0 / np.iinfo(img.dtype).max))
        img = np.clip(img, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def subpix_half_window(corners: np.ndarray, cols: int, rows: int) -> int:
    """Half window of ``cornerSubPix``: a third of the smallest neighbour spacing, 2..15 px."""
    grid = corners.reshape(rows, cols, 2)
    d_row = np.linalg.norm(np.diff(grid, axis=1), axis=2).min()
    d_col = np.linalg.norm(np.diff(grid, axis=0), axis=2).min()
    return int(np.clip(min(d_row, d_col) / 3.0, 2, 15))


_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)


def _classic(grey: np.ndarray, spec: BoardSpec) -> np.ndarray | None:
    size = (spec.cols, spec.rows)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(grey, size, flags=flags)
    if not ok or corners is None:
        return None
    corners = corners.reshape(-1, 2).astype(np.float32)
    h = subpix_half_window(corners, spec.cols, spec.rows)
    refined = cv2.cornerSubPix(grey, corners.reshape(-1, 1, 2), (h, h), (-1, -1),
                               _SUBPIX_CRITERIA)
    return refined.reshape(-1, 2).astype(np.float64)


def _sb(grey: np.ndarray, spec: BoardSpec) -> np.ndarray | None:
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY
    ok, corners = cv2.findChessboardCornersSB(grey, (spec.cols, spec.rows), flags=flags)
    if not ok or corners is None:
        return None
    return corners.reshape(-1, 2).astype(np.float64)


def _chessboard(grey: np.ndarray, spec: BoardSpec) -> BoardDetection:
    size = (grey.shape[1], grey.shape[0])
    order = [("sb", _sb), ("classic", _classic)]
    if spec.detector == "classic":
        order.reverse()
    for name, fn in order:
        corners = fn(grey, spec)
        if corners is not None and np.all(np.isfinite(corners)):
            return BoardDetection(corners, np.arange(spec.n_corners), name, size)
    return _none(size, f"no {spec.cols}x{spec.rows} chessboard found")


def charuco_board(spec: BoardSpec) -> cv2.aruco.CharucoBoard:
    """The OpenCV ``CharucoBoard`` of ``spec``."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec.dictionary))
    board = cv2.aruco.CharucoBoard((spec.cols, spec.rows), float(spec.square),
                                   float(spec.marker), dictionary)
    if spec.legacy:
        board.setLegacyPattern(True)
    return board


def _collinear(points: np.ndarray) -> bool:
    """True when the points lie on (nearly) one line: the smaller singular value vanishes."""
    centred = points - points.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    return s.size < 2 or s[1] < 1e-3 * max(s[0], 1e-12)


def _charuco(grey: np.ndarray, spec: BoardSpec) -> BoardDetection:
    size = (grey.shape[1], grey.shape[0])
    detector = cv2.aruco.CharucoDetector(charuco_board(spec))
    corners, ids, _, _ = detector.detectBoard(grey)
    if corners is None or ids is None or len(ids) == 0:
        return _none(size, "no ChArUco corners found")
    corners = corners.reshape(-1, 2).astype(np.float64)
    ids = ids.reshape(-1).astype(int)
    order = np.argsort(ids)
    corners, ids = corners[order], ids[order]
    if ids.size < spec.min_corners:
        return _none(size, f"only {ids.size} ChArUco corners (< {spec.min_corners})")
    if _collinear(spec.object_points(ids)[:, :2]):
        return _none(size, "ChArUco corners all on one line")
    return BoardDetection(corners, ids, "charuco", size)


def detect_board(image: np.ndarray, spec: BoardSpec) -> BoardDetection:
    """Find the board of ``spec`` in ``image`` (grey or BGR uint8); see the module docstring."""
    grey = to_grey(image)
    size = (int(grey.shape[1]), int(grey.shape[0]))
    if min(size) < MIN_IMAGE_PX:  # OpenCV's detectors assert on such images (adaptiveThreshold)
        return _none(size, f"image {size[0]}x{size[1]} is too small to find a board in "
                           f"(< {MIN_IMAGE_PX} px)")
    if spec.kind == "chessboard":
        return _chessboard(grey, spec)
    return _charuco(grey, spec)


def _grid_orders(cols: int, rows: int) -> list[np.ndarray]:
    """Index arrays that re-read a ``rows x cols`` corner grid from each possible start and
    direction (identity first): turns and mirror images of the grid that keep its shape
    (four; eight for a square grid)."""
    grid = np.arange(cols * rows).reshape(rows, cols)
    turns = (0, 1, 2, 3) if cols == rows else (0, 2)
    return [np.rot90(g, k).ravel() for g in (grid, grid[:, ::-1]) for k in turns]


def align_pair(left: BoardDetection, right: BoardDetection, spec: BoardSpec
               ) -> tuple[BoardDetection, bool]:
    """Make the right view's chessboard corner order agree with the left one's.

    Two detections of one full chessboard agree or differ by a turn or a mirror image of the
    id grid (quarter turns only for a square grid). Of the possible re-readings of the right
    view, the one whose first-row and first-to-last-corner directions best match the left
    view's (sum of cosines) is kept: two cameras of a rig see the board from similar
    directions. ChArUco ids are unique, so nothing changes. Returns the (possibly re-ordered)
    right view and whether it was re-ordered.
    """
    if spec.kind != "chessboard" or not (left.found and right.found):
        return right, False

    def directions(c: np.ndarray) -> np.ndarray:
        v = np.stack([c[-1] - c[0], c[spec.cols - 1] - c[0]])
        return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)

    ref = directions(left.corners)
    orders = _grid_orders(spec.cols, spec.rows)
    scores = [float(np.sum(ref * directions(right.corners[o]))) for o in orders]
    best = int(np.argmax(scores))
    if best == 0:
        return right, False
    turned = BoardDetection(right.corners[orders[best]].copy(), right.ids, right.method,
                            right.image_size, right.reason)
    return turned, True
