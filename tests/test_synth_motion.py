"""Smooth sequences (``cgavs synth scenes --motion smooth``), checked against independent truth.

* The rendered object mask (pixels, not the truth code) is mirror-symmetric about each frame's
  truth line, and its centroid follows the projected centroid: the truth moved with the body.
* Continuity: finite differences over dense times stay below :meth:`MotionPath.max_step`'s
  derivative bound, and the object does move.
* A prism's mirror plane still contains the rig's mid point; every pose stays inside both images.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from cgavs.errors import InputError
from cgavs.pipelines.synth import synth_scenes
from cgavs.synth.motion import random_path, scene_at
from cgavs.synth.rig import random_rig
from cgavs.synth.scene import random_scene, render_scene, rig_cameras, scene_truth
from tests.test_synth_scenes import _mirror_iou, _undistort_mask


@pytest.fixture(scope="module")
def rig():
    return random_rig(3)


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip(abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))


@pytest.mark.parametrize("kind,seed", [("cone", 1), ("prism", 2), ("bottle", 3)])
def test_moved_frames_render_symmetric_about_their_truth(rig, kind, seed):
    cams = rig_cameras(rig)
    base = random_scene(rig, cams, np.random.default_rng([5, seed]), occlusion_prob=0.0, kind=kind)
    path = random_path(np.random.default_rng([6, seed]))
    lines = []
    for t in (0.0, 3.0, 7.5):
        scene = scene_at(base, path, t, cams, noise_seed=seed)
        truth = scene_truth(scene, cams)
        view = render_scene(scene, cams)[0]
        mask = _undistort_mask(view.object_full, rig.left)
        theta, r = truth["left_line"]
        assert _mirror_iou(mask, theta, r) > (0.93 if kind != "prism" else 0.85)
        # the truth's axis ends project into the mask (within 3 px) and bracket its centroid
        near = cv2.dilate(mask.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
        ends = np.array(truth["left_segment"])
        q = np.round(ends).astype(int)
        assert near[q[:, 1], q[:, 0]].all()
        ys, xs = np.nonzero(mask)
        axis = ends[1] - ends[0]
        along = (np.array([xs.mean(), ys.mean()]) - ends[0]) @ axis / (axis @ axis)
        assert 0.1 < along < 0.9
        lines.append((theta, r))
    # the object moved: the truth lines differ between the three times
    assert len({(round(a, 3), round(b, 1)) for a, b in lines}) == 3


def test_motion_is_smooth_and_bounded(rig):
    cams = rig_cameras(rig)
    for seed in range(4):
        base = random_scene(rig, cams, np.random.default_rng([8, seed]))
        path = random_path(np.random.default_rng([9, seed]))
        dt = 0.1
        move, turn = path.max_step(dt)
        ts = np.arange(0, 30, dt)
        objs = [scene_at(base, path, float(t), cams).obj for t in ts]
        c = np.array([o.mass_centre for o in objs])
        a = np.array([o.axis_dir for o in objs])
        steps = np.linalg.norm(np.diff(c, axis=0), axis=1)
        turns = np.array([_angle(p, q) for p, q in zip(a[:-1], a[1:], strict=True)])
        # a shrunk pose (s < 1) can jump between two frames; none is expected on this rig
        assert steps.max() <= move + 1e-9 and turns.max() <= turn + 1e-9
        assert np.ptp(c, axis=0).max() > 0.01 and turns.sum() > np.deg2rad(5)
        for o in objs:
            for cam in cams:
                X = o.axis_ends @ cam.R.T + cam.t
                px = (X[:, :2] / X[:, 2:]) @ cam.K[:2, :2].T + cam.K[:2, 2]
                assert (px >= 0).all() and (px[:, 0] <= 639).all() and (px[:, 1] <= 479).all()


def test_prism_keeps_its_mirror_plane_through_the_rig_mid_point(rig):
    cams = rig_cameras(rig)
    mid = cams[1].centre_left / 2
    base = random_scene(rig, cams, np.random.default_rng([4, 4]), kind="prism")
    path = random_path(np.random.default_rng([4, 5]))
    for t in np.linspace(0, 20, 9):
        body = scene_at(base, path, float(t), cams).obj.body
        R = body.R
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
        c = R @ body.shape.centroid() + body.t
        # mirror plane: normal = object x; it contains the centroid and the mid point
        assert abs((mid - c) @ R[:, 0]) < 1e-12


def test_smooth_sequence_files(tmp_path, rig):
    truth = synth_scenes(tmp_path / "seq", rig, count=3, seed=2, motion="smooth")
    again = json.loads((tmp_path / "seq" / "truth.json").read_text())
    assert [t["frame"] for t in again] == [0, 1, 2]
    kinds = {t["kind"] for t in truth} | {t["colour"] for t in truth}
    assert len(kinds) == 2                                     # one object for the sequence
    d = [np.array(t["axis_dir"]) for t in truth]
    assert 0 < _angle(d[0], d[1]) < np.deg2rad(3)
    # frames are new camera frames: the sensor noise differs where nothing moved (a corner)
    a = (tmp_path / "seq" / "left" / "0000.png").read_bytes()
    b = (tmp_path / "seq" / "left" / "0001.png").read_bytes()
    assert a != b
    with pytest.raises(InputError, match="unknown motion"):
        synth_scenes(tmp_path / "bad", rig, count=1, motion="jerky")
    assert not (tmp_path / "bad").exists()
