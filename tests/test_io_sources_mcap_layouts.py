"""MCAP layouts real recorders write (red-team round 4): no summary with busy non-image topics
before the cameras, summaries that do not repeat the channel/schema records, one topic on two
channels, a declared camera that never published, and a truncated recording of these. The
truth: the pixels that went in (lossless PNG), compared with what the source yields."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.writer import IndexType
from mcap.writer import Writer as McapWriter

from cgavs.errors import InputError
from cgavs.io.sources import SourceTruncated, list_image_topics, open_stereo_source

T0 = 1_700_000_000_000_000_000  # ns
PERIOD = 100_000_000  # 10 Hz
LEFT, RIGHT = "/stereo/left/image", "/stereo/right/image"
NO_SUMMARY = dict(use_chunking=False, index_types=IndexType.NONE, repeat_channels=False, repeat_schemas=False,
                  use_statistics=False, use_summary_offsets=False)


def image(i: int, side: int) -> np.ndarray:
    return np.random.default_rng(10 * i + side).integers(0, 256, (24, 32, 3), dtype=np.uint8)


def _json_image_writer(f, options: dict) -> tuple[McapWriter, int]:
    """A started mcap ``Writer`` (``options``) and its Foxglove JSON CompressedImage schema id."""
    w = McapWriter(f, **options)
    w.start()
    schema = {"type": "object", "title": "foxglove.CompressedImage",
              "properties": {"data": {"type": "string", "contentEncoding": "base64"}}}
    return w, w.register_schema("foxglove.CompressedImage", "jsonschema", json.dumps(schema).encode())


def write_log(path: Path, n: int = 6, *, imu_before: int = 0, imu_every: int = 0, right_late: int = 0,
              second_channel_from: int | None = None, silent_camera: bool = False,
              mime_base64: bool = False, **options) -> Path:
    """Foxglove JSON CompressedImage (PNG) stereo messages, right 2 ms after left, with plain
    mcap ``Writer`` options; ``imu_before`` IMU messages before the first image and
    ``imu_every`` after each pair; the right camera's first ``right_late`` frames missing;
    frames from ``second_channel_from`` on go to a second channel of the same topics;
    ``silent_camera``: a third image channel that never publishes; ``mime_base64``: the data
    as MIME base64 (line breaks every 76 characters), which Foxglove's JSON does not allow."""
    with path.open("wb") as f:
        w, sid = _json_image_writer(f, options)
        imu_sid = w.register_schema("sensor_msgs/msg/Imu", "jsonschema", b"{}")
        imu = w.register_channel("/imu", "json", imu_sid)
        chans = {LEFT: w.register_channel(LEFT, "json", sid), RIGHT: w.register_channel(RIGHT, "json", sid)}
        if silent_camera:
            w.register_channel("/stereo/middle/image", "json", sid)
        t_imu = T0 - 10**9
        for _ in range(imu_before):
            t_imu += 1_000_000
            w.add_message(imu, log_time=t_imu, publish_time=t_imu, data=b"{}")
        for i in range(n):
            if second_channel_from is not None and i == second_channel_from:
                chans = {t: w.register_channel(t, "json", sid, {"offered_qos_profiles": "x"})
                         for t in (LEFT, RIGHT)}
            for side, topic in enumerate((LEFT, RIGHT)):
                if side == 1 and i < right_late:
                    continue
                t = T0 + i * PERIOD + side * 2_000_000
                ok, buf = cv2.imencode(".png", image(i, side))
                encode = base64.encodebytes if mime_base64 else base64.b64encode
                body = {"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}, "format": "png",
                        "data": encode(buf.tobytes()).decode()}
                w.add_message(chans[topic], log_time=t, publish_time=t, data=json.dumps(body).encode())
            for k in range(imu_every):
                t = T0 + i * PERIOD + 3_000_000 + k * 100_000
                w.add_message(imu, log_time=t, publish_time=t, data=b"{}")
        w.finish()
    return path


def frames_match(src, indices) -> None:
    frames = list(src)
    assert [f.index for f in frames] == list(range(len(indices)))
    for f, i in zip(frames, indices, strict=True):
        assert np.array_equal(f.left, image(i, 0)) and np.array_equal(f.right, image(i, 1))


def test_no_summary_with_busy_topics_before_the_cameras(tmp_path):
    """Before: 'found 0 image topics' (only the first 256 messages were scanned for topics),
    also with --left-topic/--right-topic."""
    log = write_log(tmp_path / "imu.mcap", imu_before=300, imu_every=40, **NO_SUMMARY)
    frames_match(open_stereo_source(log), range(6))
    frames_match(open_stereo_source(log, left_topic=LEFT, right_topic=RIGHT), range(6))
    assert [t for t, _s, _n in list_image_topics(log)] == [LEFT, RIGHT]


def test_no_summary_with_a_late_camera(tmp_path):
    """The right camera starts 3 frames (and 3 x 120 IMU messages) after the left one."""
    log = write_log(tmp_path / "late.mcap", imu_every=120, right_late=3, **NO_SUMMARY)
    src = open_stereo_source(log)
    assert (src.left_topic, src.right_topic) == (LEFT, RIGHT)
    frames_match(src, range(3, 6))
    assert src.stats.unpaired_left == 3


def test_truncated_recording_with_busy_topics_keeps_its_pairs(tmp_path):
    """A killed recorder: the summary is lost, and before it 300 IMU messages came first.
    Before: 'found 0 image topics' and no rows; now the pairs before the cut, then the
    truncation error."""
    full = write_log(tmp_path / "full.mcap", n=8, imu_before=300, imu_every=40, chunk_size=20_000)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    src = open_stereo_source(cut)
    got = []
    with pytest.raises(SourceTruncated):
        for f in src:
            got.append(f)
    assert len(got) >= 3
    for f in got:
        i = f.index
        assert np.array_equal(f.left, image(i, 0)) and np.array_equal(f.right, image(i, 1))


@pytest.mark.parametrize("options", [dict(repeat_channels=False), dict(repeat_schemas=False),
                                     dict(repeat_channels=False, repeat_schemas=False)])
def test_summary_without_channel_or_schema_records(tmp_path, options):
    """Before: 'found 0 image topics (image topics: none)': the summary's chunk index was used,
    but its channels (or schemas) were missing, so no chunk was read."""
    log = write_log(tmp_path / "norep.mcap", **options)
    src = open_stereo_source(log)
    frames_match(src, range(6))
    assert src.warnings == ()  # a valid log: read linearly without a word
    frames_match(open_stereo_source(log, left_topic=LEFT, right_topic=RIGHT), range(6))


@pytest.mark.parametrize("options", [{}, NO_SUMMARY])
def test_one_topic_on_two_channels_is_one_topic(tmp_path, options):
    """Before: 'found 4 image topics' (each topic listed twice), and with explicit topics the
    summary said 'dropped -8'."""
    log = write_log(tmp_path / "two.mcap", n=6, second_channel_from=3, **options)
    assert [t for t, _s, _n in list_image_topics(log)] == [LEFT, RIGHT]
    src = open_stereo_source(log)
    frames_match(src, range(6))
    assert src.stats.dropped == 0
    if not options:
        assert src.length_hint == 6


def test_a_camera_that_never_published_is_not_an_image_topic(tmp_path):
    """Before: with a summary, a declared channel without messages counted as a third image
    topic ('found 3 image topics'); without a summary it did not."""
    for name, options in (("sum.mcap", {}), ("nosum.mcap", NO_SUMMARY)):
        log = write_log(tmp_path / name, silent_camera=True, **options)
        frames_match(open_stereo_source(log), range(6))


def test_topic_count_grammar(tmp_path):
    log = write_log(tmp_path / "one.mcap", right_late=99)
    with pytest.raises(InputError, match=r"found 1 image topic, expected exactly 2"):
        open_stereo_source(log)


def test_an_undecodable_channel_names_its_topic_once(tmp_path):
    """Before: 'topic /l: topic /l: cannot decode message encoding ...' (a ros2idl schema)."""
    log = tmp_path / "idl.mcap"
    with log.open("wb") as f:
        w = McapWriter(f)
        w.start()
        sid = w.register_schema("sensor_msgs/msg/Image", "ros2idl", b"module sensor_msgs {};")
        ids = [w.register_channel(t, "cdr", sid) for t in (LEFT, RIGHT)]
        for i in range(3):
            for k, c in enumerate(ids):
                t = T0 + i * PERIOD + k
                w.add_message(c, log_time=t, publish_time=t, data=b"\x00\x01\x00\x00" + bytes(40))
        w.finish()
    with pytest.raises(InputError) as exc:
        open_stereo_source(log)
    text = str(exc.value)
    assert text.count("topic /stereo/") == 1 and "cannot decode message encoding 'cdr'" in text


def test_a_log_none_of_whose_messages_decode_says_so(tmp_path):
    """Before: exit 0, every row corrupt_both, and no word that the log itself (here: MIME
    base64 with line breaks in Foxglove JSON) is the problem."""
    from click.testing import CliRunner

    from cgavs.cli import cli

    log = write_log(tmp_path / "mime.mcap", mime_base64=True)
    src = open_stereo_source(log)
    frames = list(src)
    assert len(frames) == 6 and all(f.error == "corrupt_both" for f in frames)
    lines = [w for w in src.warnings if "could be decoded" in w]
    assert len(lines) == 2 and all("none of the 6 messages of topic /stereo/" in w for w in lines)
    assert "first error: " in lines[0]
    good = write_log(tmp_path / "good.mcap")
    src = open_stereo_source(good)
    list(src)
    assert src.warnings == ()
    calib = Path(__file__).resolve().parents[1] / "sample_data" / "rig.yaml"
    res = CliRunner().invoke(cli, ["estimate", str(log), "--calib", str(calib), "-q", "-o",
                                   str(tmp_path / "r.csv")])
    assert res.exit_code == 0, res.output
    warned = [ln for ln in res.stderr.splitlines() if "could be decoded" in ln]
    assert len(warned) == 2 and warned[0].startswith(f"cgavs: warning: {log}: none of the 6 messages")


def test_a_recording_folder_names_its_log(tmp_path):
    """Before: 'no image files among 2 files' for a rosbag2 folder (metadata.yaml + the log)."""
    from click.testing import CliRunner

    from cgavs.cli import cli

    rec = tmp_path / "rosbag2_2026_12_14"
    rec.mkdir()
    (rec / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    write_log(rec / "rosbag2_2026_12_14_0.mcap")
    calib = Path(__file__).resolve().parents[1] / "sample_data" / "rig.yaml"
    res = CliRunner().invoke(cli, ["estimate", str(rec), "--calib", str(calib), "-o",
                                   str(tmp_path / "r.csv")])
    assert res.exit_code == 1
    line = res.stderr.strip()
    assert line.endswith(f"a recording folder (rosbag2)? give its log: {rec / 'rosbag2_2026_12_14_0.mcap'}")


def _write_events(path: Path, events, **options) -> Path:
    """``events``: ``(topic, log_time, frame, side)`` written in the given (file) order."""
    with path.open("wb") as f:
        w, sid = _json_image_writer(f, options)
        chans = {t: w.register_channel(t, "json", sid) for t in (LEFT, RIGHT)}
        for topic, t, i, side in events:
            ok, buf = cv2.imencode(".png", image(i, side))
            body = {"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}, "format": "png",
                    "data": base64.b64encode(buf.tobytes()).decode()}
            w.add_message(chans[topic], log_time=t, publish_time=t, data=json.dumps(body).encode())
        w.finish()
    return path


@pytest.mark.parametrize("options", [NO_SUMMARY, {}])
def test_a_topic_written_slightly_out_of_order_keeps_every_pair(tmp_path, options):
    """Before (linear reads): left frame 3 written before left frame 2 lost a pair and
    renumbered every later frame, without a word; the indexed read already sorted by time."""
    events = [(topic, T0 + i * PERIOD + side * 2_000_000, i, side)
              for i in range(8) for side, topic in enumerate((LEFT, RIGHT))]
    events[4:8] = [events[6], events[5], events[4], events[7]]  # left 3, right 2, left 2, right 3
    log = _write_events(tmp_path / "ooo.mcap", events, **options)
    src = open_stereo_source(log)
    frames_match(src, range(8))
    assert src.stats.unpaired_left == src.stats.unpaired_right == 0


def _ros_like_log(path: Path, schema_name: str, encoding: str, definition: bytes) -> Path:
    with path.open("wb") as f:
        w = McapWriter(f)
        w.start()
        sid = w.register_schema(schema_name, encoding, definition)
        mid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        ids = [w.register_channel(t, "cdr" if encoding != "ros1msg" else "ros1", sid) for t in (LEFT, RIGHT)]
        extra = w.register_channel("/chatter", "cdr", mid)
        for i in range(3):
            for k, c in enumerate([*ids, extra]):
                t = T0 + i * PERIOD + k
                w.add_message(c, log_time=t, publish_time=t, data=b"\x00\x01\x00\x00" + bytes(40))
        w.finish()
    return path


def test_an_empty_schema_definition_is_named(tmp_path):
    """Before: 'unsupported image encoding ''' for an Image schema without its definition."""
    log = _ros_like_log(tmp_path / "empty.mcap", "sensor_msgs/msg/Image", "ros2msg", b"")
    with pytest.raises(InputError, match=r"topic /stereo/left/image: its schema sensor_msgs/msg/Image "
                                         r"\(ros2msg\) has an empty definition"):
        open_stereo_source(log)


def test_a_log_without_image_topics_lists_the_others_and_names_ros1(tmp_path):
    """Before: '(image topics: none)' and nothing else, also for a ROS 1 log converted to MCAP."""
    log = _ros_like_log(tmp_path / "ros1.mcap", "sensor_msgs/Image", "ros1msg", b"uint32 height")
    with pytest.raises(InputError) as exc:
        open_stereo_source(log)
    text = str(exc.value)
    assert "found 0 image topics" in text
    assert "other topics: /chatter (std_msgs/msg/String), /stereo/left/image (sensor_msgs/Image)" in text
    assert text.endswith("ROS 1 messages (ros1msg) are not read: convert the log to ROS 2 first")


def test_a_message_out_of_order_beyond_the_window_is_warned(tmp_path):
    """Beyond the 8-message window the pair may still be lost: now a warning says so (before:
    silence, and every later frame renumbered)."""
    events = [(topic, T0 + i * PERIOD + side * 2_000_000, i, side)
              for i in range(12) for side, topic in enumerate((LEFT, RIGHT))]
    late = events.pop(2)  # left frame 1, written 12 places later
    events.insert(14, late)
    log = _write_events(tmp_path / "far.mcap", events, **NO_SUMMARY)
    src = open_stereo_source(log)
    list(src)
    assert src.late_warning is not None and src.late_warning in src.warnings
    assert "1 message of the two topics were written more than 8 places out of log-time order" \
        in src.late_warning
    near = _write_events(tmp_path / "near.mcap", [e for e in events if e is not late] + [late][:0],
                         **NO_SUMMARY)
    src = open_stereo_source(near)
    list(src)
    assert src.late_warning is None


def test_decode_warnings_are_one_line(tmp_path):
    """Before: an OpenCV error (its message ends in a newline) split the warning in two lines:
    here raw yuv422 (UYVY) of an odd width."""
    path = tmp_path / "yuv.mcap"
    with path.open("wb") as f:
        w = McapWriter(f)
        w.start()
        schema = {"type": "object", "title": "foxglove.RawImage",
                  "properties": {"data": {"type": "string", "contentEncoding": "base64"}}}
        sid = w.register_schema("foxglove.RawImage", "jsonschema", json.dumps(schema).encode())
        ids = [w.register_channel(t, "json", sid) for t in (LEFT, RIGHT)]
        for i in range(3):
            for k, c in enumerate(ids):
                t = T0 + i * PERIOD + k
                body = {"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}, "width": 31,
                        "height": 8, "encoding": "yuv422", "step": 62,
                        "data": base64.b64encode(bytes(62 * 8)).decode()}
                w.add_message(c, log_time=t, publish_time=t, data=json.dumps(body).encode())
        w.finish()
    src = open_stereo_source(path)
    list(src)
    lines = [x for x in src.warnings if "could be decoded" in x]
    assert len(lines) == 2 and all("\n" not in x for x in lines)
    assert all(x.endswith("); every row of it is corrupt") for x in lines)


def test_a_third_camera_seen_only_later_is_warned(tmp_path):
    """Without a summary the topics are chosen from the first messages; a third image topic
    that starts later was ignored without a word (with a summary: 'found 3 image topics')."""
    events = [(topic, T0 + i * PERIOD + side * 2_000_000, i, side)
              for i in range(150) for side, topic in enumerate((LEFT, RIGHT))]
    third = "/stereo/middle/image"  # from message ~290 on: after the scan's 2 + 256 messages
    events += [(third, T0 + i * PERIOD + 5_000_000, i, 0) for i in range(145, 150)]
    events.sort(key=lambda e: e[1])
    path = tmp_path / "third.mcap"
    with path.open("wb") as f:
        w, sid = _json_image_writer(f, NO_SUMMARY)
        chans = {}
        for topic, t, i, side in events:
            if topic not in chans:
                chans[topic] = w.register_channel(topic, "json", sid)
            ok, buf = cv2.imencode(".png", image(i, side))
            body = {"format": "png", "data": base64.b64encode(buf.tobytes()).decode()}
            w.add_message(chans[topic], log_time=t, publish_time=t, data=json.dumps(body).encode())
        w.finish()
    src = open_stereo_source(path)
    assert (src.left_topic, src.right_topic) == (LEFT, RIGHT)
    list(src)
    assert src.late_topic_warning is not None and third in src.late_topic_warning
    named = open_stereo_source(path, left_topic=LEFT, right_topic=RIGHT)
    list(named)
    assert named.late_topic_warning is None  # the user chose the pair
