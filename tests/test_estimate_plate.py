"""The plate step of `cgavs estimate` (cgavs/vision/plate.py) end to end on rendered thick plates
with exact truth: it must beat the silhouette lines in 3D, touch nothing else, and the 2D
columns must be the lines the 3D columns come from (``cgavs triangulate`` gives the same 3D)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from cgavs.io.results import read_results
from cgavs.pipelines.estimate import load_params, run_estimate
from cgavs.pipelines.triangulate import run_triangulate
from cgavs.synth.rig import random_rig
from cgavs.synth.scene import random_scene, render_scene, rig_cameras
from cgavs.vision.plate import PlateParams


@pytest.fixture(scope="module")
def plates(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object, list[np.ndarray], list[str]]:
    d = tmp_path_factory.mktemp("plates")
    (d / "left").mkdir()
    (d / "right").mkdir()
    calib = random_rig(7)
    cams = rig_cameras(calib)
    rng = np.random.default_rng(11)
    axes, kinds = [], []
    for i in range(14):
        kind = "prism" if i < 10 else ("cup", "bottle", "cone", "vase")[i - 10]
        scene = random_scene(calib, cams, rng, 0.0, kind=kind, colour="red")
        left, right = render_scene(scene, cams)
        cv2.imwrite(str(d / "left" / f"{i:04d}.png"), left.image)
        cv2.imwrite(str(d / "right" / f"{i:04d}.png"), right.image)
        axes.append(scene.obj.axis_dir)
        kinds.append(kind)
    return d, calib, axes, kinds


def _errors(rows: list[dict], axes: list[np.ndarray]) -> np.ndarray:
    out = []
    for row, a in zip(rows, axes, strict=True):
        if row["status"] != "ok":
            out.append(90.0)
            continue
        d = np.array([row["axis_dx"], row["axis_dy"], row["axis_dz"]])
        out.append(math.degrees(math.acos(min(1.0, abs(float(d @ a))))))
    return np.array(out)


def test_plate_step_beats_the_silhouette_lines_and_leaves_the_rest(plates, tmp_path: Path) -> None:
    d, calib, axes, kinds = plates
    params = load_params(None, {"color": "red"})
    run_estimate(d, calib, tmp_path / "on.csv", params=params, fps=10.0)
    off_params = dataclasses.replace(params, plate=PlateParams(enabled=False))
    run_estimate(d, calib, tmp_path / "off.csv", params=off_params, fps=10.0)
    on, off = read_results(tmp_path / "on.csv"), read_results(tmp_path / "off.csv")
    assert all(r["plate"] == 0.0 for r in off)
    prism = np.array([k == "prism" for k in kinds])
    plated = np.array([r["plate"] == 1.0 for r in on])
    assert plated[prism].sum() >= 6  # the step found most of the plates
    e_on, e_off = _errors(on, axes), _errors(off, axes)
    assert np.median(e_on[prism]) < 0.7 * np.median(e_off[prism]), (e_on[prism], e_off[prism])
    # single frames can get worse (the face's outline is noisy too), the plates as a whole not
    assert np.minimum(e_on[prism], 20).mean() < np.minimum(e_off[prism], 20).mean()
    # rows the step did not refit are the plain detector's, to the bit
    for a, b, p in zip(on, off, plated, strict=True):
        if not p:
            assert {k: v for k, v in a.items() if k != "plate"} == \
                {k: v for k, v in b.items() if k != "plate"}


def test_triangulate_reproduces_the_plate_rows(plates, tmp_path: Path) -> None:
    """The 2D columns of a plate row are the refitted lines (not the detector's), and the 3D
    columns come from them: ``cgavs triangulate`` of the file gives the same axes."""
    d, calib, _axes, _kinds = plates
    params = load_params(None, {"color": "red"})
    run_estimate(d, calib, tmp_path / "on.csv", params=params, fps=10.0)
    off_params = dataclasses.replace(params, plate=PlateParams(enabled=False))
    run_estimate(d, calib, tmp_path / "off.csv", params=off_params, fps=10.0)
    run_triangulate(tmp_path / "on.csv", calib, tmp_path / "again.csv")
    a, b = read_results(tmp_path / "on.csv"), read_results(tmp_path / "again.csv")
    off = read_results(tmp_path / "off.csv")
    assert any(r["plate"] == 1.0 for r in a)
    axis = ("axis_dx", "axis_dy", "axis_dz")
    for ra, rb, ro in zip(a, b, off, strict=True):
        assert ra["status"] == rb["status"]
        if ra["status"] == "ok":
            np.testing.assert_allclose([ra[k] for k in axis], [rb[k] for k in axis], atol=1e-9)
        if ra["plate"] == 1.0:  # refitted lines, and an axis that differs from the detector's
            assert (ra["left_theta"], ra["left_r"], ra["right_theta"], ra["right_r"]) != \
                (ro["left_theta"], ro["left_r"], ro["right_theta"], ro["right_r"])
            assert max(abs(ra[k] - ro[k]) for k in axis) > 1e-6
