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
also agree with the mass centres (triangulated centroid within ``MAX_MASS_OFFSET`` of
``L_Mref``). The row records which
camera was re-detected (column ``redetected``: 0 none, 1 left, 2 right). The per-camera prior
chains are not changed, so the output does not depend on ``--jobs``.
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
#: A re-detected pair must also put the triangulated mass centre within this distance (m) of
#: ``L_Mref``. On 200 synthetic frames the re-detections that ended on a wrong axis in both
#: cameras were mostly 50-150 mm off, the right ones below 35 mm (one occluded one at 96 mm).
MAX_MASS_OFFSET = 0.045


def features_search(params: Any) -> Search:
    """A :data:`Search` over :func:`cgavs.vision.features.analyse_image` with a theta window."""
    from cgavs.vision.features import Prior, analyse_image

    def search(image: np.ndarray, camera: Any, theta: float, cx: float, cy: float, window_deg: float) -> Any:
        tracking = dataclasses.replace(params.tracking, theta_window_deg=float(window_deg))
        p = dataclasses.replace(params, tracking=tracking)
        return analyse_image(image, camera, p, prior=Prior(theta=float(theta), cx=float(cx), cy=float(cy)))

    return search


@dataclass(frozen=True)
class Redetector:
    """Re-detects the inconsistent frames of a chunk (see the module docstring)."""

    search: Search
    calib: StereoCalibration
    rig: StereoRig
    stereo: StereoParams
    to_side: Callable[[Any, Any], Any]  # (features, camera) -> SideResult
    max_mass_offset: float | None = MAX_MASS_OFFSET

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
                tri = triangulate(self.rig, [[a.theta, a.r]], [[b.theta, b.r]], [[a.cx, a.cy]],
                                  [[b.cx, b.cy]], min_plane_angle=self.stereo.min_plane_angle,
                                  max_plane_ratio=ratio)
                if tri.status[0] != "ok":
                    continue
                if self.max_mass_offset is not None and not tri.mass_offset[0] <= self.max_mass_offset:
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
