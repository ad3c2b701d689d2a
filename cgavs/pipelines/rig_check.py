"""Checks on the 3D results of a run: does the calibration belong to the images
(:class:`BehindCheck`), and do many frames fail the plane-ratio test (:func:`inconsistent_warning`)?

A visible object lies in front of the cameras, so ``ok`` rows whose ``x_Mref`` is behind the left
camera (``mass_z <= 0``, left camera frame) mean that the calibration is not the rig of these
images: the sign of ``T`` reversed, or the left and right cameras swapped. Both planes still meet
and the mass rays still have a closest point, so the geometry alone gives no error; ``cgavs
estimate`` and ``cgavs triangulate`` print one warning line instead.
"""

from __future__ import annotations

import math
from typing import Any


class BehindCheck:
    """Counts the ``ok`` rows that put ``x_Mref`` behind the left camera (``mass_z <= 0``): a
    visible object cannot be there, so the calibration is not the rig of these images (the
    sign of ``T``, or left and right swapped). Keeps two counts and the first five frames, so
    a streaming caller (``cgavs estimate``) can feed it every row."""

    def __init__(self) -> None:
        self.ok = 0
        self.behind = 0
        self.first: list[Any] = []

    def add(self, row: dict[str, Any]) -> None:
        z = row.get("mass_z")
        if row.get("status") != "ok" or z is None:
            return
        self.ok += 1
        if z <= 0:
            self.behind += 1
            if len(self.first) < 5:
                self.first.append(row["frame"])

    def warning(self, calib_name: str) -> str | None:
        """One ``cgavs: warning:`` line, or None when no ok row is behind the cameras."""
        if not self.behind:
            return None
        first = ", ".join(map(str, self.first)) + ("..." if self.behind > len(self.first) else "")
        return (f"{self.behind} of {self.ok} ok rows put x_Mref behind the cameras (mass_z <= 0; "
                f"frames {first}): is {calib_name} the rig of these images (the sign of T, left "
                "and right swapped)?")


#: :func:`inconsistent_warning` speaks up when at least this share of the frames with both lines
#: is ``inconsistent_planes`` (and at least :data:`INCONSISTENT_MIN` frames): on the synthetic
#: scenes 1-2 % are, from wrong lines of occluded views.
INCONSISTENT_SHARE = 0.2
INCONSISTENT_MIN = 3


def inconsistent_warning(statuses: dict[str, int], max_plane_ratio: float | None) -> str | None:
    """One ``cgavs: warning:`` line when many frames are ``inconsistent_planes``, else None.

    The plane-ratio test (:mod:`cgavs.vision.stereo`, step 4) is a prior on the pose: a correct
    pair's planes meet at the baseline's angle seen along the axis, ``~alpha / sin(phi)``, so an
    axis within ``asin(1 / ratio)`` of its viewing ray (42 deg at 1.5) fails it like a wrong line
    through the mass centre does, and two views cannot tell these apart. Many such frames mean
    either wrong lines or objects pointing at the rig; the warning says which option helps."""
    bad = statuses.get("inconsistent_planes", 0)
    both = bad + statuses.get("ok", 0) + statuses.get("degenerate_planes", 0)
    if not max_plane_ratio or bad < INCONSISTENT_MIN or bad < INCONSISTENT_SHARE * both:
        return None
    limit = math.degrees(math.asin(min(1.0, 1.0 / max_plane_ratio)))
    pose = (f"an object axis within ~{limit:.0f} deg of the viewing direction (pointing at the rig)"
            if max_plane_ratio > 1 else "any object axis (a ratio of 1 or less flags correct pairs too)")
    return (f"{bad} of {both} frames with both lines are inconsistent_planes: a wrong line in one camera, "
            f"or {pose}, "
            f"which the plane-ratio test (--max-plane-ratio {max_plane_ratio:g}) cannot tell apart; for "
            "such poses use --max-plane-ratio 0 (off) or a larger ratio (R: axes down to asin(1/R) "
            "from the view)")
