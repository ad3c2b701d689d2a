"""The stereo calibration solver on arrays: per-camera fits, stereo fit, outlier views.

Method (OpenCV throughout; ``X_right = R X_left + T``, pixels with centres at integers):

1. each camera alone: ``cv2.calibrateCamera`` on every usable view (Zhang's method then
   Levenberg-Marquardt over K, distortion and one board pose per view);
2. the extrinsics: ``cv2.stereoCalibrate`` with both intrinsics fixed (``CALIB_FIX_INTRINSIC``)
   on the corners both cameras saw;
3. joint refinement: ``cv2.stereoCalibrate`` again from that solution with
   ``CALIB_USE_INTRINSIC_GUESS | CALIB_USE_EXTRINSIC_GUESS``, i.e. one board pose per view
   shared by the two cameras, and both cameras' K, distortion, R and T free. It is kept only
   when its RMS is not worse than step 2's (it never was in our tests).

Outliers: a view whose per-view RMS, in any of the four columns (left alone, right alone,
stereo left, stereo right), exceeds ``factor`` (3) times that column's median (and
``floor_px``, so that sub-0.1 px noise is never called an outlier) is dropped, and 1-3 are
redone, for at most ``max_rounds`` rounds and never below ``min_pairs`` views (the worst go
first). Each drop keeps its reason.

Poses that do not constrain the camera (the same board pose in every view: a board that never
moved, a frozen driver saving one frame again and again) can give a low RMS and a calibration
that is far off (6 noisy copies of one real pair: RMS 0.11 px, fx 296 px for 538, baseline 2.3x
the truth). ``calibrateCamera``'s standard deviations of ``fx``/``fy`` tell: a result whose
focal length is uncertain by more than :data:`MAX_F_STD` (1 %) of itself is refused (the three
real rigs of ``shared/data``: 0.04-0.08 %; those 6 copies: 2.2 % and 5.6 %).

Distortion models: ``"5"`` = ``[k1, k2, p1, p2, k3]``, ``"rational"`` = ``[k1, k2, p1, p2,
k3, k4, k5, k6]`` (``CALIB_RATIONAL_MODEL``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cgavs.errors import InputError

#: distortion model name -> (OpenCV flags, number of coefficients kept)
DIST_MODELS: dict[str, tuple[int, int]] = {
    "5": (0, 5),
    "rational": (cv2.CALIB_RATIONAL_MODEL, 8),
}
_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-10)
#: a camera fit whose fx or fy standard deviation exceeds this fraction of it is refused
MAX_F_STD = 0.01


@dataclass(frozen=True)
class View:
    """One usable stereo view: board points and both cameras' detections.

    ``obj_left`` ``(N, 3)`` / ``img_left`` ``(N, 2)``: every corner the left camera saw (the
    same for the right); ``obj_common``, ``common_left``, ``common_right``: the corners both saw
    (for a full chessboard all of them).
    """

    name: str
    obj_left: np.ndarray
    img_left: np.ndarray
    obj_right: np.ndarray
    img_right: np.ndarray
    obj_common: np.ndarray
    common_left: np.ndarray
    common_right: np.ndarray


@dataclass(frozen=True)
class CameraFit:
    """``calibrateCamera`` result: K, distortion, RMS (px), per-view RMS (px) and the larger
    of the standard deviations of ``fx`` and ``fy`` relative to them (NaN: not estimated)."""

    K: np.ndarray
    dist: np.ndarray
    rms: float
    per_view: np.ndarray
    f_rel_std: float = float("nan")


@dataclass(frozen=True)
class StereoFit:
    """Final stereo solution.

    ``rms`` is the RMS over both cameras' common corners of the final model;
    ``rms_left``/``rms_right`` the same per camera; ``per_view`` ``(n, 2)`` per-view RMS
    (left, right); ``rms_fixed`` the RMS of step 2 (intrinsics fixed); ``joint`` whether the
    joint refinement was kept.
    """

    K_left: np.ndarray
    dist_left: np.ndarray
    K_right: np.ndarray
    dist_right: np.ndarray
    R: np.ndarray
    T: np.ndarray
    rms: float
    rms_left: float
    rms_right: float
    per_view: np.ndarray
    rms_fixed: float
    joint: bool


@dataclass(frozen=True)
class Dropped:
    """A view dropped as an outlier, with the reason."""

    name: str
    reason: str
    round: int


@dataclass(frozen=True)
class Solution:
    """Everything :func:`solve` found: fits, views used and dropped, warnings."""

    left: CameraFit
    right: CameraFit
    stereo: StereoFit
    used: tuple[View, ...]
    dropped: tuple[Dropped, ...]
    warnings: tuple[str, ...]


def _f32(arrays: list[np.ndarray], cols: int) -> list[np.ndarray]:
    return [np.ascontiguousarray(a, dtype=np.float32).reshape(-1, 1, cols) for a in arrays]


def fit_camera(obj: list[np.ndarray], img: list[np.ndarray], size: tuple[int, int],
               dist_model: str = "5") -> CameraFit:
    """``cv2.calibrateCamera`` on views ``obj[i]`` ``(N_i, 3)`` / ``img[i]`` ``(N_i, 2)``."""
    flags, n_dist = DIST_MODELS[dist_model]
    rms, K, dist, _, _, std, _, per_view = cv2.calibrateCameraExtended(
        _f32(obj, 3), _f32(img, 2), size, None, None, flags=flags, criteria=_CRITERIA)
    K = np.asarray(K, float)
    std = np.asarray(std, float).ravel()
    with np.errstate(divide="ignore", invalid="ignore"):
        f_rel = float(np.max(np.abs(std[:2] / np.diag(K)[:2]))) if std.size >= 2 else float("nan")
    return CameraFit(K=K, dist=np.asarray(dist, float).ravel()[:n_dist], rms=float(rms),
                     per_view=np.asarray(per_view, float).ravel(), f_rel_std=f_rel)


def _pad(dist: np.ndarray, dist_model: str) -> np.ndarray:
    n = 14 if dist_model == "rational" else 5
    out = np.zeros(n)
    out[: dist.size] = dist
    return out


def _stereo_rms(per_view: np.ndarray, counts: np.ndarray) -> tuple[float, float, float]:
    """Overall and per-camera RMS from per-view RMS values and point counts."""
    sq = per_view**2 * counts[:, None]
    n = counts.sum()
    return (float(np.sqrt(sq.sum() / (2 * n))), float(np.sqrt(sq[:, 0].sum() / n)),
            float(np.sqrt(sq[:, 1].sum() / n)))


def fit_stereo(views: list[View], size: tuple[int, int], left: CameraFit, right: CameraFit,
               dist_model: str = "5", joint: bool = True) -> StereoFit:
    """Steps 2 and 3 of the module docstring on the corners both cameras saw."""
    flags, n_dist = DIST_MODELS[dist_model]
    obj = _f32([v.obj_common for v in views], 3)
    il = _f32([v.common_left for v in views], 2)
    ir = _f32([v.common_right for v in views], 2)
    counts = np.array([v.obj_common.shape[0] for v in views], float)
    out = cv2.stereoCalibrateExtended(
        obj, il, ir, left.K.copy(), _pad(left.dist, dist_model), right.K.copy(),
        _pad(right.dist, dist_model), size, None, None,
        flags=flags | cv2.CALIB_FIX_INTRINSIC, criteria=_CRITERIA)
    rms_fixed = float(out[0])
    best = out
    used_joint = False
    if joint:
        guess = cv2.stereoCalibrateExtended(
            obj, il, ir, out[1].copy(), out[2].copy(), out[3].copy(), out[4].copy(), size,
            out[5].copy(), out[6].copy(),
            flags=flags | cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_USE_EXTRINSIC_GUESS,
            criteria=_CRITERIA)
        if np.isfinite(guess[0]) and guess[0] <= rms_fixed * (1 + 1e-9):
            best, used_joint = guess, True
    per_view = np.asarray(best[11], float).reshape(-1, 2)
    rms, rms_l, rms_r = _stereo_rms(per_view, counts)
    return StereoFit(
        K_left=np.asarray(best[1], float), dist_left=np.asarray(best[2], float).ravel()[:n_dist],
        K_right=np.asarray(best[3], float),
        dist_right=np.asarray(best[4], float).ravel()[:n_dist],
        R=np.asarray(best[5], float), T=np.asarray(best[6], float).ravel(),
        rms=rms, rms_left=rms_l, rms_right=rms_r, per_view=per_view, rms_fixed=rms_fixed,
        joint=used_joint)


def _fit_all(views: list[View], size: tuple[int, int], dist_model: str, joint: bool,
             where: str | None = None) -> tuple[CameraFit, CameraFit, StereoFit]:
    try:
        left = fit_camera([v.obj_left for v in views], [v.img_left for v in views], size,
                          dist_model)
        right = fit_camera([v.obj_right for v in views], [v.img_right for v in views], size,
                           dist_model)
        fits = left, right, fit_stereo(views, size, left, right, dist_model, joint)
    except cv2.error as exc:
        msg = " ".join(str(exc).split())[-160:]
        raise InputError(where, f"OpenCV could not calibrate from these {len(views)} views "
                         f"(too few or degenerate board poses?): {msg}") from None
    values = [fits[0].K, fits[1].K, fits[2].R, fits[2].T, fits[2].per_view]
    if not all(np.all(np.isfinite(v)) for v in values):
        raise InputError(where, f"calibration from these {len(views)} views diverged "
                         "(non-finite result); add views with the board tilted and moved about")
    return fits


_COLUMNS = ("left camera", "right camera", "stereo left", "stereo right")


def find_outliers(errors: np.ndarray, factor: float = 3.0, floor_px: float = 0.1
                  ) -> list[tuple[int, str, float]]:
    """Views (rows of ``errors`` ``(n, k)``, per-view RMS px) above ``factor`` x median.

    Returns ``(row, reason, ratio)`` for each outlier, worst (largest ratio) first; the reason
    names the worst column, e.g. ``"right camera 0.64 px > 3 x median 0.19 px"``.
    """
    med = np.median(errors, axis=0)
    limit = np.maximum(factor * med, floor_px)
    ratio = errors / np.maximum(med, 1e-12)
    out = []
    for i in np.flatnonzero(np.any(errors > limit, axis=1)):
        j = int(np.argmax(np.where(errors[i] > limit, ratio[i], -np.inf)))
        out.append((int(i), f"{_COLUMNS[j]} {errors[i, j]:.2f} px > {factor:g} x median "
                    f"{med[j]:.2f} px", float(ratio[i, j])))
    out.sort(key=lambda r: -r[2])
    return out


def _check_sane(stereo: StereoFit, size: tuple[int, int], max_rms: float, n: int,
                where: str | None, cameras: tuple[CameraFit, CameraFit] | None = None) -> None:
    hint = ("degenerate board poses (tilt the board and move it about), wrong --cols/--rows, "
            "or left and right images not taken at the same time?")
    if not stereo.rms <= max_rms:
        raise InputError(where, f"stereo RMS {stereo.rms:.3g} px over {max_rms:g} px from {n} "
                         f"views: {hint}")
    w, h = size
    for side, K in (("left", stereo.K_left), ("right", stereo.K_right)):
        cx, cy = K[0, 2], K[1, 2]
        if not (0 <= cx <= w and 0 <= cy <= h and K[0, 0] > 0 and K[1, 1] > 0):
            raise InputError(where, f"{side} camera: principal point ({cx:.4g}, {cy:.4g}) outside "
                             f"the {w}x{h} image: {hint}")
    for side, fit in zip(("left", "right"), cameras or (), strict=True):
        if not fit.f_rel_std <= MAX_F_STD and not np.isnan(fit.f_rel_std):
            raise InputError(where, f"{side} camera: the {n} views do not pin down the focal length "
                             f"(+-{100 * fit.f_rel_std:.2g} %, more than {100 * MAX_F_STD:g} %): the board "
                             "is in (almost) the same pose in every view; tilt it and move it about "
                             "between views")


def solve(views: list[View], size: tuple[int, int], *, dist_model: str = "5",
          min_pairs: int = 5, factor: float = 3.0, floor_px: float = 0.1,
          max_rounds: int = 3, joint: bool = True, max_rms: float = 2.0,
          where: str | None = None) -> Solution:
    """Calibrate the rig from ``views`` (see the module docstring).

    A result that cannot be a camera is an :class:`InputError`, never a calibration: stereo
    RMS above ``max_rms`` px, or a principal point outside the image.
    """
    if dist_model not in DIST_MODELS:
        raise InputError(where, f"unknown distortion model {dist_model!r} (known: 5, rational)")
    if len(views) < min_pairs:
        raise InputError(where, f"only {len(views)} usable pairs, need at least {min_pairs}")
    used = list(views)
    dropped: list[Dropped] = []
    left, right, stereo = _fit_all(used, size, dist_model, joint, where)
    for rnd in range(1, max_rounds + 1):
        errors = np.column_stack([left.per_view, right.per_view, stereo.per_view])
        outliers = find_outliers(errors, factor, floor_px)[: max(0, len(used) - min_pairs)]
        if not outliers:
            break
        bad = {i for i, _, _ in outliers}
        dropped += [Dropped(used[i].name, reason, rnd) for i, reason, _ in outliers]
        used = [v for i, v in enumerate(used) if i not in bad]
        left, right, stereo = _fit_all(used, size, dist_model, joint, where)
    _check_sane(stereo, size, max_rms, len(used), where, (left, right))
    warnings = []
    centre = -stereo.R.T @ stereo.T
    if centre[0] < 0:
        warnings.append(
            f"the right camera is to the LEFT of the left camera (centre x = {centre[0]:.4g}, "
            f"T[0] = {stereo.T[0]:+.4g}, OpenCV X_r = R X_l + T): left and right look "
            "swapped (or the rig is mounted upside down)")
    return Solution(left, right, stereo, tuple(used), tuple(dropped), tuple(warnings))
