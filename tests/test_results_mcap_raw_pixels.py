"""The Foxglove ImageAnnotations of ``--format mcap`` are in the raw images' pixels, where
Foxglove draws them over the recording's own camera topics (red-team round 5: they were in
undistorted pixels, up to 12 px off the object for the sample rig, 50 px for a real lens).
Truth: OpenCV's own ``undistortPoints`` takes every annotation point back onto the row's
undistorted line and mass centre."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from mcap.reader import make_reader

from cgavs.cli import cli
from cgavs.io.calibration import read_calibration
from cgavs.io.results import read_results

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "sample_data" / "scenes"
CALIB = ROOT / "sample_data" / "rig.yaml"


@pytest.fixture(scope="module")
def outputs(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("rawpx")
    csv, mcap = tmp / "r.csv", tmp / "r.mcap"
    for out in (csv, mcap):
        res = CliRunner().invoke(cli, ["estimate", str(SCENES), "--calib", str(CALIB), "--color", "red",
                                       "-q", "-o", str(out)])
        assert res.exit_code == 0, res.output
    return csv, mcap


def _annotations(path: Path) -> dict[str, list[ImageAnnotations]]:
    out: dict[str, list] = {"left": [], "right": []}
    with path.open("rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            for side in out:
                if channel.topic == f"/cgavs/{side}/annotations":
                    msg = ImageAnnotations()
                    msg.ParseFromString(message.data)
                    out[side].append(msg)
    return out


def test_annotations_undistort_onto_the_rows(outputs):
    csv, mcap = outputs
    rows = read_results(csv)
    calib = read_calibration(CALIB)
    assert np.any(calib.left.dist)  # a lens with distortion, else the test proves nothing
    ann = _annotations(mcap)
    moved = 0.0
    checked = 0
    for side, cam in (("left", calib.left), ("right", calib.right)):
        assert len(ann[side]) == len(rows)
        for row, msg in zip(rows, ann[side], strict=True):
            if row[f"{side}_theta"] is None:
                continue
            th, r = row[f"{side}_theta"], row[f"{side}_r"]
            u0, v0 = (row["image_w"] - 1) / 2, (row["image_h"] - 1) / 2  # ARCHITECTURE.md: r from the centre
            line = msg.points[0]  # the detected line first
            raw = np.array([[p.x, p.y] for p in line.points])
            und = cv2.undistortPoints(raw.reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K,
                                      criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12))
            und = und.reshape(-1, 2)
            dist = (und[:, 0] - u0) * np.cos(th) + (und[:, 1] - v0) * np.sin(th) - r
            assert np.abs(dist).max() < 1e-3
            moved = max(moved, float(np.abs(raw - und).max()))
            c = msg.circles[0].position
            cu = cv2.undistortPoints(np.array([[[c.x, c.y]]]), cam.K, cam.dist, P=cam.K).reshape(2)
            assert np.hypot(cu[0] - row[f"{side}_cx"], cu[1] - row[f"{side}_cy"]) < 1e-3
            checked += 1
    assert checked >= 30 and moved > 1.0  # the raw points are off the undistorted line by > 1 px


def test_line_samples_are_numpys_linspace_per_segment():
    """The batched sampling of the annotation lines gives np.linspace's numbers exactly, also
    for segments with a coordinate that does not change (linspace's other branch)."""
    from cgavs.io._results_mcap import LINE_SAMPLES, _samples

    rng = np.random.default_rng(3)
    segs = rng.uniform(0, 640, (50, 4))
    segs[::5, 1] = segs[::5, 3]  # horizontal
    segs[1::7, 0] = segs[1::7, 2]  # vertical
    segs[2] = [10.0, 20.0, 10.0, 20.0]  # a point
    got = _samples(segs)
    for seg, pts in zip(segs, got, strict=True):
        assert np.array_equal(pts, np.linspace(seg[:2], seg[2:], LINE_SAMPLES))


def test_a_chunk_written_at_once_is_the_bytes_of_row_by_row(outputs, tmp_path):
    """``write_many`` (the annotations of all rows in one batch per camera) writes the bytes
    that one ``write`` per row writes."""
    from cgavs.io.results import ResultsWriter, calibration_cameras

    csv, _ = outputs
    rows = read_results(csv)
    cal = read_calibration(CALIB)
    outs = []
    for many in (False, True):
        path = tmp_path / f"w{many}.mcap"
        with path.open("wb") as fh:
            w = ResultsWriter(fh, "mcap", image_size=tuple(cal.image_size), cameras=calibration_cameras(cal))
            if many:
                w.write_many(rows[:7])
                w.write_many(rows[7:])
            else:
                for r in rows:
                    w.write(r)
            w.close()
        outs.append(path.read_bytes())
    assert outs[0] == outs[1]
