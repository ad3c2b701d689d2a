"""``cgavs synth``: objects that cannot be placed in view, reruns over an --mcap output, and
rendering in row blocks (red-team s10 F2, F4 and F5).

* F2: ``synth scenes`` kept the last of 40 poses when none was in view, so a long focal
  length or a camera facing away wrote frames whose object was cut by the border or behind a
  camera while the truth said ``*_visible`` = 1.0 (and the summary counted them as "partly
  occluded" with ``--occlusion 0``). Now: one line naming the rig file and the cause, exit 1.
* F4: a view is rendered in blocks of rows (rays, noise, background, blur halo), the same
  bytes as one block as large as the image, so the memory does not grow with the image.
* F5: a rerun without ``--mcap`` into an earlier ``--mcap`` output was refused.
"""

from __future__ import annotations

import json
import tracemalloc

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.io.calibration import write_calibration
from cgavs.synth import render as render_mod
from cgavs.synth.board import BoardSpec, board_texture, random_board_pose, render_board_view
from cgavs.synth.geometry import make_view_camera
from cgavs.synth.render import Effects, Lighting, NoiseBank, render_view
from cgavs.synth.rig import random_rig
from cgavs.synth.scene import random_scene, rig_cameras


def _invoke(*args: str):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["synth", *args])


def _rig_file(tmp_path, name: str, width: int = 64, height: int = 48, edit=None):
    path = tmp_path / name
    write_calibration(path, random_rig(1, width, height))
    if edit is not None:
        data = yaml.safe_load(path.read_text())
        edit(data)
        path.write_text(yaml.safe_dump(data))
    return path


def _long_focal(data: dict) -> None:     # fx 250 px in a 64x48 image = 2500 px at 640x480
    for side in ("left", "right"):
        data[side]["K"][0][0] = data[side]["K"][1][1] = 250.0


def _facing_away(data: dict) -> None:    # the right camera turned round
    data["R"] = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]


@pytest.mark.parametrize("edit,cause", [
    (_long_focal, ("it fell outside the left 64x48 image in ", " of them (fx 250 px: its axis alone "
                   "spans about ", "focal length too long for the image size?)")),
    (_facing_away, ("it was behind the right camera in ", " of them (does the right camera face the "
                    "other way? check the rig's R and T)")),
])
def test_scenes_refuse_a_rig_that_cannot_see_the_object(tmp_path, edit, cause):
    """Before: exit 0, frames with the object cut by the border / behind the right camera and
    ``*_visible`` 1.0 in the truth; now one line naming the rig, nothing written, and an
    earlier output of the same folder kept."""
    rig = _rig_file(tmp_path, "rig.yaml", edit=edit)
    out = tmp_path / "out"
    for args in ([], ["--motion", "smooth"]):
        result = _invoke("scenes", str(out), "--rig", str(rig), "--count", "2", "--occlusion", "0", *args)
        assert result.exit_code == 1, result.output
        lines = result.stderr.splitlines()
        assert len(lines) == 1, lines
        assert lines[0].startswith(f"cgavs: error: {rig}: ")
        assert "could not place the object" in lines[0] and all(c in lines[0] for c in cause)
        assert not out.exists()
    good = _rig_file(tmp_path, "good.yaml")
    assert _invoke("scenes", str(out), "--rig", str(good), "--count", "1", "-q").exit_code == 0
    before = (out / "truth.json").read_bytes()
    assert _invoke("scenes", str(out), "--rig", str(rig), "--count", "1").exit_code == 1
    assert (out / "truth.json").read_bytes() == before


def test_calibration_placement_error_names_the_rig(tmp_path):
    """Before: 'cgavs: error: could not place a 9x6 board ...' named no file."""
    rig = _rig_file(tmp_path, "rig.yaml", edit=_facing_away)
    result = _invoke("calibration", str(tmp_path / "cv"), "--rig", str(rig), "--views", "1")
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        f"cgavs: error: {rig}: view 0: could not place a 9x6 board of 25 mm squares in view of "
        "both cameras at 0.3-0.75 m (board too large or too small?)"]


@pytest.mark.parametrize("size", [(16, 16), (24, 16), (32, 24)])
def test_tiny_images_place_the_object_inside(tmp_path, size):
    """A guard, not a failure of the old code: at 16x16 every placement missed its margin (8 px
    on both sides left no room) and the last pose was kept, which at that size happened to be
    inside; refused poses would make tiny rigs an error, so the 8 px shrink below 48 px."""
    rig = _rig_file(tmp_path, "tiny.yaml", *size)
    result = _invoke("scenes", str(tmp_path / "s"), "--rig", str(rig), "--count", "6", "--occlusion", "0")
    assert result.exit_code == 0, result.output
    assert "(0 partly occluded)" in result.stderr
    w, h = size
    for rec in json.loads((tmp_path / "s" / "truth.json").read_text()):
        for side in ("left", "right"):
            seg = np.asarray(rec[f"{side}_segment"])
            assert np.all(seg >= 0) and np.all(seg[:, 0] <= w - 1) and np.all(seg[:, 1] <= h - 1), rec


def test_scenes_rerun_without_mcap_replaces_an_mcap_output(tmp_path):
    """Before: 'out: exists and holds 'scenes.mcap', which this output would not replace'."""
    rig = _rig_file(tmp_path, "rig.yaml")
    out = tmp_path / "out"
    assert _invoke("scenes", str(out), "--rig", str(rig), "--count", "3", "--mcap", "-q").exit_code == 0
    assert (out / "scenes.mcap").is_file()
    result = _invoke("scenes", str(out), "--rig", str(rig), "--count", "2", "-q")
    assert result.exit_code == 0, result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["left", "rig.yaml", "right", "truth.json"]


def _views(calib):
    cams = rig_cameras(calib)
    scene = random_scene(calib, cams, np.random.default_rng(5), occlusion_prob=1.0)
    return cams, scene


@pytest.mark.parametrize("size", [(64, 48), (61, 47)])   # 47 rows: the whole-background path
def test_row_blocks_give_the_bytes_of_one_block(size):
    calib = random_rig(2, *size)
    cams, scene = _views(calib)
    for cam, fx in zip(cams, scene.effects, strict=True):
        whole = render_view(cam, scene.bodies, scene.background, scene.light, fx,
                            NoiseBank(cam.size, 3), rows=10_000)
        cold = make_view_camera(cam.K, cam.dist, cam.size, cam.R, cam.t, keep_rays=False)
        assert cold.rays is None
        for rows in (8, 14):
            part = render_view(cold, scene.bodies, scene.background, scene.light, fx,
                               NoiseBank(cam.size, 3, keep=False), rows=rows)
            for a, b in ((whole.image, part.image), (whole.object_mask, part.object_mask),
                         (whole.object_full, part.object_full)):
                assert np.array_equal(a, b)
        no_bank = [render_view(cam, scene.bodies, scene.background, scene.light, fx, rows=r).image
                   for r in (8, 10_000)]
        assert np.array_equal(*no_bank)


def test_board_row_blocks_give_the_bytes_of_one_block():
    calib = random_rig(2, 96, 72)
    cams = rig_cameras(calib, ss=3)
    spec = BoardSpec(cols=4, rows=3, square=0.04)
    R, t = random_board_pose(np.random.default_rng(1), cams, spec)
    light = Lighting(np.array([0.0, -0.6, -0.8]), 0.5, 0.4, (0.2, -0.1), 0.1)
    fx = Effects(0.8, 2.0, 12)
    whole = render_board_view(cams[1], spec, board_texture(spec), R, t, light, fx,
                              noise=NoiseBank(cams[1].size, 1), rows=10_000)
    cold = make_view_camera(cams[1].K, cams[1].dist, cams[1].size, cams[1].R, cams[1].t, ss=3,
                            keep_rays=False)
    part = render_board_view(cold, spec, board_texture(spec), R, t, light, fx,
                             noise=NoiseBank(cams[1].size, 1, keep=False), rows=8)
    assert np.array_equal(whole, part)


def test_view_memory_does_not_grow_with_the_image(monkeypatch):
    """Before: a view held a dozen full-size float32 layers (~95 bytes a pixel, 1.6 GB at
    4096 x 4096). Now: its uint8 image and masks (5 bytes a pixel) and one block."""
    monkeypatch.setattr(render_mod, "BLOCK_RAYS", 1 << 15, raising=False)
    calib = random_rig(4, 800, 600)
    cams, scene = _views(calib)
    cam, fx = cams[0], scene.effects[0]
    noise = NoiseBank(cam.size, 1)
    tracemalloc.start()
    try:
        render_view(cam, scene.bodies, scene.background, scene.light, fx, noise)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5 * 800 * 600 + 12e6, peak
