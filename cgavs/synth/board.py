"""Calibration boards (chessboard, ChArUco) seen by a stereo rig, with exact corner truth.

Board frames (z = 0 on the printed face, z away from a camera that faces the board):

* chessboard ``cols x rows`` inner corners, square ``s``: OpenCV's object points, corner
  ``(i, j)`` at ``(i s, j s, 0)``, ``i`` fastest; the ``(cols + 1) x (rows + 1)`` squares
  cover ``[-s, cols s] x [-s, rows s]``, the square at the top-left is black.
* ChArUco ``(cols + 1) x (rows + 1)`` squares (so ``cols x rows`` inner corners), markers of
  ``marker`` metres from an OpenCV dictionary: OpenCV's ``CharucoBoard`` frame, origin at the
  board's top-left corner, corner ``id`` at ``getChessboardCorners()[id]``.

A board pose is ``X_left = R @ X_board + t``. The printed face is a texture (``ppsq`` texels
per square plus a white margin of one square) sampled by bilinear remap at the
supersampled rays; texel ``k`` covers ``[k, k + 1)`` in texel units, so board point ``x``
maps to the remap coordinate ``(x - x_min) / texel - 0.5``. The supersampled image is box
filtered down (``INTER_AREA``), which is the pixel-area integral around each pixel centre.
Truth corners are ``cv2.projectPoints`` with the lens distortion (distorted pixels).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cgavs.errors import GeometryError
from cgavs.synth.geometry import ViewCamera
from cgavs.synth.render import Effects, Lighting, NoiseBank, block_rows, blur_kernel, noise_blocks, row_blocks

DICTIONARIES = {"4x4_50": cv2.aruco.DICT_4X4_50, "5x5_100": cv2.aruco.DICT_5X5_100,
                "6x6_250": cv2.aruco.DICT_6X6_250}


@dataclass(frozen=True)
class BoardSpec:
    """A board: ``kind`` ``chessboard`` or ``charuco``; ``cols x rows`` inner corners."""

    kind: str = "chessboard"
    cols: int = 9
    rows: int = 6
    square: float = 0.025
    marker: float = 0.018
    dictionary: str = "5x5_100"

    def to_dict(self) -> dict:
        d = {"type": self.kind, "cols": self.cols, "rows": self.rows, "square": self.square}
        if self.kind == "charuco":
            d.update(marker=self.marker, dictionary=self.dictionary,
                     squares_x=self.cols + 1, squares_y=self.rows + 1)
        return d

    def charuco_board(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary])
        return cv2.aruco.CharucoBoard((self.cols + 1, self.rows + 1), self.square, self.marker,
                                      dictionary)


def object_points(spec: BoardSpec) -> np.ndarray:
    """Inner corners ``(cols * rows, 3)`` in the board frame (see the module docstring)."""
    if spec.kind == "charuco":
        return np.asarray(spec.charuco_board().getChessboardCorners(), float).reshape(-1, 3)
    j, i = np.mgrid[0:spec.rows, 0:spec.cols]
    return np.stack([i.ravel() * spec.square, j.ravel() * spec.square, np.zeros(i.size)], -1)


def squares_extent(spec: BoardSpec) -> tuple[float, float, float, float]:
    """``(x_min, y_min, x_max, y_max)`` of the squares region in the board frame."""
    s = spec.square
    if spec.kind == "charuco":
        return 0.0, 0.0, (spec.cols + 1) * s, (spec.rows + 1) * s
    return -s, -s, spec.cols * s, spec.rows * s


@dataclass(frozen=True)
class BoardTexture:
    image: np.ndarray     # uint8 grey, 255 white
    x_min: float          # board coordinates of the texture's outer edge (with margin)
    y_min: float
    texel: float          # metres per texel


def board_texture(spec: BoardSpec, ppsq: int = 64) -> BoardTexture:
    """The printed face: squares region plus a one-square white margin."""
    n_x, n_y = spec.cols + 1, spec.rows + 1
    if spec.kind == "charuco":
        img = spec.charuco_board().generateImage((n_x * ppsq + 2 * ppsq, n_y * ppsq + 2 * ppsq),
                                                 marginSize=ppsq, borderBits=1)
        if img.shape != (n_y * ppsq + 2 * ppsq, n_x * ppsq + 2 * ppsq):
            raise ValueError(f"OpenCV drew the ChArUco board at {img.shape}, not at {ppsq} px per square")
    else:
        cells = (np.add.outer(np.arange(n_y), np.arange(n_x)) % 2).astype(np.uint8) * 255
        sq = np.kron(cells, np.ones((ppsq, ppsq), np.uint8))
        img = np.full((sq.shape[0] + 2 * ppsq, sq.shape[1] + 2 * ppsq), 255, np.uint8)
        img[ppsq:-ppsq, ppsq:-ppsq] = sq
    x0, y0, _, _ = squares_extent(spec)
    return BoardTexture(img, x0 - spec.square, y0 - spec.square, spec.square / ppsq)


def _plane_maps(cam: ViewCamera, R: np.ndarray, t: np.ndarray, tex: BoardTexture,
                rays: np.ndarray | None = None) -> np.ndarray:
    """Remap coordinates ``(n, W, 2)`` of the board texture at the (sub)pixel ``rays``
    (default: every ray of ``cam``)."""
    # normalised point (x, y, 1) ~ G (X_b, Y_b, 1), G = [Rc R e1 | Rc R e2 | Rc t + tc]
    Rc = cam.R @ R
    G = np.stack([Rc[:, 0], Rc[:, 1], cam.R @ t + cam.t], axis=1)
    S = np.array([[1 / tex.texel, 0, -tex.x_min / tex.texel - 0.5],
                  [0, 1 / tex.texel, -tex.y_min / tex.texel - 0.5], [0, 0, 1]])
    Hm = S @ np.linalg.inv(G)
    if rays is None:
        rays = cam.ray_rows(0, cam.grid[1])
    maps = cv2.perspectiveTransform(rays.reshape(-1, 1, 2).astype(np.float64), Hm)
    # rays meeting the plane behind the camera map nowhere
    n_c = Rc[:, 2]
    den = rays[..., 0] * n_c[0] + rays[..., 1] * n_c[1] + n_c[2]
    behind = (n_c @ (cam.R @ t + cam.t)) / np.where(den == 0, 1e-12, den) <= 0
    maps = maps.reshape(rays.shape).astype(np.float32)
    maps[behind] = -1e6
    return maps


def render_board_view(cam: ViewCamera, spec: BoardSpec, tex: BoardTexture, R: np.ndarray,
                      t: np.ndarray, light: Lighting, fx: Effects, wall: float = 0.4,
                      noise: NoiseBank | None = None, rows: int | None = None) -> np.ndarray:
    """Grey-world BGR ``uint8`` image of the board in front of a plain wall.

    Rendered in blocks of ``rows`` image rows (default :func:`~cgavs.synth.render.block_rows`)
    with the blur's half width more on both sides, as :func:`~cgavs.synth.render.render_view`:
    the memory does not grow with the image beyond its ``uint8`` result, the bytes are the same.
    """
    w, h = cam.size
    ss = cam.ss
    rows = block_rows(cam) if rows is None else int(rows)
    out = np.empty((h, w, 3), np.uint8)
    ldir = np.asarray(light.direction, float)
    ldir /= np.linalg.norm(ldir)
    normal = -(R[:, 2])                                    # printed face towards the cameras
    shade = light.ambient + light.diffuse * max(0.0, float(normal @ ldir))
    ones = np.full(tex.image.shape, 255, np.uint8)
    x = np.linspace(-0.5, 0.5, w, dtype=np.float32)[None, :]
    y_all = np.linspace(-0.5, 0.5, h, dtype=np.float32)[:, None]
    blocks = row_blocks(h, rows, blur_kernel(fx) // 2)
    for (y0, y1, a0, a1), nz in zip(blocks, noise_blocks(noise, fx, cam.size, [b[1] - b[0] for b in blocks]),
                                    strict=True):
        maps = _plane_maps(cam, R, t, tex, cam.ray_rows(a0 * ss, a1 * ss))
        face = cv2.remap(tex.image, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0).astype(np.float32)
        on_board = cv2.remap(ones, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                             borderValue=0).astype(np.float32) / 255
        del maps
        albedo = 0.07 + 0.83 * face / 255                      # black ink 0.07, white paper 0.9
        img = (on_board * albedo * shade + (1 - on_board) * wall) * 255
        if ss > 1:
            img = cv2.resize(img, (w, a1 - a0), interpolation=cv2.INTER_AREA)
        y = y_all[a0:a1]
        gain = 1.0 + light.gradient[0] * x + light.gradient[1] * y - light.vignette * 2 * (x * x + y * y)
        img = img * np.clip(gain, 0.05, None)
        k = blur_kernel(fx)
        if k:
            img = cv2.GaussianBlur(img, (k, k), fx.blur_sigma)
        img = cv2.cvtColor(img[y0 - a0:y1 - a0].astype(np.float32), cv2.COLOR_GRAY2BGR)
        img *= np.array([0.97, 1.0, 1.03], np.float32)          # a slightly warm light
        if nz is not None:
            out[y0:y1] = cv2.addWeighted(img, 1.0, nz, float(fx.noise_sigma), 0.0, dtype=cv2.CV_8U)
        else:
            out[y0:y1] = cv2.convertScaleAbs(img)
    return out


def project_corners(cam: ViewCamera, spec: BoardSpec, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Distorted pixel positions ``(N, 2)`` of the inner corners."""
    X = object_points(spec) @ R.T + t
    X = X @ cam.R.T + cam.t
    px, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    return px.reshape(-1, 2)


def _rodrigues(v: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(v, float).reshape(3, 1))[0]


def random_board_pose(rng: np.random.Generator, cams: tuple[ViewCamera, ViewCamera],
                      spec: BoardSpec, partial: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A board pose seen by both cameras: 0.3-0.75 m away, tilted up to 35 deg.

    ``partial`` pushes the board over an image edge so that some corners fall outside.
    """
    x0, y0, x1, y1 = squares_extent(spec)
    centre_b = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    w, h = cams[0].size
    for _ in range(200):
        depth = rng.uniform(0.3, 0.75)
        spread = 0.5 if partial else 0.28
        c = depth * np.array([rng.uniform(-spread, spread), rng.uniform(-0.75 * spread, 0.75 * spread), 1.0])
        tilt_axis = np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a), 0.0])
        tilt = rng.uniform(0, np.deg2rad(35))
        spin = rng.uniform(-np.deg2rad(20), np.deg2rad(20))
        R = _rodrigues(tilt_axis * tilt) @ _rodrigues([0, 0, spin])
        t = c - R @ centre_b
        inside, outline_in = [], []
        m = spec.square
        outline = np.array([[x0 - m, y0 - m, 0], [x1 + m, y0 - m, 0], [x1 + m, y1 + m, 0],
                            [x0 - m, y1 + m, 0]])
        outline = np.concatenate([outline + (np.roll(outline, -1, 0) - outline) * f
                                  for f in np.linspace(0, 1, 5)[:, None, None]])
        for cam in cams:
            X = (object_points(spec) @ R.T + t) @ cam.R.T + cam.t
            if np.any(X[:, 2] < 0.1) or (cam.R @ R[:, 2]) @ (cam.R @ t + cam.t) <= 0:
                break
            px = project_corners(cam, spec, R, t)
            ok = (px[:, 0] > 5) & (px[:, 0] < w - 6) & (px[:, 1] > 5) & (px[:, 1] < h - 6)
            inside.append(ok.mean())
            Xo = (outline @ R.T + t) @ cam.R.T + cam.t
            po, _ = cv2.projectPoints(Xo, np.zeros(3), np.zeros(3), cam.K, cam.dist)
            po = po.reshape(-1, 2)
            outline_in.append(bool(np.all((po >= 1) & (po <= [w - 2, h - 2]))))
        else:
            if partial and 0.35 < min(inside) < 0.9:
                return R, t
            if not partial and all(outline_in):
                return R, t
    raise GeometryError(f"could not place a {spec.cols}x{spec.rows} board of {spec.square * 1000:g} mm "
                        "squares in view of both cameras at 0.3-0.75 m (board too large or too small?)")
