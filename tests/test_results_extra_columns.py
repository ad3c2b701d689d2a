"""A user's own columns in a results file ("these columns at least ..., extra columns after
them", ARCHITECTURE.md) survive ``cgavs triangulate``: CSV, JSONL and MCAP, also in place
(red-team s10 F3). Before, every column cgavs does not write was dropped without a word."""

from __future__ import annotations

import csv
import json

import pytest
from click.testing import CliRunner
from test_triangulate_warnings import RIG, _features

from cgavs.cli import cli
from cgavs.io.results import COLUMNS, extra_columns, read_results, results_to_text, write_results


def _with_extras(tmp_path):
    """A CSV as estimate writes it, with two columns of the user's added by a spreadsheet."""
    plain = tmp_path / "plain.csv"
    write_results(plain, _features(3))
    table = list(csv.reader(plain.open()))
    table[0] += ["note", "w,x"]
    for i, row in enumerate(table[1:]):
        row += [f"take {i}" if i != 1 else "", 'a "q", b']
    path = tmp_path / "refs.csv"
    with path.open("w", newline="") as f:
        csv.writer(f).writerows(table)
    return path


def _triangulate(src, out, *extra):
    res = CliRunner().invoke(cli, ["triangulate", str(src), "--calib", str(RIG), "-o", str(out), "-q",
                                   *extra])
    assert res.exit_code == 0, res.output + res.stderr
    return res


def test_triangulate_in_place_keeps_the_users_columns_after_cgavs_own(tmp_path):
    path = _with_extras(tmp_path)
    _triangulate(path, path)
    table = list(csv.reader(path.open()))
    assert table[0] == [*COLUMNS, "note", "w,x"]
    assert [r[-2:] for r in table[1:]] == [["take 0", 'a "q", b'], ["", 'a "q", b'], ["take 2", 'a "q", b']]
    assert [r[2] for r in table[1:]] == ["ok"] * 3


@pytest.mark.parametrize("fmt", ["jsonl", "mcap"])
def test_the_users_columns_go_through_jsonl_and_mcap_and_back(tmp_path, fmt):
    path = _with_extras(tmp_path)
    _triangulate(path, tmp_path / "a.csv")
    _triangulate(path, tmp_path / f"b.{fmt}")
    _triangulate(tmp_path / f"b.{fmt}", tmp_path / "c.csv")
    assert (tmp_path / "c.csv").read_bytes() == (tmp_path / "a.csv").read_bytes()
    rows = read_results(tmp_path / f"b.{fmt}")
    assert extra_columns(rows) == ("note", "w,x")
    assert [r["note"] for r in rows] == ["take 0", None, "take 2"]


def test_jsonl_values_of_any_json_type_are_kept(tmp_path):
    src = tmp_path / "refs.jsonl"
    lines = []
    for i, row in enumerate(_features(2)):
        row.update({"tags": ["a", i], "ok_by_eye": i == 0, "w": float("nan") if i else 1.5})
        lines.append(json.dumps(row))
    src.write_text("\n".join(lines) + "\n")
    _triangulate(src, tmp_path / "out.jsonl")
    got = [json.loads(ln) for ln in (tmp_path / "out.jsonl").read_text().splitlines()]
    assert list(got[0])[-3:] == ["tags", "ok_by_eye", "w"]
    assert [(g["tags"], g["ok_by_eye"], g["w"]) for g in got] == [(["a", 0], True, 1.5),
                                                                 (["a", 1], False, None)]
    _triangulate(src, tmp_path / "out.csv")
    table = list(csv.reader((tmp_path / "out.csv").open()))
    assert table[1][-3:] == ['["a",0]', "true", "1.5"] and table[2][-1] == ""


def test_rows_without_extras_write_the_same_bytes_as_before():
    rows = _features(2)
    text = results_to_text(rows)
    assert text.splitlines()[0] == ",".join(COLUMNS)
    assert results_to_text(rows, extra_columns=()) == text


def test_an_unnamed_column_with_data_is_kept_and_a_trailing_comma_is_not(tmp_path):
    plain = tmp_path / "plain.csv"
    write_results(plain, _features(3))
    table = list(csv.reader(plain.open()))
    n = len(table[0])
    table[0] += ["", ""]  # two columns without a name: one with data, one empty (trailing comma)
    for i, row in enumerate(table[1:]):
        row += [f"v{i}" if i != 1 else "", ""]
    path = tmp_path / "refs.csv"
    with path.open("w", newline="") as f:
        csv.writer(f).writerows(table)
    _triangulate(path, path)
    back = list(csv.reader(path.open()))
    assert back[0][-1] == f"column_{n + 1}" and len(back[0]) == len(COLUMNS) + 1
    assert [r[-1] for r in back[1:]] == ["v0", "", "v2"]
