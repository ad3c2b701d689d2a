"""Command-line mistakes in option values are usage errors (exit 2) naming the option, before
any file is read or written (docs/cli.md). Each case was accepted, or was exit 1, before.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from cgavs.cli import cli

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
RIG = SAMPLE / "rig.yaml"


def run(*args: object):
    """Invoke ``cgavs ARGS`` in-process (stderr kept apart; CGAVS_DEBUG off)."""
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, [str(a) for a in args])


def usage_error(result, *needles: str) -> None:
    """Assert a click usage error (exit 2) whose message holds every needle."""
    assert result.exit_code == 2, (result.exit_code, result.stderr)
    assert "Traceback" not in result.stderr and "unexpected" not in result.stderr
    for needle in needles:
        assert needle in result.stderr, result.stderr


@pytest.fixture()
def refs(tmp_path: Path) -> Path:
    """A tiny estimate results file (two sample pairs)."""
    import shutil

    scenes = tmp_path / "sc"
    for side in ("left", "right"):
        (scenes / side).mkdir(parents=True)
        for name in ("0000.jpg", "0001.jpg"):
            shutil.copy(SAMPLE / "scenes" / side / name, scenes / side / name)
    out = tmp_path / "refs.csv"
    assert run("estimate", scenes, "--calib", RIG, "-o", out, "-q").exit_code == 0
    return out


@pytest.mark.parametrize("option", ["--min-plane-angle", "--max-plane-ratio"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_plane_options_are_usage_errors(tmp_path, refs, option, value):
    """Before: nan was accepted (every row 'degenerate_planes', or the ratio test silently off),
    and --max-plane-ratio inf too."""
    for command in (["estimate", SAMPLE / "scenes"], ["triangulate", refs]):
        out = tmp_path / "out.csv"
        result = run(*command, "--calib", RIG, option, value, "-o", out)
        usage_error(result, f"Invalid value for '{option}'")
        assert not out.exists()


@pytest.mark.parametrize("args", [
    ["calibrate", SAMPLE / "calibration", "--cols", "9", "--rows", "6", "--square", "nan"],
    ["calibrate", SAMPLE / "calibration", "--cols", "9", "--rows", "6", "--square", "0.025",
     "--max-rms", "inf"],
    ["calibrate", SAMPLE / "calibration", "--cols", "9", "--rows", "6", "--square", "0.025",
     "--outlier-factor", "nan"],
    ["synth", "scenes", "--rig", RIG, "--count", "1", "--fps", "nan"],
    ["synth", "scenes", "--rig", RIG, "--count", "1", "--fps", "0"],
    ["synth", "scenes", "--rig", RIG, "--count", "1", "--occlusion", "nan"],
    ["synth", "calibration", "--rig", RIG, "--views", "1", "--square", "inf"],
])
def test_non_finite_or_zero_values_are_usage_errors(tmp_path, args):
    """Before: nan passed the ranges (click compares and nan is never out of range), and
    synth scenes --fps 0 was 'unexpected ZeroDivisionError'."""
    out = tmp_path / "out"
    option = next(a for a in reversed(args) if isinstance(a, str) and a.startswith("--"))
    usage_error(run(*args, "-o", out), f"Invalid value for '{option}'")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, option", [
    (["synth", "rig", "--width", "1000000", "--height", "1000000"], "--width"),  # before: exit 0
    (["synth", "rig", "--height", "16385"], "--height"),
    (["synth", "scenes", "--rig", RIG, "--count", "100001"], "--count"),
    (["synth", "scenes", "--rig", RIG, "--count", "1", "--fps", "1e-310"], "--fps"),  # before: inf stamps
    (["synth", "calibration", "--rig", RIG, "--views", "1001"], "--views"),
    (["synth", "calibration", "--rig", RIG, "--views", "1", "--cols", "51"], "--cols"),
    (["synth", "calibration", "--rig", RIG, "--views", "1", "--square", "1e300"], "--square"),
    (["estimate", SAMPLE / "scenes", "--calib", RIG, "--max-plane-ratio", "1e300"], "--max-plane-ratio"),
])
def test_sizes_and_counts_beyond_their_ranges_are_usage_errors(tmp_path, args, option):
    """Before: accepted; synth rig --width 1000000 wrote a rig on which synth scenes died with
    'unexpected MemoryError', and estimate --max-plane-ratio 1e300 widened the re-detection
    window to infinity."""
    out = tmp_path / "out"
    usage_error(run(*args, "-o", out), f"Invalid value for '{option}'")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [["rig"], ["scenes", "--rig", RIG, "--count", "1"],
                                     ["calibration", "--rig", RIG, "--views", "1"]])
def test_negative_seed_is_a_usage_error(tmp_path, command):
    """Before: 'cgavs: error: unexpected ValueError: ...' exit 1."""
    out = tmp_path / "out"
    usage_error(run("synth", *command, "--seed", "-1", "-o", out),
                "Invalid value for '--seed': -1 is not in the range x>=0")
    assert not out.exists()


def test_end_before_start_is_a_usage_error(tmp_path):
    """Before: 'cgavs: error: sc: end (1.0) must be after start (3.0)' exit 1."""
    out = tmp_path / "r.csv"
    for start, end in (("3", "1"), ("2", "2")):
        usage_error(run("estimate", SAMPLE / "scenes", "--calib", RIG, "--start", start, "--end", end,
                        "-o", out), f"--end ({end}) must be after --start ({start})")
    assert not out.exists()


@pytest.mark.parametrize("flag", ["--hsv-lower", "--hsv-upper"])
def test_malformed_hsv_alone_names_the_value(tmp_path, flag):
    """Before: '--hsv-lower a,b,c' alone said 'give both or neither', not what is wrong."""
    out = tmp_path / "r.csv"
    result = run("estimate", SAMPLE / "scenes", "--calib", RIG, flag, "a,b,c", "-o", out)
    usage_error(result, f"{flag}: expected H,S,V (three integers), got 'a,b,c'")
    assert "give both" not in result.stderr
    usage_error(run("estimate", SAMPLE / "scenes", "--calib", RIG, flag, "200,0,0", "-o", out),
                f"{flag}: H must be in 0..179")
    # a well-formed value alone still needs its partner
    usage_error(run("estimate", SAMPLE / "scenes", "--calib", RIG, flag, "0,0,0", "-o", out),
                "give both or neither")
    assert not out.exists()


def test_inverted_hsv_s_v_bounds_are_a_usage_error_naming_the_options(tmp_path):
    """Before: 'cgavs: error: segmentation.hsv_lower: S and V lower bounds above the upper ones',
    exit 1: a config key the user never typed, and no values. From a config file it stays an
    error of that file (exit 1), now with the values."""
    out = tmp_path / "r.csv"
    usage_error(run("estimate", SAMPLE / "scenes", "--calib", RIG, "--hsv-lower", "10,255,255",
                    "--hsv-upper", "10,0,0", "-o", out),
                "--hsv-lower/--hsv-upper: S and V lower bounds (255, 255) above the upper ones (0, 0)")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("segmentation:\n  hsv_lower: [0, 200, 200]\n  hsv_upper: [10, 100, 255]\n")
    res = run("estimate", SAMPLE / "scenes", "--calib", RIG, "--config", cfg, "-o", out)
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [f"cgavs: error: {cfg}: segmentation.hsv_lower: S and V lower "
                                       "bounds (200, 200) above the upper ones (100, 255)"]
    assert not out.exists()


@pytest.mark.parametrize("command", [["estimate", "--calib", RIG], ["calibrate", "--cols", "9", "--rows", "6",
                                                                    "--square", "0.025"]])
@pytest.mark.parametrize("flag", ["--left", "--right"])
def test_an_empty_glob_is_a_usage_error(tmp_path, command, flag):
    """Before: '--left ""' (an unset shell variable) globbed the current folder: the error listed
    its files, and a folder holding as many images as right/ would have been used silently."""
    other = "--right" if flag == "--left" else "--left"
    out = tmp_path / "out.yaml"
    usage_error(run(*command, flag, "", other, str(SAMPLE / "scenes" / "right" / "*"), "-o", out),
                f"Invalid value for '{flag}': empty pattern")
    assert not out.exists()


@pytest.mark.parametrize("args", [
    ["estimate", SAMPLE / "scenes", "--calib", RIG, "-o"],
    ["triangulate", "REFS", "--calib", RIG, "-o"],
    ["evaluate", "REFS", SAMPLE / "scenes", "-o"],
    ["synth", "rig"],
    ["kinematics", REPO / "configs" / "robots" / "ptu.yaml", "--q", "0,0", "--export"],
])
def test_a_file_output_ending_in_a_slash_is_a_usage_error(tmp_path, refs, args):
    """Before: '-o results/' with no such folder wrote a *file* 'results' (exit 0), which then
    blocked 'mkdir results'."""
    out = f"{tmp_path / 'results'}/"
    args = [refs if a == "REFS" else a for a in args]
    flag = {"synth": "OUTPUT", "kinematics": "--export"}.get(str(args[0]), "-o")
    usage_error(run(*args, out), f"{flag} {out!r} ends in '/', a folder name")
    assert not (tmp_path / "results").exists()


def test_a_folder_output_may_end_in_a_slash(tmp_path):
    out = f"{tmp_path / 'ov'}/"
    res = run("estimate", SAMPLE / "scenes", "--calib", RIG, "--overlay", out, "-q", "-o", tmp_path / "r.csv",
              "--end", "0.15", "--fps", "10")
    assert res.exit_code == 0, res.stderr
    assert (tmp_path / "ov").is_dir()
