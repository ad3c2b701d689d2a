"""Test helper: render calibration boards seen by a known stereo rig (exact truth).

Independent of the code under test: the board texture is drawn here with numpy (or by
OpenCV's ``CharucoBoard.generateImage``), and every (supersampled) pixel is traced back to
the board plane by undistorting its pixel centre (``cv2.undistortPointsIter``, the inverse
of the distortion model) and inverting the plane homography ``[r1 r2 t]``; the texture is
sampled there (``cv2.remap``) and the supersampled image is box-filtered to pixels. Truth
corners are ``cv2.projectPoints`` of the board corners through the same K and distortion.

Board pose: ``X_left = R_b @ X_board + t_b``; rig: ``X_right = R @ X_left + T``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

SIZE = (640, 480)


@dataclass(frozen=True)
class Rig:
    """Truth of a stereo rig (OpenCV conventions)."""

    K_left: np.ndarray
    dist_left: np.ndarray
    K_right: np.ndarray
    dist_right: np.ndarray
    R: np.ndarray
    T: np.ndarray
    size: tuple[int, int] = SIZE
    _rays: dict = field(default_factory=dict, compare=False, repr=False)


def default_rig(baseline: float = 0.12) -> Rig:
    """A plausible 640x480 rig: ~90 degree lenses with barrel distortion, 12 cm baseline."""
    K_l = np.array([[600.0, 0, 322.5], [0, 602.0, 238.0], [0, 0, 1]])
    K_r = np.array([[610.0, 0, 316.0], [0, 611.5, 243.5], [0, 0, 1]])
    d_l = np.array([-0.22, 0.07, 0.0008, -0.0005, 0.0])
    d_r = np.array([-0.20, 0.05, -0.0006, 0.0007, 0.0])
    R = cv2.Rodrigues(np.array([0.008, -0.035, 0.004]))[0]
    centre = np.array([baseline, 0.002, -0.001])   # right camera centre in the left frame
    T = -R @ centre
    return Rig(K_l, d_l, K_r, d_r, R, T)


def exact_rays(K: np.ndarray, dist: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Normalised coordinates ``(N, 2)`` of distorted pixels ``(N, 2)`` (iterative inverse)."""
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
    und = cv2.undistortPoints(pixels.reshape(-1, 1, 2).astype(np.float64), K, dist, None, None,
                              None, crit)
    return und.reshape(-1, 2)


def _upsample(coarse: np.ndarray, step: int, n: int, axis: int) -> np.ndarray:
    """Cubic Lagrange interpolation along ``axis`` from nodes ``k*step`` (``k = -1, 0, ...``,
    stored from index 0) to the ``n`` points ``0..n-1``; exact for cubics."""
    j = np.arange(n)
    k, t = j // step, (j % step) / step
    w = np.stack([-t * (t - 1) * (t - 2) / 6, (t + 1) * (t - 1) * (t - 2) / 2,
                  -(t + 1) * t * (t - 2) / 2, (t + 1) * t * (t - 1) / 6])
    c = np.moveaxis(coarse, axis, 0)
    out = sum(w[m].reshape(-1, *[1] * (c.ndim - 1)) * c[k + m] for m in range(4))
    return np.moveaxis(out, 0, axis)


def _rays(rig: Rig, side: str, ss: int, step: int = 4) -> np.ndarray:
    """Normalised image coordinates ``(H*ss, W*ss, 2)`` of every supersampled pixel centre.

    The inverse distortion is exact (:func:`exact_rays`) on every ``step``-th supersampled
    pixel and cubic (Lagrange) in between: the field is smooth, so that is good to
    ~1e-5 px (tested), and 16x cheaper.
    """
    key = (side, ss)
    if key not in rig._rays:
        K, dist = (rig.K_left, rig.dist_left) if side == "left" else (rig.K_right, rig.dist_right)
        w, h = rig.size
        nx, ny = w * ss // step + 4, h * ss // step + 4          # nodes from -1 to beyond
        cu = ((np.arange(nx) - 1) * step + 0.5) / ss - 0.5
        cv = ((np.arange(ny) - 1) * step + 0.5) / ss - 0.5
        grid = np.stack(np.meshgrid(cu, cv), axis=-1).reshape(-1, 2)
        coarse = exact_rays(K, dist, grid).reshape(ny, nx, 2)
        rows = _upsample(coarse, step, h * ss, axis=0)
        rig._rays[key] = _upsample(rows, step, w * ss, axis=1)
    return rig._rays[key]


@dataclass(frozen=True)
class Texture:
    image: np.ndarray   # uint8, 255 white
    x_min: float        # board coordinates of the texture's outer edge
    y_min: float
    texel: float        # metres per texel


def chessboard_texture(cols: int, rows: int, square: float, ppsq: int = 48) -> Texture:
    """``(cols+1) x (rows+1)`` squares (top-left black) with a one-square white margin;
    inner corner ``(i, j)`` at ``(i s, j s)``."""
    cells = (np.add.outer(np.arange(rows + 1), np.arange(cols + 1)) % 2).astype(np.uint8) * 255
    sq = np.kron(cells, np.ones((ppsq, ppsq), np.uint8))
    img = np.full((sq.shape[0] + 2 * ppsq, sq.shape[1] + 2 * ppsq), 255, np.uint8)
    img[ppsq:-ppsq, ppsq:-ppsq] = sq
    return Texture(img, -2 * square, -2 * square, square / ppsq)


def charuco_texture(board: cv2.aruco.CharucoBoard, square: float, ppsq: int = 48) -> Texture:
    """OpenCV's drawing of ``board`` (squares ``[0, nx s] x [0, ny s]``) with a one-square margin."""
    nx, ny = board.getChessboardSize()
    img = board.generateImage(((nx + 2) * ppsq, (ny + 2) * ppsq), marginSize=ppsq, borderBits=1)
    return Texture(img, -square, -square, square / ppsq)


def render(rig: Rig, side: str, tex: Texture, R_b: np.ndarray, t_b: np.ndarray, *, ss: int = 2,
           blur: float = 0.5, noise: float = 1.5, seed: int = 0) -> np.ndarray:
    """Grey uint8 image of the board (pose in the LEFT frame) seen by camera ``side``."""
    if side == "right":
        R_c, t_c = rig.R @ R_b, rig.R @ t_b + rig.T
    else:
        R_c, t_c = R_b, t_b
    G = np.stack([R_c[:, 0], R_c[:, 1], t_c], axis=1)     # (x, y, 1) ~ G (X_b, Y_b, 1)
    S = np.array([[1 / tex.texel, 0, -tex.x_min / tex.texel - 0.5],
                  [0, 1 / tex.texel, -tex.y_min / tex.texel - 0.5], [0, 0, 1]])
    rays = _rays(rig, side, ss)
    maps = cv2.perspectiveTransform(rays.reshape(-1, 1, 2), S @ np.linalg.inv(G))
    maps = maps.reshape(rays.shape).astype(np.float32)
    face = cv2.remap(tex.image, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=110).astype(np.float32)
    img = 20 + face * (220 - 20) / 255
    img = cv2.resize(img, rig.size, interpolation=cv2.INTER_AREA)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    rng = np.random.default_rng(seed)
    img = img + rng.normal(0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def truth_corners(rig: Rig, side: str, obj: np.ndarray, R_b: np.ndarray, t_b: np.ndarray
                  ) -> np.ndarray:
    """Distorted pixel positions ``(N, 2)`` of board points ``obj`` ``(N, 3)``."""
    if side == "right":
        R_c, t_c = rig.R @ R_b, rig.R @ t_b + rig.T
        K, d = rig.K_right, rig.dist_right
    else:
        R_c, t_c, K, d = R_b, t_b, rig.K_left, rig.dist_left
    pts, _ = cv2.projectPoints(obj.astype(np.float64), cv2.Rodrigues(R_c)[0], t_c, K, d)
    return pts.reshape(-1, 2)


def random_poses(rig: Rig, outline: np.ndarray, n: int, seed: int = 0, margin: float = 20.0
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` board poses (in the left frame) whose ``outline`` points ``(M, 3)`` are inside
    both images with ``margin`` pixels to spare; tilts up to 40 degrees, 0.3-0.65 m away."""
    rng = np.random.default_rng(seed)
    centre_b = outline.mean(axis=0)
    mid = -rig.R.T @ rig.T / 2                                 # between the two cameras
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    while len(poses) < n:
        ang = np.radians(rng.uniform(-40, 40, 2))
        R_b = (cv2.Rodrigues(np.array([ang[0], 0, 0]))[0] @ cv2.Rodrigues(np.array([0, ang[1], 0]))[0]
               @ cv2.Rodrigues(np.array([0, 0, np.radians(rng.uniform(-25, 25))]))[0])
        z = rng.uniform(0.3, 0.65)
        c = mid + np.array([rng.uniform(-0.3, 0.3) * z, rng.uniform(-0.22, 0.22) * z, z])
        t_b = c - R_b @ centre_b
        ok = True
        for side in ("left", "right"):
            px = truth_corners(rig, side, outline, R_b, t_b)
            w, h = rig.size
            ok &= bool(np.all((px > margin) & (px < np.array([w, h]) - margin)))
        if ok:
            poses.append((R_b, t_b))
    return poses


def chessboard_outline(cols: int, rows: int, square: float) -> np.ndarray:
    """Outer corners of the squares region plus a margin of half a square."""
    lo, hx, hy = -1.5 * square, (cols + 0.5) * square, (rows + 0.5) * square
    return np.array([[lo, lo, 0], [hx, lo, 0], [hx, hy, 0], [lo, hy, 0]])


# --- the renderer's own checks --------------------------------------------------------------

def test_interpolated_rays_match_the_exact_inverse() -> None:
    rig = default_rig()
    rays = _rays(rig, "left", 2)
    rng = np.random.default_rng(0)
    iy, ix = rng.integers(0, rays.shape[0], 500), rng.integers(0, rays.shape[1], 500)
    px = np.stack([(ix + 0.5) / 2 - 0.5, (iy + 0.5) / 2 - 0.5], axis=1)
    err_px = np.abs(rays[iy, ix] - exact_rays(rig.K_left, rig.dist_left, px)).max() * 600
    assert err_px < 1e-5



def test_rendered_corners_are_where_projectpoints_puts_them() -> None:
    """Corners found in rendered images sit on the projected truth (both cameras, both
    detectors), so the synthetic tests measure the calibration, not the renderer."""
    from cgavs.vision.board import BoardSpec, detect_board

    rig = default_rig()
    tex = chessboard_texture(9, 6, 0.025)
    obj = BoardSpec("chessboard", 9, 6, 0.025).object_points()
    (R_b, t_b), = random_poses(rig, chessboard_outline(9, 6, 0.025), 1, seed=3)
    for side in ("left", "right"):
        img = render(rig, side, tex, R_b, t_b, seed=1)
        truth = truth_corners(rig, side, obj, R_b, t_b)
        for detector, tol in (("classic", 0.15), ("sb", 0.8)):
            found = detect_board(img, BoardSpec("chessboard", 9, 6, 0.025, detector=detector))
            assert found.method == detector
            err = min(np.abs(found.corners - truth).max(), np.abs(found.corners[::-1] - truth).max())
            assert err < tol, (side, detector, err)
