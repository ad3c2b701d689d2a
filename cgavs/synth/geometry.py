"""Camera geometry for the renderer: pixel rays, projection, image lines.

Conventions (ARCHITECTURE.md):

* A view camera ``c`` has ``X_c = R_c @ X_l + t_c`` (the left camera: ``R = I, t = 0``; the
  right camera of a rig: the calibration's ``R, T``), OpenCV axes (x right, y down, z forward).
* Rays are cast through the *distorted* pixels of the image: for each pixel centre
  ``(u, v)`` (integer coordinates are pixel centres) ``cv2.undistortPoints`` (iterated to
  convergence) gives the normalised pinhole coordinates ``(x_n, y_n)`` that the lens maps
  onto it, and the ray is
  ``d_c = (x_n, y_n, 1)``. The ray parameter ``t`` of a hit is therefore its depth ``z_c``.
  This applies the lens distortion exactly (it is the remap from the ideal pinhole render,
  evaluated per pixel instead of resampling an image).
* Image lines ``(x - u0) cos(theta) + (y - v0) sin(theta) = r`` in UNDISTORTED pixels with
  ``(u0, v0) = ((w-1)/2, (h-1)/2)`` and ``theta`` the normal angle in ``[0, pi)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 60, 1e-12)


#: a camera keeps the rays of all its (sub)pixels when there are at most this many (32 MB of
#: float32 pairs, 2048 x 1952 pixels without supersampling); a larger one computes the rays of
#: each row block as it renders it (the same numbers: each ray is computed on its own), so the
#: memory of a render does not grow with the image (docs/synth.md, "Memory")
RAYS_KEPT_MAX = 4_000_000


def _grid_coords(n: int, ss: int) -> np.ndarray:
    """Pixel coordinates of the ``n * ss`` (sub)pixel centres along one image axis."""
    offs = (np.arange(ss) + 0.5) / ss - 0.5
    return (np.arange(n)[:, None] + offs[None, :]).ravel()


def _rays(K: np.ndarray, dist: np.ndarray, us: np.ndarray, vs: np.ndarray) -> np.ndarray:
    """Rays ``(len(vs), len(us), 2)`` float32 of the distorted pixel points ``(us x vs)``."""
    uu, vv = np.meshgrid(us, vs)
    pts = np.stack([uu.ravel(), vv.ravel()], -1).reshape(-1, 1, 2)
    if dist.size and np.any(dist != 0):
        norm = cv2.undistortPoints(pts, K, dist, None, None, None, _UNDISTORT_CRITERIA)
    else:
        Kinv = np.linalg.inv(K)
        norm = (pts.reshape(-1, 2) @ Kinv[:2, :2].T + Kinv[:2, 2]).reshape(-1, 1, 2)
    return norm.reshape(len(vs), len(us), 2).astype(np.float32)


@dataclass(frozen=True)
class ViewCamera:
    """One camera of a rig with its pixel rays.

    A ray is ``(h * ss, w * ss, 2)``-grid float32 normalised coordinates ``(x_n, y_n)`` of a
    (sub)pixel centre; with supersampling ``ss`` the subpixel centres of pixel ``(u, v)``
    are ``u + (k + 0.5)/ss - 0.5``, ``k = 0..ss-1``. ``rays`` (and ``rays_half``, every second
    ray grid row and column from index ``1`` (``ss`` with supersampling), for the blurry
    background layer) hold all of them for an image of at most :data:`RAYS_KEPT_MAX` rays,
    else ``None``: :meth:`ray_rows` and :meth:`half_rows` give any rows either way.
    """

    K: np.ndarray
    dist: np.ndarray
    size: tuple[int, int]
    R: np.ndarray
    t: np.ndarray
    rays: np.ndarray | None
    ss: int = 1
    rays_half: np.ndarray | None = None   # every second pixel centre (u, v odd), for blurry layers

    @property
    def centre_left(self) -> np.ndarray:
        """Camera centre in the left frame, ``-R^T t``."""
        return -self.R.T @ self.t

    @property
    def grid(self) -> tuple[int, int]:
        """``(width, height)`` of the ray grid: the image size times ``ss``."""
        return self.size[0] * self.ss, self.size[1] * self.ss

    @property
    def half_grid(self) -> tuple[int, int]:
        """``(width, height)`` of the :attr:`rays_half` grid."""
        start = 1 if self.ss == 1 else self.ss
        gw, gh = self.grid
        return len(range(start, gw, 2 * self.ss)), len(range(start, gh, 2 * self.ss))

    def ray_rows(self, r0: int, r1: int) -> np.ndarray:
        """Rays of the ray-grid rows ``r0 .. r1 - 1``, ``(r1 - r0, w * ss, 2)`` float32."""
        if self.rays is not None:
            return self.rays[r0:r1]
        w, h = self.size
        return _rays(self.K, self.dist, _grid_coords(w, self.ss), _grid_coords(h, self.ss)[r0:r1])

    def half_rows(self, s0: int, s1: int) -> np.ndarray:
        """Rows ``s0 .. s1 - 1`` of the :attr:`rays_half` grid."""
        if self.rays_half is not None:
            return self.rays_half[s0:s1]
        w, h = self.size
        start, step = (1 if self.ss == 1 else self.ss), 2 * self.ss
        return _rays(self.K, self.dist, _grid_coords(w, self.ss)[start::step],
                     _grid_coords(h, self.ss)[start::step][s0:s1])


def make_view_camera(K: np.ndarray, dist: np.ndarray, size: tuple[int, int],
                     R: np.ndarray | None = None, t: np.ndarray | None = None,
                     ss: int = 1, keep_rays: bool | None = None) -> ViewCamera:
    """A camera (``ss`` x ``ss`` supersampling); its rays are computed now and kept when
    ``keep_rays`` (default: when there are at most :data:`RAYS_KEPT_MAX`)."""
    w, h = int(size[0]), int(size[1])
    K = np.asarray(K, float)
    dist = np.asarray(dist, float).ravel()
    if keep_rays is None:
        keep_rays = w * h * ss * ss <= RAYS_KEPT_MAX
    rays = half = None
    if keep_rays:  # filled in blocks of rows: all at once took ~50 bytes a ray in float64 temporaries
        us, vs = _grid_coords(w, ss), _grid_coords(h, ss)
        rays = np.empty((len(vs), len(us), 2), np.float32)
        step = max(1, (1 << 18) // len(us))
        for r0 in range(0, len(vs), step):
            rays[r0:r0 + step] = _rays(K, dist, us, vs[r0:r0 + step])
        half = np.ascontiguousarray(rays[1::2, 1::2] if ss == 1 else rays[ss::2 * ss, ss::2 * ss])
    return ViewCamera(K=K, dist=dist, size=(w, h),
                      R=np.eye(3) if R is None else np.asarray(R, float),
                      t=np.zeros(3) if t is None else np.asarray(t, float), rays=rays, ss=ss,
                      rays_half=half)


def project(cam: ViewCamera, X_left: np.ndarray, distort: bool = True) -> np.ndarray:
    """Pixels ``(N, 2)`` of left-frame points ``X_left (N, 3)`` (distorted or ideal pinhole)."""
    X = np.asarray(X_left, float).reshape(-1, 3) @ cam.R.T + cam.t
    if distort:
        px, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, cam.dist)
        return px.reshape(-1, 2)
    x = X[:, :2] / X[:, 2:3]
    return x @ cam.K[:2, :2].T + cam.K[:2, 2]


def line_through(p1: np.ndarray, p2: np.ndarray, size: tuple[int, int]) -> tuple[float, float]:
    """``(theta, r)`` of the image line through pixels ``p1``, ``p2`` (see module docstring)."""
    w, h = size
    c0 = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    e = np.asarray(p2, float) - np.asarray(p1, float)
    n = np.array([-e[1], e[0]]) / np.linalg.norm(e)
    theta = float(np.arctan2(n[1], n[0]))
    if theta < 0:
        theta += np.pi
        n = -n
    if theta >= np.pi:
        theta -= np.pi
        n = -n
    return theta, float(n @ (np.asarray(p1, float) - c0))


def sphere_pixel_box(cam: ViewCamera, centre_left: np.ndarray, radius: float,
                     pad: int = 3) -> tuple[int, int, int, int] | None:
    """Pixel box ``(x0, y0, x1, y1)`` (end-exclusive, in ray-grid units) enclosing a sphere.

    The sphere's tangent cone bounds ``x_n = x/z`` by ``tan(alpha +- beta)`` with
    ``alpha = atan2(x, z)``, ``sin(beta) = rho / sqrt(x^2 + z^2)`` (same for y). The box's
    outline is sampled densely and distorted with ``cv2.projectPoints`` because the lens
    bends its edges. ``None`` if the sphere is entirely outside the view.
    """
    w, h = cam.size
    ss = cam.ss
    full = (0, 0, w * ss, h * ss)
    c = cam.R @ np.asarray(centre_left, float) + cam.t
    lims = []
    for k in (0, 1):
        dxz = np.hypot(c[k], c[2])
        if c[2] <= 0 or dxz <= radius * 1.001:
            return full if c[2] > -radius else None
        a = np.arctan2(c[k], c[2])
        b = np.arcsin(radius / dxz)
        if a + b >= np.pi / 2 * 0.95 or a - b <= -np.pi / 2 * 0.95:
            return full
        lims.append((np.tan(a - b), np.tan(a + b)))
    (xa, xb), (ya, yb) = lims
    s = np.linspace(0, 1, 9)
    xs = np.concatenate([xa + (xb - xa) * s, np.full(9, xb), xb - (xb - xa) * s, np.full(9, xa)])
    ys = np.concatenate([np.full(9, ya), ya + (yb - ya) * s, np.full(9, yb), yb - (yb - ya) * s])
    pts = np.stack([xs, ys, np.ones_like(xs)], -1)
    px, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    px = px.reshape(-1, 2)
    x0 = int(np.floor((px[:, 0].min() - pad + 0.5) * ss))
    x1 = int(np.ceil((px[:, 0].max() + pad + 0.5) * ss))
    y0 = int(np.floor((px[:, 1].min() - pad + 0.5) * ss))
    y1 = int(np.ceil((px[:, 1].max() + pad + 0.5) * ss))
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, w * ss), min(y1, h * ss)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def _box_edge_points(n: int = 6) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8)
             if np.abs(corners[a] - corners[b]).sum() == 1]
    return np.concatenate([corners[a] + (corners[b] - corners[a]) * s[:, None] for a, b in edges])


_BOX_EDGE_POINTS = _box_edge_points()


def box_pixel_box(cam: ViewCamera, R: np.ndarray, t: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  pad: int = 3) -> tuple[int, int, int, int] | None:
    """Pixel box (ray-grid units) enclosing an oriented box ``X_l = R x + t``, ``lo <= x <= hi``.

    Points along the 12 edges are projected with the lens distortion (which bends the
    edges); ``None`` if the box is entirely outside the view, the sphere method when it
    reaches behind the camera.
    """
    pts = lo + _BOX_EDGE_POINTS * (hi - lo)
    X = (pts @ R.T + t) @ cam.R.T + cam.t
    if np.any(X[:, 2] < 0.02):
        centre = (lo + hi) / 2
        return sphere_pixel_box(cam, R @ centre + t, float(np.linalg.norm(hi - lo) / 2), pad)
    px, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    px = px.reshape(-1, 2)
    w, h = cam.size
    ss = cam.ss
    x0 = max(int(np.floor((px[:, 0].min() - pad + 0.5) * ss)), 0)
    x1 = min(int(np.ceil((px[:, 0].max() + pad + 0.5) * ss)), w * ss)
    y0 = max(int(np.floor((px[:, 1].min() - pad + 0.5) * ss)), 0)
    y1 = min(int(np.ceil((px[:, 1].max() + pad + 0.5) * ss)), h * ss)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def rotation_from_z(z_axis: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """Rotation whose columns are ``x, y, z`` with ``z = z_axis`` and ``x`` as close to ``x_hint``."""
    z = np.asarray(z_axis, float)
    z = z / np.linalg.norm(z)
    x = np.asarray(x_hint, float) - z * (z @ x_hint)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
    x = x / np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)
