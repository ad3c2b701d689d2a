"""``-`` as stdin for the results inputs: ``triangulate -`` and ``evaluate - TRUTH`` read CSV,
JSONL or MCAP piped in (the format told by the content), exactly as from the file; errors
name ``stdin``. ``evaluate`` refuses ``-`` for TRUTH and ``estimate`` refuses ``-`` for INPUT
(usage errors). ``evaluate -o x.json`` writes the JSON report without ``--json``.

Before: ``cgavs triangulate - ...`` was ``-: no such file`` (so ``estimate -o - | triangulate -``
could not be written), and ``evaluate -o report.json`` wrote the text table into ``report.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.io.results import read_results, write_results

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
CALIB = SAMPLE / "rig.yaml"
SCENES = SAMPLE / "scenes"


def _run(*args, input: bytes | None = None):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, [str(a) for a in args], input=input)


@pytest.fixture(scope="module")
def refs(tmp_path_factory) -> dict[str, Path]:
    """The sample scenes' estimate results, as CSV, JSONL and MCAP files."""
    folder = tmp_path_factory.mktemp("refs")
    csv = folder / "refs.csv"
    res = _run("estimate", SCENES, "--calib", CALIB, "--color", "red", "-q", "-o", csv)
    assert res.exit_code == 0, res.stderr
    rows = read_results(csv)
    out = {"csv": csv}
    for fmt in ("jsonl", "mcap"):
        out[fmt] = folder / f"refs.{fmt}"
        write_results(out[fmt], rows, fmt, image_size=(int(rows[0]["image_w"]), int(rows[0]["image_h"])))
    return out


def _one_error(res, exit_code: int = 1) -> str:
    assert res.exit_code == exit_code, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    return lines[0]


# ------------------------------------------------------------------------------------------
# triangulate -


@pytest.mark.parametrize("fmt", ["csv", "jsonl", "mcap"])
@pytest.mark.parametrize("out_fmt", ["csv", "jsonl"])
def test_triangulate_from_stdin_is_byte_identical_to_from_the_file(refs, fmt, out_fmt, tmp_path):
    src = refs[fmt]
    from_file = _run("triangulate", src, "--calib", CALIB, "--format", out_fmt, "-q", "-o", "-")
    assert from_file.exit_code == 0, from_file.stderr
    piped = _run("triangulate", "-", "--calib", CALIB, "--format", out_fmt, "-q", "-o", "-",
                 input=src.read_bytes())
    assert piped.exit_code == 0, piped.stderr
    assert piped.stdout_bytes == from_file.stdout_bytes
    assert len(piped.stdout.splitlines()) >= 20


def test_triangulate_from_stdin_to_a_file_and_mcap(refs, tmp_path):
    """The brief's pipeline, the stdout of estimate into triangulate -, with file outputs."""
    est = _run("estimate", SCENES, "--calib", CALIB, "--color", "red", "-q", "-o", "-")
    assert est.exit_code == 0, est.stderr
    for name in ("refs_b.csv", "refs_b.mcap"):
        a, b = tmp_path / f"file_{name}", tmp_path / f"stdin_{name}"
        assert _run("triangulate", refs["csv"], "--calib", CALIB, "-q", "-o", a).exit_code == 0
        res = _run("triangulate", "-", "--calib", CALIB, "-o", b, input=est.stdout_bytes)
        assert res.exit_code == 0, res.stderr
        assert b.read_bytes() == a.read_bytes()
        assert res.stderr.startswith("20 rows: ")


def test_triangulate_empty_stdin_is_an_error_naming_stdin(tmp_path):
    out = tmp_path / "o.csv"
    res = _run("triangulate", "-", "--calib", CALIB, "-o", out, input=b"")
    assert _one_error(res) == "cgavs: error: stdin: empty input"
    assert not out.exists()


@pytest.mark.parametrize(("data", "message"), [
    (b"frame,stamp\n1,2,3\n", "stdin: missing column(s) status,"),
    ("\ufeff{}\n".encode(), "stdin: line 1: missing key(s) frame,"),
    (b"\x89MCAP0\r\nbroken", "stdin: truncated or corrupt MCAP: read stopped after 0 rows"),
    (b"\xff\xfe\x00", "stdin: cannot read: 'utf-8' codec can't decode"),
])
def test_triangulate_bad_stdin_names_stdin(data, message):
    res = _run("triangulate", "-", "--calib", CALIB, "-o", "-", input=data)
    assert _one_error(res).startswith(f"cgavs: error: {message}")
    assert res.stdout == ""


def test_triangulate_stdin_line_numbers_and_row_checks_name_stdin(refs):
    lines = refs["csv"].read_text().splitlines(keepends=True)
    bad = "".join(lines[:3]) + lines[3].replace(",", ",,", 1) + "".join(lines[4:])
    res = _run("triangulate", "-", "--calib", CALIB, "-o", "-", input=bad.encode())
    assert _one_error(res).startswith("cgavs: error: stdin: line 4: expected ")
    res = _run("triangulate", "-", "--calib", CALIB, "-o", "-", input=lines[0].encode())
    assert _one_error(res) == "cgavs: error: stdin: no rows"
    rows = read_results(refs["csv"])
    rows[2]["left_cx"] = 1e9
    text = "".join(lines[:1]) + "".join(_csv_lines(rows))
    res = _run("triangulate", "-", "--calib", CALIB, "-o", "-", input=text.encode())
    assert _one_error(res).startswith(f"cgavs: error: stdin: frame {rows[2]['frame']}: left_cx = ")


def _csv_lines(rows):
    from cgavs.io.results import csv_line

    return [csv_line(r) for r in rows]


# ------------------------------------------------------------------------------------------
# evaluate -


@pytest.mark.parametrize("fmt", ["csv", "jsonl", "mcap"])
def test_evaluate_from_stdin_gives_the_same_report_as_from_the_file(refs, fmt):
    from_file = _run("evaluate", refs[fmt], SCENES, "--json", "-q")
    assert from_file.exit_code == 0, from_file.stderr
    piped = _run("evaluate", "-", SCENES, "--json", "-q", input=refs[fmt].read_bytes())
    assert piped.exit_code == 0, piped.stderr
    a, b = json.loads(from_file.stdout), json.loads(piped.stdout)
    assert a.pop("results_file") == str(refs[fmt]) and b.pop("results_file") == "-"
    assert a == b and b["frames"] == 20 and b["detected"] >= 19
    table = _run("evaluate", "-", SCENES, "-q", input=refs[fmt].read_bytes())
    assert table.stdout == _run("evaluate", refs[fmt], SCENES, "-q").stdout


def test_evaluate_stdin_errors_and_warnings_name_stdin(refs):
    res = _run("evaluate", "-", SCENES, input=b"")
    assert _one_error(res) == "cgavs: error: stdin: empty input"
    truth = (SCENES / "truth.json").read_bytes()  # the arguments swapped
    res = _run("evaluate", "-", SCENES, input=truth)
    assert _one_error(res).startswith("cgavs: error: stdin: a JSON list, not a results file")
    assert "(evaluate takes RESULTS, then TRUTH)" in res.stderr
    rows = read_results(refs["csv"])
    rows[1]["status"] = "garbage"
    text = refs["csv"].read_text().splitlines(keepends=True)[0] + "".join(_csv_lines(rows))
    res = _run("evaluate", "-", SCENES, "-q", input=text.encode())
    assert res.exit_code == 0, res.stderr
    assert res.stderr.startswith("cgavs: warning: stdin: 1 row with a status cgavs does not write")


def test_evaluate_truth_from_stdin_is_a_usage_error(refs):
    res = _run("evaluate", refs["csv"], "-", input=(SCENES / "truth.json").read_bytes())
    assert res.exit_code == 2, res.stderr
    assert "the truth cannot be read from stdin ('-')" in res.stderr
    assert res.stdout == ""


# ------------------------------------------------------------------------------------------
# estimate -


def test_estimate_from_stdin_is_a_usage_error(tmp_path, monkeypatch):
    import cgavs.pipelines.estimate

    def never(*args, **kwargs):
        raise AssertionError("estimate started work on '-'")

    monkeypatch.setattr(cgavs.pipelines.estimate, "run_estimate", never)
    out = tmp_path / "o.csv"
    log = SAMPLE / "log" / "scenes.mcap"
    res = _run("estimate", "-", "--calib", CALIB, "-o", out, input=log.read_bytes())
    assert res.exit_code == 2, res.stderr
    assert "estimate reads images from a folder or an .mcap file; stdin ('-') is not supported" \
        in res.stderr
    assert not out.exists()


def _help(command: str) -> str:
    return " ".join(_run(command, "--help").stdout.split())  # unwrapped


def test_help_says_which_inputs_take_stdin():
    assert "FEATURES '-' reads standard input" in _help("triangulate")
    ev = _help("evaluate")
    assert "RESULTS '-' reads standard input" in ev and "TRUTH cannot be '-'" in ev
    assert "JSON when it ends in .json or with --json, else the table" in ev
    assert "INPUT cannot be '-' (stdin)" in _help("estimate")


# ------------------------------------------------------------------------------------------
# evaluate -o: the format follows the suffix


@pytest.mark.parametrize("name", ["report.json", "REPORT.JSON"])
def test_evaluate_output_ending_in_json_is_the_json_report(refs, tmp_path, name):
    out = tmp_path / name
    res = _run("evaluate", refs["csv"], SCENES, "-q", "-o", out)
    assert res.exit_code == 0, res.stderr
    want = _run("evaluate", refs["csv"], SCENES, "-q", "--json").stdout
    assert out.read_text() == want
    assert json.loads(out.read_text())["frames"] == 20


def test_evaluate_other_suffixes_keep_the_table_and_json_flag_wins(refs, tmp_path):
    table = _run("evaluate", refs["csv"], SCENES, "-q").stdout
    report = _run("evaluate", refs["csv"], SCENES, "-q", "--json").stdout
    assert table.startswith("frames ") and report.startswith("{")
    for name, flags, want in (("r.txt", (), table), ("r.jsonl", (), table), ("r", (), table),
                              ("r.txt", ("--json",), report), ("r.json", ("--json",), report)):
        out = tmp_path / name
        res = _run("evaluate", refs["csv"], SCENES, "-q", *flags, "-o", out)
        assert res.exit_code == 0, res.stderr
        assert out.read_text() == want, (name, flags)


def test_a_json_list_under_an_unknown_suffix_is_named_as_such(tmp_path):
    """Sniffing by content (stdin, ``refs.dat``) takes a leading ``[`` for JSON: a truth list
    given as RESULTS is 'a JSON list, not a results file', as under a .json name (it was
    read as a CSV, 'missing column(s) frame, ...')."""
    from cgavs.io.results import NotResultsError

    odd = tmp_path / "truth.dat"
    odd.write_bytes((SCENES / "truth.json").read_bytes())
    want = r"a JSON list, not a results file .*; is it a truth file\?"
    with pytest.raises(NotResultsError, match=want) as exc:
        read_results(odd)
    assert exc.value.truth_like


def test_summaries_name_stdout_for_dash(refs):
    """Before: the closing summary of ``-o -`` ended in ``-> -``."""
    res = _run("triangulate", refs["csv"], "--calib", CALIB, "-o", "-")
    assert res.exit_code == 0, res.stderr
    assert res.stderr.strip().splitlines()[-1].endswith("-> stdout")
    res = _run("estimate", SCENES, "--calib", CALIB, "--color", "red", "-o", "-")
    assert res.exit_code == 0, res.stderr
    assert res.stderr.strip().splitlines()[-1].endswith("-> stdout")


def test_stdin_at_a_terminal_is_an_error_not_a_wait(monkeypatch):
    """Before: 'cgavs triangulate -' typed with nothing piped waited for end-of-file."""
    import io

    from cgavs.errors import InputError

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr("sys.stdin", Terminal(""))
    with pytest.raises(InputError, match=r"^stdin: is a terminal, not a results file"):
        read_results("-")


def test_a_run_that_fails_part_way_writes_nothing_to_stdout(tmp_path):
    """Before: 'estimate -o -' wrote the rows before an image of the wrong size (frame 18) and
    then failed; 'triangulate -' downstream took them for a whole file (exit 0 without
    pipefail) and replaced its earlier output."""
    import shutil

    import cv2

    scenes = tmp_path / "scenes"
    shutil.copytree(SCENES, scenes)
    bad = sorted((scenes / "right").iterdir())[17]
    cv2.imwrite(str(bad), cv2.resize(cv2.imread(str(bad)), (320, 240)))
    res = _run("estimate", scenes, "--calib", CALIB, "--color", "red", "-q", "-o", "-")
    assert res.exit_code == 1
    assert res.stderr.strip() == (f"cgavs: error: {bad}: image size 320x240 does not match the "
                                  f"calibration's 640x480 ({CALIB})")
    assert res.stdout_bytes == b""
    down = tmp_path / "down.csv"
    down.write_text("old\n")
    tri = _run("triangulate", "-", "--calib", CALIB, "-o", down, input=res.stdout_bytes)
    assert tri.exit_code == 1 and down.read_text() == "old\n"
