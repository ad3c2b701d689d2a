"""``cgavs kinematics``: a --q-file saved by a spreadsheet (byte-order mark) or naming a column
twice, and outputs checked before any is written. Each test failed on the code before the fix."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from cgavs.cli import cli

PTU = str(Path(__file__).resolve().parents[1] / "configs" / "robots" / "ptu.yaml")


def _run(*args):
    return CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, ["kinematics", PTU, *map(str, args)])


def test_q_file_with_a_byte_order_mark_reads(tmp_path):
    """Before: 'header has no columns q1..q2 or pan, tilt' (the first name was '\\ufeffq1')."""
    qf = tmp_path / "q.csv"
    qf.write_bytes(b"\xef\xbb\xbfq1,q2\r\n0.5,0.25\r\n")
    res = _run("--q-file", qf, "--json", "-q")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["q"] == [0.5, 0.25]


def test_q_file_naming_a_column_twice_is_an_error(tmp_path):
    """Before: the first 'q1' column was used silently."""
    qf = tmp_path / "q.csv"
    qf.write_text("t,q1,q2,q1\n0,1,2,3\n")
    res = _run("--q-file", qf, "-q")
    assert res.exit_code == 1
    assert res.stderr.strip() == f"cgavs: error: {qf}: column 'q1' appears twice in the header"


def test_a_bad_output_fails_before_the_export_is_written(tmp_path):
    """Before: --export replaced exp.yaml, then -o failed (exit 1 with one output written)."""
    exp = tmp_path / "exp.yaml"
    exp.write_text("EARLIER")
    out = tmp_path / "missing" / "k.txt"
    res = _run("--export", exp, "-o", out, "-q")
    assert res.exit_code == 1
    assert res.stderr.strip() == (f"cgavs: error: {out}: cannot write: folder "
                                  f"'{out.parent}' does not exist")
    assert exp.read_text() == "EARLIER"


def test_a_bad_export_fails_before_anything_is_written(tmp_path):
    out = tmp_path / "k.txt"
    res = _run("--export", tmp_path / "missing" / "exp.yaml", "-o", out, "-q")
    assert res.exit_code == 1 and "cannot write: folder" in res.stderr
    assert not out.exists()


def test_q_file_rows_with_more_or_fewer_fields_than_the_header_are_errors(tmp_path):
    """Before: a row with an extra field was read (its extra value ignored, so a shifted row
    gave the wrong joints silently); a short row was an error only when a q column was cut."""
    for row, got in (("1,2,3", 3), ("1", 1)):
        qf = tmp_path / "q.csv"
        qf.write_text(f"q1,q2\n0.1,0.2\n{row}\n")
        res = _run("--q-file", qf, "-q")
        assert res.exit_code == 1, res.output
        assert res.stderr.strip() == (f"cgavs: error: {qf}: line 3: expected 2 fields (as the header), "
                                      f"got {got}")


def test_a_trajectory_file_with_extra_columns_still_reads(tmp_path):
    qf = tmp_path / "trajectory.csv"
    qf.write_text("t,pan,tilt,err\n0,0.5,0.25,9\n0.1,0.6,0.3,8\n")
    res = _run("--q-file", qf, "--json", "-q")
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("text, position", [("1,,2", 2), (",1,2", 1), ("1,2,", 3), ("1, ,2", 2)])
def test_an_empty_q_value_is_a_usage_error(text, position):
    """Before: '1,,2' was read as q = [1, 2] (the empty value skipped without a word)."""
    res = _run("--q", text)
    assert res.exit_code == 2, res.output
    assert res.stderr.strip().splitlines()[-1] == (
        f"Error: Invalid value: --q: empty value at position {position} in {text!r}")


@pytest.mark.parametrize("text", ["1,2", "1, 2", "1 2", " 1,2 "])
def test_q_separated_by_commas_or_spaces_still_reads(text):
    res = _run("--q", text, "--json", "-q")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["q"] == [1.0, 2.0]


@pytest.mark.parametrize("content, line", [
    ("0.1,0.2\n1,,2\n", "line 2: empty value at position 2 in '1,,2'"),
    ("q1,q2\n0.1,0.2\n,0.5\n", "line 3: empty value at position 1 in ',0.5'"),
    ("t,pan,tilt\n0,0.5,\n", "line 2: empty value at position 3 in '0,0.5,'"),
])
def test_an_empty_value_in_a_q_file_row_is_named(tmp_path, content, line):
    """Before: 'line N: not a number in ...', which does not say what is wrong."""
    qf = tmp_path / "q.csv"
    qf.write_text(content)
    res = _run("--q-file", qf, "-q")
    assert res.exit_code == 1, res.output
    assert res.stderr.strip() == f"cgavs: error: {qf}: {line}"


def test_an_empty_cell_outside_the_q_columns_is_fine(tmp_path):
    qf = tmp_path / "trajectory.csv"
    qf.write_text("t,pan,tilt,note\n0,0.5,0.25,\n")
    res = _run("--q-file", qf, "--json", "-q")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["q"] == [0.5, 0.25]
