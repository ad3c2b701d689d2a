"""A plausible random stereo rig (``cgavs synth rig``).

The rig is returned as a :class:`~cgavs.vision.camera.StereoCalibration` with OpenCV's
conventions: pinhole ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, distortion
``[k1, k2, p1, p2, k3]`` (Brown-Conrady, mild barrel), and stereo extrinsics
``X_r = R @ X_l + T``. The right camera sits ``b`` metres to the right of the left one
(``C_r = (b, dy, dz)`` in the left frame, ``b`` in 6-12 cm) and is turned by a small
rotation (< ~1.5 deg about each axis), so ``T = -R @ C_r`` is close to ``(-b, 0, 0)``.
"""

from __future__ import annotations

import cv2
import numpy as np

from cgavs.vision.camera import CameraIntrinsics, StereoCalibration


def _camera(rng: np.random.Generator, width: int, height: int, f: float) -> CameraIntrinsics:
    scale = width / 640.0
    fx = f * rng.uniform(0.98, 1.02) * scale
    fy = fx * rng.uniform(0.995, 1.005)
    cx = (width - 1) / 2 + rng.normal(0.0, 4.0) * scale
    cy = (height - 1) / 2 + rng.normal(0.0, 4.0) * scale
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    dist = np.array([
        rng.uniform(-0.12, -0.02),   # k1: mild barrel
        rng.uniform(-0.02, 0.06),    # k2
        rng.normal(0.0, 4e-4),       # p1
        rng.normal(0.0, 4e-4),       # p2
        0.0,                         # k3
    ])
    return CameraIntrinsics(K=K, dist=dist)


def random_rig(seed: int = 0, width: int = 640, height: int = 480) -> StereoCalibration:
    """A random but plausible stereo rig; the same ``seed`` gives the same rig."""
    rng = np.random.default_rng([int(seed), 0x51A7])
    f = rng.uniform(510.0, 690.0)   # same lens model on both sides, +-2 % apart
    left = _camera(rng, width, height, f)
    right = _camera(rng, width, height, f)
    baseline = rng.uniform(0.06, 0.12)
    centre = np.array([baseline, rng.normal(0.0, 0.002), rng.normal(0.0, 0.002)])
    rvec = rng.normal(0.0, np.deg2rad(0.7), 3)
    R, _ = cv2.Rodrigues(rvec)
    T = -R @ centre
    return StereoCalibration(
        image_size=(int(width), int(height)), left=left, right=right, R=R, T=T,
        extra={"rms": 0.0, "synthetic": {"seed": int(seed), "generator": "cgavs synth rig"}},
    )
