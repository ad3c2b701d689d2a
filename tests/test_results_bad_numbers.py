"""Results and truth files with numbers JSON or CSV can hold but the tools cannot use. An
infinity is no value (as NaN or an empty cell); an integer too large for a float, an integer of
more digits than Python converts, nesting deeper than the parser's stack are one error line
naming the file. Before, each was an 'unexpected' error (a JSON writer's ValueError on inf,
OverflowError, TypeError, RecursionError)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_evaluate import _row, _truth

from cgavs.cli import cli
from cgavs.io.results import write_results

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"


def _one_error(args: list[str]) -> str:
    res = CliRunner(env={"CGAVS_DEBUG": None}).invoke(cli, args)
    lines = res.stderr.splitlines()
    assert res.exit_code == 1 and len(lines) == 1, (res.exit_code, res.stderr)
    return lines[0]


def _csv_with(tmp_path: Path, column: str, text: str) -> Path:
    good = tmp_path / "good.csv"
    write_results(good, [_row(t) for t in _truth(3)])
    head, first, *rest = good.read_text().splitlines()
    cells = first.split(",")
    cells[head.split(",").index(column)] = text
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([head, ",".join(cells), *rest]) + "\n")
    return bad


@pytest.mark.parametrize("text", ["inf", "-inf", "1e400", "nan", ""])
@pytest.mark.parametrize("out", ["out.csv", "out.jsonl", "out.mcap"])
def test_a_non_finite_csv_cell_is_no_value_whatever_the_output(tmp_path, text, out):
    """Before: an ``inf`` score was copied to the output, which JSONL and MCAP could not write
    ('unexpected ValueError: Out of range float values are not JSON compliant')."""
    from cgavs.io.results import read_results

    bad = _csv_with(tmp_path, "left_score", text)
    res = CliRunner().invoke(cli, ["triangulate", str(bad), "--calib", str(SAMPLE / "rig.yaml"), "-q",
                                   "-o", str(tmp_path / out)])
    assert res.exit_code == 0, res.output
    rows = read_results(tmp_path / out)
    assert rows[0]["left_score"] is None and rows[1]["left_score"] == 1.0


def test_a_non_finite_line_offset_leaves_the_row_without_3d(tmp_path):
    from cgavs.io.results import read_results

    bad = _csv_with(tmp_path, "left_r", "inf")
    res = CliRunner().invoke(cli, ["triangulate", str(bad), "--calib", str(SAMPLE / "rig.yaml"), "-q",
                                   "-o", str(tmp_path / "out.csv")])
    assert res.exit_code == 0, res.output
    rows = read_results(tmp_path / "out.csv")
    assert rows[0]["status"] == "incomplete_features" and rows[0]["left_r"] is None


def _jsonl_with(tmp_path: Path, value_text: str) -> Path:
    good = tmp_path / "good.jsonl"
    write_results(good, [_row(t) for t in _truth(2)])
    first, *rest = good.read_text().splitlines()
    obj = json.loads(first)
    first = first.replace(f'"left_score":{json.dumps(obj["left_score"])}', f'"left_score":{value_text}')
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join([first, *rest]) + "\n")
    return bad


@pytest.mark.parametrize("value_text, problem", [
    ("9" * 400, "left_score: a number too large for a float: an integer of 400 digits"),
    ("9" * 5000, "invalid JSON: Exceeds the limit (4300 digits) for integer string conversion: value "
                 "has 5000 digits; use sys.set_int_max_str_digits() to increase the limit"),
])
def test_jsonl_numbers_a_float_cannot_hold(tmp_path, value_text, problem):
    bad = _jsonl_with(tmp_path, value_text)
    line = _one_error(["triangulate", str(bad), "--calib", str(SAMPLE / "rig.yaml"), "-q",
                       "-o", str(tmp_path / "out.csv")])
    assert line == f"cgavs: error: {bad}: line 1: {problem}"


def test_jsonl_nested_deeper_than_the_parser_goes(tmp_path):
    bad = tmp_path / "deep.jsonl"
    bad.write_text("[" * 100000 + "]" * 100000 + "\n")
    line = _one_error(["triangulate", str(bad), "--calib", str(SAMPLE / "rig.yaml"), "-q",
                       "-o", str(tmp_path / "out.csv")])
    assert line.startswith(f"cgavs: error: {bad}: line 1: invalid JSON: maximum recursion depth exceeded")


@pytest.mark.parametrize("edit, problem", [
    (lambda t: t.__setitem__("axis_length", 10 ** 400),
     "frame 0: axis_length: expected a positive number, got an integer of 401 digits"),
    (lambda t: t.__setitem__("stamp", -10 ** 400),
     "frame 0: stamp: expected a number (seconds) or null, got an integer of 401 digits"),
    (lambda t: t.__setitem__("axis_dir", [10 ** 400, 0, 0]), "frame 0: axis_dir: expected numbers"),
])
def test_truth_integers_too_large_for_a_float(tmp_path, edit, problem):
    truth = _truth(2)
    edit(truth[0])
    tp, rp = tmp_path / "truth.json", tmp_path / "refs.csv"
    tp.write_text(json.dumps(truth))
    write_results(rp, [_row(t) for t in _truth(2)])
    assert _one_error(["evaluate", str(rp), str(tp), "-q"]) == f"cgavs: error: {tp}: {problem}"


@pytest.mark.parametrize("text, problem", [
    ("[" * 100000 + "]" * 100000, "maximum recursion depth exceeded"),
    ('[{"frame": ' + "1" * 5000 + "}]", "Exceeds the limit (4300 digits)"),
])
def test_truth_json_the_parser_cannot_read(tmp_path, text, problem):
    tp, rp = tmp_path / "truth.json", tmp_path / "refs.csv"
    tp.write_text(text)
    write_results(rp, [_row(t) for t in _truth(2)])
    line = _one_error(["evaluate", str(rp), str(tp), "-q"])
    assert line.startswith(f"cgavs: error: {tp}: not a JSON truth file: {problem}")


@pytest.mark.parametrize("fmt", ["csv", "jsonl", "mcap"])
def test_the_writers_write_an_infinity_as_no_value(tmp_path, fmt):
    """What the readers refuse the writers never write (before: JSONL and MCAP raised 'Out of
    range float values are not JSON compliant', CSV wrote 'inf')."""
    from cgavs.io.results import read_results

    row = _row(_truth(1)[0])
    row["ray_gap"], row["left_score"] = float("inf"), float("-inf")
    path = tmp_path / f"refs.{fmt}"
    write_results(path, [row], fmt)
    back = read_results(path)[0]
    assert back["ray_gap"] is None and back["left_score"] is None
    assert back["left_theta"] == pytest.approx(row["left_theta"], abs=0)


def test_a_jsonl_infinity_is_no_value(tmp_path):
    from cgavs.io.results import read_results

    bad = _jsonl_with(tmp_path, "Infinity")
    assert read_results(bad)[0]["left_score"] is None


def test_a_jsonl_key_given_twice_is_an_error(tmp_path):
    """As a CSV column named twice. Before: the last value was used silently."""
    good = tmp_path / "good.jsonl"
    write_results(good, [_row(t) for t in _truth(2)])
    first, *rest = good.read_text().splitlines()
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join([first[:-1] + ',"left_score":0.5}', *rest]) + "\n")
    line = _one_error(["triangulate", str(bad), "--calib", str(SAMPLE / "rig.yaml"), "-q",
                       "-o", str(tmp_path / "out.csv")])
    assert line == f"cgavs: error: {bad}: line 1: key 'left_score' appears twice"
