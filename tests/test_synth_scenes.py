"""Scene truth checked against the rendered pixels, independently of the truth code.

* Symmetry: the unoccluded object mask, taken to undistorted pixels with OpenCV's own
  ``initUndistortRectifyMap`` and mirrored about the truth line ``[theta, r]`` with
  ``cv2.remap``, must overlap itself (IoU); a line turned by 5 degrees must score clearly
  worse, so the check can fail.
* Colour: object pixels have the truth hue in OpenCV HSV; distractors do not.
* Files: deterministic bytes, MCAP content (raw left, JPEG right, stamps, one dropped frame).
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from cgavs.io.calibration import CameraIntrinsics, StereoCalibration
from cgavs.pipelines.synth import synth_scenes
from cgavs.synth.rig import random_rig
from cgavs.synth.scene import random_scene, render_scene, rig_cameras, scene_truth


def _mirror_iou(mask: np.ndarray, theta: float, r: float) -> float:
    """IoU of ``mask`` and its mirror image about the line (x-u0)cos + (y-v0)sin = r."""
    h, w = mask.shape
    u0, v0 = (w - 1) / 2, (h - 1) / 2
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    c, s = np.float32(np.cos(theta)), np.float32(np.sin(theta))
    dist = (xx - u0) * c + (yy - v0) * s - np.float32(r)
    mx, my = xx - 2 * dist * c, yy - 2 * dist * s
    m = mask.astype(np.uint8)
    mirrored = cv2.remap(m, mx, my, cv2.INTER_NEAREST, borderValue=0).astype(bool)
    inter = np.logical_and(mirrored, mask).sum()
    union = np.logical_or(mirrored, mask).sum()
    return float(inter / union)


def _undistort_mask(mask: np.ndarray, cam: CameraIntrinsics) -> np.ndarray:
    h, w = mask.shape
    m1, m2 = cv2.initUndistortRectifyMap(cam.K, cam.dist, None, cam.K, (w, h), cv2.CV_32FC1)
    return cv2.remap(mask.astype(np.uint8), m1, m2, cv2.INTER_NEAREST).astype(bool)


@pytest.fixture(scope="module")
def rig() -> StereoCalibration:
    return random_rig(3)


@pytest.mark.parametrize("kind,seed", [("bottle", 1), ("cone", 2), ("cup", 3), ("vase", 4),
                                       ("prism", 5), ("prism", 6)])
def test_mask_is_mirror_symmetric_about_truth_line(rig, kind, seed):
    cams = rig_cameras(rig)
    scene = random_scene(rig, cams, np.random.default_rng([99, seed]), occlusion_prob=0.0, kind=kind)
    views = render_scene(scene, cams)
    truth = scene_truth(scene, cams)
    for side, view, cam in (("left", views[0], rig.left), ("right", views[1], rig.right)):
        mask = _undistort_mask(view.object_full, cam)
        assert mask.sum() > 1500
        theta, r = truth[f"{side}_line"]
        iou = _mirror_iou(mask, theta, r)
        # revolution: exact symmetry (pixel aliasing only); plate: camera a few cm off its plane
        assert iou > (0.93 if kind != "prism" else 0.85), (side, iou)
        # a line turned by 5 degrees about the mask centre must be clearly worse
        ys, xs = np.nonzero(mask)
        p = np.array([xs.mean() - (mask.shape[1] - 1) / 2, ys.mean() - (mask.shape[0] - 1) / 2])
        th2 = theta + np.deg2rad(5)
        r2 = p @ [np.cos(th2), np.sin(th2)]
        r_self = p @ [np.cos(theta), np.sin(theta)]
        assert _mirror_iou(mask, th2, r2 + (r - r_self)) < iou - 0.05


def test_truth_geometry_is_consistent(rig):
    cams = rig_cameras(rig)
    for seed in range(6):
        scene = random_scene(rig, cams, np.random.default_rng([7, seed]))
        t = scene_truth(scene, cams)
        d = np.array(t["axis_dir"])
        assert abs(np.linalg.norm(d) - 1) < 1e-12
        ends = np.array(t["axis_ends"])
        assert np.allclose(np.cross(ends[1] - ends[0], d), 0, atol=1e-12)
        c = np.array(t["mass_centre"])
        assert np.linalg.norm(np.cross(c - ends[0], d)) < 1e-9        # centroid on the axis
        assert 0.5 <= c[2] <= 0.8 + 1e-9
        assert 0 <= t["left_line"][0] < np.pi and 0 <= t["right_line"][0] < np.pi
        # the projected ends lie on the truth line (undistorted pixels, centred coordinates)
        for side, cam in (("left", rig.left), ("right", rig.right)):
            X = ends if side == "left" else ends @ rig.R.T + rig.T
            px = (X[:, :2] / X[:, 2:]) @ cam.K[:2, :2].T + cam.K[:2, 2]
            th, r = t[f"{side}_line"]
            res = (px[:, 0] - 319.5) * np.cos(th) + (px[:, 1] - 239.5) * np.sin(th) - r
            assert np.abs(res).max() < 1e-6


def test_object_colour_is_segmentable(rig):
    cams = rig_cameras(rig)
    for seed in range(4):
        scene = random_scene(rig, cams, np.random.default_rng([11, seed]))
        view = render_scene(scene, cams)[0]
        hsv = cv2.cvtColor(view.image, cv2.COLOR_BGR2HSV)
        hue = scene_truth(scene, cams)["hue"]
        dh = np.abs(hsv[..., 0].astype(int) - hue)
        dh = np.minimum(dh, 180 - dh)
        inner = cv2.erode(view.object_mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        sat = hsv[..., 1] > 80
        obj_ok = (dh[inner] <= 8) & sat[inner]
        assert obj_ok.mean() > 0.85
        # outside the object almost nothing is saturated with the object's hue
        outside = ~cv2.dilate(view.object_full.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        assert ((dh[outside] <= 8) & (hsv[..., 1][outside] > 100)).mean() < 0.003


def test_scenes_folder_deterministic_and_mcap(tmp_path, rig):
    a = synth_scenes(tmp_path / "a", rig, count=3, seed=5, mcap=True)
    synth_scenes(tmp_path / "b", rig, count=3, seed=5, fmt="png")
    for side in ("left", "right"):
        for i in range(3):
            assert (tmp_path / "a" / side / f"{i:04d}.png").read_bytes() == \
                   (tmp_path / "b" / side / f"{i:04d}.png").read_bytes()
    truth = json.loads((tmp_path / "a" / "truth.json").read_text())
    assert [t["frame"] for t in truth] == [0, 1, 2] and truth == a
    msgs: dict[str, list] = {}
    for m in read_ros2_messages(str(tmp_path / "a" / "scenes.mcap")):
        msgs.setdefault(m.channel.topic, []).append(m)
    left, right = msgs["/stereo/left/image_raw"], msgs["/stereo/right/image_raw/compressed"]
    assert len(left) == 3 and len(right) == 2                  # one dropped right frame
    assert [t["mcap_dropped"] for t in truth] == [False, True, False]
    png = cv2.imread(str(tmp_path / "a" / "left" / "0000.png"))
    raw = left[0].ros_msg
    assert raw.encoding == "bgr8" and raw.step == 640 * 3
    assert np.array_equal(np.frombuffer(bytes(raw.data), np.uint8).reshape(480, 640, 3), png)
    assert right[0].ros_msg.format == "jpeg"
    jpg = cv2.imdecode(np.frombuffer(bytes(right[0].ros_msg.data), np.uint8), cv2.IMREAD_COLOR)
    png_r = cv2.imread(str(tmp_path / "a" / "right" / "0000.png"))
    assert np.abs(jpg.astype(int) - png_r).mean() < 3
    dts = [(r.log_time_ns - lm.log_time_ns) / 1e6 for lm, r in zip([left[0], left[2]], right, strict=True)]
    assert all(1 <= dt <= 6 for dt in dts)
    stamp = raw.header.stamp.sec + raw.header.stamp.nanosec * 1e-9
    assert abs(stamp - truth[0]["mcap_left_stamp"]) < 1e-6


def test_lens_distortion_is_applied_exactly(rig):
    """With strong barrel distortion the raw mask loses its symmetry, the undistorted one keeps it."""
    import dataclasses

    strong = np.array([-0.35, 0.15, 0.001, -0.001, 0.0])
    bent = dataclasses.replace(rig, left=CameraIntrinsics(rig.left.K, strong),
                               right=CameraIntrinsics(rig.right.K, 0.9 * strong))
    cams = rig_cameras(bent)
    good, raw = [], []
    for kind, seed in (("cup", 3), ("bottle", 1), ("prism", 6)):
        scene = random_scene(bent, cams, np.random.default_rng([99, seed]), occlusion_prob=0.0, kind=kind)
        views = render_scene(scene, cams)
        truth = scene_truth(scene, cams)
        for side, view, cam in (("left", views[0], bent.left), ("right", views[1], bent.right)):
            good.append(_mirror_iou(_undistort_mask(view.object_full, cam), *truth[f"{side}_line"]))
            raw.append(_mirror_iou(view.object_full, *truth[f"{side}_line"]))
    assert min(good) > 0.94
    assert max(np.subtract(good, raw)) > 0.05


@pytest.mark.parametrize("fps", [100.0, 1000.0])
def test_mcap_pairs_are_the_truth_frames_at_high_fps(tmp_path, fps):
    """At any --fps the log's right message stays nearer to its own left message than to
    the next frame's (the offset was 1-6 ms whatever the period, so at 100 fps the MCAP
    source paired frame 3's left image with frame 2's right one): every pair the source
    finds is one truth frame's left and right message, the dropped frame's left message is
    the only unpaired one, and the truth's mcap stamps are the log times."""
    from cgavs.io.sources import open_stereo_source

    small = random_rig(3, 64, 48)
    count = 8  # seed 2 at 100 fps: 7 pairs and 1 unpaired left, as expected, but 3 of them crossed
    truth = synth_scenes(tmp_path / "s", small, count=count, seed=2, mcap=True, fmt="jpg", fps=fps)
    period = 1.0 / fps
    with open_stereo_source(tmp_path / "s" / "scenes.mcap") as source:
        frames = list(source)
        stats = source.stats
    assert (stats.paired, stats.unpaired_left, stats.unpaired_right) == (count - 1, 1, 0)
    expected = [t for t in truth if not t["mcap_dropped"]]
    assert [t["frame"] for t in expected] == [0, 1, 2, 3, 5, 6, 7]
    for frame, rec in zip(frames, expected, strict=True):
        left_ns = int(frame.left_name.rsplit("@", 1)[1])
        right_ns = int(frame.right_name.rsplit("@", 1)[1])
        assert left_ns == 1_700_000_000_000_000_000 + round(rec["frame"] * 1e9 / fps)
        assert abs(left_ns / 1e9 - rec["mcap_left_stamp"]) < 1e-6
        assert abs(right_ns / 1e9 - rec["mcap_right_stamp"]) < 1e-6
        # the documented cap: the right message at most 10 % of the period after the left one
        assert 0 < right_ns - left_ns <= 0.1 * period * 1e9
