"""The stereo calibration file (YAML), written by ``cgavs calibrate`` and ``cgavs synth rig``.

Format (ARCHITECTURE.md)::

    image_size: [w, h]
    left:  {K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dist: [k1, k2, p1, p2, k3, ...]}
    right: {K: ..., dist: ...}
    R: 3x3          # OpenCV stereo extrinsics: X_right = R @ X_left + T
    T: [tx, ty, tz] # metres
    rms: ...        # optional, and anything else the writer adds (per_view, board, motor, ...)

Readers need only ``image_size``, ``K``, ``dist``, ``R`` and ``T`` and derive the rest, so a
calibration made by another tool can be typed in by hand. Floats are written with
``repr`` precision, so a file reads back exactly what was written.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import yaml

from cgavs.errors import InputError
from cgavs.io.atomic import atomic_write_text
from cgavs.io.config import load_yaml
from cgavs.vision.camera import CameraIntrinsics, StereoCalibration

__all__ = [
    "CameraIntrinsics", "StereoCalibration", "calibration_from_dict", "calibration_to_dict",
    "dump_calibration", "read_calibration", "write_calibration",
]


def _has_bool(data: Any) -> bool:
    """``True``/``False`` anywhere in a nested list (numpy would read them as 1.0 / 0.0)."""
    if isinstance(data, bool):
        return True
    return isinstance(data, list | tuple) and any(_has_bool(v) for v in data)


def _matrix(data: Any, shape: tuple[int, ...], path: Any, key: str) -> np.ndarray:
    if _has_bool(data):
        raise InputError(path, f"{key}: expected numbers, got true/false")
    try:
        arr = np.asarray(data, dtype=float)
    except (TypeError, ValueError):
        raise InputError(path, f"{key}: expected numbers of shape {shape}, got {data!r}") from None
    if arr.shape != shape:
        raise InputError(path, f"{key}: expected shape {list(shape)}, got {list(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        raise InputError(path, f"{key}: contains non-finite values")
    return arr


#: Largest condition number of a camera matrix: about ``fx`` for a real camera (~1e3), so
#: only values no camera has (``fx: 1e-300``, ``s: 1e15``) are refused; they gave numpy
#: overflow warnings and meaningless 3D instead of an error.
MAX_K_CONDITION = 1e12
#: Largest baseline component, in the unit of ``T`` (the board's square unit).
MAX_BASELINE = 1e9
#: Largest ``image_size`` side (px): the readers allocate per-pixel tables of that size
#: (undistortion maps, rendered images), so a typo of 10^12 px was a MemoryError later.
MAX_IMAGE_SIDE = 100_000


def _condition(K: np.ndarray) -> float:
    """The 2-norm condition number of ``K`` (``inf`` when it cannot be computed)."""
    with np.errstate(all="ignore"):
        cond = float(np.linalg.cond(K))
    return cond if np.isfinite(cond) else float("inf")


def _camera(data: Any, path: Any, name: str) -> CameraIntrinsics:
    if not isinstance(data, dict):
        raise InputError(path, f"{name}: expected a mapping with K and dist")
    for key in ("K", "dist"):
        if key not in data:
            raise InputError(path, f"{name}.{key}: missing required key")
    K = _matrix(data["K"], (3, 3), path, f"{name}.K")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1) > 1e-9 or np.any(K[[1, 2, 2], [0, 0, 1]] != 0):
        raise InputError(path, f"{name}.K: not a camera matrix [[fx,s,cx],[0,fy,cy],[0,0,1]]")
    cond = _condition(K)
    if not cond < MAX_K_CONDITION:
        raise InputError(path, f"{name}.K: nearly singular (condition number {cond:.3g}; "
                               "fx, fy, s, cx, cy are pixels)")
    try:
        if _has_bool(data["dist"]):
            raise ValueError
        dist = np.asarray(data["dist"], dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(path, f"{name}.dist: expected a list of numbers") from None
    if dist.size not in (0, 4, 5, 8, 12, 14):
        raise InputError(path, f"{name}.dist: expected 0, 4, 5, 8, 12 or 14 numbers, got {dist.size}")
    bad = np.flatnonzero(~np.isfinite(dist))
    if bad.size:
        raise InputError(path, f"{name}.dist[{bad[0]}]: not a finite number ({dist[bad[0]]})")
    return CameraIntrinsics(K=K, dist=dist)


def calibration_from_dict(data: Any, path: str | os.PathLike[str] | None = None) -> StereoCalibration:
    """Validate a parsed calibration mapping (see the module docstring)."""
    if not isinstance(data, dict):
        raise InputError(path, "not a calibration file: expected a YAML mapping")
    for key in ("image_size", "left", "right", "R", "T"):
        if key not in data:
            raise InputError(path, f"{key}: missing required key")
    size = data["image_size"]
    if (not isinstance(size, (list, tuple)) or len(size) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
        raise InputError(path, f"image_size: expected [width, height] in pixels, got {size!r}")
    if max(size) > MAX_IMAGE_SIDE:  # (a 10^12-pixel side was read, then allocated per image)
        raise InputError(path, f"image_size: {size[0]}x{size[1]} px: a side above {MAX_IMAGE_SIDE} px "
                               "is not a camera image")
    R = _matrix(data["R"], (3, 3), path, "R")
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise InputError(path, "R: not a rotation matrix")
    T = _matrix(data["T"], (3,), path, "T")
    if np.abs(T).max() > MAX_BASELINE:
        raise InputError(path, f"T: baseline component {np.abs(T).max():.3g} is larger than "
                               f"{MAX_BASELINE:g} (the unit of the board's square)")
    if not np.linalg.norm(T) > 0:  # both cameras at one point: nothing can be triangulated
        raise InputError(path, "T: zero baseline (the two cameras coincide)")
    extra = {k: v for k, v in data.items() if k not in ("image_size", "left", "right", "R", "T")}
    return StereoCalibration(
        image_size=(int(size[0]), int(size[1])),
        left=_camera(data["left"], path, "left"),
        right=_camera(data["right"], path, "right"),
        R=R, T=T, extra=extra,
    )


def read_calibration(path: str | os.PathLike[str]) -> StereoCalibration:
    """Read and validate a calibration YAML file."""
    return calibration_from_dict(load_yaml(path), path)


def _plain(value: Any) -> Any:
    """numpy values -> plain Python lists/floats for YAML."""
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def calibration_to_dict(calib: StereoCalibration) -> dict[str, Any]:
    """The YAML mapping of ``calib`` (required keys first, then ``extra``)."""
    out: dict[str, Any] = {
        "image_size": [int(calib.image_size[0]), int(calib.image_size[1])],
        "left": {"K": _plain(calib.left.K), "dist": _plain(calib.left.dist)},
        "right": {"K": _plain(calib.right.K), "dist": _plain(calib.right.dist)},
        "R": _plain(calib.R),
        "T": _plain(calib.T),
    }
    out.update(_plain(calib.extra))
    return out


def dump_calibration(calib: StereoCalibration) -> str:
    """YAML text of ``calib``; floats keep full precision so reading gives the same values."""
    return yaml.safe_dump(calibration_to_dict(calib), sort_keys=False, default_flow_style=None,
                          width=120)


def write_calibration(path: str | os.PathLike[str], calib: StereoCalibration) -> None:
    """Write ``calib`` atomically."""
    atomic_write_text(path, dump_calibration(calib))
