"""``cgavs calibrate --report DIR``: PNG plots that show whether a calibration is any good.

- ``per_view_errors.png``: per-view RMS (left, right) of the final model, with the outlier
  limit (factor x median) and the dropped/skipped views listed;
- ``coverage.png``: where the used corners fall in each image (a 2D histogram): corners only
  in the middle mean the distortion is extrapolated at the borders;
- ``rectified.png``: one pair rectified with ``cv2.stereoRectify`` and green horizontal lines;
  matching features lie on the same line when R, T and the intrinsics are right.

The folder is built with :func:`cgavs.io.atomic.atomic_dir` (complete or not there).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import cv2
import numpy as np

from cgavs.io.atomic import atomic_dir

if TYPE_CHECKING:
    from cgavs.pipelines.calibrate import CalibrationRun


def _per_view(run: CalibrationRun, path: str, plt) -> None:
    sol = run.solution
    errors = sol.stereo.per_view
    n = errors.shape[0]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.35 * n + 2), 4))
    x = np.arange(n)
    ax.bar(x - 0.2, errors[:, 0], 0.4, label="left")
    ax.bar(x + 0.2, errors[:, 1], 0.4, label="right")
    ax.axhline(sol.stereo.rms, color="k", lw=1, ls="--", label=f"stereo RMS {sol.stereo.rms:.3f}")
    ax.set_xticks(x, [v.name.split("|")[0] for v in sol.used], rotation=90, fontsize=7)
    ax.set_ylabel("per-view RMS reprojection error (px)")
    notes = [f"dropped {d.name}: {d.reason}" for d in sol.dropped]
    notes += [f"skipped {name}: {why}" for name, why in run.skipped]
    title = f"{n} views used"
    if notes:
        title += "\n" + "\n".join(notes[:4]) + ("\n..." if len(notes) > 4 else "")
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _coverage(run: CalibrationRun, path: str, plt) -> None:
    w, h = run.image_size
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, side in zip(axes, ("left", "right"), strict=True):
        pts = np.concatenate([getattr(v, f"img_{side}") for v in run.solution.used])
        bins = (16, max(4, round(16 * h / w)))
        hist, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=bins, range=[[0, w], [0, h]])
        im = ax.imshow(hist.T, extent=(0, w, h, 0), cmap="viridis", interpolation="nearest")
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1, color="w", alpha=0.5)
        empty = float((hist == 0).mean())
        ax.set_title(f"{side}: {len(pts)} corners, {empty:.0%} of cells empty", fontsize=9)
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        fig.colorbar(im, ax=ax, label="corners per cell")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def rectify_pair(run: CalibrationRun, left: np.ndarray, right: np.ndarray,
                 step: int = 32) -> np.ndarray:
    """Side-by-side rectified BGR image of one pair with horizontal lines every ``step`` px."""
    c = run.calibration
    size = tuple(c.image_size)
    R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(c.left.K, c.left.dist, c.right.K, c.right.dist,
                                                size, c.R, c.T.reshape(3, 1), alpha=0)
    out = []
    for img, K, d, Rr, P in ((left, c.left.K, c.left.dist, R1, P1),
                             (right, c.right.K, c.right.dist, R2, P2)):
        mx, my = cv2.initUndistortRectifyMap(K, d, Rr, P, size, cv2.CV_32FC1)
        rect = cv2.remap(img, mx, my, cv2.INTER_LINEAR)
        out.append(cv2.cvtColor(rect, cv2.COLOR_GRAY2BGR) if rect.ndim == 2 else rect)
    pair = np.hstack(out)
    for y in range(step // 2, pair.shape[0], step):
        cv2.line(pair, (0, y), (pair.shape[1] - 1, y), (0, 200, 0), 1)
    return pair


#: What a report folder holds (an existing folder with anything else, a user's own PNGs
#: included, is not replaced).
REPORT_FILES = ("per_view_errors.png", "coverage.png", "rectified.png")


def write_report(folder: str | os.PathLike[str], run: CalibrationRun) -> None:
    """Write the three PNGs into ``folder`` (replaced as a whole)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with atomic_dir(folder, expect=REPORT_FILES) as tmp:
        _per_view(run, str(tmp / "per_view_errors.png"), plt)
        _coverage(run, str(tmp / "coverage.png"), plt)
        if run.sample is not None:
            ok, data = cv2.imencode(".png", rectify_pair(run, *run.sample))
            if ok:
                (tmp / "rectified.png").write_bytes(data.tobytes())
