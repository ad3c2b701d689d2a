"""Per-image analysis: segmentation -> edges -> undistortion -> symmetry line and mass centre.

:func:`analyse_image` is what ``estimate`` calls for every image of a pair. Output coordinates
are *undistorted* pixels (the ideal pinhole image with the same ``K``) in ARCHITECTURE.md's line
convention ``(x - u0) cos(theta) + (y - v0) sin(theta) = r``, ``(u0, v0) = ((w-1)/2, (h-1)/2)``.

How distortion is handled: the image is segmented and edge-filtered as it is (raw pixels);
the integer edge pixels are moved to the colour-gradient maximum across the edge
(``edges.subpixel``, :mod:`cgavs.vision.subpixel`), then to their undistorted positions through a
per-camera look-up table built with ``cv2.undistortPoints(P=K)`` (:mod:`cgavs.vision.lens`;
bilinear between pixel centres), and the detector runs on those positions. The mass centre is
the centroid of the undistorted silhouette (mask pixels moved the same way, weighted by the
map's area scale). The ``mask`` diagnostic stays in raw pixels (for overlays on the raw image).

Detection: :func:`cgavs.vision.symmetry.detect_symmetry` on the undistorted edge pixels, its
coarse candidates ranked (``symmetry.rerank``) by the mirror cost of the edge set under the
harmonic homology of each line (``homology``, perspective-correct for solids of revolution; or
the plain ``reflection``), and with ``symmetry.refine: homology`` the line is then refined by
minimising that cost, from the vote's line and from the best line of a grid of
``+-symmetry.search_span_deg`` / ``+-search_span_px`` around it (:func:`cgavs.vision.refine.search_line`;
not inside an angle window ``tracking.theta_window_deg`` held by ``tracking.hold_window``),
then once more with the tighter cap ``symmetry.polish_cap`` (the reported ``cost`` stays at
``rerank_cap``). Tracking (a held window): when the line found in the window costs more than
``tracking.reacquire_cost`` (or none is found), the global search runs as well and the line of
lower cost wins.

Status values: ``ok``; ``no_object`` (no component of at least ``min_area`` pixels);
``no_edges`` (fewer than 10 edge pixels); ``no_symmetry`` (no mirror pair, or score below
``symmetry.min_score``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cgavs.vision.edges import edge_pixels
from cgavs.vision.lens import get_lut
from cgavs.vision.occlusion import boundary_pixels, find_occluder, occluded_field
from cgavs.vision.plate import face_outline
from cgavs.vision.refine import edge_field, line_cost, line_costs, polish_line, rank_lines, search_line
from cgavs.vision.segmentation import mass_centre, segment
from cgavs.vision.subpixel import subpixel_edges, undistort_positions_lut
from cgavs.vision.symmetry import detect_symmetry, fold_line

if TYPE_CHECKING:
    from cgavs.vision.camera import CameraIntrinsics
    from cgavs.vision.params import EstimateParams, TrackingParams

NAN = float("nan")


@dataclass(frozen=True)
class Prior:
    """What the previous frame knew: its line angle ``theta`` (radians, for the optional angle
    window ``tracking.theta_window_deg``) and its mass centre ``(cx, cy)`` (undistorted pixels,
    to pick the component nearest to it) and component ``area`` (raw pixels: specks below a
    share of it are not candidates, :data:`cgavs.vision.segmentation.NEAREST_MIN_SHARE`). Any of
    them may be ``None`` or NaN (ignored)."""

    theta: float | None = None
    cx: float | None = None
    cy: float | None = None
    area: float | None = None


@dataclass(frozen=True)
class ImageFeatures:
    """Result of :func:`analyse_image` (NaN numbers unless the field could be computed).

    ``theta, r``: symmetry line (undistorted pixels, ARCHITECTURE.md convention); ``score``: the
    detector's normalised peak score in [0, 1]; ``cx, cy``: mass centre (undistorted, absolute
    pixels); ``area``: component area in raw pixels; ``n_edges``: edge pixels found,
    ``n_used``: used by the vote, ``subsampled``: ``n_used < n_edges``; ``n_pairs``: pairs
    supporting the refined line; ``theta0, r0``: the accumulator peak before refinement;
    ``mask``: the selected component as a full-size ``uint8`` mask in *raw* pixels (or None);
    ``cost``: the perspective mirror cost of the final line (mean capped distance in pixels of
    the edge pixels mapped by its harmonic homology, :mod:`cgavs.vision.refine`; NaN unless
    ``symmetry.refine: homology``); ``alternatives``: ``(theta, r, cost)`` of the coarse
    candidates of the global search (coarse precision, lowest cost first; see
    :attr:`cgavs.vision.symmetry.SymmetryResult.coarse`), for a stereo caller to weigh;
    ``face``: the outline ``(n, 2)`` (undistorted pixels) of the object's dominant flat face when
    it looks like a thick plate (:func:`cgavs.vision.plate.face_outline`), else None.
    """

    status: str
    theta: float = NAN
    r: float = NAN
    score: float = NAN
    cx: float = NAN
    cy: float = NAN
    area: int = 0
    n_edges: int = 0
    n_used: int = 0
    subsampled: bool = False
    n_pairs: int = 0
    theta0: float = NAN
    r0: float = NAN
    mask: np.ndarray | None = None
    cost: float = NAN
    alternatives: tuple[tuple[float, float, float], ...] = ()
    face: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _angle_deg(a: float, b: float) -> float:
    """Angle between two line directions (modulo pi), degrees."""
    return abs(math.degrees((a - b + math.pi / 2) % math.pi - math.pi / 2))


def _finite(v: float | None) -> bool:
    return v is not None and math.isfinite(v)


@dataclass
class _Prepared:
    """What :func:`analyse_image` computes from the image and its component before the search:
    ``early`` a finished ``no_edges`` result, else the detector's inputs."""

    image: np.ndarray
    camera: object
    roi_mask: np.ndarray
    base: dict
    early: ImageFeatures | None = None
    X: np.ndarray | None = None
    Y: np.ndarray | None = None
    psi: np.ndarray | None = None
    field: object = None
    found: ImageFeatures | None = None  # the result of the global search (no theta window)
    comp: object = None  # the component, the lens table and the raw integer edge pixels
    lut: object = None
    ex: np.ndarray | None = None
    ey: np.ndarray | None = None
    occluded: object = None  # the occluder-aware _Prepared (False: looked for, none)


#: ``{key: _Prepared}`` while :func:`reuse_analyses` is active, else None.
_REUSE: dict | None = None


@contextmanager
def reuse_analyses() -> Iterator[None]:
    """Within this block :func:`analyse_image` remembers, per image object and selected
    component, everything it computed after the segmentation: a second call on the same image
    (another prior, or a theta window, as the stereo re-detection makes) that selects the same
    component skips the mass centre, edges, sub-pixel positions and edge field, and a second
    global search (no theta window) returns the first one's result. The results are exactly
    those of the calls without it. The caller promises not to modify the images inside the
    block (the estimate pipeline holds one chunk of frames there); leaving it forgets everything."""
    global _REUSE
    previous, _REUSE = _REUSE, {}
    try:
        yield
    finally:
        _REUSE = previous


def _reuse_key(image: np.ndarray, camera: object, params: EstimateParams, bbox: tuple) -> tuple:
    # everything after the segmentation depends on these (the segmentation parameters and the
    # prior only choose the component; the tracking window is handled by the caller)
    return (id(image), id(camera), params.edges, params.symmetry, params.occlusion, params.keep_mask, bbox)


@functools.lru_cache(maxsize=8)
def _centre(w: int, h: int) -> np.ndarray:
    """``[[(w - 1) / 2], [(h - 1) / 2]]`` (float64, read-only): the image centre, as a column."""
    c = np.array([[(w - 1) / 2], [(h - 1) / 2]])
    c.setflags(write=False)
    return c


def _prepare(image: np.ndarray, camera: CameraIntrinsics, params: EstimateParams, comp, lut) -> _Prepared:
    h, w = image.shape[:2]
    cx, cy = mass_centre(comp, lut)
    full = comp.full_mask((h, w)) if params.keep_mask else None
    edges = edge_pixels(image, comp, params.edges)
    face = face_outline(image, comp, lut, params.plate) if params.plate.enabled else None
    base = dict(cx=cx, cy=cy, area=comp.area, n_edges=edges.count, mask=full, face=face)
    prep = _Prepared(image, camera, comp.roi_mask, base, comp=comp, lut=lut, ex=edges.x, ey=edges.y)
    if edges.count < 10:
        prep.early = ImageFeatures(status="no_edges", **base)
        return prep
    if params.edges.subpixel:
        P = np.empty((2, edges.count))
        P[0], P[1] = subpixel_edges(image, edges.x, edges.y, edges.psi, sigma=params.edges.subpixel_sigma)
        U = undistort_positions_lut(lut, P)  # (2, n): rows ux, uy
        ux, uy = U
        XY = (U - _centre(w, h)).astype(np.float32)  # one call for X and Y
        prep.X, prep.Y = XY[0], XY[1]
    else:
        ux, uy = lut.lookup(edges.x, edges.y)
        prep.X = (ux - (w - 1) / 2).astype(np.float32)
        prep.Y = (uy - (h - 1) / 2).astype(np.float32)
    prep.psi = edges.psi
    sp = params.symmetry
    prep.field = edge_field(ux, uy) if sp.rerank != "none" or sp.refine == "homology" else None
    return prep


def analyse_image(image: np.ndarray, camera: CameraIntrinsics, params: EstimateParams,
                  prior: Prior | None = None) -> ImageFeatures:
    """Symmetry line and mass centre of the object of ``params.segmentation``'s colour in one
    raw image (BGR ``uint8`` HxWx3, or grey HxW), see the module docstring."""
    if image is None or image.ndim not in (2, 3) or image.size == 0:
        raise ValueError("analyse_image needs an HxW or HxWx3 image")
    h, w = image.shape[:2]
    seg = params.segmentation
    lut = get_lut(camera.K, camera.dist, (h, w))
    near = near_area = None
    if (prior is not None and seg.component == "nearest" and _finite(prior.cx) and _finite(prior.cy)):
        near = (float(prior.cx), float(prior.cy))
        near_area = float(prior.area) if _finite(prior.area) and prior.area > 0 else None
    comp = segment(image, seg.hsv_lower, seg.hsv_upper, seg.open_px, seg.close_px, seg.min_area_px,
                   near, lut, coarse_first=seg.coarse_first, near_area=near_area)
    if comp is None:
        return ImageFeatures(status="no_object")
    window = params.tracking.theta_window_deg
    prior_theta = float(prior.theta) if prior is not None and window is not None and _finite(prior.theta) \
        else None
    prep = None
    if _REUSE is not None:
        key = _reuse_key(image, camera, params, comp.bbox)
        prep = _REUSE.get(key)
        if prep is not None and not (prep.image is image and prep.camera is camera
                                     and np.array_equal(prep.roi_mask, comp.roi_mask)):
            prep = None
    if prep is None:
        prep = _prepare(image, camera, params, comp, lut)
        if _REUSE is not None:
            _REUSE[key] = prep
    if prep.early is not None:
        return prep.early
    if prior_theta is None and prep.found is not None:
        return prep.found
    found = _search(prep, camera, params, prior_theta, window, (w, h))
    if prior_theta is None:
        prep.found = found
    elif _lost_track(found, params.tracking):
        glob = prep.found or _search(prep, camera, params, None, None, (w, h))
        prep.found = glob
        if glob.status == "ok" and not (found.status == "ok" and found.cost <= glob.cost):
            found = glob
    return found


def _lost_track(found: ImageFeatures, tracking: TrackingParams) -> bool:
    """A held window's result that may have lost the object's line (``tracking.reacquire_cost``):
    none found, or a mirror cost above the threshold (never when the cost is not computed)."""
    limit = tracking.reacquire_cost
    if limit is None or not tracking.hold_window:
        return False
    return found.status != "ok" or (math.isfinite(found.cost) and found.cost > limit)


def _search(prep: _Prepared, camera: CameraIntrinsics, params: EstimateParams, prior_theta: float | None,
            window: float | None, size: tuple[int, int]) -> ImageFeatures:
    """:func:`_search_edges`, then, for a poorly matched line, the same search on the
    occluder-aware edge set and field (``occlusion``, :mod:`cgavs.vision.occlusion`): its line wins
    if it is cheaper by more than ``occlusion.margin`` on that field. Lines with a cost up to
    ``occlusion.min_cost``, views without an occluder, searches inside a theta window (tracking,
    re-detection: a cross axis is outside the window anyway) and second lines that do not win
    leave the result exactly as without the step."""
    found = _search_edges(prep, camera, params, prior_theta, window, size)
    op = params.occlusion
    if not (op.enabled and prior_theta is None and found.status == "ok" and found.cost > op.min_cost):
        return found
    alt = _occluded(prep, params, size)
    if alt is None:
        return found
    Kh = np.asarray(camera.K, dtype=np.float64)
    cap = params.symmetry.rerank_cap
    c0 = float(line_costs(alt.field, np.array([found.theta]), np.array([found.r]), Kh, size, cap)[0])
    if not c0 > op.min_field_cost:
        return found
    second = _search_edges(alt, camera, params, prior_theta, window, size)
    if second.status != "ok":
        return found
    c1 = float(line_costs(alt.field, np.array([second.theta]), np.array([second.r]), Kh, size, cap)[0])
    if not c1 < c0 - op.margin or _angle_deg(second.theta, found.theta) < op.min_turn_deg:
        return found
    # the reported cost stays the plain field's (what the stereo steps compare across views)
    cost = line_cost(prep.field, second.theta, second.r, Kh, size, cap)
    return dataclasses.replace(second, cost=cost, n_edges=found.n_edges)


def _occluded(prep: _Prepared, params: EstimateParams, size: tuple[int, int]) -> _Prepared | None:
    """The occluder-aware copy of ``prep`` (edge pixels on the occluder's outline dropped, the
    field with the occluder free), cached on ``prep``; None without an occluder."""
    if prep.occluded is None:
        prep.occluded = False
        seg = params.segmentation
        occ = find_occluder(prep.image, prep.comp, seg.hsv_lower, seg.hsv_upper)
        if occ is not None and prep.field is not None:
            keep = ~boundary_pixels(occ, prep.ex, prep.ey)
            w, h = size
            ux = prep.X.astype(np.float64) + (w - 1) / 2
            uy = prep.Y.astype(np.float64) + (h - 1) / 2
            field = occluded_field(ux, uy, keep, occ, prep.lut)
            if field is not None:
                alt = _Prepared(prep.image, prep.camera, prep.roi_mask, prep.base)
                alt.X, alt.Y, alt.psi, alt.field = prep.X[keep], prep.Y[keep], prep.psi[keep], field
                prep.occluded = alt
    return prep.occluded or None


def _search_edges(prep: _Prepared, camera: CameraIntrinsics, params: EstimateParams,
                  prior_theta: float | None, window: float | None, size: tuple[int, int]) -> ImageFeatures:
    """The detector, the candidates' ranking and the refinement on prepared edge pixels."""
    sp = params.symmetry
    Kh = np.asarray(camera.K, dtype=np.float64)
    field = prep.field
    verify = None
    if field is not None and sp.rerank != "none":
        Kr = Kh if sp.rerank == "homology" else None

        def verify(lines: list[tuple[float, float]]) -> np.ndarray:
            return rank_lines(field, lines, Kr, size, sp.rerank_cap)
    # copies: the prepared arrays may serve another call (reuse_analyses)
    res = detect_symmetry(prep.X.copy(), prep.Y.copy(), prep.psi.copy(), sp, prior_theta=prior_theta,
                          window_deg=window if prior_theta is not None else None, verify=verify)
    base = prep.base
    if res is None:
        return ImageFeatures(status="no_symmetry", **base)
    theta, r, score = res.theta, res.r, res.score
    cost = NAN
    if field is not None and sp.refine == "homology":
        # inside an angle window (tracking, re-detection) the grid would leave it: local only
        hold = prior_theta is not None and params.tracking.hold_window
        span = 0.0 if hold else sp.search_span_deg
        theta, r, cost = search_line(field, theta, r, Kh, size, sp.rerank_cap, span, sp.search_span_px,
                                     min_cost=sp.search_min_cost)
        if sp.polish_cap > 0:  # a last, finer refinement with a tight cap (see refine.py)
            theta, r, _ = polish_line(field, theta, r, Kh, size, sp.polish_cap)
            cost = line_cost(field, theta, r, Kh, size, sp.rerank_cap)
        if hold and window is not None and _angle_deg(theta, prior_theta) > window:
            # the refinement left the window: the window wins, keep the accumulator's peak
            # (inside the window by construction, to half an angle bin)
            theta, r = res.theta0, res.r0
            cost = line_cost(field, theta, r, Kh, size, sp.rerank_cap)
        theta, r = fold_line(theta, r)
    status = "ok" if score >= sp.min_score else "no_symmetry"
    if not (math.isfinite(theta) and math.isfinite(r)):
        status = "no_symmetry"
    return ImageFeatures(status=status, theta=theta, r=r, score=score,
                         n_used=res.n_used, subsampled=res.subsampled, n_pairs=res.n_pairs,
                         theta0=res.theta0, r0=res.r0, cost=cost, alternatives=res.coarse, **base)
