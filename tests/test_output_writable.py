"""An output whose folder takes no new files (``-o /sys/c.yaml``: permissions, a read-only
file system, a pseudo file system) is refused before any work, naming the path, exit 1.

Before: ``check_output`` only checked that the folder exists, so ``calibrate ... -o
/sys/c.yaml`` failed after the whole detection and fit, and estimate/triangulate did not
check -o before their work at all. ``os.access`` says yes to root in ``/sys``, so the tests
use ``/sys`` (root or not) and a monkeypatched ``os.access``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from click.testing import CliRunner

import cgavs.pipelines.calibrate
import cgavs.pipelines.estimate
import cgavs.pipelines.triangulate
from cgavs.cli import cli
from cgavs.errors import InputError
from cgavs.io import atomic
from cgavs.io.atomic import check_output

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
NEEDS_SYS = pytest.mark.skipif(not os.path.isdir("/sys"), reason="needs /sys")


def _never(*args, **kwargs):
    raise AssertionError("the work started before the output was checked")


def _run(*args):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, [str(a) for a in args])


def _one_line(result) -> str:
    assert result.exit_code == 1, (result.exit_code, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("cgavs: error: "), lines
    return lines[0]


def test_folder_without_write_permission_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(atomic.os, "access", lambda path, mode: False)
    with pytest.raises(InputError) as info:
        check_output(tmp_path / "c.yaml")
    assert str(info.value) == (f"{tmp_path / 'c.yaml'}: cannot write in folder "
                               f"{str(tmp_path)!r}: Permission denied")
    assert list(tmp_path.iterdir()) == []


def test_probe_leaves_nothing_behind(tmp_path):
    check_output(tmp_path / "c.yaml")
    check_output(tmp_path / "run", folder=True)
    assert list(tmp_path.iterdir()) == []


@NEEDS_SYS
def test_calibrate_into_sys_fails_before_the_detection(monkeypatch):
    monkeypatch.setattr(cgavs.pipelines.calibrate, "calibrate", _never)
    line = _one_line(_run("calibrate", SAMPLE / "calibration", "--cols", 9, "--rows", 6,
                          "--square", 0.025, "-o", "/sys/c.yaml"))
    assert line.startswith("cgavs: error: /sys/c.yaml: cannot write in folder '/sys': ")


@NEEDS_SYS
@pytest.mark.parametrize("flag", ["-o", "--overlay"])
def test_estimate_into_sys_fails_before_the_work(monkeypatch, tmp_path, flag):
    monkeypatch.setattr(cgavs.pipelines.estimate, "run_estimate", _never)
    outs = {"-o": str(tmp_path / "r.csv"), flag: "/sys/out"}
    line = _one_line(_run("estimate", SAMPLE / "scenes", "--calib", SAMPLE / "rig.yaml", "-q",
                          *[a for kv in outs.items() for a in kv]))
    assert line.startswith("cgavs: error: /sys/out: cannot write in folder '/sys': ")


@NEEDS_SYS
def test_triangulate_into_sys_fails_before_the_work(monkeypatch, tmp_path):
    monkeypatch.setattr(cgavs.pipelines.triangulate, "run_triangulate", _never)
    refs = tmp_path / "refs.csv"
    refs.write_text("frame\n")
    line = _one_line(_run("triangulate", refs, "--calib", SAMPLE / "rig.yaml", "-o", "/sys/r.csv"))
    assert line.startswith("cgavs: error: /sys/r.csv: cannot write in folder '/sys': ")


@pytest.mark.skipif(not os.path.exists("/dev/null"), reason="needs /dev/null")
def test_device_outputs_are_not_probed(monkeypatch):
    """``-o /dev/null`` is written in place: its folder need not take new files."""
    monkeypatch.setattr(atomic.os, "access", lambda path, mode: False)
    assert check_output("/dev/null") == Path("/dev/null")
