"""A truncated results MCAP (red-team s10 F5.2): read what is readable, as the image-log
reader does. Before, a file cut by 50 bytes (its footer) was 'cannot read MCAP results after
0 rows: unknown (opcode 0) record has length ... that exceeds limit' although every row was
intact in the data section."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from mcap.writer import CompressionType, Writer
from test_evaluate import _files, _row, _truth
from test_triangulate_warnings import RIG, _features

from cgavs.cli import cli
from cgavs.errors import InputError
from cgavs.io.results import ResultsTruncated, normalise_row, read_results, write_results


def _cut(path, n):
    data = path.read_bytes()
    path.write_bytes(data[:-n])
    return path


def _chunked_mcap(path, rows):
    """A results MCAP of ``rows``, one chunk per row (as a long run's file has many)."""
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=1)
        w.start(profile="", library="test")
        sid = w.register_schema(name="cgavs.EstimateRow", encoding="jsonschema", data=b"{}")
        cid = w.register_channel("/cgavs/references", "json", sid)
        for i, r in enumerate(rows):
            data = json.dumps(normalise_row(r), separators=(",", ":")).encode()
            w.add_message(cid, log_time=int(r["stamp"] * 1e9), data=data, publish_time=0, sequence=i)
        w.finish()
    return path


def test_a_cut_footer_reads_every_row_with_a_warning(tmp_path):
    p = tmp_path / "refs.mcap"
    write_results(p, _features(3), image_size=(640, 480))
    rows = read_results(_cut(p, 50))
    assert [r["frame"] for r in rows] == [0, 1, 2]
    assert len(rows.warnings) == 1 and "summary section unusable" in rows.warnings[0]


def test_triangulate_of_a_cut_footer_writes_every_row(tmp_path):
    p = tmp_path / "refs.mcap"
    write_results(p, _features(3), image_size=(640, 480))
    _cut(p, 50)
    res = CliRunner().invoke(cli, ["triangulate", str(p), "--calib", str(RIG), "-o", str(tmp_path / "o.csv")])
    assert res.exit_code == 0, res.stderr
    assert "summary section unusable" in res.stderr
    assert (tmp_path / "o.csv").read_text().count(",ok,") == 3


def test_a_cut_data_section_gives_the_rows_before_it_and_says_how_far(tmp_path):
    p = _chunked_mcap(tmp_path / "refs.mcap", _features(6))
    size = p.stat().st_size
    p.write_bytes(p.read_bytes()[: size // 2])
    with pytest.raises(ResultsTruncated) as err:
        read_results(p)
    got = err.value
    assert 0 < len(got.rows) < 6 and [r["frame"] for r in got.rows] == list(range(len(got.rows)))
    assert got.message.startswith(f"truncated or corrupt MCAP: read stopped after {len(got.rows)} rows "
                                  f"(last frame {len(got.rows) - 1}, byte ")
    assert got.message.endswith("linear read): the file ends inside a record")


def test_triangulate_of_a_cut_data_section_writes_the_rows_read_and_exits_1(tmp_path):
    p = _chunked_mcap(tmp_path / "refs.mcap", _features(6))
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    out = tmp_path / "o.csv"
    res = CliRunner().invoke(cli, ["triangulate", str(p), "--calib", str(RIG), "-o", str(out)])
    assert res.exit_code == 1
    n = out.read_text().count(",ok,")
    assert 0 < n < 6
    last = res.stderr.splitlines()[-1]
    assert last.startswith(f"cgavs: error: {p}: truncated or corrupt MCAP: read stopped after {n} rows")
    assert last.endswith(f"; triangulated the {n} rows before it into {out}")


def test_nothing_readable_leaves_the_output_alone(tmp_path):
    p = _chunked_mcap(tmp_path / "refs.mcap", _features(2))
    p.write_bytes(p.read_bytes()[:40])
    out = tmp_path / "o.csv"
    out.write_text("earlier\n")
    res = CliRunner().invoke(cli, ["triangulate", str(p), "--calib", str(RIG), "-o", str(out)])
    assert res.exit_code == 1 and res.stderr.rstrip().endswith("; nothing written")
    assert out.read_text() == "earlier\n"


def test_not_an_mcap_says_so(tmp_path):
    p = tmp_path / "r.mcap"
    p.write_bytes(b"frame,stamp\n")
    with pytest.raises(InputError, match=r"r\.mcap: not an MCAP file \(bad magic bytes\)$"):
        read_results(p)


def test_evaluate_scores_the_rows_before_the_damage_then_exits_1(tmp_path):
    truth = _truth(6)
    r, t = _files(tmp_path, truth, [_row(x) for x in truth])
    p = _chunked_mcap(tmp_path / "refs.mcap", [_row(x) for x in truth])
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    res = CliRunner().invoke(cli, ["evaluate", str(p), t, "--allow-missing", "--json"])
    assert res.exit_code == 1
    report = json.loads(res.stdout)
    assert "truncated or corrupt MCAP" in report["results_truncated"]
    assert 0 < report["detection_rate"] < 1
    assert "truncated or corrupt MCAP" in res.stderr.splitlines()[-1]


def test_mcap_annotations_take_a_rows_points_through_the_lens_in_one_call(tmp_path, monkeypatch):
    """F5.10: 'triangulate -o x.mcap' was ~10x slower than CSV, most of it per-call overhead of
    the annotations (three lens calls and two clipping calls per camera and row). Now one lens
    call per camera for all the rows written at once; the bytes are the same (checked on 5000
    rows, and on 120 estimate pairs, with cmp)."""
    import cgavs.vision.lens as lens
    from cgavs.io.calibration import read_calibration
    from cgavs.io.results import calibration_cameras

    calls = []
    real = lens.distort_pixels
    monkeypatch.setattr(lens, "distort_pixels", lambda *a: calls.append(1) or real(*a))
    from cgavs.pipelines.triangulate import triangulate_rows

    calib = read_calibration(RIG)
    rows = triangulate_rows(_features(3), calib)
    write_results(tmp_path / "o.mcap", rows, image_size=tuple(calib.image_size),
                  cameras=calibration_cameras(calib))
    assert len(calls) == 2


def test_a_damaged_zstd_chunk_is_a_one_line_error_with_the_rows_before_it(tmp_path):
    """Bytes zeroed inside a compressed chunk: the indexed read's zstd error (not a CRC error:
    it checks none) falls back to the linear read, whose CRC check stops at that chunk. Before:
    'cgavs: error: unexpected ZstdError: ... Data corruption detected'."""
    p = _chunked_mcap(tmp_path / "refs.mcap", _features(6))
    data = bytearray(p.read_bytes())
    magic = b"\x28\xb5\x2f\xfd"  # zstd frame magic: the 4th chunk's compressed records
    at = -1
    for _ in range(4):
        at = data.index(magic, at + 1)
    data[at + 8:at + 30] = bytes(22)
    p.write_bytes(bytes(data))
    with pytest.raises(ResultsTruncated) as exc:
        read_results(p)
    assert [r["frame"] for r in exc.value.rows] == [0, 1, 2]
    res = CliRunner().invoke(cli, ["triangulate", str(p), "--calib", str(RIG), "-q",
                                   "-o", str(tmp_path / "t.csv")])
    assert res.exit_code == 1 and "unexpected" not in res.output and "truncated or corrupt MCAP" in res.output


def test_triangulate_in_place_of_a_damaged_mcap_writes_nothing(tmp_path):
    """The damaged input is kept as it is (its later chunks may hold rows another tool can
    recover); writing the rows read to another file works."""
    p = _chunked_mcap(tmp_path / "refs.mcap", _features(6))
    data = bytearray(p.read_bytes())
    at = -1
    for _ in range(4):
        at = data.index(b"\x28\xb5\x2f\xfd", at + 1)
    data[at + 8:at + 30] = bytes(22)
    p.write_bytes(bytes(data))
    before = p.read_bytes()
    res = CliRunner().invoke(cli, ["triangulate", str(p), "--calib", str(RIG), "-q", "-o", str(p)])
    assert res.exit_code == 1 and "-o is the damaged input" in res.output and p.read_bytes() == before
