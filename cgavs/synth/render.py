"""Vectorised ray casting of a few analytic bodies in front of a textured background plane.

For one :class:`~cgavs.synth.geometry.ViewCamera` every body is intersected only inside
the pixel box of its bounding sphere; a depth buffer keeps the nearest hit. Shading is
Blinn-Phong in the left (world) frame:

``c = albedo * (ambient + diffuse * max(0, n.l)) + specular * max(0, n.h)^shininess``

with ``l`` the unit direction towards a directional light, ``v`` towards the eye,
``h = (l + v)/|l + v|``. The background wall is a plane ``X = o + a e1 + b e2``; the
normalised image point ``(x_n, y_n, 1) ~ G (a, b, 1)`` with ``G = [R e1 | R e2 | R o + t]``,
so its texture coordinates are the homography ``G^-1`` of the (distorted pixels') rays,
evaluated at half resolution (the wall is out of focus) and upsampled. Then the uneven
illumination field, Gaussian blur and Gaussian noise are applied (noise from a
:class:`NoiseBank` window or numpy's generator, both seeded, so a seed gives the same bytes).
Colours are BGR in ``[0, 1]`` until the final ``uint8`` conversion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from cgavs.synth.geometry import ViewCamera, box_pixel_box
from cgavs.synth.shapes import Shape


@dataclass(frozen=True)
class Material:
    """Albedo ``bgr`` in [0, 1] and Blinn-Phong specular strength / exponent."""

    bgr: tuple[float, float, float]
    specular: float = 0.4
    shininess: float = 30.0


@dataclass(frozen=True)
class Body:
    """A shape placed in the left frame: ``X_l = R @ X_o + t``."""

    shape: Shape
    R: np.ndarray
    t: np.ndarray
    material: Material


@dataclass(frozen=True)
class Background:
    """Textured plane ``X = origin + a e1 + b e2``; texel ``(a, b) / texel_size + centre``."""

    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    texture: np.ndarray      # (h, w, 3) uint8 BGR, wraps around
    texel_size: float        # metres per texel


@dataclass(frozen=True)
class Lighting:
    """Directional light (towards the light, left frame), ambient/diffuse, uneven field."""

    direction: np.ndarray
    ambient: float = 0.35
    diffuse: float = 0.7
    gradient: tuple[float, float] = (0.0, 0.0)   # gain change across the image (x, y)
    vignette: float = 0.0                        # gain loss at the corners


@dataclass(frozen=True)
class Effects:
    """Gaussian blur sigma (px) and additive Gaussian noise sigma (grey levels)."""

    blur_sigma: float = 0.0
    noise_sigma: float = 0.0
    noise_seed: int = 0


@dataclass(frozen=True)
class RenderedView:
    """The image (uint8 BGR), the visible mask of body 0 and its unoccluded mask."""

    image: np.ndarray
    object_mask: np.ndarray
    object_full: np.ndarray


class NoiseBank:
    """A fixed field of unit Gaussian noise; each image adds a seeded window of it.

    Drawing fresh normal deviates for every 640x480x3 image costs more than rendering the
    object; a contiguous window of a larger flat field, starting at a seeded random offset,
    is as good for images (and is added without a copy).
    """

    def __init__(self, size: tuple[int, int], seed: int = 0, extra_rows: int = 160) -> None:
        w, h = size
        self.size = (int(w), int(h))
        self.field = np.empty((h + extra_rows) * w * 3, np.float32)
        cv2.setRNGSeed(int(seed) & 0x7FFFFFFF)
        cv2.randn(self.field, 0.0, 1.0)

    def window(self, seed: int) -> np.ndarray:
        """Unit noise ``(h, w, 3)`` float32 (a view) for an image seed."""
        w, h = self.size
        n = h * w * 3
        off = int(np.random.default_rng(int(seed)).integers(0, self.field.size - n + 1))
        return self.field[off:off + n].reshape(h, w, 3)


def _shade(n: np.ndarray, v: np.ndarray, light: Lighting, mat: Material) -> np.ndarray:
    """Blinn-Phong colours ``(N, 3)`` for unit normals ``n`` and unit eye directions ``v``."""
    ldir = np.asarray(light.direction, np.float32)
    ldir = ldir / np.linalg.norm(ldir)
    ndl = np.maximum(n @ ldir, 0.0)
    hv = v + ldir
    nh = np.einsum("ij,ij->i", n, hv) / np.sqrt(np.einsum("ij,ij->i", hv, hv) + 1e-12)
    spec = (mat.specular * np.maximum(nh, 0.0) ** mat.shininess) * (ndl > 0)
    albedo = np.asarray(mat.bgr, np.float32)
    return albedo[None] * (light.ambient + light.diffuse * ndl)[:, None] + spec[:, None]


def _gain(x: np.ndarray, y: np.ndarray, light: Lighting) -> np.ndarray:
    """Uneven illumination ``1 + g_x x + g_y y - 2 v (x^2 + y^2)``, ``x, y`` in [-0.5, 0.5]."""
    g = 1.0 + light.gradient[0] * x + light.gradient[1] * y - light.vignette * 2 * (x * x + y * y)
    return np.clip(g, 0.05, None).astype(np.float32)


def _plane_homography(cam: ViewCamera, bg: Background) -> tuple[np.ndarray, np.ndarray, float]:
    """``G^-1`` scaled to texels, the plane normal and offset in the camera frame."""
    G = np.stack([cam.R @ bg.e1, cam.R @ bg.e2, cam.R @ bg.origin + cam.t], axis=1)
    th, tw = bg.texture.shape[:2]
    S = np.array([[1 / bg.texel_size, 0, tw / 2], [0, 1 / bg.texel_size, th / 2], [0, 0, 1]])
    n_c = cam.R @ np.cross(bg.e1, bg.e2)
    return S @ np.linalg.inv(G), n_c, float(n_c @ (cam.R @ bg.origin + cam.t))


def render_background(cam: ViewCamera, bg: Background, light: Lighting) -> np.ndarray:
    """Colour ``(H, W, 3)`` float32 in [0, 255] of the lit background plane, with the gain field.

    Evaluated at half resolution and upsampled (the wall is out of focus).
    """
    Hm, n_c, _ = _plane_homography(cam, bg)
    rays = cam.rays_half
    if rays is None:
        rays = cam.rays[1::2, 1::2] if cam.ss == 1 else cam.rays[cam.ss::2 * cam.ss, cam.ss::2 * cam.ss]
        rays = np.ascontiguousarray(rays)
    maps = cv2.perspectiveTransform(rays.reshape(-1, 1, 2), Hm).reshape(rays.shape)
    tex = cv2.remap(bg.texture, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    ldir = np.asarray(light.direction, float)
    ldir = ldir / np.linalg.norm(ldir)
    n_l = cam.R.T @ n_c
    facing = n_l if n_l @ (cam.centre_left - bg.origin) > 0 else -n_l
    shade = light.ambient + light.diffuse * max(0.0, float(facing @ ldir))
    h2, w2 = tex.shape[:2]
    gain = _gain(np.linspace(-0.5, 0.5, w2, dtype=np.float32)[None, :],
                 np.linspace(-0.5, 0.5, h2, dtype=np.float32)[:, None], light)
    tex = tex.astype(np.float32) * (gain * np.float32(shade))[..., None]
    H, W = cam.rays.shape[:2]
    return cv2.resize(tex, (W, H), interpolation=cv2.INTER_LINEAR)


def render_view(cam: ViewCamera, bodies: Sequence[Body], bg: Background, light: Lighting,
                fx: Effects, noise: NoiseBank | None = None) -> RenderedView:
    """Render ``bodies`` (``bodies[0]`` is the object whose masks are returned) over ``bg``."""
    img = render_background(cam, bg, light)
    H, W = img.shape[:2]
    depth = np.full((H, W), np.inf, np.float32)
    ids = np.full((H, W), -1, np.int16)
    full = np.zeros((H, W), bool)
    o_l = cam.centre_left
    _, n_bg, h_bg = _plane_homography(cam, bg)
    for i, body in enumerate(bodies):
        box = box_pixel_box(cam, body.R, body.t, *body.shape.bounds())
        if box is None:
            continue
        x0, y0, x1, y1 = box
        shp = (y1 - y0, x1 - x0)
        r = cam.rays[y0:y1, x0:x1].reshape(-1, 2)
        d_c = np.empty((len(r), 3), np.float32)
        d_c[:, :2] = r
        d_c[:, 2] = 1.0
        M = (body.R.T @ cam.R.T).astype(np.float32)     # camera -> object
        o_o = (body.R.T @ (o_l - body.t)).astype(np.float32)
        t, n_o = body.shape.intersect(o_o, d_c @ M.T)
        hit = np.isfinite(t)
        if i == 0:
            full[y0:y1, x0:x1] = hit.reshape(shp)
        with np.errstate(divide="ignore"):
            t_bg = h_bg / (d_c @ n_bg.astype(np.float32))
        t_bg = np.where(t_bg > 0, t_bg, np.inf)
        zreg = np.minimum(depth[y0:y1, x0:x1].reshape(-1), t_bg)
        win = hit & (t < zreg)
        if not win.any():
            continue
        n_l = (n_o[win] @ body.R.T).astype(np.float32)
        v = -(d_c[win] @ cam.R.astype(np.float32))       # towards the eye, left frame
        v /= np.sqrt(np.einsum("ij,ij->i", v, v))[:, None]
        ys, xs = np.divmod(np.flatnonzero(win), shp[1])
        ys += y0
        xs += x0
        g = _gain(xs * np.float32(1 / max(W - 1, 1)) - 0.5, ys * np.float32(1 / max(H - 1, 1)) - 0.5, light)
        img[ys, xs] = _shade(n_l, v, light, body.material) * (g * np.float32(255.0))[:, None]
        depth[ys, xs] = t[win]
        ids[ys, xs] = i
    if cam.ss > 1:
        img = cv2.resize(img, cam.size, interpolation=cv2.INTER_AREA)
        ids = ids[cam.ss // 2::cam.ss, cam.ss // 2::cam.ss]
        full = full[cam.ss // 2::cam.ss, cam.ss // 2::cam.ss]
    if fx.blur_sigma > 0:
        k = 2 * int(np.ceil(3 * fx.blur_sigma)) + 1
        img = cv2.GaussianBlur(img, (k, k), fx.blur_sigma)
    if fx.noise_sigma > 0:
        if noise is not None and noise.size == cam.size:
            nz = noise.window(fx.noise_seed)
        else:
            nz = np.random.default_rng(int(fx.noise_seed)).standard_normal(img.shape, np.float32)
        out = cv2.addWeighted(img, 1.0, nz, float(fx.noise_sigma), 0.0, dtype=cv2.CV_8U)  # rounds, saturates
    else:
        out = cv2.convertScaleAbs(img)
    return RenderedView(image=out, object_mask=ids == 0, object_full=full)
