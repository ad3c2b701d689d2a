"""Ambiguous left/right pairing: the right camera offset by close to half a frame period.

With offset ``d`` and period ``P`` a right message's partner is ``d`` away and the other left
neighbour ``P - d``: at ``d`` near ``P/2`` jitter swaps partners and any partner is half a
frame away in time. Before, estimate wrote such pairs as ``ok`` without a word. The stamp
pattern is known here (no pairing code computes the truth); images carry their frame number
as pixel value, so a pair's frame is read back from the pixels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.io import stamp_pairing
from cgavs.io.mcap_write import open_image_mcap
from cgavs.io.sources import open_stereo_source
from cgavs.io.stamp_pairing import LEFT, RIGHT, Paired, pair_stream

try:  # tests/ as a package or as a plain folder on sys.path
    from tests.test_estimate_pipeline import make_scenes
except ImportError:  # pragma: no cover
    from test_estimate_pipeline import make_scenes

T0 = 1_700_000_000_000_000_000  # ns
P = 100_000_000  # 10 fps
#: a ~30 fps period whose half, through seconds (``P / 2e9 * 1e9``), rounds a hair below
#: ``P / 2``: a default tolerance computed that way did not pair an offset of exactly ``P / 2``
P_ROUNDS_LOW = 33_333_336
LEFT_TOPIC, RIGHT_TOPIC = "/cam/left/image_raw", "/cam/right/image_raw"


def _stamp_log(path: Path, offset: int, *, n: int = 12, period: int = P,
               jitter: int = 0, seed: int = 0) -> Path:
    """Left at ``T0 + i P``, right ``offset`` ns later (plus uniform jitter up to ``jitter``);
    4x4 mono8 images whose pixels are the frame number (left) and 100 + it (right)."""
    rng = np.random.default_rng(seed)
    with open_image_mcap(path) as w:
        for i in range(n):
            t = T0 + i * period
            w.write_raw(LEFT_TOPIC, t, np.full((4, 4), i, np.uint8))
            dt = int(rng.integers(-jitter, jitter + 1)) if jitter else 0
            w.write_raw(RIGHT_TOPIC, t + offset + dt, np.full((4, 4), 100 + i, np.uint8))
    return path


def _frames(source) -> list[tuple[int, int]]:
    """(left frame, right frame) of every pair, from the pixels."""
    return [(int(f.left[0, 0]), int(f.right[0, 0]) - 100) for f in source]


# -- the offset measure ------------------------------------------------------------------------

@pytest.mark.parametrize("fraction, flagged", [
    (0.0, False), (0.05, False), (0.2, False), (0.25, False),  # at most a quarter: not flagged
    (0.3, True), (0.45, True), (0.5, True), (-0.45, True), (0.55, True),  # 0.55 P late = 0.45 early
])
def test_ambiguous_offset_is_a_quarter_period(fraction, flagged):
    left = T0 + P * np.arange(40)
    right = left + int(fraction * P)
    got = stamp_pairing.ambiguous_offset(left, right, P)
    if flagged:
        folded = min(abs(fraction), 1 - abs(fraction)) * P  # distance to the nearest left
        assert got == pytest.approx(folded)
    else:
        assert got is None
    assert stamp_pairing.AMBIGUOUS_FRACTION == 0.25


def test_nearest_offsets_ignore_right_times_outside_the_left_span():
    """A right camera that started earlier (or stopped later) has messages with one left
    neighbour only: they say nothing about the offset and are left out."""
    left = T0 + P * np.arange(10)
    right = T0 + P * np.arange(-20, 30) + P // 20  # 5 ms late, 20 frames before, 20 after
    offsets = stamp_pairing.nearest_offsets(left, right)
    assert offsets.tolist() == [P // 20] * 9  # right of frames 0..8 (frame 9's is after the span)
    assert stamp_pairing.ambiguous_offset(left, right, P) is None
    assert stamp_pairing.nearest_offsets([], right).size == 0
    assert stamp_pairing.ambiguous_offset(left, T0 - P * np.arange(1, 5), P) is None  # no overlap
    assert stamp_pairing.ambiguous_offset(left, right, None) is None


# -- the MCAP source ---------------------------------------------------------------------------

@pytest.mark.parametrize("fraction", [0.45, -0.45])
def test_offset_near_half_a_period_warns(tmp_path, fraction):
    log = _stamp_log(tmp_path / "far.mcap", int(fraction * P))
    src = open_stereo_source(log)
    warning = src.pairing_warning
    assert warning is not None and src.warnings == (warning,)
    assert warning.startswith(f"{log}: right messages are 45 ms (median) from the nearest left "
                              "message, 0.45 of the 100 ms frame period: pairing by log time is "
                              "ambiguous")
    assert "--left-topic/--right-topic" in warning and "--tolerance of at most 0.025 s" in warning
    assert "\n" not in warning
    pairs = _frames(src)
    assert pairs == [(i, i) for i in range(12)]  # no jitter: still the own partner
    assert src.stats.ambiguous_pairs == 12


@pytest.mark.parametrize("fraction", [0.05, -0.05, 0.2])
def test_small_offsets_do_not_warn(tmp_path, fraction):
    log = _stamp_log(tmp_path / "near.mcap", int(fraction * P), jitter=P // 50)
    src = open_stereo_source(log)
    assert src.pairing_warning is None and src.warnings == ()
    assert _frames(src) == [(i, i) for i in range(12)]
    assert src.stats.ambiguous_pairs == 0


def test_jitter_near_half_a_period_swaps_partners_and_warns(tmp_path):
    """The danger itself: 0.45 P with +-0.1 P jitter pairs some right images with the wrong
    left frame (nothing in the stamps can tell); the warning says so."""
    log = _stamp_log(tmp_path / "swap.mcap", int(0.45 * P), n=40, jitter=P // 10, seed=3)
    src = open_stereo_source(log)
    pairs = _frames(src)
    assert any(a != b for a, b in pairs)
    assert src.pairing_warning is not None
    assert src.stats.ambiguous_pairs == len(pairs)


def test_a_tolerance_of_at_most_a_quarter_period_silences_the_warning(tmp_path):
    log = _stamp_log(tmp_path / "far.mcap", int(0.45 * P))
    narrow = open_stereo_source(log, tolerance=0.02)  # 20 ms < P/4: no far pair can form
    assert narrow.pairing_warning is None
    assert _frames(narrow) == [] and narrow.stats.unpaired_left == 12
    assert open_stereo_source(log, tolerance=0.025).pairing_warning is None  # the bound it names
    wide = open_stereo_source(log, tolerance=0.05)
    assert wide.pairing_warning is not None and len(_frames(wide)) == 12


@pytest.mark.parametrize("period", [P, P_ROUNDS_LOW])
@pytest.mark.parametrize("late", [True, False], ids=["right-late", "right-early"])
def test_exactly_half_a_period_pairs_the_first_message_with_the_next(tmp_path, period, late):
    """A tie (each right message equally far from two left ones) is decided by time order:
    the earlier message gets the partner, so right-late pairs each right image with the left
    one before it and right-early each left image with the right one before it; every message
    pairs (a gap equal to the default tolerance, half the period, pairs: also for periods
    whose half does not survive the trip through seconds), and the warning is given. The
    bare pairing gives the same, in log-time order or one side after the other (the rule
    itself is unchanged from before: these lines guard it)."""
    n, half = 12, period // 2
    offset = half if late else -half
    left = [(LEFT, i * period, i) for i in range(n)]
    right = [(RIGHT, i * period + offset, i) for i in range(n)]
    for ordered, messages in ((True, sorted(left + right, key=lambda m: (m[1], m[0]))),
                              (False, left + right)):
        events = list(pair_stream(messages, half, ordered=ordered))
        assert [(e.left, e.right) for e in events] == [(i, i) for i in range(n)]
        assert all(isinstance(e, Paired) for e in events)
    log = _stamp_log(tmp_path / "tie.mcap", offset, n=n, period=period)
    src = open_stereo_source(log)
    assert _frames(src) == [(i, i) for i in range(n)]
    assert (src.stats.unpaired_left, src.stats.unpaired_right) == (0, 0)
    assert src.pairing_warning is not None and ", 0.50 of the " in src.pairing_warning


@pytest.mark.parametrize("fps", [10.0, 100.0])
def test_synthetic_logs_do_not_warn(tmp_path, fps):
    from cgavs.pipelines.synth import synth_scenes
    from cgavs.synth.rig import random_rig

    synth_scenes(tmp_path / "s", random_rig(3, 64, 48), count=4, seed=2, mcap=True, fmt="jpg", fps=fps)
    with open_stereo_source(tmp_path / "s" / "scenes.mcap") as src:
        assert src.warnings == ()
        assert len(list(src)) == 3 and src.stats.ambiguous_pairs == 0


# -- cgavs estimate ----------------------------------------------------------------------------

def _scenes_log(folder: Path, out: Path, offset: int) -> Path:
    """The scenes' PNGs as raw bgr8 messages, left at ``T0 + i P``, right ``offset`` later."""
    import cv2

    lefts, rights = sorted((folder / "left").iterdir()), sorted((folder / "right").iterdir())
    with open_image_mcap(out) as w:
        for i, (lp, rp) in enumerate(zip(lefts, rights, strict=True)):
            w.write_raw(LEFT_TOPIC, T0 + i * P, cv2.imread(str(lp)))
            w.write_raw(RIGHT_TOPIC, T0 + i * P + offset, cv2.imread(str(rp)))
    return out


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("offset")
    folder, calib, _ = make_scenes(tmp, n=4)
    return tmp, folder, calib


def test_estimate_warns_about_a_half_period_offset_also_quietly(scenes, tmp_path):
    """0.45 P: one warning line, also with -q, and the summary counts the far pairs; a
    synchronised log (3 ms at 10 fps) prints what it printed before."""
    _, folder, calib = scenes
    log = _scenes_log(folder, tmp_path / "far.mcap", int(0.45 * P))
    runner = CliRunner()
    for quiet in ((), ("-q",)):
        out = tmp_path / "refs.csv"
        res = runner.invoke(cli, ["estimate", str(log), "--calib", str(calib), "--color", "red",
                                  "-o", str(out), *quiet])
        assert res.exit_code == 0, res.output
        warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("cgavs: warning:")]
        assert len(warnings) == 1, res.stderr
        assert warnings[0].startswith(f"cgavs: warning: {log}: right messages are 45 ms (median)")
        assert warnings == [f"cgavs: warning: {open_stereo_source(log).pairing_warning}"]
        if quiet:
            assert res.stderr.splitlines() == warnings
        else:
            assert "4 pairs: 4 ok, 0 failed; ambiguous pairs 4 -> " in res.stderr
    log = _scenes_log(folder, tmp_path / "near.mcap", 3_000_000)
    res = runner.invoke(cli, ["estimate", str(log), "--calib", str(calib), "--color", "red",
                              "-o", str(tmp_path / "refs.csv")])
    assert res.exit_code == 0, res.output
    assert "warning" not in res.stderr and "ambiguous" not in res.stderr
    assert res.stderr.splitlines()[-1] == f"4 pairs: 4 ok, 0 failed -> {tmp_path / 'refs.csv'}"


def test_calibrate_reports_an_ambiguous_pairing_too(tmp_path):
    """Before: calibrate on such a log said nothing (a moving board then pairs views of two
    instants); the warning is printed and kept in the calibration file's warnings."""
    from cgavs.io.calibration import read_calibration

    runner = CliRunner()
    rig, views = tmp_path / "rig.yaml", tmp_path / "views"
    assert runner.invoke(cli, ["synth", "rig", str(rig), "--quiet"]).exit_code == 0
    res = runner.invoke(cli, ["synth", "calibration", str(views), "--rig", str(rig), "--views", "8",
                              "--seed", "1", "--quiet"])
    assert res.exit_code == 0, res.output
    log = _scenes_log(views, tmp_path / "far.mcap", int(0.45 * P))
    out = tmp_path / "calib.yaml"
    res = runner.invoke(cli, ["calibrate", str(log), "--cols", "9", "--rows", "6", "--square",
                              "0.025", "--jobs", "1", "-q", "-o", str(out)])
    assert res.exit_code == 0, res.output
    line = open_stereo_source(log).pairing_warning
    assert line and f"cgavs: warning: {line}" in res.stderr.splitlines()
    assert line in read_calibration(out).extra["warnings"]
