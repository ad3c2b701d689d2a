"""Thick mirror-symmetric plates: the outline of the dominant flat face, and its symmetry line
under one mirror plane shared by both cameras.

Why: a thick plate seen from off its mirror plane ``Pi`` shows a side face on one side only, so
its silhouette is not symmetric about the projected axis under any homology (docs/vision.md,
"Left out"): both cameras' lines are 0.3-1.8 degrees off, in opposite senses, and the narrow
angle between the interpretation planes turns that into 3-25 degrees in 3D. A *planar* face is
exactly symmetric: the 3D reflection in ``Pi`` maps the face onto itself, so its image is
invariant under the harmonic homology ``W = I - 2 v l^T / (v^T l)`` whose axis ``l`` is the image
of the face's mirror line (``Pi`` meets the face plane) and whose vertex ``v = K u`` is the image
of ``Pi``'s normal ``u`` (the same 3D direction for both cameras; ``K R u`` in the right camera,
``X_r = R X_l + T``). The solid-of-revolution model of :mod:`cgavs.vision.refine` uses
``v = K K^T l`` instead: the plane through *this* camera's centre and the axis. For a plate that
vertex is off by the camera's angle from ``Pi`` (opposite in the two cameras), and on exact face
outlines it alone gives 1.3 degrees of 3D axis error (median; 0.00 with the true ``u``).

``u`` is not observed; it is taken from the stereo estimate, as the normal of the plane through
the current 3D line ``L_Mref`` (point ``p``, direction ``d``) and the rig's mid point ``m``
(half way between the camera centres): ``u = d x (m - p)``, computed without the meet as the
plane of the two interpretation planes' pencil through ``m`` (:func:`pencil_normal`); the lines
are refitted under it and ``u`` taken again (:data:`PlateParams.rounds` times). A plate facing
the rig has its mirror plane near ``m``; when it does not, both cameras get the *same* wrong
``u``, whose effect is common to both lines and is not amplified by the meet (turned 2 degrees
about the axis: 0.13-1.37 degrees in 3D on exact faces; turned further, the model choice of
:func:`fit_plates` often keeps the detector's lines; tests/test_vision_plate.py).

The face (:func:`face_outline`): inside the component's box, the brightness ``V = max(B, G, R)``
(OpenCV's HSV V) of a flat face is a linear function of the pixel position plus noise (a
directional light and a smooth shading gradient), while a side face differs by a step. The noise
``sigma`` is measured on the image (1.4826 x the median of the absolute differences of
horizontal neighbours inside the eroded mask, / sqrt 2); the
face is the largest connected set of mask pixels within ``band_sigmas sigma`` (at least 2
levels) of the plane ``a + b x + c y`` fitted, twice, by least squares to the pixels within the
band (starting from the mode of ``V``), opened by 3x3. Its outer contour (integer raw pixels,
moved to undistorted pixels through the camera's table) is the face outline when the face covers
at least ``min_face_share`` of the component; otherwise the object is not a plate and nothing
changes. On the 480 synthetic frames a solid of revolution's "face" is a shading band (median
share 0.24, p90 0.45), a plate's front face median 0.87. A contour moved to the sub-pixel
gradient maximum across the edge was tried: its mean offset from the true face is 0.06 px instead
of -1.1 px (the threshold shrinks the face), but where the side face has nearly the face's
shade the search jumps to the silhouette 1-3 px out, and more frames ended above 3 degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from cgavs.vision.image_lines import fold_line
from cgavs.vision.lens import UndistortLUT
from cgavs.vision.refine import EdgeField, edge_field, polish_line, refine_line
from cgavs.vision.segmentation import Component
from cgavs.vision.stereo import StereoRig

#: the histogram test of :func:`face_outline`: at least this fraction of ``min_face_share`` of the
#: mask within ``_QUICK_BAND`` brightness levels of the mode (on the 480 synthetic frames every
#: face that passed the full test had at least 0.57 there)
_QUICK_SHARE = 0.7
_QUICK_BAND = 12
_OPEN = np.ones((3, 3), np.uint8)
#: the grid of :func:`camera_model_cost`'s polish
_POLISH_STEP_THETA = math.radians(0.15)
_POLISH_STEP_R = 0.4
_ERODE = np.ones((5, 5), np.uint8)


@dataclass(frozen=True)
class PlateParams:
    """``enabled``: look for a plate's flat face and refit its lines (:mod:`cgavs.vision.plate`);
    ``min_face_share``: the face must cover at least this share of the component in both images;
    ``band_sigmas``: the face's brightness band in noise sigmas; ``rounds``: refits of the two
    lines (each from the mirror plane of the lines before); ``cap``: the mirror cost's cap (px)."""

    enabled: bool = True
    min_face_share: float = 0.7
    band_sigmas: float = 4.0
    rounds: int = 2
    cap: float = 2.0


def _noise_sigma(V8: np.ndarray, inner: np.ndarray) -> float:
    """The brightness noise ``sigma`` from horizontal neighbour differences inside ``inner``:
    ``1.4826 median |V(x+1) - V(x)| / sqrt(2)`` (the median of the integer differences from
    their histogram, interpolated inside its bin; a smooth shading gradient adds well under a
    level per pixel)."""
    if V8.shape[1] < 2:
        return math.nan
    both = inner[:, 1:] & inner[:, :-1]
    d = cv2.absdiff(V8[:, 1:], V8[:, :-1])[both]
    if d.size < 20:
        return math.nan
    c = np.cumsum(np.bincount(d, minlength=256))
    half = d.size / 2
    k = int(np.searchsorted(c, half))  # the bin holding the median
    below = float(c[k - 1]) if k else 0.0
    med = k - 0.5 + (half - below) / max(float(c[k] - below), 1.0)  # bin k spans [k - 0.5, k + 0.5)
    return 1.4826 * max(med, 0.25) / math.sqrt(2.0)


def _plane_inliers(x: np.ndarray, y: np.ndarray, v: np.ndarray, keep: np.ndarray, band: float
                   ) -> np.ndarray | None:
    """Which of the mask pixels ``(x, y)`` (centred coordinates) of brightness ``v`` lie within
    ``band`` of the least-squares plane ``a + b x + c y`` through the pixels ``keep`` (normal
    equations from the sums, solved by Cramer's rule). No BLAS or LAPACK call: on this kind of
    machine a multithreaded ``dot`` of 10-40k elements wakes OpenBLAS's threads, whose spinning
    cost more CPU than the whole face (analyse_image 1.5x with it)."""
    xs, ys, vs = x[keep], y[keep], v[keep]
    n = xs.size
    if n < 10:
        return None
    add = np.add.reduce  # ndarray.sum without its Python wrapper (the same pairwise sums)
    sx, sy, sv = float(add(xs)), float(add(ys)), float(add(vs))
    sxx, sxy, syy = float(add(xs * xs)), float(add(xs * ys)), float(add(ys * ys))
    sxv, syv = float(add(xs * vs)), float(add(ys * vs))
    A = ((float(n), sx, sy), (sx, sxx, sxy), (sy, sxy, syy))
    rhs = (sv, sxv, syv)

    def det(m: tuple) -> float:
        return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))

    d = det(A)
    if not abs(d) > 1e-9 * max(1.0, abs(A[0][0] * A[1][1] * A[2][2])):
        return None
    a, b, c = (det(tuple(tuple(rhs[r] if col == j else A[r][col] for col in range(3)) for r in range(3))) / d
               for j in range(3))
    res = v - (a + b * x + c * y)
    return np.abs(res, out=res) <= band


def _v_histogram(roi: np.ndarray, mask8: np.ndarray, value: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``V = max(B, G, R)`` of a BGR (or grey) ROI and its 256-bin histogram under ``mask8``;
    ``value``: that V already (the segmentation's HSV value of the same pixels)."""
    if value is not None:
        V8 = np.ascontiguousarray(value)
    elif roi.ndim == 3:
        b, g, r = cv2.split(roi)[:3]
        V8 = cv2.max(cv2.max(b, g), r)
    else:
        V8 = np.ascontiguousarray(roi)
    return V8, cv2.calcHist([V8], [0], mask8, [256], [0, 256]).ravel()


def _mode(hist: np.ndarray, area: float) -> int:
    """The brightness level whose 5-bin window of the (float32) histogram of ``area`` pixels
    holds the most: ``argmax(np.convolve(hist, np.ones(5), "same"))``, the window sums by
    ``cv2.boxFilter`` when they are exact in float32 (integer counts below 2^24; 6 instead of
    10 us)."""
    if not area < 2.0 ** 24:
        return int(np.argmax(np.convolve(hist, np.ones(5), "same")))
    sums = cv2.boxFilter(hist.reshape(1, -1), -1, (5, 1), normalize=False, borderType=cv2.BORDER_CONSTANT)
    return int(sums.argmax())


def face_outline(image: np.ndarray, comp: Component, lut: UndistortLUT, params: PlateParams
                 ) -> np.ndarray | None:
    """The outline ``(n, 2)`` (undistorted pixels, float64) of the dominant flat face of the
    component, or None when there is none covering ``params.min_face_share`` of it (see the
    module docstring). A first test on the brightness histogram alone (the share of the mask
    within :data:`_QUICK_BAND` levels of its mode must reach :data:`_QUICK_SHARE` x
    ``min_face_share``) ends most solids of revolution before any pixel-wise work."""
    x0, y0, w, h = comp.bbox
    if w < 3 or h < 3:  # no face (and no neighbour differences) in a component 1-2 px wide
        return None
    mask8 = comp.roi_mask
    roi = image[y0:y0 + h, x0:x0 + w]
    # the histogram test on every second row and column (a quarter of the work for the images
    # that stop here), the rest at full resolution
    value = comp.value  # the segmentation's HSV value of the box, when it kept it (the same V)
    hist = _v_histogram(roi[::2, ::2], np.ascontiguousarray(mask8[::2, ::2]),
                        None if value is None else value[::2, ::2])[1]
    area = float(hist.sum())
    if area < 12:
        return None
    mode = _mode(hist, area)
    quick = hist[max(mode - _QUICK_BAND, 0):mode + _QUICK_BAND + 1].sum()
    if quick < _QUICK_SHARE * params.min_face_share * area:
        return None
    V8, hist = _v_histogram(roi, mask8, value)
    area = float(hist.sum())
    mode = _mode(hist, area)
    V = V8.astype(np.float32)
    mask = mask8 > 0
    # the box's border counts as outside: the component touches its box on all four sides
    inner = cv2.erode(mask8, _ERODE, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
    sigma = _noise_sigma(V8, inner)
    if not math.isfinite(sigma):
        return None
    band = max(2.0, params.band_sigmas * sigma)
    ys, xs = np.nonzero(mask)
    v = V[ys, xs].astype(np.float64)
    x = xs - w / 2.0
    y = ys - h / 2.0
    keep = np.abs(v - mode) <= band
    for _ in range(2):
        keep = _plane_inliers(x, y, v, keep, band)
        if keep is None:
            return None
    sel = np.zeros((h, w), np.uint8)
    sel[ys[keep], xs[keep]] = 1
    face = cv2.morphologyEx(sel, cv2.MORPH_OPEN, _OPEN)
    contours, _ = cv2.findContours(face, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    c = max(contours, key=cv2.contourArea)
    if cv2.contourArea(c) + 0.5 * len(c) < params.min_face_share * area:
        return None
    c = c.reshape(-1, 2)
    ux, uy = lut.lookup(c[:, 0] + x0, c[:, 1] + y0)
    return np.stack([ux, uy], axis=1).astype(np.float64)


#: a pair's two lines ``((theta, r) left, (theta, r) right)``
Lines = tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class PlateFit:
    """The two refitted lines ``(theta, r)`` (undistorted pixels, ARCHITECTURE.md convention)
    and their mirror costs (px) on the face outlines."""

    left: tuple[float, float]
    right: tuple[float, float]
    left_cost: float
    right_cost: float


def mirror_normal(point: np.ndarray, direction: np.ndarray, mid: np.ndarray) -> np.ndarray | None:
    """``u = d x (m - p)`` normalised: the normal of the plane through the line ``(p, d)`` and the
    point ``m`` (None when ``m`` is on the line)."""
    u = np.cross(direction, mid - point)
    n = float(np.linalg.norm(u))
    return u / n if n > 1e-12 else None


def pencil_normal(lines: Lines, rig: StereoRig, min_plane_angle: float) -> np.ndarray | None:
    """The unit normal ``u`` (left frame) of the plane through the meet of the two interpretation
    planes and the rig's mid point ``m``, without the meet: that plane is the member of the
    pencil ``pi_r(m) pi_l - pi_l(m) pi_r`` through ``m``, with ``pi_l(X) = n_l . X`` (through
    ``c_l = 0``) and ``pi_r(X) = n_r . (X - c_r)``, ``n`` the planes' unit normals ``K^T l``
    (as :func:`cgavs.vision.image_lines.normalised_line`, on scalars; the right one turned into
    the left frame by ``R^T``). Equal to :func:`mirror_normal` of ``L_Mref``
    (tests/test_vision_plate.py). None when the planes meet at less than ``min_plane_angle``
    (rad) or ``m`` lies on their meet."""
    u0, v0 = (rig.image_size[0] - 1) / 2, (rig.image_size[1] - 1) / 2
    normals = []
    for (theta, r), K in zip(lines, (rig.K_left, rig.K_right), strict=True):
        c, si = math.cos(theta), math.sin(theta)
        n = K.T @ np.array([c, si, -(r + u0 * c + v0 * si)])  # K^T l: the plane through the centre
        normals.append(n / np.linalg.norm(n))
    n_l, n_r = normals[0], normals[1] @ rig.R  # R^T n_r: the right plane's normal in the left frame
    sin = float(np.linalg.norm(np.cross(n_l, n_r)))
    if sin < math.sin(min_plane_angle):
        return None
    m = rig.right_centre / 2
    u = float(n_r @ (m - rig.right_centre)) * n_l - float(n_l @ m) * n_r
    norm = float(np.linalg.norm(u))
    return u / norm if norm > 1e-12 else None


#: distance-field cells per pixel of a face outline's field. 2 (exact transform) is finer on exact
#: outlines (3D axis 0.04 instead of 0.26 deg median on tests/test_vision_plate.py's faces) but
#: the rendered faces' integer contours carry +-0.5 px anyway: on the 480 synthetic frames 15
#: instead of 13 plates ended above 3 deg, at 4x the cost of the field
FIELD_SCALE = 1


def face_field(outline: np.ndarray) -> EdgeField:
    """The distance field of a face outline ``(n, 2)`` (:func:`cgavs.vision.refine.edge_field`,
    :data:`FIELD_SCALE` cells per pixel)."""
    return edge_field(outline[:, 0], outline[:, 1], scale=FIELD_SCALE)


def refit_lines(fields: tuple[EdgeField, EdgeField], lines: Lines, u: np.ndarray, rig: StereoRig,
                cap: float) -> PlateFit:
    """Each face's symmetry line under the homology with the vertex ``K_l u`` (left) and
    ``K_r R u`` (right), refined from ``lines`` (:func:`cgavs.vision.refine.refine_line`) and
    folded to ``theta`` in ``[0, pi)``."""
    out = []
    for field, (theta, r), v in zip(fields, lines, (rig.K_left @ u, rig.K_right @ (rig.R @ u)), strict=True):
        t, rr, cost = refine_line(field, theta, r, None, rig.image_size, cap, vertex=v)
        t, rr = fold_line(t, rr)
        out.append((float(t), float(rr), cost))
    return PlateFit(out[0][:2], out[1][:2], out[0][2], out[1][2])


def camera_model_cost(fields: tuple[EdgeField, EdgeField], lines: Lines, rig: StereoRig, cap: float) -> float:
    """The summed mirror cost of the two face outlines under the solid-of-revolution model (each
    camera's own homology ``v = K K^T l``, :mod:`cgavs.vision.refine`), polished from ``lines``
    (the detector's lines, that model's optimum on the silhouette, which the face mostly is;
    :func:`cgavs.vision.refine.polish_line`, 0.15 deg x 0.4 px, re-centred up to 3 times: the same
    choices as a full refinement on the 480 synthetic frames, at ~1/4 of its cost): what
    :func:`fit_plates` compares the shared mirror plane against."""
    total = 0.0
    for field, (theta, r), K in zip(fields, lines, (rig.K_left, rig.K_right), strict=True):
        total += polish_line(field, theta, r, K, rig.image_size, cap, step_theta=_POLISH_STEP_THETA,
                             step_r=_POLISH_STEP_R)[2]
    return total


def fit_plates(rig: StereoRig, fields: list[tuple[EdgeField, EdgeField]], left_line: np.ndarray,
               right_line: np.ndarray, params: PlateParams, min_plane_angle: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plate lines of ``N`` pairs: ``params.rounds`` times, the shared mirror normal of the
    current lines (:func:`pencil_normal`: the plane through their meet ``L_Mref`` and the rig's
    mid point) and both lines refitted under it (:func:`refit_lines`). A pair keeps the refitted
    lines only if its two faces cost less under the shared mirror plane than under each
    camera's own homology (:func:`camera_model_cost`): a model choice on the same outlines. A
    region of flat shade on a solid of revolution (the body of a cup in shadow, below its lit
    lid) is a "face" too, but it is symmetric under the camera's homology, not under one mirror
    plane; on the 480 synthetic frames the step refits 73 of the 89 plates and 3 of the 391
    solids of revolution.

    Returns the new ``(N, 2)`` left and right lines (the given ones where not kept) and which
    pairs were refitted."""
    ll = np.array(left_line, dtype=float, copy=True)
    rl = np.array(right_line, dtype=float, copy=True)
    fitted = np.zeros(ll.shape[0], dtype=bool)
    for i in range(ll.shape[0]):
        cost = math.inf
        for _ in range(params.rounds):
            u = pencil_normal((tuple(ll[i]), tuple(rl[i])), rig, min_plane_angle)
            if u is None:
                cost = math.inf
                break
            fit = refit_lines(fields[i], (tuple(ll[i]), tuple(rl[i])), u, rig, params.cap)
            ll[i], rl[i] = fit.left, fit.right
            cost = fit.left_cost + fit.right_cost
        start = (tuple(left_line[i]), tuple(right_line[i]))
        fitted[i] = cost < math.inf and cost < camera_model_cost(fields[i], start, rig, params.cap)
    ll[~fitted] = left_line[~fitted]
    rl[~fitted] = right_line[~fitted]
    return ll, rl, fitted
