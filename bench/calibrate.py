"""Benchmark of ``cgavs calibrate``: detection and solving timed separately.

    python bench/calibrate.py            # 13 OpenCV pairs + 40 synthetic pairs
    python bench/calibrate.py --quick    # 13 OpenCV pairs + 12 synthetic pairs

Sets: OpenCV's 13 real stereo pairs (tests/data/opencv_stereo, 640x480 JPEG) and 40
synthetic 640x480 pairs rendered from a known rig (tests/test_calibrate_render.py; the
rendering is not timed). For each set: corner detection with 1 and with 2 worker
processes (the 2-worker time includes starting the pool, as a user sees it; the ratio
jobs2/jobs1 is the figure to compare across machines), the classic detector against
findChessboardCornersSB, and the solver (per-camera, stereo, joint refinement, outlier
rounds). Accuracy is printed too: against plain OpenCV on the same detections (real set)
and against the truth (synthetic set). Times are the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_calibrate_render import (  # noqa: E402
    chessboard_outline,
    chessboard_texture,
    default_rig,
    random_poses,
    render,
)

from cgavs.io.sources import open_stereo_source  # noqa: E402
from cgavs.pipelines.calibrate import (  # noqa: E402
    CalibrateOptions,
    calibrate_detections,
    detect_pairs,
)
from cgavs.vision.board import BoardSpec  # noqa: E402


class Frame:
    def __init__(self, index: int, left: np.ndarray, right: np.ndarray) -> None:
        self.index, self.left, self.right, self.error, self.ok = index, left, right, None, True
        self.left_name, self.right_name = f"l{index:02d}", f"r{index:02d}"


def best(fn, repeat: int) -> tuple[float, object]:
    out, times = None, []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def bench_set(name: str, frames: list, spec: BoardSpec, repeat: int) -> tuple:
    n = len(frames)
    t1, found = best(lambda: detect_pairs(frames, spec, jobs=1), repeat)
    t2, found2 = best(lambda: detect_pairs(frames, spec, jobs=2), repeat)
    dets, size, dets2 = found.pairs, found.image_size, found2.pairs
    assert all(np.array_equal(a.left.corners, b.left.corners) for a, b in zip(dets, dets2,
                                                                             strict=True))
    sb = BoardSpec(spec.kind, spec.cols, spec.rows, spec.square, detector="sb")
    t_sb, _ = best(lambda: detect_pairs(frames, sb, jobs=1), 1)
    t_sb2, _ = best(lambda: detect_pairs(frames, sb, jobs=2), 1)
    ts, (calib, solution, _) = best(
        lambda: calibrate_detections(dets, size, spec, CalibrateOptions()), repeat)
    print(f"{name}: {n} pairs")
    print(f"  detect  jobs=1 {t1:6.2f} s ({1000 * t1 / n:5.1f} ms/pair)   jobs=2 {t2:6.2f} s"
          f"   ratio jobs2/jobs1 {t2 / t1:.2f}")
    print(f"  detect  SB-first jobs=1 {t_sb:6.2f} s   jobs=2 {t_sb2:6.2f} s   ratio jobs2/jobs1 "
          f"{t_sb2 / t_sb:.2f}   ratio SB/classic (jobs=1) {t_sb / t1:.2f}")
    print(f"  solve   {ts:6.2f} s   ({len(solution.used)} used, {len(solution.dropped)} dropped,"
          f" joint refinement {'kept' if solution.stereo.joint else 'rejected'})")
    return dets, size, calib


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="12 synthetic pairs instead of 40")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    cv2.setNumThreads(1)

    spec = BoardSpec("chessboard", 9, 6, 1.0)
    with open_stereo_source(ROOT / "tests" / "data" / "opencv_stereo") as source:
        frames = list(source)
    dets, size, calib = bench_set("OpenCV stereo set", frames, spec, args.repeat)
    obj = [spec.object_points().astype(np.float32)] * len(dets)
    left = [p.left.corners.astype(np.float32) for p in dets]
    right = [p.right.corners.astype(np.float32) for p in dets]
    _, K1, d1, _, _ = cv2.calibrateCamera(obj, left, size, None, None)
    _, K2, d2, _, _ = cv2.calibrateCamera(obj, right, size, None, None)
    rms_cv, *_, T_cv, _, _ = cv2.stereoCalibrate(obj, left, right, K1, d1, K2, d2, size,
                                                flags=cv2.CALIB_FIX_INTRINSIC)
    ex = calib.extra
    print(f"  accuracy: RMS left/right/stereo {ex['rms_per_camera']['left']:.3f} / "
          f"{ex['rms_per_camera']['right']:.3f} / {ex['rms']:.3f} px (plain OpenCV stereo "
          f"{rms_cv:.3f}); fx {calib.left.fx:.1f} / {calib.right.fx:.1f} (OpenCV "
          f"{K1[0, 0]:.1f} / {K2[0, 0]:.1f}); baseline {calib.baseline:.4f} squares "
          f"(OpenCV {np.linalg.norm(T_cv):.4f}, ratio {calib.baseline / np.linalg.norm(T_cv):.4f})")

    n = 12 if args.quick else 40
    rig = default_rig()
    tex = chessboard_texture(9, 6, 0.025)
    poses = random_poses(rig, chessboard_outline(9, 6, 0.025), n, seed=42)
    synth = [Frame(k, render(rig, "left", tex, R, t, seed=2 * k),
                   render(rig, "right", tex, R, t, seed=2 * k + 1))
             for k, (R, t) in enumerate(poses)]
    spec = BoardSpec("chessboard", 9, 6, 0.025)
    _, _, calib = bench_set("synthetic set", synth, spec, args.repeat)
    k_err = max(float(np.max(np.abs(c.K[[0, 1, 0, 1], [0, 1, 2, 2]] / K[[0, 1, 0, 1], [0, 1, 2, 2]]
                                    - 1))) for c, K in ((calib.left, rig.K_left),
                                                        (calib.right, rig.K_right)))
    rot = np.degrees(np.linalg.norm(cv2.Rodrigues(calib.R @ rig.R.T)[0]))
    print(f"  truth: worst K entry error {100 * k_err:.3f} %, baseline error "
          f"{100 * (calib.baseline / np.linalg.norm(rig.T) - 1):+.3f} %, rotation error "
          f"{rot:.4f} deg, stereo RMS {calib.extra['rms']:.3f} px")


if __name__ == "__main__":
    main()
