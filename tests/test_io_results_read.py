"""cgavs.io.results.read_results on hand-edited files: a byte-order mark (a CSV saved by a
spreadsheet), a column given twice, an empty MCAP file, a status that is not a plain word.
Each test failed on the code before the fix."""

from __future__ import annotations

import json

import pytest

from cgavs.errors import InputError
from cgavs.io.results import REQUIRED_COLUMNS, read_results, results_to_text

HAND = ",".join(REQUIRED_COLUMNS[:13]) + "\n0,0.5,ok,0.1,2,0.9,0.2,3,0.8,300,200,310,201\n"


def test_csv_with_a_byte_order_mark_reads(tmp_path):
    """Before: 'missing column(s) frame' (the header's first name was '\\ufeffframe')."""
    p = tmp_path / "excel.csv"
    p.write_bytes(b"\xef\xbb\xbf" + HAND.encode())
    rows = read_results(p, required=REQUIRED_COLUMNS[:13])
    assert rows[0]["frame"] == 0 and rows[0]["right_cy"] == 201.0


def test_jsonl_with_a_byte_order_mark_reads(tmp_path):
    """Before: 'line 1: invalid JSON'."""
    p = tmp_path / "r.jsonl"
    text = results_to_text([{"frame": 3, "stamp": 0.1, "status": "ok"}], "jsonl")
    p.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert read_results(p, required=("frame",))[0]["frame"] == 3


def test_a_column_given_twice_is_an_input_error(tmp_path):
    """Before: the first 'frame' column was used silently (the last for csv.DictReader)."""
    p = tmp_path / "twice.csv"
    header, row = HAND.splitlines()
    p.write_text(f"{header},frame\n{row},7\n")
    with pytest.raises(InputError, match="column 'frame' appears twice in the header"):
        read_results(p, required=REQUIRED_COLUMNS[:13])


def test_empty_header_fields_are_not_a_repeated_column(tmp_path):
    p = tmp_path / "trailing.csv"
    header, row = HAND.splitlines()
    p.write_text(f"{header},,\n{row},,\n")
    assert read_results(p, required=REQUIRED_COLUMNS[:13])[0]["frame"] == 0


def test_an_empty_mcap_results_file_says_it_is_empty(tmp_path):
    """Before: 'cannot read MCAP results after 0 rows: ' (an empty reason)."""
    p = tmp_path / "r.mcap"
    p.write_bytes(b"")
    with pytest.raises(InputError, match=r"r\.mcap: empty results file$"):
        read_results(p)


@pytest.mark.parametrize("status", ["a,b", 'say "ok"', 5])
def test_a_status_that_is_not_a_plain_word_is_an_input_error(tmp_path, status):
    """Before: read, then 'unexpected ValueError: status must be a plain word' when
    triangulate wrote it as CSV (a number was turned into text silently)."""
    p = tmp_path / "r.jsonl"
    p.write_text(json.dumps({"frame": 0, "stamp": 0.0, "status": status}) + "\n")
    with pytest.raises(InputError, match=r"line 1: status: expected a plain word such as 'ok', got"):
        read_results(p, required=("frame",))


def test_a_quoted_csv_status_with_a_comma_is_an_input_error(tmp_path):
    p = tmp_path / "r.csv"
    header, row = HAND.splitlines()
    p.write_text(header + "\n" + row.replace(",ok,", ',"o,k",') + "\n")
    with pytest.raises(InputError, match=r"line 2: status: expected a plain word"):
        read_results(p, required=REQUIRED_COLUMNS[:13])


@pytest.mark.parametrize("fmt", ["csv", "jsonl", "mcap"])
@pytest.mark.parametrize("name", ["refs.dat", "refs", "refs.bin"])
def test_a_results_file_with_an_unknown_suffix_reads_by_its_content(tmp_path, fmt, name):
    """Before: 'estimate --format jsonl -o refs.dat' (allowed) wrote a file its own readers
    refused ('missing column(s) frame, stamp, ...'; MCAP: 'cannot read: utf-8 codec ...')."""
    from cgavs.io.results import write_results

    rows = [{"frame": 0, "stamp": 0.5, "status": "ok", "left_theta": 0.1, "left_r": 2.0},
            {"frame": 1, "stamp": 0.6, "status": "no_object_left", "left_theta": None, "left_r": None}]
    p = tmp_path / name
    write_results(p, rows, fmt, image_size=(640, 480))
    got = read_results(p, required=("frame", "stamp", "status"))
    assert [(r["frame"], r["stamp"], r["status"], r["left_r"]) for r in got] == [
        (0, 0.5, "ok", 2.0), (1, 0.6, "no_object_left", None)]


@pytest.mark.parametrize("status, fixed", [("OK", "ok"), ("No_Object_Left", "no_object_left"),
                                           ("DEGENERATE_PLANES", "degenerate_planes")])
def test_a_known_status_in_other_letter_case_is_an_error(tmp_path, status, fixed):
    """Before: 'OK' was read as a failure reason: triangulate emptied every 3D column with exit
    0, evaluate reported 0 % detection without a word."""
    p = tmp_path / "r.csv"
    p.write_text(HAND.replace(",ok,", f",{status},"))
    with pytest.raises(InputError) as err:
        read_results(p, required=REQUIRED_COLUMNS[:13])
    assert str(err.value) == f"{p}: line 2: status {status!r}: statuses are lower case ({fixed!r})"


@pytest.mark.parametrize("status, known", [
    ("ok", True), ("inconsistent_planes", True), ("no_object_right", True), ("corrupt_both", True),
    ("corrupt_left+no_object_right", True), ("missing_left", True), ("garbage", False), ("ok_left", False),
    ("no_object_up", False), ("corrupt_left+", False), ("", False)])
def test_known_statuses(status, known):
    from cgavs.io.results import known_status

    assert known_status(status) is known
