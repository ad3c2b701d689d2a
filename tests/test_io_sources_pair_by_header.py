"""``pair_by='header'`` / ``--pair-by header``: MCAP pairs by the messages' own capture stamps.

The logs are written here with mcap's own writers (mcap-ros2-support, mcap-protobuf-support,
plain mcap ``Writer`` for Foxglove JSON) with header stamps that differ from the log times:
hardware-synchronised cameras (the same stamp on both sides) whose messages reach the recorder
with jitter. The truth is in the pixels: each 4x4 image's value is its frame number (left) or
100 + it (right), so a pair's frames are read back from the images, not from any pairing code.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage as PbCompressed
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage as PbRaw
from mcap.writer import Writer as McapWriter
from mcap_protobuf.writer import Writer as ProtobufWriter
from mcap_ros2.writer import Writer as Ros2Writer

from cgavs.cli import cli
from cgavs.errors import InputError
from cgavs.io.sources import open_stereo_source
from cgavs.io.stamp_pairing import LEFT, RIGHT, reorder_sides

try:  # tests/ as a package or as a plain folder on sys.path
    from tests.test_estimate_pipeline import fake_analyser, make_scenes
    from tests.test_io_sources_mcap import COMPRESSED_DEF, IMAGE_DEF
except ImportError:  # pragma: no cover
    from test_estimate_pipeline import fake_analyser, make_scenes
    from test_io_sources_mcap import COMPRESSED_DEF, IMAGE_DEF

T0 = 1_700_000_000_000_000_000  # ns
P = 100_000_000  # 10 fps
MS = 1_000_000
L_TOPIC, R_TOPIC = "/stereo/left/image", "/stereo/right/image"


def _ros_time(t: int) -> dict:
    return {"sec": t // 10**9, "nanosec": t % 10**9}


def _raw(img: np.ndarray) -> dict:
    h, w = img.shape[:2]
    channels = 1 if img.ndim == 2 else img.shape[2]
    return dict(width=w, height=h, encoding="mono8" if channels == 1 else "bgr8", step=w * channels,
                data=np.ascontiguousarray(img).tobytes())


def _png(img: np.ndarray) -> dict:
    return dict(format="png", data=cv2.imencode(".png", img)[1].tobytes())


def write_log(path: Path, flavour: str, messages, chunk_size: int = 1 << 20) -> Path:
    """``messages``: ``(topic, log_time_ns, stamp_ns, image)`` in writing order; ``flavour``
    ``{ros2,protobuf,json}_{raw,png}``; the stamp goes into ``header.stamp`` (ROS 2) or
    ``timestamp`` (Foxglove); a stamp of ``None`` leaves a Foxglove timestamp out."""
    encoding, kind = flavour.split("_")
    with path.open("wb") as f:
        if encoding == "ros2":
            w = Ros2Writer(f, chunk_size=chunk_size)
            schema = (w.register_msgdef("sensor_msgs/msg/Image", IMAGE_DEF) if kind == "raw" else
                      w.register_msgdef("sensor_msgs/msg/CompressedImage", COMPRESSED_DEF))
            for topic, t, stamp, img in messages:
                fields = {**_raw(img), "is_bigendian": 0} if kind == "raw" else _png(img)
                w.write_message(topic, schema, {"header": {"stamp": _ros_time(stamp or 0),
                                                           "frame_id": "cam"}, **fields},
                                log_time=t, publish_time=t)
            w.finish()
        elif encoding == "protobuf":
            w = ProtobufWriter(f)
            for topic, t, stamp, img in messages:
                msg = PbRaw(**_raw(img)) if kind == "raw" else PbCompressed(**_png(img))
                if stamp is not None:
                    msg.timestamp.FromNanoseconds(stamp)
                w.write_message(topic, msg, log_time=t, publish_time=t)
            w.finish()
        else:
            w = McapWriter(f)
            w.start()
            name = "foxglove.RawImage" if kind == "raw" else "foxglove.CompressedImage"
            sid = w.register_schema(name, "jsonschema", json.dumps({"title": name}).encode())
            ids: dict[str, int] = {}
            for topic, t, stamp, img in messages:
                if topic not in ids:
                    ids[topic] = w.register_channel(topic, "json", sid)
                body = _raw(img) if kind == "raw" else _png(img)
                body["data"] = base64.b64encode(body["data"]).decode()
                if stamp is not None:
                    body["timestamp"] = {"sec": stamp // 10**9, "nsec": stamp % 10**9}
                w.add_message(ids[topic], log_time=t, publish_time=t, data=json.dumps(body).encode())
            w.finish()
    return path


def _frame_image(i: int, side: int) -> np.ndarray:
    return np.full((4, 4), i + 100 * side, np.uint8)


def jittered(n: int, *, late_right: int = 65 * MS, stamp=lambda i, side: T0 + i * P,
             image=_frame_image):
    """Both cameras stamped ``T0 + i P`` (hardware sync); left delivered 5 ms later, right 5 ms
    (even frames) or ``late_right`` (odd frames) later: by log time an odd right message is
    closer to the next left one. In log-time order."""
    msgs = []
    for i in range(n):
        t = T0 + i * P
        msgs.append((L_TOPIC, t + 5 * MS, stamp(i, 0), image(i, 0)))
        msgs.append((R_TOPIC, t + (late_right if i % 2 else 5 * MS), stamp(i, 1), image(i, 1)))
    return sorted(msgs, key=lambda m: m[1])


def _pairs(source) -> list[tuple[int, int]]:
    """(left frame, right frame) of every pair, from the pixels."""
    return [(int(f.left[0, 0]), int(f.right[0, 0]) - 100) for f in source]


FLAVOURS = ["ros2_raw", "ros2_png", "protobuf_raw", "protobuf_png", "json_raw", "json_png"]


# -- pairing ----------------------------------------------------------------------------------

@pytest.mark.parametrize("flavour", FLAVOURS)
def test_header_stamps_pair_what_log_times_cross_pair(tmp_path, flavour):
    """ROS 2 Image / CompressedImage (header.stamp), Foxglove RawImage / CompressedImage in
    protobuf and JSON (timestamp): by log time an odd right frame is nearer the next left frame
    and both lose their pairs; by header stamp every pair is (i, i), stamped with the header
    stamp."""
    log = write_log(tmp_path / f"{flavour}.mcap", flavour, jittered(8))
    by_log = _pairs(open_stereo_source(log))  # [(0, 0), (2, 2), (4, 4), (6, 6), (7, 7)]
    assert len(by_log) < 8  # the jitter loses (or swaps) pairs: the reason for header stamps
    src = open_stereo_source(log, pair_by="header")
    frames = list(src)
    assert [(int(f.left[0, 0]), int(f.right[0, 0]) - 100) for f in frames] == [(i, i) for i in range(8)]
    assert [f.stamp for f in frames] == [(T0 + i * P) / 1e9 for i in range(8)]
    assert [f.right_stamp for f in frames] == [f.stamp for f in frames]
    assert src.stats.paired == 8 and src.stats.unpaired_left == src.stats.unpaired_right == 0
    assert src.warnings == ()
    assert "pairing by header stamp" in src.description
    assert src.tolerance == pytest.approx(P / 2e9)


def test_a_camera_delivering_frames_late_pairs_by_header(tmp_path):
    """Left messages reach the recorder 2.5 frames after the right ones of the same instant: the
    header stamps of the two topics are not in one global order (a pairing that assumed the
    indexed read's global order declared every right message unpaired)."""
    msgs = []
    for i in range(10):
        t = T0 + i * P
        msgs.append((L_TOPIC, t + 250 * MS, t, _frame_image(i, LEFT)))
        msgs.append((R_TOPIC, t + 3 * MS, t, _frame_image(i, RIGHT)))
    log = write_log(tmp_path / "late_left.mcap", "ros2_raw", sorted(msgs, key=lambda m: m[1]))
    assert _pairs(open_stereo_source(log)) != [(i, i) for i in range(10)]
    src = open_stereo_source(log, pair_by="header")
    assert _pairs(src) == [(i, i) for i in range(10)]
    assert src.warnings == ()


def test_header_mode_linear_read(tmp_path):
    """A log cut after its data (no footer: read linearly, in file order, here not log-time
    order) pairs by header stamp too."""
    msgs = sorted(jittered(6), key=lambda m: (m[2], m[0]))  # file order = frame order
    log = write_log(tmp_path / "full.mcap", "ros2_raw", msgs)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[:-40])
    src = open_stereo_source(cut, pair_by="header")
    assert "linear read" in src.description
    assert _pairs(src) == [(i, i) for i in range(6)]
    assert src.stamp_warnings == ()


def test_start_end_are_header_stamps(tmp_path):
    """``start``/``end`` select by header stamp: relative to the first header stamp (here 1 h
    after the log times), or absolute."""
    offset = 3600 * 10**9  # header stamps an hour after the log times: fine
    log = write_log(tmp_path / "r.mcap", "ros2_raw",
                    jittered(10, late_right=5 * MS, stamp=lambda i, s: T0 + offset + i * P))
    src = open_stereo_source(log, pair_by="header", start=0.25, end=0.65)
    assert _pairs(src) == [(i, i) for i in (3, 4, 5, 6)]
    assert src.stats.dropped == 12
    absolute = open_stereo_source(log, pair_by="header", start=(T0 + offset) / 1e9 + 0.25,
                                  end=(T0 + offset) / 1e9 + 0.65)
    assert [f.stamp for f in absolute] == [(T0 + offset + i * P) / 1e9 for i in (3, 4, 5, 6)]
    by_log = open_stereo_source(log, start=(T0 + offset) / 1e9 + 0.25)  # log times: nothing there
    assert list(by_log) == []


# -- order ------------------------------------------------------------------------------------

def test_out_of_order_stamps_within_a_topic_are_put_back_in_order(tmp_path):
    """A left driver that publishes frames 2 and 3, 5 and 7 in swapped order (log times in
    order): within the window the pairs are as if in order, no warning (without the reordering
    such frames lost their pairs)."""
    swap = {2: 3, 3: 2, 5: 7, 7: 5}
    msgs = []
    for i in range(10):
        j, t = swap.get(i, i), T0 + i * P  # the left frame delivered i-th
        msgs.append((L_TOPIC, t + 5 * MS, T0 + j * P, _frame_image(j, LEFT)))
        msgs.append((R_TOPIC, t + 6 * MS, t, _frame_image(i, RIGHT)))
    log = write_log(tmp_path / "swap.mcap", "ros2_raw", msgs)
    src = open_stereo_source(log, pair_by="header")
    assert _pairs(src) == [(i, i) for i in range(10)]
    assert src.stats.unpaired_left == src.stats.unpaired_right == 0
    assert src.warnings == ()


def test_a_stamp_beyond_the_window_is_left_out_with_a_warning(tmp_path):
    """Left frame 1 delivered after frame 15 (14 places late, window 8): it is not paired, the
    others are (i, i), right frame 1 is unpaired and one warning line names the topic."""
    msgs = jittered(16, late_right=5 * MS)
    late = next(m for m in msgs if m[0] == L_TOPIC and m[2] == T0 + P)
    msgs.remove(late)
    msgs.append((L_TOPIC, msgs[-1][1] + MS, *late[2:]))
    log = write_log(tmp_path / "late.mcap", "ros2_raw", msgs)
    src = open_stereo_source(log, pair_by="header")
    assert _pairs(src) == [(i, i) for i in range(16) if i != 1]
    assert (src.stats.unpaired_left, src.stats.unpaired_right) == (1, 1)
    (line,) = src.warnings
    assert line.startswith(f"{log}: topic {L_TOPIC}: 1 message whose header.stamp is more than 8 "
                           "messages of the topic out of order not paired")


def test_reorder_sides_restores_each_side_within_the_window():
    """Per side sorted output; every item kept when no item is more than ``window`` places of
    its side out of order, whatever the interleaving of the sides; the rest given to ``late``."""
    rng = np.random.default_rng(3)
    sides = []
    for _side in (LEFT, RIGHT):
        times = list(range(0, 400, 10))
        for k in range(0, len(times), 4):  # shuffle blocks of 4 (at most 3 places out)
            block = times[k:k + 4]
            rng.shuffle(block)
            times[k:k + 4] = block
        sides.append(times)
    msgs, pos = [], [0, 0]
    while pos[LEFT] < 40 or pos[RIGHT] < 40:  # interleave at random, each side's order kept
        side = int(rng.integers(2)) if pos[LEFT] < 40 and pos[RIGHT] < 40 else int(pos[LEFT] >= 40)
        t = sides[side][pos[side]]
        msgs.append((side, t, (side, t)))
        pos[side] += 1
    late: list = []
    out = list(reorder_sides(msgs, 4, lambda s, t, it: late.append(it)))
    assert late == []
    for side in (LEFT, RIGHT):
        assert [t for s, t, _it in out if s == side] == list(range(0, 400, 10))
    out = list(reorder_sides(msgs, 0, lambda s, t, it: late.append(it)))
    assert late and len(out) + len(late) == len(msgs)
    assert all(it == (s, t) for s, t, it in out)


# -- zero or missing stamps --------------------------------------------------------------------

@pytest.mark.parametrize("flavour, stamp, field", [
    ("ros2_raw", 0, "header.stamp"),  # a driver that never sets it
    ("protobuf_png", None, "timestamp"),  # never set: protobuf reads zeros
    ("json_raw", None, "timestamp"),  # no key
])
def test_a_topic_without_stamps_is_refused_at_open(tmp_path, flavour, stamp, field):
    msgs = jittered(4, late_right=5 * MS, stamp=lambda i, side: stamp if side == RIGHT else T0 + i * P)
    log = write_log(tmp_path / "zero.mcap", flavour, msgs)
    with pytest.raises(InputError, match=f"topic {R_TOPIC}: {field} is zero or missing in the first "
                                         "4 messages .*--pair-by log"):
        open_stereo_source(log, pair_by="header")
    assert len(list(open_stereo_source(log))) == 4  # by log time it reads


def test_some_zero_stamps_are_unpaired_with_a_warning(tmp_path):
    msgs = jittered(8, late_right=5 * MS, stamp=lambda i, side: 0 if (i, side) == (3, LEFT) else T0 + i * P)
    log = write_log(tmp_path / "some.mcap", "ros2_raw", msgs)
    src = open_stereo_source(log, pair_by="header")
    assert _pairs(src) == [(i, i) for i in range(8) if i != 3]
    assert (src.stats.unpaired_left, src.stats.unpaired_right) == (1, 1)
    assert src.warnings == (f"{log}: topic {L_TOPIC}: 1 message with a zero or missing header.stamp "
                            "not paired (does the driver set it?); pair by log time with --pair-by log",)


def test_cli_zero_stamps_one_error_line_exit_1(tmp_path):
    folder, calib, _ = make_scenes(tmp_path, n=2)
    log = write_log(tmp_path / "z.mcap", "ros2_raw", jittered(3, stamp=lambda i, side: 0))
    out = tmp_path / "refs.csv"
    out.write_text("before\n")
    res = CliRunner().invoke(cli, ["estimate", str(log), "--calib", str(calib), "--pair-by", "header",
                                   "-q", "-o", str(out)])
    assert res.exit_code == 1
    assert res.stderr.splitlines() == [
        f"cgavs: error: {log}: topic {L_TOPIC}: header.stamp is zero or missing in the first 3 "
        "messages (the driver does not set it?): pair by log time with --pair-by log"]
    assert out.read_text() == "before\n"  # nothing lost


# -- estimate and calibrate --------------------------------------------------------------------

def _scenes_log(folder: Path, out: Path) -> Path:
    """The scenes' PNGs as raw bgr8 messages stamped ``T0 + i P`` with the jittered delivery of
    :func:`jittered` (odd right frames 65 ms late)."""
    lefts, rights = sorted((folder / "left").iterdir()), sorted((folder / "right").iterdir())
    msgs = []
    for i, (lp, rp) in enumerate(zip(lefts, rights, strict=True)):
        t = T0 + i * P
        msgs.append((L_TOPIC, t + 5 * MS, t, cv2.imread(str(lp))))
        msgs.append((R_TOPIC, t + (65 if i % 2 else 5) * MS, t, cv2.imread(str(rp))))
    return write_log(out, "ros2_raw", sorted(msgs, key=lambda m: m[1]))


def _without_stamps(csv: Path) -> list[str]:
    """The CSV lines with the stamp (second) column cut out, and the stamps."""
    lines = csv.read_text().splitlines()
    return [ln.split(",", 2)[0] + "," + ln.split(",", 2)[2] for ln in lines]


def test_estimate_by_header_equals_the_folder(tmp_path):
    """The folder of the same images (``--fps 10``) is the oracle: by header stamp every row is
    the folder's but for its stamp, which is the header stamp; by log time rows differ."""
    from cgavs.pipelines.estimate import run_estimate

    folder, calib, _ = make_scenes(tmp_path, n=8)
    log = _scenes_log(folder, tmp_path / "scenes.mcap")
    oracle, by_log, by_header = tmp_path / "folder.csv", tmp_path / "log.csv", tmp_path / "header.csv"
    run_estimate(folder, calib, oracle, fps=10, analyser=fake_analyser)
    run_estimate(log, calib, by_log, analyser=fake_analyser)
    run_estimate(log, calib, by_header, pair_by="header", analyser=fake_analyser)
    assert _without_stamps(by_header) == _without_stamps(oracle)
    assert _without_stamps(by_log) != _without_stamps(oracle)
    stamps = [ln.split(",")[1] for ln in by_header.read_text().splitlines()[1:]]
    assert stamps == [repr((T0 + i * P) / 1e9) for i in range(8)]


def test_cli_estimate_pair_by_and_default_unchanged(tmp_path):
    """The CLI option reaches the source (real analyser); no option = ``--pair-by log`` to the
    byte; ``--pair-by`` with a folder is a usage error (exit 2)."""
    folder, calib, _ = make_scenes(tmp_path, n=4)
    log = _scenes_log(folder, tmp_path / "scenes.mcap")
    runner = CliRunner()
    outs = {}
    for name, opts in (("default", []), ("log", ["--pair-by", "log"]), ("header", ["--pair-by", "header"])):
        outs[name] = tmp_path / f"{name}.csv"
        res = runner.invoke(cli, ["estimate", str(log), "--calib", str(calib), "-q", "-o",
                                  str(outs[name]), *opts])
        assert res.exit_code == 0, res.output
    assert outs["default"].read_bytes() == outs["log"].read_bytes()
    folder_out = tmp_path / "folder.csv"
    assert runner.invoke(cli, ["estimate", str(folder), "--calib", str(calib), "--fps", "10", "-q",
                               "-o", str(folder_out)]).exit_code == 0
    assert _without_stamps(outs["header"]) == _without_stamps(folder_out)
    res = runner.invoke(cli, ["estimate", str(folder), "--calib", str(calib), "--pair-by", "header",
                              "-o", str(tmp_path / "x.csv")])
    assert res.exit_code == 2 and "--pair-by applies to MCAP logs only" in res.output
    res = runner.invoke(cli, ["calibrate", str(folder), "--pair-by", "header", "--cols", "9", "--rows",
                              "6", "--square", "0.025", "-o", str(tmp_path / "c.yaml")])
    assert res.exit_code == 2 and "--pair-by applies to MCAP logs only" in res.output


def test_calibrate_pairs_by_header(tmp_path):
    """A board log delivered 45 ms apart (right late) but stamped alike: by log time calibrate
    warns of an ambiguous pairing; by header stamp it pairs the same views without a word."""
    from cgavs.io.calibration import read_calibration

    runner = CliRunner()
    rig, views = tmp_path / "rig.yaml", tmp_path / "views"
    assert runner.invoke(cli, ["synth", "rig", str(rig), "--quiet"]).exit_code == 0
    res = runner.invoke(cli, ["synth", "calibration", str(views), "--rig", str(rig), "--views", "8",
                              "--seed", "1", "--quiet"])
    assert res.exit_code == 0, res.output
    lefts, rights = sorted((views / "left").iterdir()), sorted((views / "right").iterdir())
    msgs = []
    for i, (lp, rp) in enumerate(zip(lefts, rights, strict=True)):
        msgs.append((L_TOPIC, T0 + i * P, T0 + i * P, cv2.imread(str(lp))))
        msgs.append((R_TOPIC, T0 + i * P + 45 * MS, T0 + i * P, cv2.imread(str(rp))))
    log = write_log(tmp_path / "board.mcap", "ros2_raw", msgs)
    base = ["calibrate", str(log), "--cols", "9", "--rows", "6", "--square", "0.025", "--jobs", "1", "-q"]
    res = runner.invoke(cli, [*base, "-o", str(tmp_path / "log.yaml")])
    assert res.exit_code == 0, res.output
    assert "pairing by log time is ambiguous" in res.stderr
    res = runner.invoke(cli, [*base, "--pair-by", "header", "-o", str(tmp_path / "header.yaml")])
    assert res.exit_code == 0, res.output
    assert "warning" not in res.stderr
    calib = read_calibration(tmp_path / "header.yaml")
    assert "warnings" not in calib.extra or not calib.extra["warnings"]


# -- memory -----------------------------------------------------------------------------------

def _peak_by_header(path: Path) -> tuple[int, int]:
    import tracemalloc

    tracemalloc.start()
    try:
        with open_stereo_source(path, pair_by="header") as src:
            count = sum(1 for frame in src if frame.ok)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return count, peak


def test_memory_by_header_does_not_grow_with_the_log(tmp_path):
    """Streaming: a 6x longer log (jittered delivery, 3 kB images) peaks no higher (the queues
    and each topic's reorder window are bounded)."""
    img = np.random.default_rng(0).integers(0, 256, (48, 64), dtype=np.uint8)

    def log(name: str, n: int) -> Path:
        return write_log(tmp_path / name, "ros2_raw",
                         jittered(n, late_right=45 * MS, image=lambda i, side: img),
                         chunk_size=64 * 1024)

    short, long = log("short.mcap", 150), log("long.mcap", 900)
    _peak_by_header(short)  # warm-up: imports, generated decoders, caches
    (n_short, peak_short), (n_long, peak_long) = _peak_by_header(short), _peak_by_header(long)
    assert (n_short, n_long) == (150, 900)
    assert peak_long < 1.1 * peak_short + 32 * 1024, (peak_short, peak_long)


def test_truncated_log_by_header_yields_its_pairs_then_reports(tmp_path):
    """Damage part-way: the pairs read before it come out, then ``SourceTruncated`` (which the
    commands turn into one error line after writing those rows)."""
    from cgavs.io.sources import SourceTruncated

    img = np.random.default_rng(1).integers(0, 256, (48, 64), dtype=np.uint8)
    log = write_log(tmp_path / "full.mcap", "ros2_raw",
                    jittered(40, late_right=5 * MS, image=lambda i, side: img),
                    chunk_size=16 * 1024)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[: log.stat().st_size // 2])
    src = open_stereo_source(cut, pair_by="header")
    frames = []
    with pytest.raises(SourceTruncated, match="truncated or corrupt MCAP: read stopped after"):
        for frame in src:
            frames.append(frame)
    assert 5 < len(frames) < 40
    assert [f.stamp for f in frames] == [(T0 + i * P) / 1e9 for i in range(len(frames))]
