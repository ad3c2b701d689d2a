"""``cgavs synth rig``: a plausible rig, OpenCV extrinsics, deterministic for a seed."""

from __future__ import annotations

import numpy as np
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.io.calibration import read_calibration


def test_rig_is_plausible_and_deterministic(tmp_path):
    runner = CliRunner()
    for name in ("a.yaml", "b.yaml"):
        res = runner.invoke(cli, ["synth", "rig", str(tmp_path / name), "--seed", "7"])
        assert res.exit_code == 0, res.output
    assert (tmp_path / "a.yaml").read_bytes() == (tmp_path / "b.yaml").read_bytes()
    calib = read_calibration(tmp_path / "a.yaml")
    assert calib.image_size == (640, 480)
    for cam in (calib.left, calib.right):
        assert 490 < cam.fx < 710 and abs(cam.fy / cam.fx - 1) < 0.01
        assert abs(cam.K[0, 2] - 319.5) < 25 and abs(cam.K[1, 2] - 239.5) < 25
        assert -0.2 < cam.dist[0] < 0 and np.all(np.abs(cam.dist[2:4]) < 0.005)
    assert 0.06 <= calib.baseline <= 0.125
    # right camera to the right of the left one (x_l of the right centre = +baseline)
    assert calib.right_centre[0] > 0.055
    angle = np.degrees(np.arccos((np.trace(calib.R) - 1) / 2))
    assert 0.01 < angle < 5.0
    other = runner.invoke(cli, ["synth", "rig", str(tmp_path / "c.yaml"), "--seed", "8"])
    assert other.exit_code == 0
    assert (tmp_path / "c.yaml").read_bytes() != (tmp_path / "a.yaml").read_bytes()


def test_synth_refuses_a_rig_larger_than_it_renders(tmp_path):
    """Before: synth scenes on a rig of 1,000,000 x 1,000,000 px was 'unexpected MemoryError';
    the reader takes sides up to 100000 px, synth renders up to 16384."""
    import yaml
    from click.testing import CliRunner

    from cgavs.cli import cli
    from cgavs.io.calibration import write_calibration
    from cgavs.synth.rig import random_rig

    rig = tmp_path / "big.yaml"
    write_calibration(rig, random_rig(1))
    data = yaml.safe_load(rig.read_text())
    data["image_size"] = [20000, 480]
    rig.write_text(yaml.safe_dump(data))
    for cmd in (["scenes", "--count", "1"], ["calibration", "--views", "1"]):
        result = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
            cli, ["synth", *cmd, "--rig", str(rig), "-o", str(tmp_path / "out")])
        assert result.exit_code == 1, result.stderr
        assert result.stderr.splitlines() == [
            f"cgavs: error: {rig}: image_size: 20000x480 px is larger than synth renders "
            "(at most 16384 px a side)"]
        assert not (tmp_path / "out").exists()
