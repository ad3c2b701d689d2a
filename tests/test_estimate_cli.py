"""``cgavs estimate`` / ``cgavs triangulate`` from the command line (real analyser, red bars)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from cgavs.cli import cli

try:  # tests/ as a package or as a plain folder on sys.path
    from tests.test_estimate_pipeline import make_scenes
except ImportError:  # pragma: no cover
    from test_estimate_pipeline import make_scenes
from cgavs.io.results import read_results


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    folder, calib, truth = make_scenes(tmp, n=5, blank={(3, "right")})
    return tmp, folder, calib, truth


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def test_estimate_csv_and_summary(scenes, tmp_path):
    _, folder, calib, truth = scenes
    out = tmp_path / "refs.csv"
    res = run("estimate", folder, "--calib", calib, "--color", "red", "-o", out)
    assert res.exit_code == 0, res.output
    assert "5 pairs: 4 ok, 1 failed (no_object_right: 1)" in res.output
    rows = read_results(out)
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "no_object_right", "ok"]
    for r, (_c, d) in zip(rows, truth, strict=True):
        if r["status"] == "ok":
            axis = np.array([r["axis_dx"], r["axis_dy"], r["axis_dz"]])
            assert np.degrees(np.arccos(min(1.0, abs(axis @ d)))) < 6.0  # plumbing, not accuracy


def test_stdout_and_quiet(scenes):
    _, folder, calib, _ = scenes
    res = run("estimate", folder, "--calib", calib, "-q", "--format", "jsonl", "-o", "-")
    assert res.exit_code == 0
    lines = res.output.strip().splitlines()
    assert len(lines) == 5 and lines[0].startswith('{"frame":0,')


def test_triangulate_with_new_calibration(scenes, tmp_path):
    """Moving the right camera changes the 3D columns; triangulate with the true calibration
    reproduces estimate's own 3D columns exactly."""
    _, folder, calib, _ = scenes
    out = tmp_path / "refs.csv"
    assert run("estimate", folder, "--calib", calib, "-q", "-o", out).exit_code == 0
    same = tmp_path / "same.csv"
    res = run("triangulate", out, "--calib", calib, "-o", same)
    assert res.exit_code == 0 and "5 rows: 4 ok" in res.output
    assert same.read_bytes() == out.read_bytes()
    data = yaml.safe_load(calib.read_text())
    data["T"] = [2 * t for t in data["T"]]  # twice the baseline: twice the depth
    calib2 = tmp_path / "calib2.yaml"
    calib2.write_text(yaml.safe_dump(data))
    new = tmp_path / "new.jsonl"
    assert run("triangulate", out, "--calib", calib2, "-q", "-o", new).exit_code == 0
    a, b = read_results(out), read_results(new)
    for ra, rb in zip(a, b, strict=True):
        assert ra["status"] == rb["status"]
        if ra["status"] == "ok":
            assert rb["mass_z"] == pytest.approx(2 * ra["mass_z"], rel=1e-9)
            assert rb["axis_dx"] == pytest.approx(ra["axis_dx"], abs=1e-9)
            assert rb["left_theta"] == ra["left_theta"]


def test_bad_input_one_line_errors(scenes, tmp_path):
    tmp, folder, calib, _ = scenes
    res = run("estimate", folder, "--calib", tmp / "missing.yaml", "-o", tmp_path / "x.csv")
    assert res.exit_code == 1 and res.output.strip().endswith("missing.yaml: no such file")
    assert len(res.output.strip().splitlines()) == 1
    res = run("estimate", tmp_path, "--calib", calib, "-o", tmp_path / "x.csv")
    assert res.exit_code == 1 and "cgavs: error:" in res.output
    res = run("estimate", folder, "--calib", calib, "--color", "mauve", "-o", tmp_path / "x.csv")
    assert res.exit_code == 2 and "mauve" in res.output  # a bad option value: a usage error
    res = run("estimate", "--calib", calib, "-o", tmp_path / "x.csv")
    assert res.exit_code == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,stamp\n0,1\n")
    res = run("triangulate", bad, "--calib", calib, "-o", tmp_path / "y.csv")
    assert res.exit_code == 1 and "missing column" in res.output
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "y.csv").exists()


def test_help_has_example():
    for cmd in ("estimate", "triangulate"):
        res = run(cmd, "--help")
        assert res.exit_code == 0 and "Example:" in res.output and "cgavs " + cmd in res.output


def test_globs_and_overlay_with_mask_outline(scenes, tmp_path):
    _, folder, calib, _ = scenes
    out, ov = tmp_path / "refs.csv", tmp_path / "ov"
    res = run("estimate", "--left", f"{folder}/left/*.png", "--right", f"{folder}/right/*.png",
              "--calib", calib, "--overlay", ov, "-q", "-o", out)
    assert res.exit_code == 0, res.output
    assert len(read_results(out)) == 5 and len(list(ov.iterdir())) == 5
    import cv2

    img = cv2.imread(str(ov / "000000.png"))
    yellow = (img[..., 2] > 200) & (img[..., 1] > 200) & (img[..., 0] < 80)
    assert yellow.sum() > 50  # the mask outline is drawn
    res = run("estimate", folder, "--left", f"{folder}/left/*.png", "--calib", calib, "-o", out)
    assert res.exit_code == 2


def test_image_size_columns_and_triangulate_size_check(scenes, tmp_path):
    """estimate records the image size of the 2D columns (CSV, JSONL, MCAP); triangulate refuses
    a calibration of another image_size (the line centre (w-1)/2, (h-1)/2 moves) with one line
    naming the file, and accepts a file without those columns as before."""
    _, folder, calib, _ = scenes
    data = yaml.safe_load(calib.read_text())
    w, h = data["image_size"]
    outs = {}
    for fmt in ("csv", "jsonl", "mcap"):
        outs[fmt] = tmp_path / f"refs.{fmt}"
        res = run("estimate", folder, "--calib", calib, "-q", "--format", fmt, "-o", outs[fmt])
        assert res.exit_code == 0, res.output
        rows = read_results(outs[fmt])
        assert [(r["image_w"], r["image_h"]) for r in rows] == [(w, h)] * 5, fmt
    header = outs["csv"].read_text().splitlines()[0].split(",")
    assert header[-2:] == ["image_w", "image_h"] and header[-4:-2] == ["redetected", "plate"]
    data["image_size"] = [w + 2, h]  # same K, R, T: only the image centre moves
    calib2 = tmp_path / "calib_wide.yaml"
    calib2.write_text(yaml.safe_dump(data))
    for fmt, path in outs.items():
        target = tmp_path / f"tri_{fmt}.csv"
        res = run("triangulate", path, "--calib", calib2, "-o", target)
        assert res.exit_code == 1, (fmt, res.output)
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"cgavs: error: {path}: "), lines
        assert f"{w}x{h}" in lines[0] and f"{w + 2}x{h}" in lines[0]
        assert not target.exists()
    # an older / hand-made file without the columns: accepted, as before
    old = tmp_path / "old.csv"
    text = outs["csv"].read_text().splitlines()
    old.write_text("\n".join(",".join(line.split(",")[:-2]) for line in text) + "\n")
    res = run("triangulate", old, "--calib", calib2, "-o", tmp_path / "old_tri.csv")
    assert res.exit_code == 0, res.output
    assert [(r["image_w"], r["image_h"]) for r in read_results(tmp_path / "old_tri.csv")] == [(w + 2, h)] * 5


def test_triangulate_refuses_a_duplicate_frame(scenes, tmp_path):
    """Like cgavs evaluate: a frame given twice is one line naming the file and the frame."""
    _, folder, calib, _ = scenes
    out = tmp_path / "refs.csv"
    assert run("estimate", folder, "--calib", calib, "-q", "-o", out).exit_code == 0
    lines = out.read_text().splitlines()
    lines[4] = "1" + lines[4][lines[4].index(","):]            # frame 3's row says frame 1
    out.write_text("\n".join(lines) + "\n")
    res = run("triangulate", out, "--calib", calib, "-o", tmp_path / "t.csv")
    assert res.exit_code == 1
    err = res.output.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"cgavs: error: {out}: ") and "frame 1 appears twice" in err[0]
    assert not (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("channels", [1, 3])
def test_grey_images_give_one_warning(scenes, tmp_path, channels):
    """Grey images (single-channel, or B = G = R) cannot be colour-segmented: every pair is
    no_object_both, and one ``cgavs: warning:`` line says why (also with --quiet)."""
    import cv2

    _, folder, calib, _ = scenes
    for side in ("left", "right"):
        (tmp_path / "grey" / side).mkdir(parents=True)
        for p in sorted((folder / side).iterdir()):
            g = cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2GRAY)
            cv2.imwrite(str(tmp_path / "grey" / side / p.name), g if channels == 1 else cv2.merge([g, g, g]))
    for quiet in ((), ("-q",)):
        res = run("estimate", tmp_path / "grey", "--calib", calib, "--color", "red", "-o", tmp_path / "g.csv",
                  *quiet)
        assert res.exit_code == 0, res.output
        warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("cgavs: warning:")]
        assert len(warnings) == 1 and "no colour" in warnings[0] and "left and right" in warnings[0]
        assert {r["status"] for r in read_results(tmp_path / "g.csv")} == {"no_object_both"}


def test_colour_images_with_a_black_frame_give_no_warning(scenes, tmp_path):
    _, folder, calib, _ = scenes  # frame 3 right is all black (no_object_right)
    res = run("estimate", folder, "--calib", calib, "--color", "red", "-o", tmp_path / "c.csv")
    assert res.exit_code == 0 and "warning" not in res.stderr


def test_a_missing_image_keeps_the_frame_numbers_and_warns_also_quietly(scenes, tmp_path):
    """Before: with left/0001 gone, image 0002 came out as frame 1, stamp 0.1 (every later frame
    shifted), and only the summary's 'unpaired right 1' said so, which -q hides."""
    import shutil

    _, folder, calib, _ = scenes
    gap = tmp_path / "gap"
    shutil.copytree(folder, gap)
    removed = sorted((gap / "left").iterdir())[1]
    removed.unlink()
    res = run("estimate", gap, "--calib", calib, "--color", "red", "--fps", "10", "-q",
              "-o", tmp_path / "g.csv")
    assert res.exit_code == 0, res.output
    rows = read_results(tmp_path / "g.csv")
    assert [r["frame"] for r in rows] == [0, 2, 3, 4]
    assert [r["stamp"] for r in rows] == pytest.approx([0.0, 0.2, 0.3, 0.4])
    partner = gap / "right" / removed.name
    assert res.stderr.splitlines() == [
        f"cgavs: warning: 1 right image without a left partner (e.g. {str(partner)!r}): not in the "
        "results; the other pairs keep the frame numbers of their names"]


def test_the_same_images_for_both_cameras_are_refused(scenes, tmp_path):
    """Before: --left and --right naming the same images gave exit 0 and every row
    degenerate_planes, with no hint (calibrate already refused the same mistake)."""
    _, folder, calib, _ = scenes
    glob = str(folder / "left" / "*.png")
    out = tmp_path / "r.csv"
    out.write_text("earlier\n")
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(
        cli, ["estimate", "--left", glob, "--right", glob, "--calib", str(calib), "-o", str(out)])
    assert res.exit_code == 1
    first = sorted((folder / "left").glob("*.png"))[0]
    assert res.stderr.splitlines() == [
        f"cgavs: error: {glob}: 5 pairs of 5 use the same file for both cameras (e.g. {str(first)!r}): "
        "--left and --right must name each camera's own images"]
    assert out.read_text() == "earlier\n"


def _window(*args, config=None):
    from cgavs.commands.estimate import _load_params

    track = {"--track": True, "--no-track": False}.get(args[0]) if args else None
    window = float(args[1]) if len(args) > 1 else None
    return _load_params(config, {}, track, window).tracking.theta_window_deg


def test_track_flags_set_the_tracking_window(tmp_path):
    """--track: the config's window, else 10 deg; --track-window: that; --no-track: none."""
    cfg = tmp_path / "track6.yaml"
    cfg.write_text("tracking:\n  theta_window_deg: 6.0\n")
    assert _window() is None and _window(config=str(cfg)) == 6.0
    assert _window("--track") == 10.0 and _window("--track", config=str(cfg)) == 6.0
    assert _window("--track", 4) == 4.0 and _window("--track", 4, config=str(cfg)) == 4.0
    assert _window("--no-track", config=str(cfg)) is None


def test_track_gives_the_rows_of_the_config_window(scenes, tmp_path):
    """``--track`` = a config with ``tracking.theta_window_deg: 10``; ``--no-track`` over that
    config = the defaults."""
    _, folder, calib, _ = scenes
    cfg = tmp_path / "track10.yaml"
    cfg.write_text("tracking:\n  theta_window_deg: 10.0\n")
    outs = {}
    for name, extra in (("flag", ["--track"]), ("config", ["--config", cfg]), ("default", []),
                        ("off", ["--config", cfg, "--no-track"])):
        outs[name] = tmp_path / f"{name}.csv"
        res = run("estimate", folder, "--calib", calib, "-q", "-o", outs[name], *extra)
        assert res.exit_code == 0, res.output
    assert outs["flag"].read_bytes() == outs["config"].read_bytes()
    assert outs["off"].read_bytes() == outs["default"].read_bytes()


@pytest.mark.parametrize("args,message", [
    (["--track-window", "0"], "expected a finite number > 0 and <= 90"),
    (["--track-window", "91"], "expected a finite number > 0 and <= 90"),
    (["--no-track", "--track-window", "5"], "--track-window implies --track"),
])
def test_bad_track_options_are_usage_errors(scenes, tmp_path, args, message):
    _, folder, calib, _ = scenes
    out = tmp_path / "refs.csv"
    res = run("estimate", folder, "--calib", calib, "-o", out, *args)
    assert res.exit_code == 2 and message in res.output and not out.exists()


def test_a_track_window_too_fine_for_the_vote_names_the_flag(scenes, tmp_path):
    _, folder, calib, _ = scenes
    cfg = tmp_path / "fine.yaml"
    cfg.write_text("symmetry:\n  theta_step_deg: 0.05\n")
    res = run("estimate", folder, "--calib", calib, "--config", cfg, "-o", tmp_path / "r.csv",
              "--track-window", "80")
    assert res.exit_code == 2 and "--track-window: 3201 angle bins" in res.output


def test_a_bad_window_in_the_config_is_the_files_error_also_with_the_flags(scenes, tmp_path):
    _, folder, calib, _ = scenes
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("tracking:\n  theta_window_deg: 120\n")
    for extra in ([], ["--track"], ["--track-window", "5"]):
        res = run("estimate", folder, "--calib", calib, "--config", cfg, "-o", tmp_path / "r.csv", *extra)
        assert res.exit_code == 1 and str(cfg) in res.output, (extra, res.output)
        assert "--track" not in res.output, (extra, res.output)


def test_track_reaches_the_pipeline(scenes, tmp_path, monkeypatch):
    """The parameters run_estimate gets: window 10 with --track, none by default (the rows of the
    5 red-bar scenes are the same either way, so this checks the plumbing itself)."""
    import cgavs.pipelines.estimate as pipeline

    seen = []
    real = pipeline.run_estimate

    def spy(*args, **kwargs):
        seen.append(kwargs["params"].tracking.theta_window_deg)
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "run_estimate", spy)
    _, folder, calib, _ = scenes
    for extra in (["--track"], [], ["--track-window", "4"]):
        res = run("estimate", folder, "--calib", calib, "-q", "-o", tmp_path / "r.csv", *extra)
        assert res.exit_code == 0
    assert seen == [10.0, None, 4.0]
