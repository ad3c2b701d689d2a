"""A write that fails part-way (a full disk: ENOSPC on a write, the final flush or fsync) is
one line ``<file>: cannot write: No space left on device``, exit 1; the temporary file or
folder is removed and an earlier output is kept.

Before: ``cgavs: error: unexpected OSError: [Errno 28] No space left on device (rerun with
--debug ...)``, naming no file.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.errors import InputError
from cgavs.io import atomic
from cgavs.io.atomic import atomic_dir, atomic_open, atomic_write_text

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
FULL = "No space left on device"


def _no_room(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_fsync_failure_names_the_file_and_keeps_the_old_one(tmp_path, monkeypatch):
    out = tmp_path / "c.yaml"
    out.write_text("old\n")
    monkeypatch.setattr(atomic.os, "fsync", _no_room)
    with pytest.raises(InputError) as info:
        atomic_write_text(out, "new\n")
    assert str(info.value) == f"{out}: cannot write: {FULL}"
    assert out.read_text() == "old\n"
    assert _leftovers(tmp_path) == []


def test_write_failure_in_the_block_names_the_file(tmp_path):
    out = tmp_path / "r.csv"
    with pytest.raises(InputError) as info, atomic_open(out) as fh:
        fh.write("a,b\n")
        _no_room()  # what fh.write raises when its buffer meets a full disk
    assert str(info.value) == f"{out}: cannot write: {FULL}"
    assert not out.exists() and _leftovers(tmp_path) == []


def test_other_os_errors_of_the_block_pass_unchanged(tmp_path):
    """An input that cannot be read while the output is open is not the output's fault."""
    with pytest.raises(FileNotFoundError), atomic_open(tmp_path / "r.csv") as fh:
        fh.write("x\n")
        open(tmp_path / "missing.png", "rb")  # noqa: SIM115
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_device_output_full_at_the_last_flush():
    with pytest.raises(InputError) as info, atomic_open("/dev/full") as fh:
        fh.write("a,b\n")
    assert str(info.value) == f"/dev/full: cannot write: {FULL}"


def test_folder_full_disk_names_the_folder_and_keeps_the_old_one(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "trajectory.csv").write_text("old\n")
    with pytest.raises(InputError) as info, atomic_dir(out) as tmp:
        (tmp / "trajectory.csv").write_text("new\n")
        _no_room()
    assert str(info.value) == f"{out}: cannot write: {FULL}"
    assert (out / "trajectory.csv").read_text() == "old\n"
    assert _leftovers(tmp_path) == []


def test_file_in_a_folder_output_is_named_as_in_the_output(tmp_path, monkeypatch):
    """Not the temporary folder's name (``.run.abc.tmp/metrics.json``)."""
    out = tmp_path / "run"
    monkeypatch.setattr(atomic.os, "fsync", _no_room)
    with pytest.raises(InputError) as info, atomic_dir(out) as tmp:
        atomic_write_text(tmp / "metrics.json", "{}")
    assert str(info.value) == f"{out / 'metrics.json'}: cannot write: {FULL}"
    assert not out.exists() and _leftovers(tmp_path) == []


def test_failed_last_rename_puts_the_old_folder_back(tmp_path, monkeypatch):
    out = tmp_path / "run"
    out.mkdir()
    (out / "trajectory.csv").write_text("old\n")
    real = os.replace

    def replace(src, dst):
        if Path(dst) == out and str(src).endswith(".tmp"):  # the new folder, not the restore
            _no_room()
        real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    with pytest.raises(InputError, match="cannot write"), atomic_dir(out) as tmp:
        (tmp / "trajectory.csv").write_text("new\n")
    assert (out / "trajectory.csv").read_text() == "old\n"
    assert _leftovers(tmp_path) == []


def _triangulate(refs: Path, out: str):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["triangulate", str(refs), "--calib", str(SAMPLE / "rig.yaml"), "-q", "-o", out])


@pytest.fixture(scope="module")
def refs(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("refs") / "refs.csv"
    res = CliRunner().invoke(cli, ["estimate", str(SAMPLE / "scenes"), "--calib",
                                   str(SAMPLE / "rig.yaml"), "-q", "-o", str(out)])
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_cli_output_on_a_full_device_is_one_line(refs):
    res = _triangulate(refs, "/dev/full")
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: /dev/full: cannot write: {FULL}"]


def test_cli_full_disk_keeps_the_earlier_output(refs, tmp_path, monkeypatch):
    out = tmp_path / "new.csv"
    out.write_text("earlier\n")
    monkeypatch.setattr(atomic.os, "fsync", _no_room)
    res = _triangulate(refs, str(out))
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {out}: cannot write: {FULL}"]
    assert out.read_text() == "earlier\n" and _leftovers(tmp_path) == []


def test_cli_full_disk_in_the_overlays_names_the_overlay_not_the_results(tmp_path, monkeypatch):
    """The results file is open around the overlay writes: a full disk while a PNG is written
    must name that PNG (in the overlay folder), not -o (a reviewer's reproduction)."""
    sample = Path(__file__).resolve().parents[1] / "sample_data"
    real = Path.write_bytes

    def full_for_pngs(self, data):
        if self.suffix == ".png":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full_for_pngs)
    out, ov = tmp_path / "refs.csv", tmp_path / "ov"
    res = CliRunner().invoke(cli, ["estimate", str(sample / "scenes"), "--calib", str(sample / "rig.yaml"),
                                   "--end", "2", "--overlay", str(ov), "-q", "-o", str(out)])
    assert res.exit_code == 1
    assert res.stderr.strip() == f"cgavs: error: {ov / '000000.png'}: cannot write: No space left on device"
    assert not out.exists() and not ov.exists()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_cli_stdout_on_a_full_device_is_one_line(refs):
    """`-o -` with the standard output on a full device (a real process: CliRunner would capture
    the output): one error line naming the standard output, exit status 1, no traceback."""
    import subprocess
    import sys

    with open("/dev/full", "w") as full:
        res = subprocess.run([sys.executable, "-m", "cgavs.cli", "triangulate", str(refs), "--calib",
                              str(SAMPLE / "rig.yaml"), "-q", "-o", "-"], stdout=full,
                             stderr=subprocess.PIPE, text=True, env={**os.environ, "CGAVS_DEBUG": ""})
    assert res.returncode == 1
    assert res.stderr.splitlines() == [f"cgavs: error: cannot write to the standard output: {FULL}"]
