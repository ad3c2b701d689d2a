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

from collections.abc import Iterator, Sequence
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


#: a :class:`NoiseBank` keeps its field in memory up to this many values (64 MB of float32;
#: images up to about 2300 x 2300), a larger one draws each image's window as it is used
NOISE_KEPT_MAX = 16_000_000
#: the values of the field drawn at a time when it is not kept
_NOISE_CHUNK = 1 << 20


class NoiseBank:
    """A fixed field of unit Gaussian noise; each image adds a seeded window of it.

    Drawing fresh normal deviates for every 640x480x3 image costs more than rendering the
    object; a contiguous window of a larger flat field, starting at a seeded random offset,
    is as good for images (and is added without a copy). The field is ``cv2.randn`` after
    ``cv2.setRNGSeed(seed)``; above :data:`NOISE_KEPT_MAX` values it is not kept but drawn
    again up to each window (OpenCV's generator gives the same values however the field is
    cut into pieces, and its state is per thread), so its memory does not grow with the image.
    """

    def __init__(self, size: tuple[int, int], seed: int = 0, extra_rows: int = 160,
                 keep: bool | None = None) -> None:
        w, h = size
        self.size = (int(w), int(h))
        self.seed = int(seed) & 0x7FFFFFFF
        self.length = (h + extra_rows) * w * 3
        self.field: np.ndarray | None = None
        if keep if keep is not None else self.length <= NOISE_KEPT_MAX:
            self.field = np.empty(self.length, np.float32)
            cv2.setRNGSeed(self.seed)
            cv2.randn(self.field, 0.0, 1.0)

    def _offset(self, seed: int) -> int:
        w, h = self.size
        return int(np.random.default_rng(int(seed)).integers(0, self.length - h * w * 3 + 1))

    def window(self, seed: int) -> np.ndarray:
        """Unit noise ``(h, w, 3)`` float32 (a view of the kept field) for an image seed."""
        h = self.size[1]
        return next(self.rows(seed, [h]))

    def rows(self, seed: int, counts) -> Iterator[np.ndarray]:
        """The window of image seed ``seed`` cut into blocks of ``counts`` rows (in order),
        each ``(n, w, 3)`` float32."""
        w, _ = self.size
        pos = self._offset(seed)
        if self.field is not None:
            for n in counts:
                yield self.field[pos:pos + n * w * 3].reshape(n, w, 3)
                pos += n * w * 3
            return
        cv2.setRNGSeed(self.seed)
        skip = pos
        while skip:
            part = np.empty(min(skip, _NOISE_CHUNK), np.float32)
            cv2.randn(part, 0.0, 1.0)
            skip -= part.size
        for n in counts:
            block = np.empty((n, w, 3), np.float32)
            cv2.randn(block.reshape(-1), 0.0, 1.0)
            yield block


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


#: a view is rendered in blocks of rows of about this many (sub)pixel rays each, so its
#: working memory does not grow with the image (only its uint8 image and masks do)
BLOCK_RAYS = 1 << 18


def block_rows(cam: ViewCamera, rays: int | None = None) -> int:
    """Image rows of one render block: ``rays`` (default :data:`BLOCK_RAYS`) rays, at least 8
    rows, an even number (the background is upsampled two to one)."""
    n = max(8, (BLOCK_RAYS if rays is None else rays) // (cam.grid[0] * cam.ss))
    return n + n % 2


def _background_half(cam: ViewCamera, bg: Background, light: Lighting, s0: int, s1: int) -> np.ndarray:
    """Rows ``s0 .. s1 - 1`` of the half-resolution lit background, float32 ``(n, w2, 3)``."""
    Hm, n_c, _ = _plane_homography(cam, bg)
    rays = cam.half_rows(s0, s1)
    maps = cv2.perspectiveTransform(rays.reshape(-1, 1, 2), Hm).reshape(rays.shape)
    tex = cv2.remap(bg.texture, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    ldir = np.asarray(light.direction, float)
    ldir = ldir / np.linalg.norm(ldir)
    n_l = cam.R.T @ n_c
    facing = n_l if n_l @ (cam.centre_left - bg.origin) > 0 else -n_l
    shade = light.ambient + light.diffuse * max(0.0, float(facing @ ldir))
    w2, h2 = cam.half_grid
    gain = _gain(np.linspace(-0.5, 0.5, w2, dtype=np.float32)[None, :],
                 np.linspace(-0.5, 0.5, h2, dtype=np.float32)[s0:s1, None], light)
    return tex.astype(np.float32) * (gain * np.float32(shade))[..., None]


def render_background(cam: ViewCamera, bg: Background, light: Lighting) -> np.ndarray:
    """Colour ``(H, W, 3)`` float32 in [0, 255] of the lit background plane, with the gain field
    (``H, W``: the ray grid).

    Evaluated at half resolution and upsampled (the wall is out of focus).
    """
    W, H = cam.grid
    return cv2.resize(_background_half(cam, bg, light, 0, cam.half_grid[1]), (W, H),
                      interpolation=cv2.INTER_LINEAR)


def _background_rows(cam: ViewCamera, bg: Background, light: Lighting, r0: int, r1: int,
                     whole: np.ndarray | None) -> np.ndarray:
    """Ray-grid rows ``r0 .. r1 - 1`` of :func:`render_background`, the same numbers.

    Without supersampling and with an even height the upsampling is exactly two to one, so a
    block of rows is the upsampled half-resolution rows around it (one more on each side, then
    cut): OpenCV's bilinear weights depend only on the row's position in that block. Other
    grids take the rows of ``whole`` (the full layer, rendered once).
    """
    if whole is not None:
        return whole[r0:r1].copy()
    W, _ = cam.grid
    h2 = cam.half_grid[1]
    s0, s1 = max(0, r0 // 2 - 1), min(h2, (r1 + 1) // 2 + 1)
    part = cv2.resize(_background_half(cam, bg, light, s0, s1), (W, 2 * (s1 - s0)),
                      interpolation=cv2.INTER_LINEAR)
    return part[r0 - 2 * s0:r1 - 2 * s0]


def _rows_exact(cam: ViewCamera) -> bool:
    """Whether :func:`_background_rows` can upsample row blocks on their own."""
    return cam.ss == 1 and cam.size[1] % 2 == 0 and cam.half_grid[1] * 2 == cam.grid[1]


def blur_kernel(fx: Effects) -> int:
    """Side of the Gaussian blur kernel (0: no blur)."""
    return 2 * int(np.ceil(3 * fx.blur_sigma)) + 1 if fx.blur_sigma > 0 else 0


def finish_rows(img: np.ndarray, y0: int, y1: int, a0: int, fx: Effects,
                noise_block: np.ndarray | None) -> np.ndarray:
    """Rows ``y0 .. y1 - 1`` of the final ``uint8`` image from the float rows ``img`` that start
    at row ``a0`` and reach the blur kernel's half width beyond them (or the image edge):
    Gaussian blur, then the noise (``noise_block``, unit, scaled by ``fx.noise_sigma``),
    rounded and saturated. A row of the blurred block is the row of the whole blurred image."""
    k = blur_kernel(fx)
    if k:
        img = cv2.GaussianBlur(img, (k, k), fx.blur_sigma)
    img = img[y0 - a0:y1 - a0]
    if noise_block is not None:
        return cv2.addWeighted(img, 1.0, noise_block, float(fx.noise_sigma), 0.0, dtype=cv2.CV_8U)
    return cv2.convertScaleAbs(img)


def noise_blocks(noise: NoiseBank | None, fx: Effects, size: tuple[int, int],
                 counts: list[int]) -> Iterator[np.ndarray | None]:
    """The unit noise of an image in blocks of ``counts`` rows: a window of ``noise`` when it
    has the image's size, else numpy's generator seeded with ``fx.noise_seed`` (drawn block by
    block: the same values as one draw of the whole image); ``None`` blocks without noise."""
    if fx.noise_sigma <= 0:
        yield from (None for _ in counts)
    elif noise is not None and noise.size == tuple(size):
        yield from noise.rows(fx.noise_seed, counts)
    else:
        gen = np.random.default_rng(int(fx.noise_seed))
        for n in counts:
            yield gen.standard_normal((n, size[0], 3), np.float32)


def row_blocks(h: int, rows: int, halo: int) -> list[tuple[int, int, int, int]]:
    """``(y0, y1, a0, a1)`` per block: its rows ``y0 .. y1 - 1`` and the rows ``a0 .. a1 - 1``
    rendered for it (``halo`` more on each side, inside the image)."""
    return [(y0, min(h, y0 + rows), max(0, y0 - halo), min(h, y0 + rows + halo))
            for y0 in range(0, h, rows)]


def render_view(cam: ViewCamera, bodies: Sequence[Body], bg: Background, light: Lighting,
                fx: Effects, noise: NoiseBank | None = None, rows: int | None = None) -> RenderedView:
    """Render ``bodies`` (``bodies[0]`` is the object whose masks are returned) over ``bg``.

    The image is rendered in blocks of ``rows`` image rows (default :func:`block_rows`), each
    with the blur kernel's half width of rows more on both sides, so the memory of a view is
    its ``uint8`` image and masks plus one block's working arrays, whatever the image size;
    the bytes are those of one block as large as the image.
    """
    W, H = cam.size
    ss = cam.ss
    rows = block_rows(cam) if rows is None else int(rows)
    rows += rows % 2
    out = np.empty((H, W, 3), np.uint8)
    object_mask = np.zeros((H, W), bool)
    object_full = np.zeros((H, W), bool)
    whole = None if _rows_exact(cam) else render_background(cam, bg, light)
    boxes = [box_pixel_box(cam, body.R, body.t, *body.shape.bounds()) for body in bodies]
    blocks = row_blocks(H, rows, blur_kernel(fx) // 2)
    for (y0, y1, a0, a1), nz in zip(blocks, noise_blocks(noise, fx, cam.size, [b[1] - b[0] for b in blocks]),
                                    strict=True):
        img, ids, full = _render_rows(cam, bodies, boxes, bg, light, a0 * ss, a1 * ss, whole)
        if ss > 1:
            img = cv2.resize(img, (W, a1 - a0), interpolation=cv2.INTER_AREA)
            ids = ids[ss // 2::ss, ss // 2::ss]
            full = full[ss // 2::ss, ss // 2::ss]
        out[y0:y1] = finish_rows(img, y0, y1, a0, fx, nz)
        object_mask[y0:y1] = ids[y0 - a0:y1 - a0] == 0
        object_full[y0:y1] = full[y0 - a0:y1 - a0]
    return RenderedView(image=out, object_mask=object_mask, object_full=object_full)


def _render_rows(cam: ViewCamera, bodies: Sequence[Body], boxes: list, bg: Background,
                 light: Lighting, r0: int, r1: int, whole: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Colour (float32, before blur and noise), body index (-1: background) and the object's
    unoccluded hits of the ray-grid rows ``r0 .. r1 - 1``."""
    img = _background_rows(cam, bg, light, r0, r1, whole)
    W, H = cam.grid
    n = r1 - r0
    depth = np.full((n, W), np.inf, np.float32)
    ids = np.full((n, W), -1, np.int16)
    full = np.zeros((n, W), bool)
    rays = cam.ray_rows(r0, r1)
    o_l = cam.centre_left
    _, n_bg, h_bg = _plane_homography(cam, bg)
    for i, (body, box) in enumerate(zip(bodies, boxes, strict=True)):
        if box is None:
            continue
        x0, y0, x1, y1 = box
        y0, y1 = max(y0, r0), min(y1, r1)
        if y1 <= y0:
            continue
        shp = (y1 - y0, x1 - x0)
        r = rays[y0 - r0:y1 - r0, x0:x1].reshape(-1, 2)
        d_c = np.empty((len(r), 3), np.float32)
        d_c[:, :2] = r
        d_c[:, 2] = 1.0
        M = (body.R.T @ cam.R.T).astype(np.float32)     # camera -> object
        o_o = (body.R.T @ (o_l - body.t)).astype(np.float32)
        t, n_o = body.shape.intersect(o_o, d_c @ M.T)
        hit = np.isfinite(t)
        if i == 0:
            full[y0 - r0:y1 - r0, x0:x1] = hit.reshape(shp)
        with np.errstate(divide="ignore"):
            t_bg = h_bg / (d_c @ n_bg.astype(np.float32))
        t_bg = np.where(t_bg > 0, t_bg, np.inf)
        zreg = np.minimum(depth[y0 - r0:y1 - r0, x0:x1].reshape(-1), t_bg)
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
        ys -= r0
        img[ys, xs] = _shade(n_l, v, light, body.material) * (g * np.float32(255.0))[:, None]
        depth[ys, xs] = t[win]
        ids[ys, xs] = i
    return img, ids, full
