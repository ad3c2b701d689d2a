"""Colour segmentation of the tracked object (paper Sec. IV-A): HSV ``inRange``, clean-up, one
connected component, its mass centre.

Conventions
-----------
* Colours are in OpenCV's HSV ranges: ``H`` in 0..179 (degrees / 2), ``S`` and ``V`` in 0..255.
  A range ``lower..upper`` with ``lower[0] > upper[0]`` wraps through red: it is the union of
  ``H in [lower_H, 179]`` and ``H in [0, upper_H]`` (with the same S and V bounds).
* Masks are ``uint8`` images of the input's size with 255 inside the object, in *raw* (distorted)
  pixel coordinates. The mass centre returned by :func:`mass_centre` is the centroid of the
  component *after* undistortion (see :class:`cgavs.vision.lens.UndistortLUT`):

      c = sum_p u(p) J(p) / sum_p J(p),

  over the mask pixels ``p``, with ``u(p)`` the undistorted position of pixel ``p`` and ``J(p)``
  the area scale of the undistortion map there. That is the centroid of the ideal (undistorted)
  silhouette, not the undistorted centroid of the distorted one (they differ by a term second
  order in the distortion).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from cgavs.vision.lens import UndistortLUT

HSV = tuple[int, int, int]

#: ``component: nearest`` only considers components with at least this share of the previous
#: frame's component area (``near_area``; without it, of the largest qualifying component): the
#: object, not a speck of its colour that happens to lie next to the previous frame's centre
#: (seen on synthetic scenes: a 50-pixel blob was chosen over a 14,000-pixel vase and then
#: failed the full-resolution check). Relative to the *previous* area, a small tracked object
#: still wins over a large object of the same colour further away.
NEAREST_MIN_SHARE = 0.1

#: ``coarse_first``: the component is chosen on every ``COARSE_STEP``-th pixel of every
#: ``COARSE_STEP``-th row.
COARSE_STEP = 4

#: Colour presets: ``name -> (lower, upper)`` in OpenCV HSV. Red wraps through H = 0. The low
#: ``V`` bound (30) keeps the shaded side of a lit object; ``S >= 80`` keeps out greys.
COLOR_PRESETS: dict[str, tuple[HSV, HSV]] = {
    "red": ((170, 80, 30), (10, 255, 255)),
    "orange": ((10, 80, 30), (25, 255, 255)),
    "yellow": ((25, 80, 30), (35, 255, 255)),
    "green": ((40, 80, 30), (85, 255, 255)),
    "cyan": ((85, 80, 30), (100, 255, 255)),
    "blue": ((100, 80, 30), (130, 255, 255)),
    "magenta": ((140, 80, 30), (170, 255, 255)),
}


def _label_box(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, int, int]:
    """``(n, labels, stats, centroids, x0, y0)``: ``cv2.connectedComponentsWithStats(connectivity=8)``
    of the box of the non-zero pixels of an 8-bit mask (its origin ``(x0, y0)`` rounded down to
    even coordinates, so OpenCV's 2x2-block scan, and with it the label numbering, is that of
    the whole mask), with 16-bit labels when they cannot overflow (an 8-connected mask of
    ``h x w`` pixels has at most ``ceil(h/2) ceil(w/2)`` components; with statistics OpenCV
    labels 3x faster in 16 than in 32 bits). ``labels``, ``stats`` and ``centroids`` are in the
    box's coordinates; the box is the whole (all-zero) mask when it is empty."""
    x, y, bw, bh = cv2.boundingRect(mask)
    if bw == 0 or bh == 0:  # empty: label the whole (all-zero) mask
        x, y, bw, bh = 0, 0, mask.shape[1], mask.shape[0]
    x0, y0 = x - x % 2, y - y % 2
    x1, y1 = x + bw, y + bh
    ltype = cv2.CV_16U if ((y1 - y0 + 1) // 2) * ((x1 - x0 + 1) // 2) < 65535 else cv2.CV_32S
    n, labels, stats, cents = cv2.connectedComponentsWithStats(mask[y0:y1, x0:x1], connectivity=8,
                                                               ltype=ltype)
    return n, labels, stats, cents, x0, y0


def _label(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """``cv2.connectedComponentsWithStats(mask, connectivity=8)`` of an 8-bit mask, faster and
    with the same components, labels, stats and centroids (except row 0, the background, which
    describes the labelled box): :func:`_label_box`, its labels pasted into a full-size array (0
    outside the box) and its statistics moved to the mask's coordinates."""
    n, lab_sub, stats, cents, x0, y0 = _label_box(mask)
    if (x0, y0, lab_sub.shape[1], lab_sub.shape[0]) == (0, 0, mask.shape[1], mask.shape[0]) or n <= 1:
        return n, lab_sub, stats, cents
    labels = np.zeros(mask.shape, lab_sub.dtype)
    labels[y0:y0 + lab_sub.shape[0], x0:x0 + lab_sub.shape[1]] = lab_sub
    stats[1:, cv2.CC_STAT_LEFT] += x0
    stats[1:, cv2.CC_STAT_TOP] += y0
    cents[1:] += (x0, y0)
    return n, labels, stats, cents


def _labels(mask: np.ndarray) -> tuple[int, np.ndarray]:
    """``cv2.connectedComponents(mask, connectivity=8)``: the labels of :func:`_label` without the
    statistics (the same algorithm and numbering; on the ~21,000-pixel boxes of the
    full-resolution pass 33 us against 97 us with statistics), 16-bit when they cannot overflow."""
    h, w = mask.shape
    ltype = cv2.CV_16U if ((h + 1) // 2) * ((w + 1) // 2) < 65535 else cv2.CV_32S
    return cv2.connectedComponents(mask, connectivity=8, ltype=ltype)


def _component_mask(labels: np.ndarray, label: int, bbox: tuple[int, int, int, int]) -> np.ndarray:
    """``uint8`` 0/255 mask of ``labels == label`` inside ``bbox`` (x, y, w, h)."""
    x, y, w, h = bbox
    return cv2.compare(labels[y:y + h, x:x + w], label, cv2.CMP_EQ)


def hsv_mask(image: np.ndarray, lower: HSV, upper: HSV) -> np.ndarray:
    """``uint8`` mask (0/255) of the pixels of a BGR image inside the HSV box ``lower..upper``.

    ``lower[0] > upper[0]`` wraps through red (see the module docstring). A grey image has no hue
    and saturation 0, so it only matches ranges with ``S`` lower bound 0.
    """
    return mask_of_hsv(to_hsv(image), lower, upper)


def to_hsv(image: np.ndarray) -> np.ndarray:
    """OpenCV's 8-bit HSV of a BGR (or grey) image: ``V = max(B, G, R)`` exactly."""
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    return cv2.cvtColor(image, cv2.COLOR_BGR2HSV)


def mask_of_hsv(hsv: np.ndarray, lower: HSV, upper: HSV) -> np.ndarray:
    """:func:`hsv_mask` of an image already converted by :func:`to_hsv`."""
    bounds = _bounds(tuple(lower), tuple(upper))
    if len(bounds) == 1:
        return cv2.inRange(hsv, *bounds[0])
    return cv2.bitwise_or(cv2.inRange(hsv, *bounds[0]), cv2.inRange(hsv, *bounds[1]))


@functools.lru_cache(maxsize=32)
def _bounds(lower: HSV, upper: HSV) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The ``(lo, hi)`` ``uint8`` bound arrays of the ``inRange`` calls of :func:`mask_of_hsv`
    (two for a range through red), made once per range (read-only)."""
    lo = np.array(lower, dtype=np.uint8)
    hi = np.array(upper, dtype=np.uint8)
    if lower[0] <= upper[0]:
        pairs = ((lo, hi),)
    else:
        hi1 = hi.copy()
        hi1[0] = 179
        lo2 = lo.copy()
        lo2[0] = 0
        pairs = ((lo, hi1), (lo2, hi))
    for pair in pairs:
        for a in pair:
            a.setflags(write=False)
    return pairs


@functools.lru_cache(maxsize=16)
def _ellipse(size: int) -> np.ndarray:
    """``cv2.getStructuringElement(MORPH_ELLIPSE, (size, size))``, made once per size (read-only)."""
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    k.setflags(write=False)
    return k


def clean_mask(mask: np.ndarray, open_px: int, close_px: int) -> np.ndarray:
    """Morphological opening (removes specks smaller than ``open_px``) then closing (fills holes
    and gaps narrower than ``close_px``), with elliptical kernels; 0 disables a step."""
    out = mask
    if open_px > 1:
        out = cv2.morphologyEx(out, cv2.MORPH_OPEN, _ellipse(open_px))
    if close_px > 1:
        out = cv2.morphologyEx(out, cv2.MORPH_CLOSE, _ellipse(close_px))
    return out


def _halve(image: np.ndarray) -> np.ndarray:
    """Every second pixel of every second row, ``image[::2, ::2]`` as a contiguous array
    (:func:`_subsample` with step 2)."""
    return _subsample(image, 2)


def _subsample(image: np.ndarray, step: int) -> np.ndarray:
    """Every ``step``-th pixel of every ``step``-th row, ``image[::step, ::step]`` as a contiguous
    array. For a BGR image whose width is a multiple of ``step`` and whose rows are contiguous,
    one ``cv2.mixChannels`` from the ``3 step``-channel view of pixel groups of the kept rows
    (step 2: 99 us for 640 x 480, against 125 us for ``cv2.resize(INTER_NEAREST)`` and 550 us
    for numpy's strided copy); else ``resize`` for sizes that are multiples of ``step`` (the
    same pixels), numpy's copy otherwise."""
    h, w = image.shape[:2]
    if (image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8 and w % step == 0
            and image.strides[1:] == (3, 1)):
        rows = image[::step]
        groups = rows.reshape(rows.shape[0], w // step, 3 * step)  # a view: rows stay contiguous
        out = np.empty((rows.shape[0], w // step, 3), np.uint8)
        cv2.mixChannels([groups], [out], [0, 0, 1, 1, 2, 2])
        return out
    if h % step == 0 and w % step == 0:
        return cv2.resize(image, (w // step, h // step), interpolation=cv2.INTER_NEAREST)
    return np.ascontiguousarray(image[::step, ::step])


def _subsample_for_hsv(image: np.ndarray, step: int) -> np.ndarray:
    """``image[::step, ::step]`` for :func:`hsv_mask` (``cv2.cvtColor(BGR2HSV)`` reads the first
    three channels of a 4-channel image, so the result is the same). For a BGR ``uint8`` image
    with contiguous rows whose width is a multiple of ``step``, and ``step`` a multiple of 4
    (a group of ``step`` pixels is ``3 step / 4`` 32-bit words), a numpy copy of every
    ``3 step / 4``-th word of the kept rows: the pixel's B, G, R and one byte of its neighbour,
    as a 4-channel image (step 4, 640 x 480: ~55 us against ~85 us for :func:`_subsample`'s
    ``mixChannels``; measured in the per-image pipeline with the image not in cache).
    Otherwise :func:`_subsample`."""
    h, w = image.shape[:2]
    if (image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8 and step % 4 == 0
            and w % step == 0 and image.strides[1:] == (3, 1)):
        rows = image[::step]
        words = rows.reshape(rows.shape[0], 3 * w).view(np.uint32)  # a view: rows stay contiguous
        kept = np.ascontiguousarray(words[:, ::3 * step // 4])  # (rows, w / step) words
        return kept.view(np.uint8).reshape(rows.shape[0], w // step, 4)
    return _subsample(image, step)


@dataclass(frozen=True)
class Component:
    """The selected connected component: its bounding box ``(x, y, w, h)`` in raw pixels, its
    area in pixels, and ``roi_mask``, the ``uint8`` mask (0/255) of only this component inside
    the box (so the full mask is that box pasted into zeros)."""

    bbox: tuple[int, int, int, int]
    area: int
    roi_mask: np.ndarray
    #: the HSV value ``V = max(B, G, R)`` of the box (``uint8``, a view into the segmentation's
    #: HSV image), when the segmentation had it; None otherwise (see
    #: :func:`cgavs.vision.plate.face_outline`, which needs it)
    value: np.ndarray | None = None

    def full_mask(self, shape: tuple[int, int]) -> np.ndarray:
        """The component as a full-size ``uint8`` mask of ``shape`` (h, w)."""
        out = np.zeros(shape[:2], dtype=np.uint8)
        x, y, w, h = self.bbox
        out[y:y + h, x:x + w] = self.roi_mask
        return out


def select_component(mask: np.ndarray, min_area: int, near: tuple[float, float] | None = None,
                     lut: UndistortLUT | None = None, near_area: float | None = None) -> Component | None:
    """The largest 8-connected component of ``mask`` with at least ``min_area`` pixels, or, when
    ``near`` (an undistorted pixel position, e.g. the previous frame's mass centre) is given, the
    qualifying component whose (undistorted) centroid is nearest to it, among those with at least
    :data:`NEAREST_MIN_SHARE` of ``near_area`` (the previous frame's area; default: of the largest
    one's), so a speck of the object's colour next to the previous position does not win over
    the object. ``None`` if none qualifies."""
    n, labels, stats, cents = _label(mask)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    ok = (areas >= min_area).nonzero()[0]
    if ok.size == 0:
        return None
    if near is None or ok.size == 1:
        pick = ok[areas[ok].argmax()]
    else:
        ok = _big_enough(ok, areas, near_area)
        c = cents[1:][ok]
        if lut is not None:
            c = lut.undistort_points(c)
        d2 = (c[:, 0] - near[0]) ** 2 + (c[:, 1] - near[1]) ** 2
        pick = ok[d2.argmin()]
    x, y, w, h, area = (int(v) for v in stats[pick + 1])
    return Component(bbox=(x, y, w, h), area=area,
                     roi_mask=_component_mask(labels, int(pick) + 1, (x, y, w, h)))


def mass_centre(comp: Component, lut: UndistortLUT | None) -> tuple[float, float]:
    """Centroid of the component in undistorted pixels (see the module docstring); with
    ``lut=None`` (no distortion) the plain centroid ``(m10/m00, m01/m00)`` of the mask."""
    x, y, w, h = comp.bbox
    if lut is None or lut.identity:
        m = cv2.moments(comp.roi_mask, binaryImage=True)
        return x + m["m10"] / m["m00"], y + m["m01"] / m["m00"]
    sel = comp.roi_mask.astype(bool)
    tux, tuy, tjac = lut.rows(y, y + h)
    ux = tux[y:y + h, x:x + w][sel]
    uy = tuy[y:y + h, x:x + w][sel]
    jac = tjac[y:y + h, x:x + w][sel]
    s = float(np.add.reduce(jac))
    return float(ux @ jac) / s, float(uy @ jac) / s


def _big_enough(ok: np.ndarray, areas: np.ndarray, near_area: float | None) -> np.ndarray:
    """The candidates ``ok`` with at least :data:`NEAREST_MIN_SHARE` of ``near_area`` (or of the
    largest candidate's area); all of them if that would leave none."""
    ref = near_area if near_area is not None and near_area > 0 else float(areas[ok].max())
    keep = ok[areas[ok] >= NEAREST_MIN_SHARE * ref]
    return keep if keep.size else ok


def _select_in(mask: np.ndarray, min_area: int, near: tuple[float, float] | None,
               lut: UndistortLUT | None, offset: tuple[int, int] = (0, 0), scale: float = 1.0,
               near_area: float | None = None) -> tuple[int, np.ndarray, np.ndarray, int, int] | None:
    """Label ``mask`` (:func:`_label_box`) and pick a component (largest, or centroid nearest
    ``near`` among those of at least :data:`NEAREST_MIN_SHARE` of ``near_area`` or of the largest
    area); returns ``(label, labels, stats, x0, y0)`` with the labels and statistics of the box
    at ``(x0, y0)`` of ``mask``, or None. Centroids are mapped to full-resolution raw pixels by
    ``(c + offset) * scale`` before the distance test."""
    n, labels, stats, cents, bx0, by0 = _label_box(mask)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    ok = (areas * scale * scale >= min_area).nonzero()[0]
    if ok.size == 0:
        return None
    if near is None or ok.size == 1:
        pick = ok[areas[ok].argmax()]
    else:
        ok = _big_enough(ok, areas * scale * scale, near_area)
        c = cents[1:][ok]
        if (bx0, by0) != (0, 0):  # to the mask's coordinates, as _label does
            c = c + (bx0, by0)
        c = (c + np.asarray(offset, float)) * scale + (scale - 1) / 2
        if lut is not None:
            c = lut.undistort_points(c)
        pick = ok[((c[:, 0] - near[0]) ** 2 + (c[:, 1] - near[1]) ** 2).argmin()]
    return int(pick) + 1, labels, stats, bx0, by0


def _flood(mask: np.ndarray, coarse: np.ndarray, rs: slice, cs: slice, first: int, hits: int
           ) -> tuple[np.ndarray, int, tuple[int, int, int, int]] | None:
    """The 8-connected component of ``mask`` through the ``first`` coarse pixel that lies in it
    (``mask[rs, cs][coarse]``, ``hits`` of them non-zero): ``(sel, area, bbox)``, its 0/255 mask
    (a view), pixel count and bounding box, from one ``cv2.floodFill``, when it holds every coarse
    pixel in the mask (the component :func:`_vote` would pick, as it has all the votes); None
    otherwise. One fill of the ~20,000-pixel object costs ~27 us, against ~57 us for the labels,
    ``compare``, ``countNonZero`` and ``boundingRect`` of :func:`_vote`."""
    qi, qj = divmod(int(np.flatnonzero(coarse)[first]), coarse.shape[1])
    seed = (cs.start + cs.step * qj, rs.start + rs.step * qi)
    h, w = mask.shape
    filled = np.zeros((h + 2, w + 2), np.uint8)
    area, _, _, rect = cv2.floodFill(mask, filled, seed, 0, 0, 0, 8 | cv2.FLOODFILL_MASK_ONLY | (255 << 8))
    sel = filled[1:-1, 1:-1]
    if hits > 1 and np.count_nonzero(sel[rs, cs][coarse]) != hits:
        return None  # coarse pixels in other components too: vote
    return sel, int(area), tuple(int(v) for v in rect)


def _vote(mask: np.ndarray, coarse: np.ndarray, rs: slice, cs: slice
          ) -> tuple[np.ndarray, int, tuple[int, int, int, int]]:
    """``(sel, area, bbox)`` of the full-resolution component of ``mask`` that covers most of the
    coarse component's pixels ``mask[rs, cs][coarse]`` (ties: the lowest label), at least one of
    which is in the mask."""
    n, labels = _labels(mask)
    votes = np.bincount(labels[rs, cs][coarse], minlength=n)
    votes[0] = 0
    pick = int(votes.argmax())
    # the statistics of the picked component only (OpenCV's are its bounding box and pixel count)
    sel = cv2.compare(labels, pick, cv2.CMP_EQ)
    return sel, cv2.countNonZero(sel), cv2.boundingRect(sel)


def segment(image: np.ndarray, lower: HSV, upper: HSV, open_px: int, close_px: int, min_area: int,
            near: tuple[float, float] | None = None, lut: UndistortLUT | None = None,
            coarse_first: bool = True, near_area: float | None = None) -> Component | None:
    """HSV mask, clean-up and component selection (see :func:`select_component`).

    With ``coarse_first`` the component is first chosen on a coarse copy (every
    :data:`COARSE_STEP`-th pixel, 4: a quarter of the resolution, clean-up kernels divided by
    the step), then the mask, clean-up and labelling are redone at full resolution only inside
    that component's box (grown by ``2 step + max(open_px, close_px)``), where the
    full-resolution component that covers most of the coarse one is kept (a component cut by
    the box is redone on the whole image). Same result as the full-resolution path for objects
    a few pixels wide, at a fraction of the cost. Step 4 instead of 2: on 480 synthetic frames
    the same rows (the coarse pass only chooses the component; the HSV conversion of
    160 x 120 instead of 320 x 240 pixels), ~0.4 ms less per 640 x 480 image. When the coarse
    copy has no component at all, the full-resolution path decides (an object thinner than
    the grid can fall between its samples)."""
    if not coarse_first:
        mask = clean_mask(hsv_mask(image, lower, upper), open_px, close_px)
        return select_component(mask, min_area, near, lut, near_area)
    h, w = image.shape[:2]
    k = COARSE_STEP
    small = _subsample_for_hsv(image, k)  # every k-th pixel: image[::k, ::k]
    ms = clean_mask(hsv_mask(small, lower, upper), max(open_px // k, 0), max(close_px // k, 0))
    got = _select_in(ms, min_area, near, lut, scale=float(k), near_area=near_area)
    if got is None:
        # nothing at the coarse resolution: an object thinner than the grid (a few pixels
        # wide) may fall between its samples, so look once at full resolution (this costs
        # only in frames without a coarse component, e.g. an object missing from the view)
        return segment(image, lower, upper, open_px, close_px, min_area, near, lut,
                       coarse_first=False, near_area=near_area)
    lab, labels_s, stats_s, bx0, by0 = got
    qx, qy, sw, sh = (int(v) for v in stats_s[lab, :4])  # in the coarse label box
    sx, sy = qx + bx0, qy + by0
    coarse = labels_s[qy:qy + sh, qx:qx + sw] == lab  # the coarse component, at (sx, sy)
    margin = 2 * k + max(open_px, close_px)
    x0, y0 = max(k * sx - margin, 0), max(k * sy - margin, 0)
    x1, y1 = min(k * (sx + sw) + margin, w), min(k * (sy + sh) + margin, h)
    while True:
        hsv = to_hsv(image[y0:y1, x0:x1])
        mask = clean_mask(mask_of_hsv(hsv, lower, upper), open_px, close_px)
        # the mask under the coarse component's pixels: coarse pixel (i, j) is full-resolution
        # pixel (k i, k j), inside the box (x0 <= k sx, k (sx + sw - 1) < x1)
        rs = slice(k * sy - y0, k * (sy + sh) - y0, k)
        cs = slice(k * sx - x0, k * (sx + sw) - x0, k)
        hit = mask[rs, cs][coarse]
        first = int(hit.argmax())
        if not hit[first]:  # no full-resolution object pixel under the coarse component
            return None
        got = _flood(mask, coarse, rs, cs, first, int(np.count_nonzero(hit)))
        if got is None:
            got = _vote(mask, coarse, rs, cs)
        sel, area, (bx, by, bw, bh) = got
        if area < min_area:
            return None
        # a component cut by the box (a part thinner than the coarse grid, lost at half
        # resolution, sticking out of the margin): redo on the whole image
        cut = (bx == 0 < x0) or (by == 0 < y0) or (bx + bw == x1 - x0 and x1 < w) or \
            (by + bh == y1 - y0 and y1 < h)
        if not cut:
            break
        x0, y0, x1, y1 = 0, 0, w, h
    return Component(bbox=(bx + x0, by + y0, bw, bh), area=area, roi_mask=sel[by:by + bh, bx:bx + bw].copy(),
                     value=hsv[by:by + bh, bx:bx + bw, 2])
