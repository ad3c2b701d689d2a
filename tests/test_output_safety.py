"""Outputs never destroy inputs or each other (commands/_common.check_outputs, io/atomic).

Each test was a bug found by a review: an output folder or file named an input (an image
folder, an image, truth.json, the robot model) or another output, and the command replaced
the input (exit 0) or failed only after the work. Now these are usage errors (exit 2) before
any work, and every input survives byte for byte. Runs use click's CliRunner on 3 sample pairs.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from cgavs.cli import cli

try:  # tests/ as a package or as a plain folder on sys.path
    from tests.test_cli_bad_input import SIM_CONFIG, copy_sample_pairs
except ImportError:  # pragma: no cover
    from test_cli_bad_input import SIM_CONFIG, copy_sample_pairs

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
ROBOTS = REPO / "configs" / "robots"
BOARD = ["--cols", "9", "--rows", "6", "--square", "0.025", "--min-pairs", "3", "--jobs", "1"]


def run(*args: object, cwd: Path | None = None):
    """Invoke ``cgavs ARGS`` in-process (stderr kept apart; CGAVS_DEBUG off)."""
    import os

    runner = CliRunner(env={"CGAVS_DEBUG": None})
    old = os.getcwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        return runner.invoke(cli, [str(a) for a in args])
    finally:
        os.chdir(old)


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative path -> bytes)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def usage_error(result, *needles: str) -> str:
    """Assert a click usage error (exit 2) whose message holds every needle."""
    assert result.exit_code == 2, (result.exit_code, result.stderr)
    assert "Traceback" not in result.stderr
    for needle in needles:
        assert needle in result.stderr, result.stderr
    return result.stderr


@pytest.fixture()
def scenes(tmp_path: Path) -> Path:
    """Three stereo pairs of the sample scenes in ``tmp_path/sc`` (with truth.json)."""
    out = copy_sample_pairs(tmp_path / "sc")
    shutil.copy(SAMPLE / "scenes" / "truth.json", out / "truth.json")
    return out


@pytest.fixture()
def views(tmp_path: Path) -> Path:
    """Four calibration pairs of the sample data in ``tmp_path/calv``."""
    out = tmp_path / "calv"
    for side in ("left", "right"):
        (out / side).mkdir(parents=True)
        for src in sorted((SAMPLE / "calibration" / side).iterdir())[:4]:
            shutil.copy(src, out / side / src.name)
    return out


@pytest.fixture()
def no_work(monkeypatch):
    """Make the estimate and calibrate pipelines fail if they are reached."""
    import cgavs.pipelines.calibrate as calibrate
    import cgavs.pipelines.estimate as estimate

    def boom(*args, **kwargs):
        raise AssertionError("the work started before the outputs were checked")

    monkeypatch.setattr(estimate, "run_estimate", boom)
    monkeypatch.setattr(calibrate, "calibrate", boom)


# --------------------------------------------------------------------------------------------
# folder outputs (--overlay, --report, simulate -o) onto inputs


@pytest.mark.parametrize("where, message", [
    ("sc/left", "is an image folder of the input"),
    ("sc", "is also the input"),
    ("sc/right/new", "lies in the image folder"),
])
def test_overlay_onto_an_input_folder_is_a_usage_error(tmp_path, scenes, no_work, where, message):
    """Before: --overlay sc/left replaced the left images by the overlays (exit 0)."""
    before = snapshot(scenes)
    result = run("estimate", "sc", "--calib", SAMPLE / "rig.yaml", "-o", "ov.csv",
                 "--overlay", where, cwd=tmp_path)
    usage_error(result, f"--overlay '{where}' {message}")
    assert snapshot(scenes) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sc"]


def test_overlay_onto_a_glob_input_folder_is_a_usage_error(tmp_path, scenes, no_work):
    before = snapshot(scenes)
    result = run("estimate", "--left", "sc/left/*.jpg", "--right", "sc/right", "--calib",
                 SAMPLE / "rig.yaml", "-o", "ov.csv", "--overlay", "sc/left", cwd=tmp_path)
    usage_error(result, "--overlay 'sc/left' is an image folder of the left input 'sc/left/*.jpg'")
    assert snapshot(scenes) == before


@pytest.mark.parametrize("where", ["calv/right", "calv"])
def test_report_onto_an_input_folder_is_a_usage_error(tmp_path, views, no_work, where):
    """Before: --report calv/right replaced the right images by the three plots (exit 0)."""
    before = snapshot(views)
    result = run("calibrate", "calv", *BOARD, "--report", where, "-o", "c.yaml", cwd=tmp_path)
    usage_error(result, f"--report '{where}'")
    assert snapshot(views) == before
    assert not (tmp_path / "c.yaml").exists()


def test_simulate_output_holding_the_config_is_a_usage_error(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    cfg = run_dir / "cfg.yaml"
    shutil.copy(REPO / "configs" / "paper_section6.yaml", cfg)
    result = run("simulate", cfg, "-o", run_dir)
    usage_error(result, f"-o '{run_dir}' holds the config")
    assert sorted(p.name for p in run_dir.iterdir()) == ["cfg.yaml"]


# --------------------------------------------------------------------------------------------
# folders cgavs did not write are never replaced


def test_overlay_never_replaces_a_folder_of_photos(tmp_path, scenes):
    """Before: any folder of *.png was taken for an earlier overlay output and replaced."""
    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "0000.png").write_bytes(b"my holiday")
    out = tmp_path / "r.csv"
    out.write_text("PRECIOUS")
    result = run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", out, "--overlay", photos)
    assert result.exit_code == 1, result.stderr
    assert result.stderr.strip() == (f"cgavs: error: {photos}: exists and holds '0000.png', which "
                                     "this output would not replace; remove the folder or choose a new one")
    assert (photos / "0000.png").read_bytes() == b"my holiday"
    assert out.read_text() == "PRECIOUS"


def test_report_never_replaces_a_folder_of_other_pngs(tmp_path, views, no_work):
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "figure1.png").write_bytes(b"thesis figure")
    result = run("calibrate", views, *BOARD, "--report", rep, "-o", tmp_path / "c.yaml")
    assert result.exit_code == 1, result.stderr
    assert f"{rep}: exists and holds 'figure1.png'" in result.stderr
    assert (rep / "figure1.png").read_bytes() == b"thesis figure"




def test_simulate_never_replaces_a_folder_of_pngs_but_reruns_still_replace(tmp_path):
    """Before: a folder holding only the user's *.png was replaced by the run (exit 0)."""
    cfg = tmp_path / "sim.yaml"
    refs = REPO / "configs" / "data" / "ptu_refs.csv"
    cfg.write_text(SIM_CONFIG.format(robot=ROBOTS / "ptu.yaml", refs=refs))
    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "beach.png").write_bytes(b"mine")
    result = run("simulate", cfg, "-o", photos, "-q")
    assert result.exit_code == 1, result.stderr
    assert f"{photos}: exists and holds 'beach.png', which this output would not replace" in result.stderr
    assert sorted(p.name for p in photos.iterdir()) == ["beach.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photos", "sim.yaml"]  # no temp left
    out = tmp_path / "run"
    assert run("simulate", cfg, "-o", out, "-q").exit_code == 0
    (out / "pose.png").write_bytes(b"an earlier run's plot")
    assert run("simulate", cfg, "-o", out, "-q").exit_code == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "trajectory.csv"]


# --------------------------------------------------------------------------------------------
# file outputs onto a file inside an input folder


def test_output_onto_an_input_image_is_a_usage_error(tmp_path, scenes, views, no_work):
    """Before: estimate -o sc/left/0000.jpg replaced an input image by the results (exit 0)."""
    before = snapshot(tmp_path)
    rig = SAMPLE / "rig.yaml"
    cases = [
        ["estimate", "sc", "--calib", rig, "-o", "sc/left/0000.jpg"],
        ["estimate", "--left", "sc/left/*.jpg", "--right", "sc/right", "--calib", rig,
         "-o", "sc/right/0001.jpg"],
        ["calibrate", "calv", *BOARD, "-o", f"calv/left/{sorted((views / 'left').iterdir())[0].name}"],
    ]
    for args in cases:
        usage_error(run(*args, cwd=tmp_path), f"-o '{args[args.index('-o') + 1]}' is also an input")
    # a new image name in an input image folder would be read next time: refused too
    usage_error(run("estimate", "sc", "--calib", rig, "-o", "sc/left/9999.png", cwd=tmp_path),
                "would be read as an input")
    assert snapshot(tmp_path) == before


def test_evaluate_output_onto_the_truth_in_a_truth_folder_is_a_usage_error(tmp_path, scenes):
    """Before: evaluate refs.csv seqc -o seqc/truth.json replaced the truth by the report."""
    refs = tmp_path / "refs.csv"
    assert run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", refs, "-q").exit_code == 0
    truth = (scenes / "truth.json").read_bytes()
    usage_error(run("evaluate", refs, scenes, "--allow-missing", "-o", scenes / "truth.json"),
                "is also the truth file")
    assert (scenes / "truth.json").read_bytes() == truth
    # a report next to the truth, and results next to the image folders, stay allowed
    result = run("evaluate", refs, scenes, "--allow-missing", "-o", scenes / "report.txt", "-q")
    assert result.exit_code == 0, result.stderr
    result = run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", scenes / "refs.csv", "-q")
    assert result.exit_code == 0, result.stderr
    assert (scenes / "refs.csv").read_bytes() == refs.read_bytes()


def test_kinematics_export_onto_the_model_or_the_output_is_a_usage_error(tmp_path):
    """Before: --export MODEL overwrote the robot model; --export X -o X wrote one over the other."""
    model = tmp_path / "ptu.yaml"
    shutil.copy(ROBOTS / "ptu.yaml", model)
    before = model.read_bytes()
    usage_error(run("kinematics", model, "--export", model, "-o", tmp_path / "k.txt"),
                f"--export '{model}' is also the model")
    same = tmp_path / "same.txt"
    usage_error(run("kinematics", model, "--export", same, "-o", same),
                f"-o and --export are one path ('{same}')")
    assert model.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ptu.yaml"]


# --------------------------------------------------------------------------------------------
# two outputs on one path


def test_output_and_overlay_on_one_path_is_a_usage_error(tmp_path, scenes, no_work):
    """Before: 'unexpected IsADirectoryError' after the whole run, and a folder left behind."""
    result = run("estimate", "sc", "--calib", SAMPLE / "rig.yaml", "-o", "ovs.csv",
                 "--overlay", "ovs.csv", cwd=tmp_path)
    usage_error(result, "-o and --overlay are one path ('ovs.csv')")
    assert not (tmp_path / "ovs.csv").exists()


def test_output_and_report_on_one_path_is_a_usage_error(tmp_path, views, no_work):
    """Before: the whole calibration ran, then the output failed on the report folder."""
    result = run("calibrate", "calv", *BOARD, "--report", "rep2", "-o", "rep2", cwd=tmp_path)
    usage_error(result, "-o and --report are one path ('rep2')")
    assert not (tmp_path / "rep2").exists()


@pytest.mark.parametrize("command, marker", [(["scenes", "--count", "1"], "truth.json"),
                                             (["calibration", "--views", "1"], "truth.yaml")])
def test_synth_never_replaces_a_folder_of_images_but_reruns_still_replace(tmp_path, command, marker):
    """Before: synth scenes/calibration -o a folder of the user's PNGs replaced it (exit 0)."""
    photos = tmp_path / "photos"
    (photos / "left").mkdir(parents=True)
    (photos / "left" / "0000.png").write_bytes(b"mine")
    result = run("synth", *command, "--rig", SAMPLE / "rig.yaml", "-o", photos, "-q")
    assert result.exit_code == 1, result.stderr
    assert result.stderr.strip() == (f"cgavs: error: {photos}: exists and holds 'left', which this "
                                     "output would not replace; remove the folder or choose a new one")
    assert snapshot(photos) == {"left/0000.png": b"mine"}
    out = tmp_path / "out"
    for _ in range(2):
        result = run("synth", *command, "--rig", SAMPLE / "rig.yaml", "-o", out, "-q")
        assert result.exit_code == 0, result.stderr
    assert (out / marker).is_file()


@pytest.mark.parametrize("command, marker", [(["scenes", "--count", "1"], "truth.json"),
                                             (["calibration", "--views", "1"], "truth.yaml")])
def test_synth_output_holding_its_rig_is_a_usage_error(tmp_path, command, marker):
    """Before: a rerun into OUT_DIR with --rig OUT_DIR/myrig.yaml deleted myrig.yaml (a .yaml
    beside the rig.yaml it writes looked like an earlier output), exit 0."""
    out = tmp_path / "out"
    assert run("synth", *command, "--rig", SAMPLE / "rig.yaml", "-o", out, "-q").exit_code == 0
    rig = out / "myrig.yaml"
    shutil.copy(SAMPLE / "rig.yaml", rig)
    before = snapshot(out)
    result = run("synth", *command, "--rig", rig, "-o", out, "-q")
    usage_error(result, f"OUT_DIR '{out}' holds the rig '{rig}'; give another folder")
    assert snapshot(out) == before and (out / marker).is_file()
