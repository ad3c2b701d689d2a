"""An option for the other kind of input (``--left-topic``/``--right-topic``/``--tolerance``
with an image folder or globs, ``--fps`` with an MCAP log) is a command-line mistake: a
usage error (exit 2) before any work, with the reader's wording.

Before: ``estimate scenes/ --left-topic /a`` exited 1 from ``cgavs/io/sources.py``
(``scenes: --left-topic/--right-topic apply to MCAP logs only``), after reading the
calibration and the estimate parameters.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

import cgavs.pipelines.estimate
from cgavs.cli import cli

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
SCENES = SAMPLE / "scenes"


def _never(*args, **kwargs):
    raise AssertionError("the work started before the options were checked")


def _estimate(tmp_path: Path, *args):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["estimate", *map(str, args), "--calib", str(SAMPLE / "rig.yaml"), "-q",
              "-o", str(tmp_path / "r.csv")])


@pytest.fixture(autouse=True)
def no_work(monkeypatch):
    monkeypatch.setattr(cgavs.pipelines.estimate, "run_estimate", _never)


@pytest.mark.parametrize(("args", "message"), [
    (["--left-topic", "/left"], "--left-topic/--right-topic apply to MCAP logs only"),
    (["--right-topic", "/right"], "--left-topic/--right-topic apply to MCAP logs only"),
    (["--tolerance", "0.01"], "--tolerance applies to MCAP logs only"),
])
def test_mcap_options_with_a_folder(tmp_path, args, message):
    res = _estimate(tmp_path, SCENES, *args)
    assert res.exit_code == 2, res.stderr
    assert f"{message}; {str(SCENES)!r} is not one" in res.stderr


def test_mcap_options_with_globs(tmp_path):
    left = str(SCENES / "left" / "*.jpg")
    res = _estimate(tmp_path, "--left", left, "--right", SCENES / "right" / "*.jpg",
                    "--tolerance", "0.01")
    assert res.exit_code == 2, res.stderr
    assert f"--tolerance applies to MCAP logs only; {left!r} is not one" in res.stderr


def test_fps_with_an_mcap_log(tmp_path):
    log = SAMPLE / "log" / "scenes.mcap"
    res = _estimate(tmp_path, log, "--fps", "10")
    assert res.exit_code == 2, res.stderr
    assert "--fps applies to image folders only (MCAP has log times)" in res.stderr


def test_the_right_options_reach_the_work(tmp_path):
    res = _estimate(tmp_path, SAMPLE / "log" / "scenes.mcap", "--tolerance", "0.01",
                    "--left-topic", "/left/image")
    assert res.exit_code == 1 and "the work started" in res.stderr


def test_calibrate_mcap_options_with_a_folder(tmp_path, monkeypatch):
    """calibrate has --left-topic/--right-topic too: the same usage error before the detection."""
    import cgavs.pipelines.calibrate

    monkeypatch.setattr(cgavs.pipelines.calibrate, "calibrate", _never)
    folder = SAMPLE / "calibration"
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["calibrate", str(folder), "--cols", "9", "--rows", "6", "--square", "0.025",
              "--left-topic", "/left", "-q", "-o", str(tmp_path / "c.yaml")])
    assert res.exit_code == 2, res.stderr
    assert f"--left-topic/--right-topic apply to MCAP logs only; {str(folder)!r} is not one" in res.stderr
    assert not (tmp_path / "c.yaml").exists()
