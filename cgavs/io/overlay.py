"""``--overlay DIR``: one PNG per stereo frame, left and right side by side.

Drawn on the undistorted images (``cv2.undistort`` with the same ``K``, so the 2D columns'
undistorted pixels land where they belong; a camera without distortion is drawn as is):
the mask outline (yellow), the detected symmetry line (green), the image of the 3D line
``L_Mref`` (red, eqs. 30-31 as a perspective projection) and the mass centre (cyan), with the
frame number and status. Files are ``NNNNNN.png`` by frame index; the folder appears
atomically when the run ends (:func:`cgavs.io.atomic.atomic_dir`).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cgavs.io.atomic import atomic_dir, full_disk_names
from cgavs.io.calibration import StereoCalibration
from cgavs.vision.image_lines import line_segment_in_image

YELLOW, GREEN, RED, CYAN, WHITE = (0, 255, 255), (0, 200, 0), (0, 0, 255), (255, 255, 0), (255, 255, 255)


def _bgr(img: np.ndarray | None, size: tuple[int, int]) -> np.ndarray:
    if img is None:
        return np.zeros((size[1], size[0], 3), np.uint8)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    return img.copy()


def _line(canvas: np.ndarray, theta: Any, r: Any, color: tuple[int, int, int], thickness: int) -> None:
    if theta is None or r is None:
        return
    h, w = canvas.shape[:2]
    seg = line_segment_in_image(np.array(theta), np.array(r), (w, h))
    if np.all(np.isfinite(seg)):
        p = np.round(seg * 16).astype(int)  # 4 fractional bits
        cv2.line(canvas, (int(p[0]), int(p[1])), (int(p[2]), int(p[3])), color, thickness, cv2.LINE_AA, 4)


def draw_side(image: np.ndarray | None, camera: Any, size: tuple[int, int], side: str, res: Any,
              row: dict) -> np.ndarray:
    """One camera's panel."""
    canvas = _bgr(image, size)
    if image is not None and camera.dist.size and np.any(camera.dist != 0):
        canvas = cv2.undistort(canvas, camera.K, camera.dist)
    if res is not None and getattr(res, "outline", None) is not None and len(res.outline) >= 2:
        pts = np.round(np.asarray(res.outline) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(canvas, [pts], True, YELLOW, 1, cv2.LINE_AA, 4)
    _line(canvas, row.get(f"{side}_theta"), row.get(f"{side}_r"), GREEN, 2)
    _line(canvas, row.get(f"{side}_reproj_theta"), row.get(f"{side}_reproj_r"), RED, 1)
    cx, cy = row.get(f"{side}_cx"), row.get(f"{side}_cy")
    if cx is not None and cy is not None:
        cv2.circle(canvas, (int(round(cx * 16)), int(round(cy * 16))), 5 * 16, CYAN, 2, cv2.LINE_AA, 4)
    return canvas


def render_overlay(left: np.ndarray | None, right: np.ndarray | None, calib: StereoCalibration,
                   left_res: Any, right_res: Any, row: dict) -> np.ndarray:
    """The side-by-side BGR overlay of one frame."""
    size = tuple(calib.image_size)
    a = draw_side(left, calib.left, size, "left", left_res, row)
    b = draw_side(right, calib.right, size, "right", right_res, row)
    out = np.concatenate([a, b], axis=1)
    cv2.putText(out, f"frame {row['frame']}  {row['status']}", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55,
                WHITE, 1, cv2.LINE_AA)
    return out


#: What an overlay folder holds: ``NNNNNN.png`` (six or more digits). An existing folder with
#: anything else, such as a camera's ``0000.png`` or ``IMG_1.png``, is not replaced.
OVERLAY_FILES = ("[0-9][0-9][0-9][0-9][0-9][0-9]*.png",)


class OverlayWriter:
    """Writes overlays into a folder that is moved into place by :meth:`finish`."""

    def __init__(self, path: str | os.PathLike[str], calib: StereoCalibration) -> None:
        self.calib = calib
        self.path = path
        self._ctx = atomic_dir(path, expect=OVERLAY_FILES)
        self.dir = self._ctx.__enter__()
        self.count = 0

    def write_chunk(self, frames: list, lefts: list, rights: list, rows: list[dict]) -> None:
        for fr, a, b, row in zip(frames, lefts, rights, rows, strict=True):
            img = render_overlay(fr.left, fr.right, self.calib, a, b, row)
            ok, buf = cv2.imencode(".png", img)
            if ok:
                name = f"{int(fr.index):06d}.png"
                # a full disk names this PNG as it will be in the overlay folder (the caller's
                # results file is open around this call and would otherwise be blamed)
                with full_disk_names(Path(self.path) / name):
                    (self.dir / name).write_bytes(buf.tobytes())
                self.count += 1

    def finish(self) -> None:
        self._ctx.__exit__(None, None, None)

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            err = RuntimeError("aborted")
            self._ctx.__exit__(RuntimeError, err, None)
