"""Does a calibration belong to the images? A check on the 3D results of a run.

A visible object lies in front of the cameras, so ``ok`` rows whose ``x_Mref`` is behind the left
camera (``mass_z <= 0``, left camera frame) mean that the calibration is not the rig of these
images: the sign of ``T`` reversed, or the left and right cameras swapped. Both planes still meet
and the mass rays still have a closest point, so the geometry alone gives no error; ``cgavs
estimate`` and ``cgavs triangulate`` print one warning line instead.
"""

from __future__ import annotations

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
