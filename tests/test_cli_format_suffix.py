"""An explicit ``--format`` that contradicts the results format of the output's suffix is a
usage error (exit 2) before any work, naming both; stdout and unknown suffixes take any
format. ``kinematics --export`` (always joint-axis YAML) refuses a URDF name.

Before: ``triangulate refs.csv -o o.mcap --format csv`` wrote CSV text into ``o.mcap`` (same
for estimate), and ``kinematics --export x.urdf`` wrote YAML that loads back as a broken URDF.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

import cgavs.pipelines.estimate
import cgavs.pipelines.triangulate
from cgavs.cli import cli

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"


def _never(*args, **kwargs):
    raise AssertionError("the work started before --format was checked")


def _run(*args):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, [str(a) for a in args])


@pytest.fixture()
def no_work(monkeypatch):
    monkeypatch.setattr(cgavs.pipelines.estimate, "run_estimate", _never)
    monkeypatch.setattr(cgavs.pipelines.triangulate, "run_triangulate", _never)


def _inputs(command: str, tmp_path: Path) -> list:
    if command == "estimate":
        return ["estimate", SAMPLE / "scenes"]
    refs = tmp_path / "refs.csv"
    refs.write_text("frame\n")
    return ["triangulate", refs]


@pytest.mark.parametrize("command", ["estimate", "triangulate"])
@pytest.mark.parametrize(("fmt", "name", "suffix"), [
    ("csv", "o.mcap", ".mcap"), ("jsonl", "o.csv", ".csv"), ("mcap", "o.json", ".json"),
    ("csv", "o.JSONL", ".JSONL")])
def test_contradicting_format_is_a_usage_error(command, fmt, name, suffix, tmp_path, no_work):
    out = tmp_path / name
    res = _run(*_inputs(command, tmp_path), "--calib", SAMPLE / "rig.yaml", "--format", fmt,
               "-o", out)
    assert res.exit_code == 2, res.stderr
    assert f"--format {fmt} does not match the output suffix {suffix}" in res.stderr
    assert not out.exists()


@pytest.mark.parametrize(("fmt", "name"), [("jsonl", "o.ndjson"), ("csv", "o.CSV"),
                                           ("jsonl", "o.txt"), ("mcap", "o"), ("jsonl", "-")])
def test_matching_or_unknown_suffixes_and_stdout_pass(fmt, name, tmp_path):
    from cgavs.commands._common import check_format

    check_format(fmt, name if name == "-" else str(tmp_path / name))


def test_triangulate_to_stdout_with_a_format_still_works(tmp_path):
    refs = tmp_path / "refs.csv"
    assert _run("estimate", SAMPLE / "scenes", "--calib", SAMPLE / "rig.yaml", "-q",
                "-o", refs).exit_code == 0
    res = _run("triangulate", refs, "--calib", SAMPLE / "rig.yaml", "-q", "--format", "jsonl",
               "-o", "-")
    assert res.exit_code == 0, res.stderr
    assert res.stdout.startswith('{"frame":0,')


@pytest.mark.parametrize("name", ["x.urdf", "x.XML"])
def test_kinematics_export_under_a_urdf_name_is_a_usage_error(name, tmp_path):
    out = tmp_path / name
    res = _run("kinematics", REPO / "configs" / "robots" / "ptu.yaml", "--export", out)
    assert res.exit_code == 2, res.stderr
    assert f"does not match the suffix {Path(name).suffix}" in res.stderr
    assert not out.exists() and res.stdout == ""


@pytest.mark.parametrize("command", ["estimate", "triangulate"])
@pytest.mark.parametrize(("name", "tool"), [("refs.csv.gz", "gzip"), ("refs.jsonl.xz", "xz"),
                                           ("r.ZST", "zstd")])
def test_a_compression_suffix_is_a_usage_error(command, name, tool, tmp_path, no_work):
    """Before: '-o refs.csv.gz' wrote plain CSV under a name that says gzip."""
    out = tmp_path / name
    res = _run(*_inputs(command, tmp_path), "--calib", SAMPLE / "rig.yaml", "-o", out)
    assert res.exit_code == 2, res.stderr
    suffix = Path(name).suffix.lower()
    assert (f"-o {str(out)!r}: compressed output ({suffix}) is not written; give a plain name, or pipe: "
            f"-o - | {tool} > {name}") in " ".join(res.stderr.split())
    assert not out.exists()
