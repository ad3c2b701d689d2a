"""cgavs.io.results: CSV / JSONL / MCAP rows, exact round trip, deterministic bytes, bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cgavs.errors import InputError
from cgavs.io.results import (
    COLUMNS,
    REQUIRED_COLUMNS,
    read_results,
    results_to_text,
    rows_to_arrays,
    write_results,
)


def sample_rows():
    rng = np.random.default_rng(1)
    rows = []
    for i in range(5):
        row = {c: float(v) for c, v in zip(COLUMNS[3:], rng.normal(size=len(COLUMNS) - 3), strict=True)}
        row.update(frame=i, stamp=i / 30.0, status="ok")
        rows.append(row)
    rows[2].update(status="no_object_right", **{c: None for c in COLUMNS[6:]})
    rows[3]["left_score"] = float("nan")
    rows[4]["mass_x"] = 1e-300
    return rows


def test_columns_in_architecture_order():
    assert REQUIRED_COLUMNS == tuple(
        "frame, stamp, status, left_theta, left_r, left_score, right_theta, right_r, right_score, "
        "left_cx, left_cy, right_cx, right_cy, mass_x, mass_y, mass_z, axis_dx, axis_dy, axis_dz, "
        "view_dx, view_dy, view_dz".split(", "))
    assert COLUMNS[: len(REQUIRED_COLUMNS)] == REQUIRED_COLUMNS


@pytest.mark.parametrize("fmt", ["csv", "jsonl", "mcap"])
def test_round_trip_exact(tmp_path, fmt):
    rows = sample_rows()
    path = tmp_path / f"refs.{fmt}"
    assert write_results(path, rows, fmt, image_size=(640, 480)) == 5
    back = read_results(path)
    assert len(back) == 5
    for a, b in zip(rows, back, strict=True):
        for c in COLUMNS:
            va, vb = a.get(c), b[c]
            if va is None or (isinstance(va, float) and np.isnan(va)):
                assert vb is None, c
            else:
                assert vb == va, c  # exact float round trip
    assert back[2]["status"] == "no_object_right" and back[2]["mass_x"] is None


@pytest.mark.parametrize("fmt", ["csv", "jsonl", "mcap"])
def test_same_bytes_twice(tmp_path, fmt):
    a, b = tmp_path / f"a.{fmt}", tmp_path / f"b.{fmt}"
    write_results(a, sample_rows(), fmt, image_size=(640, 480))
    write_results(b, sample_rows(), fmt, image_size=(640, 480))
    assert a.read_bytes() == b.read_bytes()


def test_csv_text_layout():
    text = results_to_text(sample_rows()[:3])
    lines = text.splitlines()
    assert lines[0] == ",".join(COLUMNS)
    fields = lines[3].split(",")
    assert fields[0] == "2" and fields[2] == "no_object_right"
    assert all(f == "" for f in fields[6:])
    assert fields[1] == repr(2 / 30.0)


def test_jsonl_nulls():
    line = results_to_text(sample_rows()[3:4], "jsonl")
    obj = json.loads(line)
    assert obj["left_score"] is None and list(obj) == list(COLUMNS)


def test_mcap_has_foxglove_messages(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "refs.mcap"
    write_results(path, sample_rows(), "mcap", image_size=(640, 480))
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        kinds = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        assert kinds["/cgavs/scene"] == "foxglove.SceneUpdate"
        assert kinds["/cgavs/left/annotations"] == "foxglove.ImageAnnotations"
        assert kinds["/cgavs/right/annotations"] == "foxglove.ImageAnnotations"
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

        msgs = [m for _s, _c, m in reader.iter_messages(topics=["/cgavs/scene"])]
    assert len(msgs) == 5
    assert msgs[1].log_time == round(1 / 30.0 * 1e9)
    upd = SceneUpdate.FromString(msgs[0].data)
    ent = upd.entities[0]
    assert ent.frame_id == "left_camera" and len(ent.lines) == 2 and len(ent.spheres) == 1
    assert ent.spheres[0].pose.position.x == sample_rows()[0]["mass_x"]


def test_missing_columns_and_bad_numbers(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("frame,stamp,status\n0,0.0,ok\n")
    with pytest.raises(InputError, match="missing column"):
        read_results(p)
    p.write_text(",".join(REQUIRED_COLUMNS) + "\n" + "0,0.0,ok," + "x," + ",".join([""] * 18) + "\n")
    with pytest.raises(InputError, match="line 2: column left_theta: not a number"):
        read_results(p)
    p.write_text("")
    with pytest.raises(InputError, match="empty"):
        read_results(p)
    with pytest.raises(InputError, match="no such file"):
        read_results(tmp_path / "nope.csv")


def test_read_hand_written_csv_with_required_columns_only(tmp_path):
    p = tmp_path / "few.csv"
    p.write_text(",".join(REQUIRED_COLUMNS[:13]) + "\n0,0.5,ok,0.1,2,0.9,0.2,3,0.8,300,200,310,201\n")
    rows = read_results(p, required=REQUIRED_COLUMNS[:13])
    assert rows[0]["right_cy"] == 201.0 and rows[0]["mass_x"] is None
    arr = rows_to_arrays(rows)
    assert np.isnan(arr["mass_x"][0]) and arr["left_r"][0] == 2.0


def test_write_failure_leaves_nothing(tmp_path):
    p = tmp_path / "refs.csv"

    def rows():
        yield sample_rows()[0]
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        write_results(p, rows())
    assert not p.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fmt", ["csv", "jsonl"])
def test_duplicate_frame_is_an_input_error(tmp_path, fmt):
    """triangulate / simulate --references / evaluate read through read_results: a frame
    given twice is refused, naming the file and the first repeated frame."""
    rows = [{"frame": f, "stamp": 0.1 * k, "status": "ok"} for k, f in enumerate([0, 1, 2, 1, 0])]
    p = tmp_path / f"dup.{fmt}"
    write_results(p, rows)
    with pytest.raises(InputError) as err:
        read_results(p)
    assert err.value.path == str(p) and "frame 1 appears twice (rows 2 and 4)" in str(err.value)


@pytest.mark.parametrize("fmt,text", [("csv", "stamp,status\n0.5,ok\n"),
                                      ("jsonl", '{"stamp":0.5,"status":"ok"}\n')])
def test_missing_frame_column_is_an_input_error(tmp_path, fmt, text):
    """Before: a file without ``frame`` read with a ``required`` that omits it (as simulate's
    reference reader does) raised KeyError('frame')."""
    p = tmp_path / f"noframe.{fmt}"
    p.write_text(text)
    with pytest.raises(InputError, match="frame"):
        read_results(p, required=("stamp", "status"))
