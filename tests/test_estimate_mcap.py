"""The same scenes through an MCAP log and through folders give the same rows; truncated logs.

The log is written here with ``mcap-protobuf-support`` as ``foxglove.CompressedImage`` PNGs
(lossless), log time ``index / fps``, so even the stamps agree with ``--fps``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from cgavs.cli import cli

try:  # tests/ as a package or as a plain folder on sys.path
    from tests.test_estimate_pipeline import fake_analyser, make_scenes
except ImportError:  # pragma: no cover
    from test_estimate_pipeline import fake_analyser, make_scenes
from cgavs.io.results import read_results
from cgavs.pipelines.estimate import EstimateTruncated, run_estimate

FPS = 10.0


def folder_to_mcap(folder: Path, out: Path, fps: float = FPS, repeat: int = 1,
                   chunk_size: int = 1024) -> int:
    """Write ``folder/left, folder/right`` PNGs as a Foxglove CompressedImage log; returns frames."""
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from mcap_protobuf.writer import Writer

    lefts = sorted((folder / "left").iterdir())
    rights = sorted((folder / "right").iterdir())
    n = 0
    with open(out, "wb") as fh, Writer(fh, chunk_size=chunk_size) as w:
        for _ in range(repeat):
            for lp, rp in zip(lefts, rights, strict=True):
                t = int(round(n / fps * 1e9))
                for topic, p in (("/stereo/left/image", lp), ("/stereo/right/image", rp)):
                    msg = CompressedImage(format="png", data=p.read_bytes(), frame_id=topic)
                    msg.timestamp.FromNanoseconds(t)
                    w.write_message(topic, msg, log_time=t, publish_time=t)
                n += 1
    return n


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mcap")
    folder, calib, _ = make_scenes(tmp, n=7, blank={(2, "left")})
    log = tmp / "scenes.mcap"
    folder_to_mcap(folder, log)
    return tmp, folder, calib, log


def test_mcap_rows_equal_folder_rows(scenes, tmp_path):
    _, folder, calib, log = scenes
    a, b = tmp_path / "folder.csv", tmp_path / "log.csv"
    run_estimate(folder, calib, a, fps=FPS, analyser=fake_analyser)
    run_estimate(log, calib, b, analyser=fake_analyser)
    assert a.read_bytes() == b.read_bytes()
    assert read_results(b)[2]["status"] == "no_object_left"


def test_mcap_rows_equal_folder_rows_real_analyser(scenes, tmp_path):
    _, folder, calib, log = scenes
    a, b = tmp_path / "folder.csv", tmp_path / "log.csv"
    runner = CliRunner()
    ra = runner.invoke(cli, ["estimate", str(folder), "--calib", str(calib), "--fps", str(FPS), "-q",
                             "-o", str(a)])
    rb = runner.invoke(cli, ["estimate", str(log), "--calib", str(calib), "-q", "-o", str(b), "--jobs", "2"])
    assert ra.exit_code == 0 and rb.exit_code == 0, ra.output + rb.output
    assert a.read_bytes() == b.read_bytes()


def test_truncated_mcap_keeps_rows(scenes, tmp_path):
    _, _, calib, log = scenes
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    out = tmp_path / "refs.csv"
    with pytest.raises(EstimateTruncated) as info:
        run_estimate(cut, calib, out, analyser=fake_analyser)
    rows = read_results(out)
    assert 0 < len(rows) < 7 and info.value.summary.rows == len(rows)
    assert f"kept the {len(rows)} rows" in str(info.value)
    # the CLI: summary line, then one error line, exit 1, rows kept
    res = CliRunner().invoke(cli, ["estimate", str(cut), "--calib", str(calib), "-o",
                                   str(tmp_path / "c.csv")])
    assert res.exit_code == 1
    assert res.output.strip().splitlines()[-1].startswith("cgavs: error:")
    assert len(read_results(tmp_path / "c.csv")) == len(rows)


def test_damage_before_the_first_pair_keeps_an_earlier_output(scenes, tmp_path):
    """A log whose first chunk is damaged yields no row: the run fails (exit 1, one line) and
    an existing output file is left as it was, not replaced by a header-only file."""
    _, _, calib, log = scenes
    data = bytearray(log.read_bytes())
    at = data.index(b"\x89PNG") + 60                  # inside the first image of the log
    data[at] ^= 0x10
    bad = tmp_path / "first.mcap"
    bad.write_bytes(bytes(data))
    out = tmp_path / "refs.csv"
    out.write_text("earlier results\n")
    res = CliRunner().invoke(cli, ["estimate", str(bad), "--calib", str(calib), "-q", "-o", str(out)])
    assert res.exit_code == 1
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "nothing written" in lines[0] and str(bad) in lines[0], res.output
    assert out.read_text() == "earlier results\n"


def test_unknown_topic_is_fatal(scenes, tmp_path):
    _, _, calib, log = scenes
    res = CliRunner().invoke(cli, ["estimate", str(log), "--calib", str(calib), "--left-topic", "/nope",
                                   "--right-topic", "/stereo/right/image", "-o", str(tmp_path / "x.csv"),
                                   "--overlay", str(tmp_path / "ov")])
    assert res.exit_code == 1 and "/nope" in res.output and "cgavs: error:" in res.output
    assert list(tmp_path.iterdir()) == []  # no results, no overlay folder, no temporary left over


def test_mcap_results_output(scenes, tmp_path):
    _, folder, calib, _ = scenes
    out = tmp_path / "refs.mcap"
    res = CliRunner().invoke(cli, ["estimate", str(folder), "--calib", str(calib), "-q", "--format", "mcap",
                                   "-o", str(out)])
    assert res.exit_code == 0, res.output
    rows = read_results(out)
    assert len(rows) == 7 and rows[0]["status"] == "ok"
