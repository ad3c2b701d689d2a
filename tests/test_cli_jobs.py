"""``--jobs`` above the CPU count is capped with a warning (``capped_jobs``); values below the
minimum stay usage errors (exit 2).

Before: ``calibrate -j 1000`` on 15 pairs started 15 detection workers on a 2-CPU machine
(one per pair, up to 1000). ``estimate --jobs`` never uses more than two workers (one per
camera): above 2 it says so (before: silently, although docs/cli.md promised a warning).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.commands._common import capped_jobs

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"


def test_jobs_above_the_cpus_are_capped_with_a_warning(capsys):
    assert capped_jobs(1000, cpus=2) == 2
    assert capsys.readouterr().err == ("cgavs: warning: --jobs 1000 is more than the 2 CPU(s) "
                                       "this process may use; using 2\n")


@pytest.mark.parametrize("jobs", [0, 1, 2])
def test_jobs_within_the_cpus_pass_quietly(jobs, capsys):
    assert capped_jobs(jobs, cpus=2) == jobs
    assert capsys.readouterr().err == ""


def test_default_cpus_is_at_least_one():
    assert capped_jobs(10**6) >= 1


@pytest.mark.parametrize(("command", "jobs"), [("estimate", "0"), ("estimate", "-1"),
                                               ("calibrate", "-1")])
def test_jobs_below_the_minimum_are_usage_errors(command, jobs, tmp_path):
    res = CliRunner().invoke(cli, [command, str(SAMPLE / "scenes"), "--calib", str(SAMPLE / "rig.yaml"),
                                   "--jobs", jobs, "-o", str(tmp_path / "o")]
                             if command == "estimate" else
                             [command, str(SAMPLE / "calibration"), "--cols", "9", "--rows", "6",
                              "--square", "0.025", "--jobs", jobs, "-o", str(tmp_path / "o")])
    assert res.exit_code == 2 and "--jobs" in res.stderr


def test_calibrate_caps_its_jobs(tmp_path, monkeypatch):
    """calibrate hands the capped value to the pipeline (and warns)."""
    import cgavs.commands._common as common
    import cgavs.pipelines.calibrate

    seen = {}

    def stop(inputs, spec, options, **kwargs):
        seen["jobs"] = options.jobs
        raise SystemExit(0)

    monkeypatch.setattr(cgavs.pipelines.calibrate, "calibrate", stop)
    monkeypatch.setattr(common.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    args = ["calibrate", str(SAMPLE / "calibration"), "--cols", "9", "--rows", "6", "--square", "0.025",
            "--jobs", "1000", "-o", str(tmp_path / "c.yaml")]
    res = CliRunner().invoke(cli, args)
    assert seen == {"jobs": 2}, res.output
    assert "--jobs 1000 is more than the 2 CPU(s)" in res.stderr


def test_estimate_says_it_uses_at_most_two_workers(tmp_path, monkeypatch):
    import cgavs.pipelines.estimate

    seen = {}

    def stop(*args, **kwargs):
        seen["jobs"] = kwargs["jobs"]
        raise SystemExit(0)

    monkeypatch.setattr(cgavs.pipelines.estimate, "run_estimate", stop)
    for jobs, warning in (("2", ""), ("8", "cgavs: warning: --jobs 8: estimate uses at most 2 worker "
                                           "processes (one per camera); using 2\n")):
        args = ["estimate", str(SAMPLE / "scenes"), "--calib", str(SAMPLE / "rig.yaml"), "--jobs", jobs,
                "-o", str(tmp_path / "r.csv")]
        res = CliRunner().invoke(cli, args)
        assert seen.pop("jobs") == 2, res.output
        assert res.stderr == warning
