"""A file output inside a folder output of the same command is a usage error (exit 2), before
any work: the folder is replaced as a whole, so the first run worked and every rerun refused the
folder ("exists and holds 'c.yaml'"). Each test failed on the code before the fix."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from cgavs.cli import cli

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"


def _usage_error(*args: str | Path) -> str:
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, [str(a) for a in args])
    assert res.exit_code == 2, (res.exit_code, res.output)
    return res.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("inner", ["c.yaml", "sub/c.yaml"])
def test_calibrate_output_inside_the_report_folder(tmp_path, inner):
    rep = tmp_path / "rep"
    out = rep / inner
    line = _usage_error("calibrate", SAMPLE / "calibration", "--cols", "9", "--rows", "6",
                        "--square", "0.025", "--report", rep, "-o", out, "-q")
    assert line == (f"Error: -o '{out}' lies in the --report folder '{rep}', which is replaced "
                    "as a whole; write it elsewhere")
    assert not rep.exists()


def test_estimate_results_inside_the_overlay_folder(tmp_path):
    ov = tmp_path / "ov"
    line = _usage_error("estimate", SAMPLE / "scenes", "--calib", SAMPLE / "rig.yaml",
                        "--overlay", ov, "-o", ov / "refs.csv", "-q")
    assert "-o" in line and "lies in the --overlay folder" in line


def test_a_file_next_to_the_folder_is_fine(tmp_path):
    from cgavs.commands._common import check_outputs

    check_outputs({"-o": str(tmp_path / "c.yaml"), "--report": str(tmp_path / "rep")}, {},
                  folders={"--report"})
    check_outputs({"-o": str(tmp_path / "rep2" / "c.yaml"), "--report": str(tmp_path / "rep")},
                  {}, folders={"--report"})
