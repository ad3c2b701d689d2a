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

#: margin (raw pixels) around the component's box in which occluders are looked for
PAD = 24
#: opening (pixels, elliptic) of the hull-minus-mask concavities and of a candidate's own ones
OPEN_PX = 5
#: a concavity (connected part) of at least :data:`MIN_PX` pixels is an occluder's when at least
#: this share of it is saturated pixels of another hue
FILL = 0.8
#: the smallest concavity, and the smallest overlap of a candidate with the concavities (pixels)
MIN_PX = 30
#: a candidate whose own hull-minus-region holds at least this share (of its concavity overlap)
#: of the object's pixels is behind the object, not in front
CUT_RATIO = 0.5
#: edge pixels within this distance (raw pixels) of the occluder are its outline
BOUNDARY_PX = 3
#: saturated: OpenCV HSV ``S >= 80`` and ``V >= 30`` (the colour presets' lower bounds)
_SAT_LO = np.array([0, 80, 30], np.uint8)
_SAT_HI = np.array([179, 255, 255], np.uint8)
_K3 = np.ones((3, 3), np.uint8)


@dataclass(frozen=True)
class OcclusionParams:
    """``enabled``: look for an occluder when the detected line's mirror cost (``rerank_cap``)
    exceeds ``min_cost`` (px); with one, search again on the occluder-aware field
    (:func:`occluded_field`) if the first line costs more than ``min_field_cost`` there, and keep
    the second line if it is cheaper there by more than ``margin`` (px)."""

    enabled: bool = True
    min_cost: float = 0.8
    min_field_cost: float = 0.5
    margin: float = 0.2


@dataclass(frozen=True)
class Occluder:
    """The occluder's mask (``uint8`` 0/255, raw pixels) inside the box with origin ``(x0, y0)``."""

    mask: np.ndarray
    x0: int
    y0: int


def _ellipse(size: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def _concavities(mask: np.ndarray) -> np.ndarray:
    """``uint8`` 0/255: the mask's convex hull minus the mask (all its outer contours), opened."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull = np.zeros_like(mask)
    if contours:
        cv2.fillConvexPoly(hull, cv2.convexHull(np.concatenate(contours)), 255)
    hull[mask > 0] = 0
    return cv2.morphologyEx(hull, cv2.MORPH_OPEN, _ellipse(OPEN_PX))


def _own_range(hsv: np.ndarray, lower: tuple, upper: tuple) -> np.ndarray:
    lo, hi = np.array(lower, np.uint8), np.array(upper, np.uint8)
    if lower[0] <= upper[0]:
        return cv2.inRange(hsv, lo, hi)
    hi1, lo2 = hi.copy(), lo.copy()
    hi1[0], lo2[0] = 179, 0
    return cv2.bitwise_or(cv2.inRange(hsv, lo, hi1), cv2.inRange(hsv, lo2, hi))


def find_occluder(image: np.ndarray, comp: Component, lower: tuple, upper: tuple) -> Occluder | None:
    """The saturated regions of another hue in front of the component (see the module
    docstring), or None. ``lower``/``upper``: the object's own HSV range."""
    if image.ndim != 3:
        return None
    h, w = image.shape[:2]
    bx, by, bw, bh = comp.bbox
    x0, y0 = max(bx - PAD, 0), max(by - PAD, 0)
    x1, y1 = min(bx + bw + PAD, w), min(by + bh + PAD, h)
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    mask[by - y0:by - y0 + bh, bx - x0:bx - x0 + bw] = comp.roi_mask
    conc = _concavities(mask)
    nc, labc = cv2.connectedComponents(conc, connectivity=8)
    if nc <= 1:
        return None
    hsv = cv2.cvtColor(image[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
    other = cv2.inRange(hsv, _SAT_LO, _SAT_HI)
    other[_own_range(hsv, lower, upper) > 0] = 0
    other = cv2.morphologyEx(other, cv2.MORPH_OPEN, _K3)
    area = np.bincount(labc.ravel(), minlength=nc)
    filled = np.bincount(labc.ravel(), weights=(other > 0).ravel(), minlength=nc)
    good = (area >= MIN_PX) & (filled >= FILL * area)
    good[0] = False
    if not good.any():
        return None
    n, lab, stats, _ = cv2.connectedComponentsWithStats(other, connectivity=8)
    overlap = np.bincount(lab[good[labc]], minlength=n)
    keep = overlap >= MIN_PX
    keep[0] = False
    for k in np.flatnonzero(keep):  # a few candidates: is the candidate itself cut by the object?
        x, y, cw, ch = (int(v) for v in stats[k, :4])
        own = cv2.compare(lab[y:y + ch, x:x + cw], int(k), cv2.CMP_EQ)
        cut = int(np.count_nonzero(_concavities(own) & mask[y:y + ch, x:x + cw]))
        if cut >= CUT_RATIO * overlap[k]:
            keep[k] = False
    if not keep.any():
        return None
    return Occluder(np.where(keep[lab], np.uint8(255), np.uint8(0)), x0, y0)


def boundary_pixels(occ: Occluder, ex: np.ndarray, ey: np.ndarray) -> np.ndarray:
    """Which raw integer edge pixels ``(ex, ey)`` lie within :data:`BOUNDARY_PX` of the occluder."""
    near = cv2.dilate(occ.mask, _K3, iterations=BOUNDARY_PX)
    ox, oy = ex - occ.x0, ey - occ.y0
    inside = (ox >= 0) & (oy >= 0) & (ox < near.shape[1]) & (oy < near.shape[0])
    out = np.zeros(ex.size, bool)
    out[inside] = near[oy[inside], ox[inside]] > 0
    return out


def occluded_field(ux: np.ndarray, uy: np.ndarray, keep: np.ndarray, occ: Occluder, lut: UndistortLUT
                   ) -> EdgeField | None:
    """The edge field of the undistorted edge pixels ``(ux, uy)[keep]`` with the occluder's
    pixels (undistorted through ``lut``) at distance 0 (:func:`cgavs.vision.refine.edge_field`'s
    ``free``); None with fewer than 10 pixels left."""
    if int(np.count_nonzero(keep)) < 10:
        return None
    oy, ox = np.nonzero(occ.mask)
    fx, fy = lut.lookup(ox + occ.x0, oy + occ.y0)
    return edge_field(ux[keep], uy[keep], free=(fx, fy))


__all__ = ["OcclusionParams", "Occluder", "find_occluder", "boundary_pixels", "occluded_field"]
