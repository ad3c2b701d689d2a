"""Occluders in front of the object: where they are, and a mirror cost that does not count them.

An object partly hidden by something in front of it has a silhouette whose outline is partly the
*occluder's* outline, and whose mirror partners of visible outline pixels may lie where the object
is hidden. The plain mirror cost (:mod:`cgavs.vision.refine`) counts both as unmatched, which on
occluded views can make a wrong axis (a cylinder's cross axis, a line through the visible part
only) cheaper than the true one. On rigs 1-24 of the synthetic benchmark (960 frames) 10 of the
frames with a 3D axis error above 3 degrees had a line 35-90 degrees off in one camera, always
an occluded view: under the cost below the true line was the cheaper one in most of them (e.g.
1.42 px for the detected cross axis against 0.20 px for the true axis, where the plain cost had
1.07 against 1.32 px).

**Which region is an occluder** (:func:`find_occluder`): adjacency alone does not say which of
two touching regions is in front (an unoccluded cup in front of a saturated disc of the
background lost a side when every pixel next to another colour was dropped; docs/vision.md).
The silhouette of a convex-ish object cut by a convex occluder gets a *concavity* that the
occluder fills: the region between the mask and its convex hull (opened, so that the 1-px
slivers of a digitised straight edge do not count) is, in its connected parts, at least
:data:`FILL` covered by saturated pixels of another hue (OpenCV HSV ``S >= 80``, ``V >= 30``,
outside the object's own range). A region *behind* the object is the one that is cut: its own
hull contains the object's pixels (a bottle's shoulder against a disc of the background fills a
concavity of the bottle, but the bottle is inside the disc's hull); a candidate for which that
overlap is at least :data:`CUT_RATIO` of its concavity overlap is not an occluder. Occluders
cut by a straight edge (a box's face across the object) leave no concavity and are not found.

**The cost** (:func:`occluded_field`): the edge pixels within :data:`BOUNDARY_PX` of the
occluder are dropped (they are its outline, not the object's), and in the distance field the
occluder's pixels (undistorted) are at distance 0: a visible pixel whose mirror image falls
behind the occluder is not penalised. ``analyse_image`` uses it only as a second opinion, when
the first line is poorly matched (:class:`OcclusionParams`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cgavs.vision.lens import UndistortLUT
from cgavs.vision.refine import EdgeField, edge_field
from cgavs.vision.segmentation import Component

#: the occluder is looked for on every :data:`STEP`-th pixel of every :data:`STEP`-th row (its
#: outline only needs to be known to a pixel or two; 4x fewer pixels than the full image)
STEP = 2
#: margin (raw pixels) around the component's box in which occluders are looked for
PAD = 24
#: opening (coarse pixels, elliptic) of the hull-minus-mask concavities and of a candidate's own
#: ones (the 1-2 px slivers along a digitised straight edge are no concavity)
OPEN_PX = 3
#: a concavity (connected part) of at least :data:`MIN_PX` coarse pixels is an occluder's when at
#: least this share of it is saturated pixels of another hue
FILL = 0.8
#: the smallest concavity (coarse pixels)
MIN_PX = 8
#: a candidate whose own hull-minus-region holds at least this share (of its concavity overlap)
#: of the object's pixels is behind the object, not in front
CUT_RATIO = 0.5
#: edge pixels within this distance (coarse pixels, i.e. about twice as many raw pixels) of the
#: occluder are its outline
BOUNDARY_PX = 2
#: saturated: OpenCV HSV ``S >= 80`` and ``V >= 30`` (the colour presets' lower bounds)
_SAT_LO = np.array([0, 80, 30], np.uint8)
_SAT_HI = np.array([179, 255, 255], np.uint8)
_K3 = np.ones((3, 3), np.uint8)
_OPEN = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (OPEN_PX, OPEN_PX))


@dataclass(frozen=True)
class OcclusionParams:
    """``enabled``: look for an occluder when the detected line's mirror cost (``rerank_cap``)
    exceeds ``min_cost`` (px); with one, search again on the occluder-aware field
    (:func:`occluded_field`) if the first line costs more than ``min_field_cost`` there, and keep
    the second line if it is cheaper there by more than ``margin`` (px) and turned by at least
    ``min_turn_deg`` from the first (a wrong axis, not a nudge of the right one)."""

    enabled: bool = True
    min_cost: float = 1.0
    min_field_cost: float = 0.7
    margin: float = 0.2
    min_turn_deg: float = 3.0


@dataclass(frozen=True)
class Occluder:
    """The occluder's mask (``uint8`` 0/255) on the coarse grid: its cell ``(i, j)`` is the raw
    pixel ``(x0 + STEP j, y0 + STEP i)``."""

    mask: np.ndarray
    x0: int
    y0: int


def _concavities(mask: np.ndarray) -> np.ndarray:
    """``uint8`` 0/255: the mask's convex hull minus the mask (all its outer contours), opened."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull = np.zeros_like(mask)
    if contours:
        cv2.fillConvexPoly(hull, cv2.convexHull(np.concatenate(contours)), 255)
    cv2.subtract(hull, mask, dst=hull)
    return cv2.morphologyEx(hull, cv2.MORPH_OPEN, _OPEN)


def _own_range(hsv: np.ndarray, lower: tuple, upper: tuple) -> np.ndarray:
    lo, hi = np.array(lower, np.uint8), np.array(upper, np.uint8)
    if lower[0] <= upper[0]:
        return cv2.inRange(hsv, lo, hi)
    hi1, lo2 = hi.copy(), lo.copy()
    hi1[0], lo2[0] = 179, 0
    return cv2.bitwise_or(cv2.inRange(hsv, lo, hi1), cv2.inRange(hsv, lo2, hi))


def find_occluder(image: np.ndarray, comp: Component, lower: tuple, upper: tuple) -> Occluder | None:
    """The saturated regions of another hue in front of the component (see the module
    docstring), or None. ``lower``/``upper``: the object's own HSV range. The concavities come
    first (the mask only); each one at least :data:`FILL` saturated seeds a flood fill of the
    saturated pixels, which is the candidate occluder."""
    if image.ndim != 3:
        return None
    h, w = image.shape[:2]
    bx, by, bw, bh = comp.bbox
    x0, y0 = max(bx - PAD, 0), max(by - PAD, 0)
    x1, y1 = min(bx + bw + PAD, w), min(by + bh + PAD, h)
    x1 -= (x1 - x0) % STEP  # whole cells (the image's last row or column may be left out)
    y1 -= (y1 - y0) % STEP
    # the coarse grid starts at (x0, y0); the box's cells on it
    mask = np.zeros(((y1 - y0) // STEP, (x1 - x0) // STEP), np.uint8)
    ox, oy = (-(bx - x0)) % STEP, (-(by - y0)) % STEP  # first box pixel on the grid
    mx, my = (bx - x0 + ox) // STEP, (by - y0 + oy) // STEP
    sub = comp.roi_mask[oy::STEP, ox::STEP][:mask.shape[0] - my, :mask.shape[1] - mx]
    mask[my:my + sub.shape[0], mx:mx + sub.shape[1]] = sub
    if mask.size == 0:
        return None
    conc = _concavities(mask)
    nc, labc, cstats, _ = cv2.connectedComponentsWithStats(conc, connectivity=8)
    big = [k for k in range(1, nc) if cstats[k, cv2.CC_STAT_AREA] >= MIN_PX]
    if not big:
        return None
    # the coarse grid's pixels (a nearest-neighbour resize by exactly 1/STEP picks every STEP-th)
    small = cv2.resize(image[y0:y1, x0:x1], (mask.shape[1], mask.shape[0]), interpolation=cv2.INTER_NEAREST)
    hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV)
    other = cv2.inRange(hsv, _SAT_LO, _SAT_HI)
    cv2.subtract(other, _own_range(hsv, lower, upper), dst=other)
    other = cv2.morphologyEx(other, cv2.MORPH_OPEN, _K3)
    out = np.zeros_like(mask)
    flood = np.zeros((mask.shape[0] + 2, mask.shape[1] + 2), np.uint8)
    for k in big:  # a few concavities
        x, y, cw, ch, area = (int(v) for v in cstats[k])
        sub = (labc[y:y + ch, x:x + cw] == k) & (other[y:y + ch, x:x + cw] > 0)
        filled = int(np.count_nonzero(sub))
        if filled == 0 or filled < FILL * area:
            continue
        sy, sx = np.unravel_index(int(np.argmax(sub)), sub.shape)
        if out[y + sy, x + sx]:  # already part of an occluder
            continue
        flood.fill(0)
        _, _, _, rect = cv2.floodFill(other, flood, (x + sx, y + sy), 0, 0, 0,
                                      4 | cv2.FLOODFILL_MASK_ONLY | (255 << 8))
        rx, ry, rw, rh = rect
        own = flood[ry + 1:ry + 1 + rh, rx + 1:rx + 1 + rw]
        # behind the object, not in front: the object's pixels fill a concavity of the region
        cut = int(np.count_nonzero(_concavities(own) & mask[ry:ry + rh, rx:rx + rw]))
        if cut >= CUT_RATIO * filled:
            continue
        cv2.bitwise_or(out[ry:ry + rh, rx:rx + rw], own, dst=out[ry:ry + rh, rx:rx + rw])
    if not out.any():
        return None
    return Occluder(out, x0, y0)


def boundary_pixels(occ: Occluder, ex: np.ndarray, ey: np.ndarray) -> np.ndarray:
    """Which raw integer edge pixels ``(ex, ey)`` lie within :data:`BOUNDARY_PX` coarse cells of
    the occluder (their nearest cell, rounded)."""
    near = cv2.dilate(occ.mask, _K3, iterations=BOUNDARY_PX)
    ox = (ex - occ.x0 + STEP // 2) // STEP
    oy = (ey - occ.y0 + STEP // 2) // STEP
    inside = (ox >= 0) & (oy >= 0) & (ox < near.shape[1]) & (oy < near.shape[0])
    out = np.zeros(ex.size, bool)
    out[inside] = near[oy[inside], ox[inside]] > 0
    return out


def occluded_field(ux: np.ndarray, uy: np.ndarray, keep: np.ndarray, occ: Occluder, lut: UndistortLUT
                   ) -> EdgeField | None:
    """The edge field of the undistorted edge pixels ``(ux, uy)[keep]`` with the occluder's
    pixels at distance 0 (:func:`cgavs.vision.refine.edge_field`'s ``free``: the occluder's outer
    contours moved to undistorted pixels through ``lut`` and filled); None with fewer than 10
    pixels left."""
    if int(np.count_nonzero(keep)) < 10:
        return None
    contours, _ = cv2.findContours(occ.mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    sizes = [len(c) for c in contours]
    pts = np.concatenate(contours).reshape(-1, 2) * STEP
    h, w = lut.shape if not lut.identity else (np.iinfo(np.int32).max,) * 2
    px = np.minimum(pts[:, 0] + occ.x0, w - 1)
    py = np.minimum(pts[:, 1] + occ.y0, h - 1)
    fx, fy = lut.lookup(px, py)
    return edge_field(ux[keep], uy[keep], free=(fx, fy, sizes))


__all__ = ["OcclusionParams", "Occluder", "find_occluder", "boundary_pixels", "occluded_field"]
