"""A calibrated stereo rig as plain data: intrinsics per camera and the OpenCV extrinsics.

Core modules (vision, synth) take these; reading and writing the calibration YAML is
:mod:`cgavs.io.calibration`'s job.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics ``K`` (3x3) and OpenCV distortion coefficients ``dist``."""

    K: np.ndarray
    dist: np.ndarray

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def principal_point(self) -> tuple[float, float]:
        return float(self.K[0, 2]), float(self.K[1, 2])


@dataclass(frozen=True)
class StereoCalibration:
    """A calibrated stereo rig; the left camera frame is the world frame.

    ``R``, ``T`` follow OpenCV: a point with coordinates ``X_l`` in the left camera frame has
    ``X_r = R @ X_l + T`` in the right one, so ``X_l = R.T @ (X_r - T)`` and the right
    camera centre in the left frame is ``-R.T @ T``.
    """

    image_size: tuple[int, int]
    left: CameraIntrinsics
    right: CameraIntrinsics
    R: np.ndarray
    T: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def right_centre(self) -> np.ndarray:
        """Right camera centre in the left (world) frame, ``-R^T T``."""
        return -self.R.T @ self.T

    @property
    def baseline(self) -> float:
        """Distance between the camera centres, ``|T|``."""
        return float(np.linalg.norm(self.T))
