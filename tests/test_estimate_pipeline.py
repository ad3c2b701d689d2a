"""cgavs.pipelines.estimate with a fake analyser: rows, statuses, priors, jobs, bad input.

Scenes are thick 3D segments drawn with their OpenCV projection into a known rig; the fake
analyser takes the mask's second moments (the major axis of a symmetric bar is its symmetry
line), so the 3D axis must come back within a fraction of a degree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from cgavs.errors import InputError
from cgavs.io.calibration import CameraIntrinsics, StereoCalibration, write_calibration
from cgavs.io.results import read_results
from cgavs.pipelines.estimate import EstimateTruncated, run_estimate

SIZE = (320, 240)


@dataclass(frozen=True)
class FakeFeatures:
    status: str
    theta: float = math.nan
    r: float = math.nan
    score: float = math.nan
    cx: float = math.nan
    cy: float = math.nan
    mask: np.ndarray | None = None


def fake_analyser(image, camera, params, prior=None):
    """Second-moment axis of the non-black pixels; score records the prior chain length."""
    grey = image if image.ndim == 2 else image.max(axis=2)
    mask = (grey > 0).astype(np.uint8)
    m = cv2.moments(mask, binaryImage=True)
    if m["m00"] < 20:
        return FakeFeatures("no_object")
    cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
    ang = 0.5 * math.atan2(2 * m["mu11"], m["mu20"] - m["mu02"])  # major-axis direction
    theta = ang + math.pi / 2  # normal of the axis line
    theta = theta % math.pi
    u0, v0 = (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2
    r = (cx - u0) * math.cos(theta) + (cy - v0) * math.sin(theta)
    chain = 1.0 if prior is None else prior.score + 1.0
    return FakeFeatures("ok", theta, r, chain, cx, cy, mask)


def make_calib(dist=False) -> StereoCalibration:
    K = np.array([[300.0, 0, 160.5], [0, 300.0, 119.0], [0, 0, 1]])
    R, _ = cv2.Rodrigues(np.array([0.0, -0.1, 0.0]))
    c_r = np.array([0.1, 0.0, 0.0])
    d = np.array([0.01, 0, 0, 0, 0.0]) if dist else np.zeros(5)
    return StereoCalibration(SIZE, CameraIntrinsics(K, d), CameraIntrinsics(K.copy(), d), R, -R @ c_r)


def render(calib, a, b, cam):
    K = calib.left.K if cam == "left" else calib.right.K
    R, T = (np.eye(3), np.zeros(3)) if cam == "left" else (calib.R, calib.T)
    pts = np.stack([a, b]) @ R.T + T
    p = pts @ K.T
    p = p[:, :2] / p[:, 2:]
    img = np.zeros((SIZE[1], SIZE[0], 3), np.uint8)
    # an egg symmetric about the projected axis only (a bar or an ellipse has two symmetry axes)
    u = p[1] - p[0]
    nrm = np.array([-u[1], u[0]]) / np.linalg.norm(u)
    s = np.linspace(-1.0, 1.0, 41)
    w = 16.0 * np.sqrt(1 - s**2) * (1 - 0.45 * s)
    mid = 0.5 * (p[0] + p[1]) + 0.5 * s[:, None] * u
    poly = np.concatenate([mid + w[:, None] * nrm, (mid - w[:, None] * nrm)[::-1]])
    cv2.fillPoly(img, [np.round(poly * 16).astype(np.int32)], (0, 0, 255), cv2.LINE_8, 4)
    return img


def make_scenes(tmp_path, n=6, blank=None, corrupt=None, size=SIZE):
    calib = make_calib()
    (tmp_path / "scenes" / "left").mkdir(parents=True)
    (tmp_path / "scenes" / "right").mkdir(parents=True)
    truth = []
    rng = np.random.default_rng(0)
    for i in range(n):
        c = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.03, 0.03), rng.uniform(0.5, 0.7)])
        d = np.array([rng.uniform(-0.4, 0.4), 1.0, rng.uniform(-0.3, 0.3)])
        d /= np.linalg.norm(d)
        truth.append((c, d))
        for cam in ("left", "right"):
            img = render(calib, c - 0.1 * d, c + 0.1 * d, cam)
            if blank and (i, cam) in blank:
                img[:] = 0
            if size != SIZE:
                img = cv2.resize(img, size)
            path = tmp_path / "scenes" / cam / f"{i:03d}.png"
            cv2.imwrite(str(path), img)
            if corrupt and (i, cam) in corrupt:
                path.write_bytes(path.read_bytes()[:100])
    write_calibration(tmp_path / "calib.yaml", calib)
    return tmp_path / "scenes", tmp_path / "calib.yaml", truth


def test_rows_and_axis_accuracy(tmp_path):
    scenes, calib, truth = make_scenes(tmp_path)
    out = tmp_path / "refs.csv"
    summary = run_estimate(scenes, calib, out, analyser=fake_analyser)
    assert summary.rows == 6 and summary.ok == 6
    rows = read_results(out)
    assert [r["frame"] for r in rows] == list(range(6))
    for row, (c, d) in zip(rows, truth, strict=True):
        axis = np.array([row["axis_dx"], row["axis_dy"], row["axis_dz"]])
        assert math.degrees(math.acos(min(1.0, abs(axis @ d)))) < 3.0  # 320x240, 10 deg plane angle
        mass = np.array([row["mass_x"], row["mass_y"], row["mass_z"]])
        assert np.linalg.norm(np.cross(mass - c, d)) < 0.005  # on the true axis within 5 mm
        view = np.array([row["view_dx"], row["view_dy"], row["view_dz"]])
        np.testing.assert_allclose(view, mass / np.linalg.norm(mass), atol=1e-12)
        assert row["axis_dy"] < 0  # sign convention: up in the image
    # the prior chain: score counts consecutive ok frames
    assert [r["left_score"] for r in rows] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


def test_failed_sides_keep_rows_and_reset_prior(tmp_path):
    scenes, calib, _ = make_scenes(tmp_path, blank={(2, "right"), (4, "left"), (4, "right")},
                                   corrupt={(3, "left")})
    out = tmp_path / "refs.jsonl"
    summary = run_estimate(scenes, calib, out, analyser=fake_analyser)
    rows = read_results(out)
    st = [r["status"] for r in rows]
    assert st == ["ok", "ok", "no_object_right", "corrupt_left", "no_object_both", "ok"]
    assert summary.statuses == {"ok": 3, "no_object_right": 1, "corrupt_left": 1, "no_object_both": 1}
    assert rows[2]["left_theta"] is not None and rows[2]["right_theta"] is None and rows[2]["mass_x"] is None
    assert rows[3]["left_theta"] is None and rows[3]["right_theta"] is not None
    assert [r["right_score"] for r in rows] == [1.0, 2.0, None, 1.0, None, 1.0]
    assert [r["left_score"] for r in rows] == [1.0, 2.0, 3.0, None, None, 1.0]
    assert "3 ok, 3 failed" in summary.line()


@pytest.mark.parametrize("fmt", ["csv", "mcap"])
def test_jobs_give_same_bytes(tmp_path, fmt, monkeypatch):
    import cgavs.pipelines.estimate as est

    monkeypatch.setattr(est, "CHUNK", 4)  # several chunks in flight
    scenes, calib, _ = make_scenes(tmp_path, n=11, blank={(5, "left")})
    a, b = tmp_path / f"a.{fmt}", tmp_path / f"b.{fmt}"
    run_estimate(scenes, calib, a, analyser=fake_analyser, jobs=1)
    run_estimate(scenes, calib, b, analyser=fake_analyser, jobs=2)
    assert a.read_bytes() == b.read_bytes()


def test_overlay_folder(tmp_path):
    scenes, calib, _ = make_scenes(tmp_path, n=3, blank={(1, "right")})
    run_estimate(scenes, calib, tmp_path / "refs.csv", analyser=fake_analyser, overlay=tmp_path / "ov")
    files = sorted(p.name for p in (tmp_path / "ov").iterdir())
    assert files == ["000000.png", "000001.png", "000002.png"]
    img = cv2.imread(str(tmp_path / "ov" / "000000.png"))
    assert img.shape == (SIZE[1], 2 * SIZE[0], 3)
    # green detected line and red reprojected line both drawn
    assert np.any((img[..., 1] > 150) & (img[..., 0] < 80) & (img[..., 2] < 80))
    assert np.any((img[..., 2] > 200) & (img[..., 1] < 80) & (img[..., 0] < 80))


def test_image_size_mismatch_is_fatal(tmp_path):
    scenes, calib, _ = make_scenes(tmp_path, n=2, size=(330, 240))
    out = tmp_path / "refs.csv"
    msg = r"000.png: image size 330x240 does not match the calibration's 320x240"
    with pytest.raises(InputError, match=msg):
        run_estimate(scenes, calib, out, analyser=fake_analyser)
    assert not out.exists()


def test_calibration_missing_key(tmp_path):
    scenes, calib, _ = make_scenes(tmp_path, n=1)
    calib.write_text("\n".join(line for line in calib.read_text().splitlines() if not line.startswith("T:")))
    with pytest.raises(InputError, match="T: missing required key"):
        run_estimate(scenes, calib, tmp_path / "refs.csv", analyser=fake_analyser)


def test_empty_input(tmp_path):
    (tmp_path / "e" / "left").mkdir(parents=True)
    (tmp_path / "e" / "right").mkdir(parents=True)
    write_calibration(tmp_path / "calib.yaml", make_calib())
    with pytest.raises(InputError):
        run_estimate(tmp_path / "e", tmp_path / "calib.yaml", tmp_path / "refs.csv", analyser=fake_analyser)
    assert not (tmp_path / "refs.csv").exists()


def test_truncated_source_keeps_rows(tmp_path, monkeypatch):
    """A log that ends early: rows so far are written, then EstimateTruncated says how far."""
    from cgavs.io import sources
    from cgavs.io.source_types import SourceTruncated

    scenes, calib, _ = make_scenes(tmp_path, n=5)
    real = sources.open_stereo_source

    class Cut:
        def __init__(self, src):
            self.src = src
            self.length_hint = None
            self.description = "cut log"

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.src.close()

        @property
        def stats(self):
            return self.src.stats

        def __iter__(self):
            for fr in self.src:
                if fr.index == 3:
                    raise SourceTruncated("log.mcap", "truncated at byte 1234", pairs=3, stamp=2.0,
                                          offset=1234)
                yield fr

    monkeypatch.setattr(sources, "open_stereo_source", lambda *a, **k: Cut(real(*a, **k)))
    out = tmp_path / "refs.csv"
    with pytest.raises(EstimateTruncated, match=r"log.mcap: truncated at byte 1234; kept the 3 rows"):
        run_estimate(scenes, calib, out, analyser=fake_analyser)
    assert [r["frame"] for r in read_results(out)] == [0, 1, 2]


def wrong_left_analyser(image, camera, params, prior=None):
    """The fake analyser, but the left camera's line is turned by 50 degrees about the centre
    (a detector locked onto another axis); the right camera is fine."""
    f = fake_analyser(image, camera, params, prior)
    if f.status != "ok" or camera.K[0, 2] != LEFT_CX:
        return f
    theta = (f.theta + math.radians(50)) % math.pi
    u0, v0 = (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2
    r = (f.cx - u0) * math.cos(theta) + (f.cy - v0) * math.sin(theta)
    return FakeFeatures("ok", theta, r, f.score, f.cx, f.cy, f.mask)


def fake_search(image, camera, theta, cx, cy, window_deg):
    """Re-detection: the honest second-moment line if it lies in the window, else no_symmetry."""
    f = fake_analyser(image, camera, None)
    d = abs((f.theta - theta + math.pi / 2) % math.pi - math.pi / 2)
    return f if math.degrees(d) <= window_deg else FakeFeatures("no_symmetry", cx=f.cx, cy=f.cy)


LEFT_CX = 160.5  # make_calib(): both cameras share K, so tell them apart by a tweak below


def test_redetection_recovers_a_wrong_line(tmp_path):
    from cgavs.io.calibration import read_calibration

    scenes, calib_path, truth = make_scenes(tmp_path, n=5)
    calib = read_calibration(calib_path)
    K_r = calib.right.K.copy()
    K_r[0, 2] = LEFT_CX + 1e-9  # a different principal point, same images to 1e-9 px
    calib = StereoCalibration(calib.image_size, calib.left, CameraIntrinsics(K_r, calib.right.dist),
                              calib.R, calib.T)
    plain = tmp_path / "plain.csv"
    run_estimate(scenes, calib, plain, analyser=wrong_left_analyser, redetect=False)
    assert all(r["status"] == "inconsistent_planes" for r in read_results(plain))
    fixed = tmp_path / "fixed.csv"
    summary = run_estimate(scenes, calib, fixed, analyser=wrong_left_analyser, search=fake_search)
    rows = read_results(fixed)
    assert summary.ok == 5 and [r["redetected"] for r in rows] == [1.0] * 5
    for row, (_c, d) in zip(rows, truth, strict=True):
        axis = np.array([row["axis_dx"], row["axis_dy"], row["axis_dz"]])
        assert math.degrees(math.acos(min(1.0, abs(axis @ d)))) < 3.0


def test_triangulate_reproduces_chunked_estimate_bytes(tmp_path, monkeypatch):
    import cgavs.pipelines.estimate as est
    from cgavs.pipelines.triangulate import run_triangulate

    monkeypatch.setattr(est, "CHUNK", 4)
    scenes, calib, _ = make_scenes(tmp_path, n=11, blank={(5, "left")})
    a, b = tmp_path / "est.csv", tmp_path / "tri.csv"
    run_estimate(scenes, calib, a, analyser=fake_analyser)
    summary = run_triangulate(a, calib, b)
    assert summary.rows == 11 and a.read_bytes() == b.read_bytes()


def _shm_names() -> set[str]:
    from pathlib import Path

    shm = Path("/dev/shm")
    return {p.name for p in shm.iterdir()} if shm.is_dir() else set()


def test_jobs_2_images_through_shared_memory(tmp_path, monkeypatch):
    """With --jobs 2 the workers read the images from shared-memory blocks (reused from chunk to
    chunk) instead of pickles: same bytes as jobs 1, every block freed at the end."""
    import cgavs.pipelines.estimate as est
    import cgavs.pipelines.estimate_analysis as ana

    monkeypatch.setattr(est, "CHUNK", 3)
    scenes, calib, _ = make_scenes(tmp_path, n=10, blank={(4, "right")}, corrupt={(7, "left")})
    created = []
    real_pack = ana._pack

    def pack(images, free):
        got = real_pack(images, free)
        created.append(None if got is None else got[0].name)
        return got
    monkeypatch.setattr(ana, "_pack", pack)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    run_estimate(scenes, calib, a, analyser=fake_analyser, jobs=1)
    run_estimate(scenes, calib, b, analyser=fake_analyser, jobs=2)
    assert a.read_bytes() == b.read_bytes()
    assert len(created) == 8 and None not in created  # 4 chunks x 2 cameras
    assert len(set(created)) <= 6  # blocks are reused (at most 2 chunks are in flight)
    # every block this run made is gone (only its own: other tests of an xdist run, or other
    # programs, may hold blocks of their own meanwhile)
    left_over = {name.lstrip("/") for name in created} & _shm_names()
    assert not left_over, left_over


def test_shared_memory_roundtrip_in_place(monkeypatch):
    """``_pack`` + ``_worker_run_shared``: the worker sees the same pixels (colour, grey, missing),
    read-only views into the block."""
    import cgavs.pipelines.estimate_analysis as est

    rng = np.random.default_rng(1)
    images = [rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), None,
              rng.integers(0, 256, (48, 64), dtype=np.uint8)]
    seen = []

    class Chain:
        def run(self, imgs):
            seen.extend(imgs)
            return [None] * len(imgs)

    monkeypatch.setattr(est, "_WORKER_CHAIN", Chain())
    monkeypatch.setattr(est, "_ATTACHED", {})
    free: list = []
    block, descs = est._pack(images, free)
    try:
        est._worker_run_shared(block.name, descs)
        assert seen[1] is None
        for got, want in ((seen[0], images[0]), (seen[2], images[2])):
            assert got.shape == want.shape and np.array_equal(got, want) and not got.flags.writeable
        free.append(block)
        again, _ = est._pack(images[:1], free)  # smaller: the free block is reused
        assert again is block and not free
    finally:
        seen.clear()
        for b in est._ATTACHED.values():
            b.close()
        est._release(block)
