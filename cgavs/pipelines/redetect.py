"""Stereo-guided re-detection of a frame whose two symmetry lines disagree (``inconsistent_planes``).

A frame is ``inconsistent_planes`` when its interpretation planes meet at more than
``max_plane_ratio`` times the angle ``alpha`` that the baseline subtends at the mass centre
(:mod:`cgavs.vision.stereo`): one detector locked onto a wrong mirror axis (a cup's handle, an
occluder, the cross axis of a squat object). Each camera in turn is assumed wrong: its line is
searched again, only within ``+-(max_plane_ratio * alpha + margin)`` of the line that the other
camera's plane predicts through this camera's mass centre
(:func:`cgavs.vision.stereo.transferred_line`), using the detector's own prior/theta-window
interface (the authors' tracking mode). The camera whose first detection scored lower is searched
first (the likelier wrong one; searching the confident one again tends to find a line that agrees
with the wrong one); the other only if that gives no consistent pair. A re-detected pair must
also agree with the mass centres (triangulated centroid within ``MAX_MASS_OFFSET`` times its
distance from the left camera centre of ``L_Mref``: a ratio, so the rule does not depend on the
calibration's length unit). The row records which
camera was re-detected (column ``redetected``: 0 none, 1 left, 2 right, 3 both). The per-camera
prior chains are not changed, so the output does not depend on ``--jobs``.

Joint candidates first (when the search offers ``analyse``, as :func:`features_search` does):
both images are analysed again without a window and each camera's coarse candidates
(:attr:`cgavs.vision.features.ImageFeatures.alternatives`, its detected line first) are paired
across the cameras. Every pair is triangulated; those consistent under a loosened ratio
(coarse lines are +-1.5 degrees) are tried in order of the summed perspective mirror cost: a
candidate other than the detected line is re-detected in a +-``JOINT_WINDOW_DEG`` window around
it, and the first pair that passes the full test (ratio and mass offset) wins. This recovers
frames in which *both* first lines are wrong (an occluder cut both silhouettes), which the
one-camera-at-a-time search cannot: it only looks near the line the other, wrong, camera
predicts. Without a consistent joint pair the one-camera search below runs as before.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cgavs.io.calibration import StereoCalibration
from cgavs.vision.stereo import INCONSISTENT, StereoParams, StereoRig, transferred_line, triangulate

#: ``search(image, camera, theta, cx, cy, window_deg) -> features`` (the analyser's result type).
Search = Callable[[np.ndarray, Any, float, float, float, float], Any]

#: Extra half width (degrees) of the re-detection window beyond ``max_plane_ratio * alpha``.
MARGIN_DEG = 2.0
#: A re-detected pair must also put the triangulated mass centre within this fraction of its
#: distance from the left camera centre of ``L_Mref`` (unit-free). On 200 synthetic frames at
#: 0.5-0.8 m the re-detections that ended on a wrong axis in both cameras were mostly 50-150 mm
#: off, the right ones below 35 mm (one occluded one at 96 mm); 0.07 is 35-56 mm there.
MAX_MASS_OFFSET = 0.07
#: Half width (degrees) of the re-detection window around a coarse joint candidate.
JOINT_WINDOW_DEG = 2.0
#: Coarse candidate pairs are screened with ``max_plane_ratio`` times this (their lines are only
#: known to a coarse bin).
JOINT_SCREEN = 1.5
#: At most this many screened pairs are re-detected and tested in full.
JOINT_TRIES = 3


@dataclass(frozen=True)
class FeatureSearch:
    """A :data:`Search` over :func:`cgavs.vision.features.analyse_image` with a theta window
    (``__call__``), and ``analyse(image, camera, cx, cy)``: the global search (no window) whose
    ``alternatives`` feed the joint step."""

    params: Any

    def __call__(self, image: np.ndarray, camera: Any, theta: float, cx: float, cy: float,
                 window_deg: float) -> Any:
        from cgavs.vision.features import Prior, analyse_image

        # the window seeds the search; the refinement may leave it (the pair is checked after)
        tracking = dataclasses.replace(self.params.tracking, theta_window_deg=float(window_deg),
                                       hold_window=False)
        p = dataclasses.replace(self.params, tracking=tracking)
        return analyse_image(image, camera, p, prior=Prior(theta=float(theta), cx=float(cx), cy=float(cy)))

    def analyse(self, image: np.ndarray, camera: Any, cx: float, cy: float) -> Any:
        from cgavs.vision.features import Prior, analyse_image

        tracking = dataclasses.replace(self.params.tracking, theta_window_deg=None)
        p = dataclasses.replace(self.params, tracking=tracking)
        return analyse_image(image, camera, p, prior=Prior(cx=float(cx), cy=float(cy)))


def features_search(params: Any) -> FeatureSearch:
    """A :class:`FeatureSearch` over :func:`cgavs.vision.features.analyse_image`."""
    return FeatureSearch(params)


def _candidates(feat: Any) -> list[tuple[float, float, float, bool]]:
    """``(theta, r, cost, is_detected_line)``: the detected line, then its other coarse candidates
    (those not within 2 degrees and 6 px of it)."""
    if getattr(feat, "status", None) != "ok" or not math.isfinite(getattr(feat, "cost", math.nan)):
        return []
    out = [(float(feat.theta), float(feat.r), float(feat.cost), True)]
    for th, r, c in getattr(feat, "alternatives", ()):
        d = abs((th - feat.theta + math.pi / 2) % math.pi - math.pi / 2)
        dr = r - feat.r if abs(th - feat.theta) < math.pi / 2 else r + feat.r  # folded: r flips at the wrap
        if not (d < math.radians(2.0) and abs(dr) < 6):
            out.append((float(th), float(r), float(c), False))
    return out


@dataclass(frozen=True)
class Redetector:
    """Re-detects the inconsistent frames of a chunk (see the module docstring)."""

    search: Search
    calib: StereoCalibration
    rig: StereoRig
    stereo: StereoParams
    to_side: Callable[[Any, Any], Any]  # (features, camera) -> SideResult
    max_mass_offset: float | None = MAX_MASS_OFFSET

    def _test(self, lines_l: Any, lines_r: Any, centres_l: Any, centres_r: Any, ratio: float) -> Any:
        """:func:`triangulate` without its reprojection (steps 6-7): the status and the mass
        offset are all a consistency test reads."""
        return triangulate(self.rig, lines_l, lines_r, centres_l, centres_r,
                           min_plane_angle=self.stereo.min_plane_angle, max_plane_ratio=ratio,
                           reproject=False)

    def _consistent(self, a: Any, b: Any, ratio: float, mass: bool) -> bool:
        tri = self._test([[a.theta, a.r]], [[b.theta, b.r]], [[a.cx, a.cy]], [[b.cx, b.cy]], ratio)
        if tri.status[0] != "ok":
            return False
        return not mass or self._mass_agrees(tri)

    def _mass_agrees(self, tri: Any) -> bool:
        """``mass_offset <= max_mass_offset * |mass_raw|`` (the centroid ray midpoint's depth
        scale; always true when the limit is None)."""
        if self.max_mass_offset is None:
            return True
        limit = self.max_mass_offset * float(np.linalg.norm(tri.mass_raw[0]))
        return bool(tri.mass_offset[0] <= limit)

    def _joint(self, frame: Any, left: Any, right: Any, ratio: float) -> tuple[Any, Any, int] | None:
        """The joint step of the module docstring: ``(left, right, code)`` or None."""
        analyse = getattr(self.search, "analyse", None)
        if analyse is None or not all(math.isfinite(v) for v in (left.cx, left.cy, right.cx, right.cy)):
            return None
        fl = analyse(frame.left, self.calib.left, left.cx, left.cy)
        fr = analyse(frame.right, self.calib.right, right.cx, right.cy)
        cl, cr = _candidates(fl), _candidates(fr)
        if not cl or not cr:
            return None
        pl = [(a, b) for a in range(len(cl)) for b in range(len(cr))]
        lines_l = np.array([cl[a][:2] for a, _ in pl])
        lines_r = np.array([cr[b][:2] for _, b in pl])
        n = len(pl)
        tri = self._test(lines_l, lines_r, np.tile([[fl.cx, fl.cy]], (n, 1)),
                         np.tile([[fr.cx, fr.cy]], (n, 1)), ratio * JOINT_SCREEN)
        ok = [q for q in range(n) if tri.status[q] == "ok"]
        ok.sort(key=lambda q: cl[pl[q][0]][2] + cr[pl[q][1]][2])
        for q in ok[:JOINT_TRIES]:
            a, b = pl[q]
            got = []
            for cand, feat, image, camera in ((cl[a], fl, frame.left, self.calib.left),
                                               (cr[b], fr, frame.right, self.calib.right)):
                if not cand[3]:
                    feat = self.search(image, camera, cand[0], feat.cx, feat.cy, JOINT_WINDOW_DEG)
                side = self.to_side(feat, camera)
                if side.status != "ok" or not (math.isfinite(side.theta) and math.isfinite(side.r)):
                    break
                got.append(side)
            if len(got) == 2 and self._consistent(got[0], got[1], ratio, True):
                code = (0 if cl[a][3] else 1) + (0 if cr[b][3] else 2)
                return got[0], got[1], code
        return None

    def apply(self, frames: list, lefts: list, rights: list, rows: list[dict],
              ref: Any, idx: np.ndarray) -> tuple[list, list, dict[int, int]]:
        """New ``lefts``/``rights`` with the winning re-detections, and ``{chunk index: 1|2}``."""
        if ref is None or not self.stereo.max_plane_ratio:
            return lefts, rights, {}
        lefts, rights = list(lefts), list(rights)
        which: dict[int, int] = {}
        ratio = float(self.stereo.max_plane_ratio)
        for k, i in enumerate(idx):
            i = int(i)
            if ref.status[k] != INCONSISTENT or frames[i].left is None or frames[i].right is None:
                continue
            alpha = float(ref.baseline_angle[k])
            if not math.isfinite(alpha):
                continue
            joint = self._joint(frames[i], lefts[i], rights[i], ratio)
            if joint is not None:
                lefts[i], rights[i], which[i] = joint
                continue
            window = math.degrees(ratio * alpha) + MARGIN_DEG
            best = None
            # the camera with the less confident first detection is the likelier wrong one: search
            # it again first, and the other only if that gives no consistent pair
            sl = lefts[i].score if math.isfinite(lefts[i].score) else 0.0
            sr = rights[i].score if math.isfinite(rights[i].score) else 0.0
            order = (("left", 1), ("right", 2)) if sl <= sr else (("right", 2), ("left", 1))
            for side, code in order:
                if best is not None:
                    break
                mine, other = (lefts[i], rights[i]) if side == "left" else (rights[i], lefts[i])
                theta0, _r0 = transferred_line(self.rig, side, [[other.theta, other.r]], [[mine.cx, mine.cy]])
                camera = self.calib.left if side == "left" else self.calib.right
                image = frames[i].left if side == "left" else frames[i].right
                feat = self.search(image, camera, float(theta0[0]), mine.cx, mine.cy, window)
                new = self.to_side(feat, camera)
                if new.status != "ok" or not (math.isfinite(new.theta) and math.isfinite(new.r)):
                    continue
                a, b = (new, rights[i]) if side == "left" else (lefts[i], new)
                if not self._consistent(a, b, ratio, True):
                    continue
                best = (side, code, new)
            if best is not None:
                side, code, new = best
                if side == "left":
                    lefts[i] = new
                else:
                    rights[i] = new
                which[i] = code
        return lefts, rights, which
