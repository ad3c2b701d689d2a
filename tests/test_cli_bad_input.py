"""Bad input across the commands: one line ``cgavs: error: <file>: <problem>``, exit 1 (2 for
usage errors), no traceback, and nothing already written is lost.

Each test here was a bug found by the CLI audit; the test fails on the code before the fix.
Runs are in-process (click's CliRunner) and small (3 sample pairs, 20 simulation steps).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from cgavs.cli import cli

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
ROBOTS = REPO / "configs" / "robots"


def run(*args: str, cwd: Path | None = None):
    """Invoke ``cgavs ARGS`` (stderr kept apart; CGAVS_DEBUG off)."""
    runner = CliRunner(env={"CGAVS_DEBUG": None})
    if cwd is None:
        return runner.invoke(cli, [str(a) for a in args])
    import os

    old = os.getcwd()
    os.chdir(cwd)
    try:
        return runner.invoke(cli, [str(a) for a in args])
    finally:
        os.chdir(old)


def one_error(result, exit_code: int = 1) -> str:
    """The single stderr line of a failed run (asserting there is exactly one, no traceback)."""
    assert result.exit_code == exit_code, (result.exit_code, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1, lines
    assert "Traceback" not in result.stderr
    assert lines[0].startswith("cgavs: error: "), lines
    return lines[0]


def copy_sample_pairs(out: Path) -> Path:
    """Three stereo pairs of the sample scenes copied into ``out/left``, ``out/right``."""
    for side in ("left", "right"):
        (out / side).mkdir(parents=True)
        for name in ("0000.jpg", "0001.jpg", "0002.jpg"):
            shutil.copy(SAMPLE / "scenes" / side / name, out / side / name)
    return out


@pytest.fixture()
def scenes(tmp_path: Path) -> Path:
    """Three stereo pairs of the sample scenes in ``tmp_path/sc``."""
    return copy_sample_pairs(tmp_path / "sc")


SIM_CONFIG = """\
robot: {robot}
initial_q: [0.3, -0.2]
duration: 0.2
dt: 0.01
controller: {{law: tanh, K: 7.5, epsilon: 5.0, task: look_at, feedforward: true}}
reference: {{kind: file, file: {refs}, direction_columns: view,
  rotation: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]],
  translation: [0.03, 0.06, 0.12]}}
metrics: {{after: 0.1}}
output: {{plots: false}}
"""


@pytest.fixture()
def sim_config(tmp_path: Path) -> Path:
    cfg = tmp_path / "sim.yaml"
    cfg.write_text(SIM_CONFIG.format(robot=ROBOTS / "ptu.yaml",
                                     refs=REPO / "configs" / "data" / "ptu_refs.csv"))
    return cfg


# --------------------------------------------------------------------------------------------
# output folders and files


def test_simulate_into_a_foreign_folder_refuses_and_keeps_it(tmp_path, sim_config):
    """Before: ``-o`` naming an existing folder replaced it wholesale (a project folder given
    by mistake was deleted)."""
    proj = tmp_path / "proj"
    (proj / "src").mkdir(parents=True)
    (proj / "notes.txt").write_text("important")
    line = one_error(run("simulate", sim_config, "-o", proj, "--quiet"))
    assert line == (f"cgavs: error: {proj}: exists and holds 'notes.txt', which this output would "
                    "not replace; remove the folder or choose a new one")
    assert (proj / "notes.txt").read_text() == "important" and (proj / "src").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["proj", "sim.yaml"]  # no temp left


def test_simulate_into_the_current_folder_refuses(tmp_path, sim_config):
    """Before: ``-o .`` failed with 'unexpected OSError'; ``-o ../here`` deleted the cwd."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "keep.txt").write_text("x")
    for out in (".", "../work"):
        line = one_error(run("simulate", sim_config, "-o", out, "-q", cwd=work))
        assert line == (f"cgavs: error: {out}: is the current folder or one of its parents; "
                        "give a new folder's name")
    assert sorted(p.name for p in work.iterdir()) == ["keep.txt"]


def test_simulate_rerun_replaces_its_own_output(tmp_path, sim_config):
    out = tmp_path / "run"
    assert run("simulate", sim_config, "-o", out, "-q").exit_code == 0
    first = (out / "trajectory.csv").read_bytes()
    result = run("simulate", sim_config, "-o", out, "-q")
    # --quiet leaves only the run's own warnings (docs/cli.md): no error about the folder
    assert result.exit_code == 0
    assert all(ln.startswith("cgavs: warning: ") for ln in result.stderr.splitlines()), result.stderr
    assert (out / "trajectory.csv").read_bytes() == first  # same input, same bytes
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "trajectory.csv"]


def test_simulate_output_dash_is_a_usage_error(tmp_path, sim_config):
    """Before: ``-o -`` made a folder named '-'."""
    result = run("simulate", sim_config, "-o", "-", cwd=tmp_path)
    assert result.exit_code == 2
    assert "'-' (stdout) is for tables only" in result.stderr
    assert not (tmp_path / "-").exists()


@pytest.mark.parametrize("command", ["estimate", "kinematics", "triangulate"])
def test_output_that_is_a_folder_is_one_line(command, tmp_path, scenes):
    """Before: 'unexpected IsADirectoryError ... .sc.xxxx.tmp -> sc' after all the work."""
    refs = tmp_path / "refs.csv"
    if command == "triangulate":
        assert run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", refs, "-q").exit_code == 0
    args = {"estimate": ["estimate", scenes, "--calib", SAMPLE / "rig.yaml"],
            "kinematics": ["kinematics", ROBOTS / "ptu.yaml"],
            "triangulate": ["triangulate", refs, "--calib", SAMPLE / "rig.yaml"]}[command]
    folder = tmp_path / "outdir"
    folder.mkdir()
    line = one_error(run(*args, "-o", folder, "-q"))
    assert line == f"cgavs: error: {folder}: is a folder; give a file name"
    assert list(folder.iterdir()) == []


# --------------------------------------------------------------------------------------------
# progress bars and the summary line


def test_no_progress_bar_frames_when_stderr_is_not_a_terminal(tmp_path, scenes):
    """Before: tqdm wrote its carriage-return frames into a redirected stderr, on the same
    line as the summary (and before the error line)."""
    result = run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", tmp_path / "r.csv")
    assert result.exit_code == 0
    assert result.stderr == f"3 pairs: 3 ok, 0 failed -> {tmp_path / 'r.csv'}\n"
    quiet = run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", tmp_path / "q.csv", "-q")
    assert quiet.exit_code == 0 and quiet.stderr == ""
    assert (tmp_path / "q.csv").read_bytes() == (tmp_path / "r.csv").read_bytes()


# --------------------------------------------------------------------------------------------
# estimate / triangulate / synth: calibrations and image sizes


def _small_copy(src: Path, dst: Path) -> None:
    import cv2

    img = cv2.imread(str(src))
    cv2.imwrite(str(dst), cv2.resize(img, (320, 240)))


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_image_size_error_names_the_image_file(tmp_path, scenes, jobs):
    """Before: the message named only '0001.jpg' (left or right? which folder?)."""
    _small_copy(scenes / "right" / "0001.jpg", scenes / "right" / "0001.jpg")
    out = tmp_path / "refs.csv"
    out.write_text("PRECIOUS")
    line = one_error(run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", out, "-j", jobs))
    assert line == (f"cgavs: error: {scenes / 'right' / '0001.jpg'}: image size 320x240 does not "
                    f"match the calibration's 640x480 ({SAMPLE / 'rig.yaml'})")
    assert out.read_text() == "PRECIOUS"


def test_image_size_error_in_an_mcap_names_the_log_and_message(tmp_path):
    rig = yaml.safe_load((SAMPLE / "rig.yaml").read_text())
    rig["image_size"] = [320, 240]
    calib = tmp_path / "rig320.yaml"
    calib.write_text(yaml.safe_dump(rig))
    log = SAMPLE / "log" / "scenes.mcap"
    line = one_error(run("estimate", log, "--calib", calib, "-o", tmp_path / "r.csv"))
    assert line.startswith(f"cgavs: error: {log}: /stereo/left/image_raw@")
    assert line.endswith(f"image size 640x480 does not match the calibration's 320x240 ({calib})")


@pytest.fixture()
def zero_baseline(tmp_path: Path) -> Path:
    rig = yaml.safe_load((SAMPLE / "rig.yaml").read_text())
    rig["T"] = [0.0, 0.0, 0.0]
    path = tmp_path / "t0.yaml"
    path.write_text(yaml.safe_dump(rig))
    return path


@pytest.mark.parametrize("command", ["estimate", "triangulate", "synth"])
def test_zero_baseline_calibration_is_refused(command, tmp_path, scenes, zero_baseline):
    """Before: T = 0 gave 'ok' rows with every mass centre at the origin (and synth rendered
    scenes from it)."""
    refs = tmp_path / "refs.csv"
    assert run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", refs, "-q").exit_code == 0
    before = refs.read_bytes()
    args = {"estimate": ["estimate", scenes, "--calib", zero_baseline, "-o", refs],
            "triangulate": ["triangulate", refs, "--calib", zero_baseline, "-o", refs],
            "synth": ["synth", "scenes", tmp_path / "s", "--rig", zero_baseline, "--count", "1"]}
    line = one_error(run(*args[command]))
    assert line == f"cgavs: error: {zero_baseline}: T: zero baseline (the two cameras coincide)"
    assert refs.read_bytes() == before and not (tmp_path / "s").exists()


def test_triangulate_core_refuses_a_zero_baseline_rig():
    from cgavs.errors import GeometryError
    from cgavs.vision.stereo import StereoRig, triangulate

    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    rig = StereoRig((640, 480), K, K, np.eye(3), np.zeros(3))
    with pytest.raises(GeometryError, match="zero baseline"):
        triangulate(rig, [[0.1, 5.0]], [[0.1, -5.0]], [[320.0, 240.0]], [[300.0, 240.0]])


# --------------------------------------------------------------------------------------------
# kinematics


def test_kinematics_non_finite_q_is_a_usage_error():
    """Before: exit 1 with 'cgavs: error: joint values must be finite' (no option, no file)."""
    result = run("kinematics", ROBOTS / "ptu.yaml", "--q", "nan,0")
    assert result.exit_code == 2
    assert "--q: joint values must be finite, got 'nan,0'" in result.stderr


def test_kinematics_non_finite_q_file_names_file_and_line(tmp_path):
    qf = tmp_path / "q.txt"
    qf.write_text("0.1, 0.2\ninf, 0.3\n")
    line = one_error(run("kinematics", ROBOTS / "ptu.yaml", "--q-file", qf))
    assert line == f"cgavs: error: {qf}: line 2: joint values must be finite, got 'inf, 0.3'"


# --------------------------------------------------------------------------------------------
# synth: -o/--output like every other command, '-' for the rig


def test_synth_accepts_dash_o_like_the_positional(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert run("synth", "rig", a, "--seed", "3", "-q").exit_code == 0
    result = run("synth", "rig", "-o", b, "--seed", "3")
    assert result.exit_code == 0 and result.stderr.startswith(f"wrote {b}: 640x480 rig")
    assert a.read_bytes() == b.read_bytes()
    scenes = run("synth", "scenes", "--rig", a, "--count", "1", "-o", tmp_path / "s", "-q")
    assert scenes.exit_code == 0 and sorted(p.name for p in (tmp_path / "s").iterdir()) == [
        "left", "rig.yaml", "right", "truth.json"]


@pytest.mark.parametrize("args, message", [
    (["rig", "a.yaml", "-o", "b.yaml"], "two outputs given: OUTPUT 'a.yaml' and -o 'b.yaml'"),
    (["rig"], "give the output: OUTPUT or -o/--output"),
    (["scenes", "-", "--rig", "r.yaml"], "OUT_DIR is a folder; '-' (stdout) is for tables only"),
    (["calibration", "--rig", "r.yaml", "-o", "-"],
     "OUT_DIR is a folder; '-' (stdout) is for tables only"),
])
def test_synth_output_usage_errors(tmp_path, args, message):
    result = run("synth", *args, cwd=tmp_path)
    assert result.exit_code == 2 and message in result.stderr
    assert sorted(tmp_path.iterdir()) == []


def test_synth_rig_to_stdout(tmp_path):
    """Before: the YAML went to stdout, then 'cgavs: error: -: no such file' and exit 1."""
    result = run("synth", "rig", "-", "--seed", "1", "-q")
    assert result.exit_code == 0 and result.stderr == ""
    assert result.stdout == (SAMPLE / "rig.yaml").read_text()


# --------------------------------------------------------------------------------------------
# calibrate: bad options are usage errors, a bad -o fails before the detection


@pytest.mark.parametrize("extra, message", [
    (["--square", "-1"], "Invalid value for '--square': -1.0 is not in the range x>0."),
    (["--cols", "1"], "--cols/rows: a chessboard needs at least 3x3, got 1x6"),
    (["--board", "charuco"], "--marker: a ChArUco board needs a marker size"),
    (["--jobs", "-1"], "Invalid value for '--jobs' / '-j': -1 is not in the range x>=0."),
    (["--outlier-factor", "0.5"], "Invalid value for '--outlier-factor': 0.5 is not in the range x>1."),
    (["--min-pairs", "1"], "Invalid value for '--min-pairs': 1 is not in the range x>=3."),
])
def test_calibrate_bad_option_values_are_usage_errors(tmp_path, extra, message):
    """Before: exit 1 with e.g. 'cgavs: error: square: must be > 0, got -1.0'."""
    args = ["calibrate", SAMPLE / "calibration", "--cols", "9", "--rows", "6", "--square", "0.025",
            *extra, "-o", tmp_path / "c.yaml"]
    result = run(*args)
    assert result.exit_code == 2, result.stderr
    assert message in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_calibrate_bad_output_fails_before_detecting(tmp_path, monkeypatch):
    """Before: the missing output folder was found only after the whole corner detection."""
    import cgavs.pipelines.calibrate as pipeline

    def no_detection(*args, **kwargs):
        raise AssertionError("detection ran before the output was checked")

    monkeypatch.setattr(pipeline, "calibrate", no_detection)
    base = ["calibrate", SAMPLE / "calibration", "--cols", "9", "--rows", "6", "--square", "0.025"]
    line = one_error(run(*base, "-o", tmp_path / "nodir" / "c.yaml"))
    assert line == (f"cgavs: error: {tmp_path / 'nodir' / 'c.yaml'}: cannot write: folder "
                    f"'{tmp_path / 'nodir'}' does not exist")
    (tmp_path / "report.txt").write_text("x")
    line = one_error(run(*base, "--report", tmp_path / "report.txt", "-o", tmp_path / "c.yaml"))
    assert line == f"cgavs: error: {tmp_path / 'report.txt'}: exists and is not a folder"
    report = tmp_path / "report"
    report.mkdir()
    (report / "thesis.tex").write_text("mine")
    line = one_error(run(*base, "--report", report, "-o", tmp_path / "c.yaml"))
    assert line == (f"cgavs: error: {report}: exists and holds 'thesis.tex', which this output "
                    "would not replace; remove the folder or choose a new one")
    assert (report / "thesis.tex").read_text() == "mine"


def test_calibrate_size_mismatch_names_both_image_paths(tmp_path):
    """Before: 'cgavs: error: 0000.jpg: image size 320x240 differs from 640x480 of 0000.jpg'."""
    import cv2

    data = tmp_path / "pairs"
    for side in ("left", "right"):
        (data / side).mkdir(parents=True)
        for name in ("0000.jpg", "0003.jpg"):
            shutil.copy(SAMPLE / "calibration" / side / name, data / side / name)
    small = cv2.resize(cv2.imread(str(data / "right" / "0000.jpg")), (320, 240))
    cv2.imwrite(str(data / "right" / "0000.jpg"), small)
    out = tmp_path / "c.yaml"
    out.write_text("PRECIOUS")
    line = one_error(run("calibrate", data, "--cols", "9", "--rows", "6", "--square", "0.025",
                         "--jobs", "1", "-o", out))
    assert line == (f"cgavs: error: {data / 'right' / '0000.jpg'}: image size 320x240 differs from "
                    f"640x480 of {data / 'left' / '0000.jpg'} (all images of a calibration must "
                    "have one size)")
    assert out.read_text() == "PRECIOUS"


# --------------------------------------------------------------------------------------------
# simulate --sweep


@pytest.mark.parametrize("spec", ["controller.K", "controller.K="])
def test_malformed_sweep_is_a_usage_error(tmp_path, sim_config, spec):
    """Before: exit 1 with 'cgavs: error: --sweep ...' (a command-line mistake)."""
    result = run("simulate", sim_config, "-o", tmp_path / "sw", "--sweep", spec)
    assert result.exit_code == 2
    assert f"Invalid value for '--sweep': {spec!r}: expected KEY=V1,V2,..." in result.stderr


def test_bad_sweep_value_says_it_came_from_the_command_line(tmp_path, sim_config):
    """Before: '<config>: controller.K: expected a number ...', blaming a file that is fine."""
    line = one_error(run("simulate", sim_config, "-o", tmp_path / "sw", "--sweep",
                         "controller.K=1,abc"))
    assert line == (f"cgavs: error: {sim_config}: controller.K: expected a number or a list, "
                    "got 'abc' (from --sweep controller.K=abc)")


def test_sweep_rerun_with_other_values_replaces_the_earlier_sweep(tmp_path, sim_config):
    out = tmp_path / "sw"
    assert run("simulate", sim_config, "-o", out, "-q", "--sweep", "controller.epsilon=1,2").exit_code == 0
    assert run("simulate", sim_config, "-o", out, "-q", "--sweep", "controller.epsilon=3").exit_code == 0
    assert sorted(p.name for p in out.iterdir()) == ["comparison.csv", "epsilon=3"]


# --------------------------------------------------------------------------------------------
# special output paths (never replaced by a rename)


def test_output_to_a_fifo_is_written_in_place(tmp_path):
    """Before: an existing non-regular output (a FIFO; as root also /dev/null, /dev/stdout) was
    replaced by a regular file through the atomic rename."""
    import os
    import threading

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    result = run("kinematics", ROBOTS / "ptu.yaml", "--q", "0,0", "-o", fifo, "-q")
    reader.join(timeout=10)
    assert result.exit_code == 0, result.stderr
    assert fifo.is_fifo()
    assert got and got[0].startswith(b"# ptu: 2 joints")


def test_output_through_a_symlink_keeps_the_link(tmp_path):
    real, link = tmp_path / "real.txt", tmp_path / "link.txt"
    real.write_text("old")
    link.symlink_to(real.name)
    assert run("kinematics", ROBOTS / "ptu.yaml", "-o", link, "-q").exit_code == 0
    assert link.is_symlink() and real.read_text().startswith("# ptu: 2 joints")


def test_unwritable_output_folder_is_one_line(tmp_path, monkeypatch):
    """Before: 'unexpected PermissionError: ... .k.txt.xxxx.tmp' (e.g. -o /sys/k.txt)."""
    import tempfile

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    monkeypatch.setattr(tempfile, "mkdtemp", denied)
    out = tmp_path / "k.txt"
    line = one_error(run("kinematics", ROBOTS / "ptu.yaml", "-o", out))
    assert line == f"cgavs: error: {out}: cannot write in folder '{tmp_path}': Permission denied"
    line = one_error(run("simulate", REPO / "configs" / "ptu_tracking.yaml", "-o", tmp_path / "r"))
    assert line == (f"cgavs: error: {tmp_path / 'r'}: cannot write in folder '{tmp_path}': "
                    "Permission denied")


def test_duplicate_joint_names_are_refused(tmp_path):
    """Before: two joints named 'pan' were accepted (--q-file columns and plots use names)."""
    model = yaml.safe_load((ROBOTS / "ptu.yaml").read_text())
    model["joints"][1]["name"] = "pan"
    path = tmp_path / "dup.yaml"
    path.write_text(yaml.safe_dump(model))
    line = one_error(run("kinematics", path))
    assert line == f"cgavs: error: {path}: joints[1].name: duplicate joint name 'pan' (also joints[0])"


@pytest.mark.parametrize("option, value, message", [
    ("--fps", "0", "Invalid value for '--fps': expected a finite number >= 0.001 and <= 1e+06, got 0.0"),
    ("--fps", "nan", "Invalid value for '--fps': expected a finite number >= 0.001 and <= 1e+06, got nan"),
    ("--tolerance", "-1", "Invalid value for '--tolerance': expected a finite number >= 0 and <= 3600, "
                          "got -1.0"),
    ("--start", "nan", "Invalid value for '--start': expected a finite number >= -1.84467e+10 and "
                       "<= 1.84467e+10 (s; MCAP log times are uint64 ns), got nan"),
    # before: exit 0 with 'inf' stamps (1e-310 passed the > 0 test)
    ("--fps", "1e-310", "Invalid value for '--fps': expected a finite number >= 0.001 and <= 1e+06, "
                        "got 1e-310"),
    ("--fps", "1e7", "Invalid value for '--fps': expected a finite number >= 0.001 and <= 1e+06"),
    # before: accepted (pairs anything)
    ("--tolerance", "1e300", "Invalid value for '--tolerance': expected a finite number >= 0 and <= 3600"),
    # before (an MCAP log): 'unexpected OverflowError: cannot convert float infinity to integer'
    ("--start", "1e300", "Invalid value for '--start': expected a finite number >= -1.84467e+10"),
    ("--start", "-1e300", "Invalid value for '--start': expected a finite number >= -1.84467e+10"),
    ("--end", "1e300", "Invalid value for '--end': expected a finite number >= -1.84467e+10"),
])
def test_estimate_bad_numeric_options_are_usage_errors(tmp_path, scenes, option, value, message):
    """Before: exit 1 with 'cgavs: error: fps must be positive, got 0.0' (no option named;
    --start nan ran and reported 'no stereo pairs')."""
    result = run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", option, value, "-o",
                 tmp_path / "r.csv")
    assert result.exit_code == 2 and message in result.stderr
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.parametrize("option", ["--start", "--end"])
def test_estimate_mcap_time_beyond_uint64_ns_is_a_usage_error(tmp_path, option):
    """Before: 'cgavs: error: unexpected OverflowError: cannot convert float infinity to
    integer' (seconds to nanoseconds of the log time), exit 1; an earlier output is kept."""
    log = SAMPLE / "log" / "scenes.mcap"
    out = tmp_path / "r.csv"
    out.write_text("PRECIOUS\n")
    result = run("estimate", log, "--calib", SAMPLE / "log" / "rig.yaml", option, "1e300", "-o", out)
    assert result.exit_code == 2, result.stderr
    assert f"Invalid value for '{option}'" in result.stderr and "uint64" in result.stderr
    assert out.read_text() == "PRECIOUS\n"


def test_mcap_source_refuses_a_time_beyond_uint64_ns():
    """The library too: an InputError naming the log, not an OverflowError."""
    from cgavs.errors import InputError
    from cgavs.io.mcap_source import McapStereoSource

    log = SAMPLE / "log" / "scenes.mcap"
    with pytest.raises(InputError) as exc:
        McapStereoSource(log, start=1e300)
    assert str(log) in str(exc.value) and "uint64" in str(exc.value)


# --------------------------------------------------------------------------------------------
# YAML: a key given twice


def test_duplicate_yaml_key_is_an_error(tmp_path, sim_config):
    """Before: PyYAML kept the last 'duration' silently (the run ignored the line above it)."""
    text = sim_config.read_text().replace("duration: 0.2\n", "duration: 0.2\nduration: 5\n")
    cfg = tmp_path / "dup.yaml"
    cfg.write_text(text)
    line = one_error(run("simulate", cfg, "-o", tmp_path / "run"))
    assert line == f"cgavs: error: {cfg}: invalid YAML at line 4: duplicate key 'duration'"
    rig = (SAMPLE / "rig.yaml").read_text() + "rms: 0.5\n"
    calib = tmp_path / "rig.yaml"
    calib.write_text(rig)
    line = one_error(run("synth", "scenes", tmp_path / "s", "--rig", calib, "--count", "1"))
    assert line.startswith(f"cgavs: error: {calib}: invalid YAML at line ")
    assert line.endswith(": duplicate key 'rms'")


# --------------------------------------------------------------------------------------------
# estimate --overlay


def test_overlay_into_a_foreign_folder_fails_first_and_keeps_the_results(tmp_path, scenes):
    """Before: the results file was replaced, then the overlay folder failed (exit 1 with the
    earlier results lost)."""
    out = tmp_path / "refs.csv"
    out.write_text("PRECIOUS")
    ov = tmp_path / "ov"
    ov.mkdir()
    (ov / "notes.md").write_text("mine")
    line = one_error(run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", out,
                         "--overlay", ov))
    assert line == (f"cgavs: error: {ov}: exists and holds 'notes.md', which this output would not "
                    "replace; remove the folder or choose a new one")
    assert out.read_text() == "PRECIOUS"
    assert sorted(p.name for p in ov.iterdir()) == ["notes.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ov", "refs.csv", "sc"]


def test_overlay_rerun_replaces_its_pngs_and_dash_is_a_usage_error(tmp_path, scenes):
    ov = tmp_path / "ov"
    args = ["estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", tmp_path / "r.csv", "-q"]
    assert run(*args, "--overlay", ov).exit_code == 0
    (scenes / "left" / "0002.jpg").unlink()
    (scenes / "right" / "0002.jpg").unlink()
    assert run(*args, "--overlay", ov).exit_code == 0
    assert sorted(p.name for p in ov.iterdir()) == ["000000.png", "000001.png"]
    result = run(*args, "--overlay", "-")
    assert result.exit_code == 2 and "'-' (stdout) is for tables only" in result.stderr


@pytest.mark.parametrize("command", ["estimate", "calibrate"])
def test_folder_with_left_but_no_right_says_so(tmp_path, scenes, command):
    """Before: 'cgavs: error: sc: empty folder' for a folder holding left/ with images."""
    shutil.rmtree(scenes / "right")
    args = {"estimate": ["--calib", SAMPLE / "rig.yaml"],
            "calibrate": ["--cols", "9", "--rows", "6", "--square", "0.025"]}[command]
    line = one_error(run(command, scenes, *args, "-o", tmp_path / "out"))
    assert line == f"cgavs: error: {scenes}: has a left/ sub-folder but no right/ sub-folder"


def test_estimate_start_past_the_end_says_why_there_are_no_pairs(tmp_path, scenes):
    """Before: 'sc: no stereo pairs in sc: 3 image pairs (matched by name)' (which contradicts
    itself unless you remember --start)."""
    line = one_error(run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "--start", "50",
                         "-o", tmp_path / "r.csv"))
    assert line == (f"cgavs: error: {scenes}: no stereo pairs between --start and --end (6 images "
                    f"outside them) in {scenes}: 3 image pairs (matched by name)")


def test_two_outputs_on_stdout_are_usage_errors(tmp_path, scenes):
    """Before: triangulate --format mcap -o - was exit 1 (estimate: 2); kinematics --export -
    interleaved the YAML with the table on stdout."""
    refs = tmp_path / "refs.csv"
    assert run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "-o", refs, "-q").exit_code == 0
    result = run("triangulate", refs, "--calib", SAMPLE / "rig.yaml", "--format", "mcap", "-o", "-")
    assert result.exit_code == 2 and "--format mcap needs a file for -o" in result.stderr
    result = run("kinematics", ROBOTS / "ptu.yaml", "--export", "-")
    assert result.exit_code == 2 and "--export - and the output both go to stdout" in result.stderr
    assert result.stdout == ""


@pytest.mark.parametrize("command", ["estimate", "calibrate"])
def test_mcap_cut_before_its_first_image_says_truncated(tmp_path, command):
    """Before: 'found 0 image topics, expected exactly 2; choose with --left-topic/...'
    (the log is cut, no topic choice can help)."""
    log = tmp_path / "cut.mcap"
    log.write_bytes((SAMPLE / "log" / "scenes.mcap").read_bytes()[:100])
    args = {"estimate": ["--calib", SAMPLE / "rig.yaml"],
            "calibrate": ["--cols", "9", "--rows", "6", "--square", "0.025"]}[command]
    line = one_error(run(command, log, *args, "-o", tmp_path / "out"))
    assert line.startswith(f"cgavs: error: {log}: truncated or corrupt MCAP: 0 image topics found "
                           "before the damage (index: ")
    assert not (tmp_path / "out").exists()


def test_simulate_never_replaces_a_folder_of_csv_files(tmp_path, sim_config):
    """A folder of the user's CSV files is not an earlier simulate output, although simulate
    writes CSV files too (it must share a name such as trajectory.csv)."""
    data = tmp_path / "data"
    data.mkdir()
    (data / "refs.csv").write_text("frame,stamp\n")
    line = one_error(run("simulate", sim_config, "-o", data, "-q"))
    assert line == (f"cgavs: error: {data}: exists and holds 'refs.csv', which this output would "
                    "not replace; remove the folder or choose a new one")
    assert sorted(p.name for p in data.iterdir()) == ["refs.csv"]


def test_simulate_rerun_without_plots_or_sweep_replaces_the_earlier_run(tmp_path, sim_config):
    out = tmp_path / "run"
    assert run("simulate", sim_config, "-o", out, "-q").exit_code == 0
    (out / "errors.png").write_bytes(b"an earlier run's plot (plots: true; drawing one is slow)")
    assert run("simulate", sim_config, "-o", out, "-q", "--sweep", "controller.K=1,2").exit_code == 0
    result = run("simulate", sim_config, "-o", out, "-q")
    assert result.exit_code == 0, result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "trajectory.csv"]


# --------------------------------------------------------------------------------------------
# -o naming one of the command's inputs


def test_output_that_is_an_input_is_a_usage_error(tmp_path, scenes):
    """Before: 'estimate --calib c.yaml -o c.yaml' replaced the calibration with the results,
    'evaluate refs.csv ... -o refs.csv' the results with the report (both exit 0)."""
    calib = tmp_path / "c.yaml"
    shutil.copy(SAMPLE / "rig.yaml", calib)
    refs = tmp_path / "refs.csv"
    assert run("estimate", scenes, "--calib", calib, "-o", refs, "-q").exit_code == 0
    before = {p: p.read_bytes() for p in (calib, refs)}
    truth = SAMPLE / "scenes" / "truth.json"
    cases = [
        (["estimate", scenes, "--calib", calib, "-o", calib], "is also the calibration"),
        (["triangulate", refs, "--calib", calib, "-o", calib], "is also the calibration"),
        (["evaluate", refs, truth, "--allow-missing", "-o", refs], "is also the results file"),
        (["kinematics", ROBOTS / "ptu.yaml", "--q-file", refs, "-o", refs], "is also the q file"),
    ]
    for args, message in cases:
        result = run(*args)
        assert result.exit_code == 2, (args, result.stderr)
        assert message in result.stderr
    assert {p: p.read_bytes() for p in (calib, refs)} == before
    # triangulating a results file in place stays allowed (same kind of file, atomic)
    assert run("triangulate", refs, "--calib", calib, "-o", refs, "-q").exit_code == 0


@pytest.mark.parametrize("args, message", [
    (["--color", "purple"], "--color: unknown colour 'purple' (presets: red,"),
    (["--hsv-lower", "1,2,3", "--hsv-upper", "500,1,1"], "--hsv-upper: H must be in 0..179"),
])
def test_estimate_bad_colour_options_are_usage_errors(tmp_path, scenes, args, message):
    """Before: exit 1 ('cgavs: error: --color: ...'), the code of a bad file."""
    result = run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", *args, "-o", tmp_path / "r.csv")
    assert result.exit_code == 2 and message in result.stderr
    assert not (tmp_path / "r.csv").exists()


def test_estimate_bad_colour_in_the_config_file_stays_a_file_error(tmp_path, scenes):
    cfg = tmp_path / "e.yaml"
    cfg.write_text("segmentation: {color: purple}\n")
    line = one_error(run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "--config", cfg,
                         "-o", tmp_path / "r.csv"))
    assert line.startswith(f"cgavs: error: {cfg}: segmentation.color: unknown colour 'purple'")


def test_a_null_colour_in_the_config_file_says_null(tmp_path, scenes):
    """Before: 'unknown colour None' (Python's None, not the YAML the user wrote)."""
    cfg = tmp_path / "e.yaml"
    cfg.write_text("segmentation: {color: null}\n")
    line = one_error(run("estimate", scenes, "--calib", SAMPLE / "rig.yaml", "--config", cfg,
                         "-o", tmp_path / "r.csv"))
    assert line == (f"cgavs: error: {cfg}: segmentation.color: no colour (null) (presets: red, orange, "
                    "yellow, green, cyan, blue, magenta; or give hsv_lower and hsv_upper)")


def test_simulate_bad_output_fails_before_the_run(tmp_path, sim_config, monkeypatch):
    """Before: '-o missing/run' failed only after every run of the sweep had been simulated."""
    import cgavs.pipelines.simulate as pipeline

    def no_run(*args, **kwargs):
        raise AssertionError("simulated before the output was checked")

    monkeypatch.setattr(pipeline, "run_group", no_run)
    out = tmp_path / "missing" / "run"
    line = one_error(run("simulate", sim_config, "-o", out))
    assert line == f"cgavs: error: {out}: cannot write: folder '{out.parent}' does not exist"
