"""MCAP stereo sources: every message type and encoding, topics, pairing, time range, damage.

Test logs are written on the fly with mcap's own writers (mcap-ros2-support for ROS 2 CDR,
mcap-protobuf-support with foxglove-schemas-protobuf, plain mcap Writer for Foxglove JSON).
Truth is independent of the reader: the pixels that went in (lossless encodings), OpenCV's
own decoder on the same JPEG bytes, or a Bayer mosaic built with numpy slicing.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage as PbCompressed
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage as PbRaw
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.writer import Writer as ProtobufWriter
from mcap_ros2.writer import Writer as Ros2Writer

from cgavs.errors import InputError
from cgavs.io.sources import SourceTruncated, list_image_topics, open_stereo_source

DATA = Path(__file__).parent / "data" / "io_sources"
_SUB = "=" * 80
_HEADER_DEF = (
    f"{_SUB}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    f"{_SUB}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
)
IMAGE_DEF = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
    "uint8 is_bigendian\nuint32 step\nuint8[] data\n" + _HEADER_DEF
)
COMPRESSED_DEF = "std_msgs/Header header\nstring format\nuint8[] data\n" + _HEADER_DEF
T0 = 1_700_000_000_000_000_000  # ns
PERIOD = 100_000_000  # 10 Hz
LEFT, RIGHT = "/stereo/left/image", "/stereo/right/image"


def smooth_bgr(h: int = 32, w: int = 48, seed: int = 0) -> np.ndarray:
    """A smooth colour image (so demosaicing is nearly exact away from the border)."""
    y, x = np.mgrid[0:h, 0:w]
    s = seed * 7
    return np.stack([40 + 3 * x + s, 90 + 2 * y, 200 - 2 * x - y], -1).astype(np.uint8)


def random_bgr(h: int = 24, w: int = 32, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def raw_fields(image: np.ndarray, encoding: str, pad: int = 0, bigendian: bool = False) -> dict:
    """``width, height, encoding, step, is_bigendian, data`` for an array in that encoding,
    with ``pad`` bytes of junk at the end of every row."""
    h, w = image.shape[:2]
    arr = image.astype(">u2" if bigendian else "<u2") if image.dtype == np.uint16 else image
    rows = arr.reshape(h, -1).view(np.uint8)
    junk = np.full((h, pad), 0xAB, np.uint8)
    data = np.ascontiguousarray(np.hstack([rows, junk])).tobytes()
    return dict(width=w, height=h, encoding=encoding, step=rows.shape[1] + pad,
                is_bigendian=int(bigendian), data=data)


def _ros_header(t: int) -> dict:
    return {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "cam"}


def write_ros2(path: Path, messages, *, chunk_size=1 << 20, compression=CompressionType.ZSTD):
    """``messages``: iterable of ``(topic, log_time_ns, kind, fields)``; kind 'raw'/'compressed'."""
    with path.open("wb") as f:
        writer = Ros2Writer(f, chunk_size=chunk_size, compression=compression)
        schemas = {
            "raw": writer.register_msgdef("sensor_msgs/msg/Image", IMAGE_DEF),
            "compressed": writer.register_msgdef("sensor_msgs/msg/CompressedImage", COMPRESSED_DEF),
        }
        for topic, t, kind, fields in messages:
            writer.write_message(topic, schemas[kind], {"header": _ros_header(t), **fields},
                                 log_time=t, publish_time=t)
        writer.finish()
    return path


def write_protobuf(path: Path, messages):
    with path.open("wb") as f:
        writer = ProtobufWriter(f)
        for topic, t, kind, fields in messages:
            fields = {k: v for k, v in fields.items() if k != "is_bigendian"}
            msg = PbRaw(**fields) if kind == "raw" else PbCompressed(**fields)
            msg.timestamp.FromNanoseconds(t)
            writer.write_message(topic, msg, log_time=t, publish_time=t)
        writer.finish()
    return path


def write_json(path: Path, messages, **writer_options):
    """Foxglove JSON encoding: schema encoding 'jsonschema', ``bytes`` fields as base64."""
    with path.open("wb") as f:
        writer = McapWriter(f, **writer_options)
        writer.start()
        ids: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        for topic, t, kind, fields in messages:
            name = "foxglove.RawImage" if kind == "raw" else "foxglove.CompressedImage"
            if name not in schema_ids:
                schema = {"type": "object", "title": name,
                          "properties": {"data": {"type": "string", "contentEncoding": "base64"}}}
                schema_ids[name] = writer.register_schema(name, "jsonschema",
                                                          json.dumps(schema).encode())
            if topic not in ids:
                ids[topic] = writer.register_channel(topic, "json", schema_ids[name])
            body = {k: v for k, v in fields.items() if k != "is_bigendian"}
            body["data"] = base64.b64encode(fields["data"]).decode()
            body["timestamp"] = {"sec": t // 10**9, "nsec": t % 10**9}
            writer.add_message(ids[topic], log_time=t, publish_time=t,
                               data=json.dumps(body).encode())
        writer.finish()
    return path


def stereo_messages(n, left_fields, right_fields, *, start=T0, skew=2_000_000):
    """Interleaved left/right messages, right ``skew`` ns after left; fields(i) -> (kind, dict)."""
    for i in range(n):
        t = start + i * PERIOD
        yield (LEFT, t, *left_fields(i))
        yield (RIGHT, t + skew, *right_fields(i))


def png_fields(image: np.ndarray, fmt: str = "png") -> tuple[str, dict]:
    ok, buf = cv2.imencode(".png", image)
    return "compressed", {"format": fmt, "data": buf.tobytes()}


def jpeg_fields(image: np.ndarray, fmt: str = "jpeg") -> tuple[str, dict]:
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    return "compressed", {"format": fmt, "data": buf.tobytes()}


# ---------------------------------------------------------------------------------------------
# encodings


def _mosaic(bgr: np.ndarray, pattern: str) -> np.ndarray:
    """Bayer mosaic by slicing: ``pattern`` names the 2x2 tile row-major, e.g. 'rggb'."""
    channel = {"b": 0, "g": 1, "r": 2}
    out = np.empty(bgr.shape[:2], bgr.dtype)
    for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        out[dy::2, dx::2] = bgr[dy::2, dx::2, channel[pattern[k]]]
    return out


def _yuv422(order: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Random 4:2:2 data and its BGR by the BT.601 limited-range formulas."""
    rng = np.random.default_rng(11)
    y = rng.integers(16, 236, (8, 16)).astype(float)
    u, v = (np.repeat(rng.integers(16, 241, (8, 8)), 2, 1).astype(float) for _ in range(2))
    packed = np.empty((8, 16, 2), np.uint8)
    luma, chroma = (0, 1) if order == "yuyv" else (1, 0)
    packed[:, :, luma] = y
    packed[:, 0::2, chroma] = u[:, 0::2]
    packed[:, 1::2, chroma] = v[:, 1::2]
    yy = 1.164 * (y - 16)
    bgr = np.stack([yy + 2.018 * (u - 128), yy - 0.813 * (v - 128) - 0.391 * (u - 128),
                    yy + 1.596 * (v - 128)], -1)
    return packed, np.clip(np.rint(bgr), 0, 255).astype(np.uint8), 1.0


RAW_CASES = {
    # encoding: (array written, expected array read, max mean abs error)
    "bgr8": (random_bgr(seed=1), random_bgr(seed=1), 0),
    "8UC3": (random_bgr(seed=1), random_bgr(seed=1), 0),
    "rgb8": (random_bgr(seed=2)[:, :, ::-1], random_bgr(seed=2), 0),
    "mono8": (random_bgr(seed=3)[:, :, 0], random_bgr(seed=3)[:, :, 0], 0),
    "bgra8": (np.dstack([random_bgr(seed=4), np.full((24, 32), 9, np.uint8)]),
              random_bgr(seed=4), 0),
    "rgba8": (np.dstack([random_bgr(seed=5)[:, :, ::-1], np.full((24, 32), 9, np.uint8)]),
              random_bgr(seed=5), 0),
    "mono16": (np.arange(24 * 32, dtype=np.uint16).reshape(24, 32) * 85,
               (np.arange(24 * 32).reshape(24, 32) * 85 // 256).astype(np.uint8), 0),
    **{f"bayer_{p}8": (_mosaic(smooth_bgr(), p), smooth_bgr(), 1.0)
       for p in ("rggb", "bggr", "gbrg", "grbg")},
    "bayer_rggb16": (_mosaic(smooth_bgr().astype(np.uint16) * 256, "rggb"), smooth_bgr(), 1.0),
    "yuyv": _yuv422("yuyv"),
    "uyvy": _yuv422("uyvy"),
}


def _check(actual: np.ndarray, expected: np.ndarray, tol: float) -> None:
    assert actual.dtype == np.uint8 and actual.shape == expected.shape
    if tol == 0:
        np.testing.assert_array_equal(actual, expected)
    else:  # demosaicing: compare away from the 2-pixel border
        err = np.abs(actual.astype(float) - expected)[2:-2, 2:-2].mean()
        assert err <= tol, err


@pytest.mark.parametrize("encoding", sorted(RAW_CASES))
@pytest.mark.parametrize("pad", [0, 5])
def test_ros2_raw_image_encodings_with_row_padding(tmp_path, encoding, pad):
    written, expected, tol = RAW_CASES[encoding]
    fields = raw_fields(written, encoding, pad=pad)
    log = write_ros2(tmp_path / "raw.mcap", stereo_messages(3, lambda i: ("raw", fields),
                                                            lambda i: ("raw", fields)))
    frames = list(open_stereo_source(log))
    assert len(frames) == 3 and all(f.ok for f in frames)
    _check(frames[0].left, expected, tol)
    _check(frames[2].right, expected, tol)


def test_bayer_pattern_is_not_confused():
    """The wrong pattern must be visibly wrong, so the tolerance above means something."""
    from cgavs.io.image_messages import ImageMessage, raw_to_array
    mosaic = _mosaic(smooth_bgr(), "rggb")
    wrong = raw_to_array(ImageMessage("raw", mosaic.tobytes(), 48, 32, "bayer_bggr8", 48))
    assert np.abs(wrong.astype(float) - smooth_bgr())[2:-2, 2:-2].mean() > 10


def test_mono16_big_endian(tmp_path):
    img = (np.arange(24 * 32, dtype=np.uint16).reshape(24, 32) * 81).astype(np.uint16)
    fields = raw_fields(img, "mono16", pad=3, bigendian=True)
    log = write_ros2(tmp_path / "be.mcap", stereo_messages(1, lambda i: ("raw", fields),
                                                           lambda i: ("raw", fields)))
    frame = next(iter(open_stereo_source(log)))
    np.testing.assert_array_equal(frame.left, (img >> 8).astype(np.uint8))


@pytest.mark.parametrize("fmt", ["jpeg", "rgb8; jpeg compressed bgr8", "png", ""])
def test_ros2_compressed_jpeg_png(tmp_path, fmt):
    images = [random_bgr(seed=i) for i in range(4)]
    make = png_fields if "png" in fmt or fmt == "" else jpeg_fields
    log = write_ros2(tmp_path / "c.mcap", stereo_messages(
        4, lambda i: make(images[i], fmt), lambda i: make(images[3 - i], fmt)))
    frames = list(open_stereo_source(log))
    for f in frames:
        expected = images[f.index]
        if make is png_fields:
            np.testing.assert_array_equal(f.left, expected)
        else:  # OpenCV's decoder on the same bytes is the oracle
            ok, buf = cv2.imencode(".jpg", expected, [cv2.IMWRITE_JPEG_QUALITY, 90])
            np.testing.assert_array_equal(f.left, cv2.imdecode(buf, cv2.IMREAD_UNCHANGED))
    assert len(frames) == 4


@pytest.mark.parametrize("writer", [write_protobuf, write_json], ids=["protobuf", "json"])
@pytest.mark.parametrize("kind", ["raw_rgb8", "raw_mono16", "png", "jpeg"])
def test_foxglove_images(tmp_path, writer, kind):
    img = random_bgr(seed=7)
    if kind == "raw_rgb8":
        fields, expected = ("raw", raw_fields(img[:, :, ::-1], "rgb8", pad=2)), img
    elif kind == "raw_mono16":
        img16 = img[:, :, 0].astype(np.uint16) * 257
        fields, expected = ("raw", raw_fields(img16, "mono16")), img[:, :, 0]
    elif kind == "png":
        fields, expected = png_fields(img), img
    else:
        fields = jpeg_fields(img)
        expected = cv2.imdecode(np.frombuffer(fields[1]["data"], np.uint8), cv2.IMREAD_UNCHANGED)
    log = writer(tmp_path / "fox.mcap", stereo_messages(2, lambda i: fields, lambda i: fields))
    assert {t for t, _s, _n in list_image_topics(log)} == {LEFT, RIGHT}
    frames = list(open_stereo_source(log))
    assert len(frames) == 2
    np.testing.assert_array_equal(frames[1].right, expected)


@pytest.mark.parametrize("kind, fields, name", [
    ("raw", raw_fields(np.zeros((4, 4), np.float32).view(np.uint8), "32FC1"), "32FC1"),
    ("compressed", {"format": "h264", "data": b"\0\0\1"}, "h264"),
])
def test_unsupported_encoding_is_named_at_open(tmp_path, kind, fields, name):
    log = write_ros2(tmp_path / "u.mcap", stereo_messages(2, lambda i: (kind, fields),
                                                          lambda i: (kind, fields)))
    with pytest.raises(InputError, match=f"unsupported.*{name}"):
        open_stereo_source(log)


# ---------------------------------------------------------------------------------------------
# topics, pairing, time range


def _png_log(tmp_path, topics, n=3, name="t.mcap"):
    img = png_fields(random_bgr(seed=1))
    msgs = [(topic, T0 + i * PERIOD + k, *img) for i in range(n) for k, topic in enumerate(topics)]
    return write_ros2(tmp_path / name, msgs)


def test_topics_found_by_left_right_words_not_sort_order(tmp_path):
    log = _png_log(tmp_path, ["/a/right/image", "/b/left/image"])
    src = open_stereo_source(log)
    assert (src.left_topic, src.right_topic) == ("/b/left/image", "/a/right/image")
    log = _png_log(tmp_path, ["/cam1", "/cam0"], name="c.mcap")
    src = open_stereo_source(log)
    assert (src.left_topic, src.right_topic) == ("/cam0", "/cam1")
    assert "sorted order" in src.description


def test_topic_errors_list_the_image_topics(tmp_path):
    log = _png_log(tmp_path, ["/l", "/r", "/depth"])
    with pytest.raises(InputError, match=r"found 3 image topics.*/depth.*/l.*/r"):
        open_stereo_source(log)
    with pytest.raises(InputError, match=r"no image topic '/x'.*/depth"):
        open_stereo_source(log, left_topic="/x", right_topic="/r")
    src = open_stereo_source(log, left_topic="/l", right_topic="/r")
    assert len(list(src)) == 3
    with pytest.raises(InputError, match="exactly 2"):
        open_stereo_source(log, left_topic="/l")
    one = _png_log(tmp_path, ["/only"], name="one.mcap")
    with pytest.raises(InputError, match="found 1 image topic, expected"):
        open_stereo_source(one)


def test_pairing_with_drops_and_jitter_default_tolerance(tmp_path):
    rng = np.random.default_rng(4)
    img = png_fields(random_bgr(seed=2))
    missing_left, missing_right = {3, 10}, {7, 10, 15}
    msgs = []
    for i in range(20):
        t = T0 + i * PERIOD
        if i not in missing_left:
            msgs.append((LEFT, t + int(rng.uniform(-15e6, 15e6)), *img))
        if i not in missing_right:
            msgs.append((RIGHT, t + int(rng.uniform(-15e6, 15e6)), *img))
    msgs.append((RIGHT, T0 + 3 * PERIOD + 40_000_000, *img))  # a spare right near frame 3
    log = write_ros2(tmp_path / "p.mcap", msgs)
    src = open_stereo_source(log)
    assert src.tolerance == pytest.approx(PERIOD / 2e9, rel=0.2)  # half the median period
    frames = list(src)
    expected = [i for i in range(20) if i not in missing_left | missing_right]
    got = [round((f.stamp - T0 / 1e9) * 10) for f in frames]
    assert got == expected
    assert all(abs(f.right_stamp - f.stamp) < 0.031 for f in frames)
    stats = src.stats
    assert stats.paired == len(expected)
    assert stats.unpaired_left == 2 and stats.unpaired_right == 2  # L7, L15; R3 and the spare
    assert stats.dropped == 0


def test_explicit_tolerance_rejects_far_partners(tmp_path):
    img = png_fields(random_bgr(seed=2))
    log = write_ros2(tmp_path / "t.mcap", stereo_messages(
        5, lambda i: img, lambda i: img, skew=20_000_000))
    assert len(list(open_stereo_source(log))) == 5
    src = open_stereo_source(log, tolerance=0.01)
    assert list(src) == [] and src.stats.unpaired_left == 5 == src.stats.unpaired_right


def test_start_end_relative_and_absolute(tmp_path):
    img = png_fields(random_bgr(seed=2))
    log = write_ros2(tmp_path / "r.mcap", stereo_messages(10, lambda i: img, lambda i: img))
    src = open_stereo_source(log, start=0.25, end=0.65)
    frames = list(src)
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert [f.stamp for f in frames] == pytest.approx([T0 / 1e9 + k / 10 for k in (3, 4, 5, 6)])
    assert src.stats.dropped == 12
    absolute = open_stereo_source(log, start=T0 / 1e9 + 0.25, end=T0 / 1e9 + 0.65)
    assert [f.stamp for f in absolute] == [f.stamp for f in frames]
    with pytest.raises(InputError, match="must be after"):
        open_stereo_source(log, start=0.5, end=0.1)


def test_corrupt_message_in_good_log_gives_error_frame(tmp_path):
    good = png_fields(random_bgr(seed=2))
    bad = ("compressed", {"format": "png", "data": b"\x89PNG\r\n\x1a\n garbage"})
    log = write_ros2(tmp_path / "c.mcap", stereo_messages(
        4, lambda i: bad if i == 1 else good, lambda i: good))
    src = open_stereo_source(log)
    frames = list(src)
    assert [f.error for f in frames] == [None, "corrupt_left", None, None]
    assert frames[1].left is None and frames[1].right is not None
    assert src.stats.decode_errors == 1


def test_short_raw_data_is_a_corrupt_frame(tmp_path):
    fields = raw_fields(random_bgr(seed=1), "bgr8")
    short = {**fields, "data": fields["data"][:-10]}
    log = write_ros2(tmp_path / "s.mcap", stereo_messages(
        3, lambda i: ("raw", fields), lambda i: ("raw", short if i == 2 else fields)))
    assert [f.error for f in open_stereo_source(log)] == [None, None, "corrupt_right"]


# ---------------------------------------------------------------------------------------------
# damaged logs


def _truth_log(tmp_path, n=12, compression=CompressionType.ZSTD):
    images = [random_bgr(seed=i) for i in range(2 * n)]
    log = write_ros2(tmp_path / "d.mcap", stereo_messages(
        n, lambda i: png_fields(images[2 * i]), lambda i: png_fields(images[2 * i + 1])),
        chunk_size=2048, compression=compression)  # ~one message per chunk
    return log, images


def test_truncated_log_yields_what_it_can_then_reports(tmp_path):
    log, images = _truth_log(tmp_path)
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.raises(McapError):  # mcap's indexed reader alone cannot read it at all
        list(make_reader(cut.open("rb")).iter_messages())
    src = open_stereo_source(cut)
    assert "linear read" in src.description
    frames = []
    with pytest.raises(SourceTruncated, match=r"read stopped after \d+ frames") as info:
        for frame in src:
            frames.append(frame)
    assert 4 <= len(frames) < 12 and info.value.pairs == len(frames)
    for f in frames:
        np.testing.assert_array_equal(f.left, images[2 * f.index])
        np.testing.assert_array_equal(f.right, images[2 * f.index + 1])
    assert src.stats.stopped is not None and "truncated" in str(info.value)
    assert str(cut) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("indexed", [True, False], ids=["indexed", "linear"])
def test_flipped_byte_in_chunk_is_detected_by_crc(tmp_path, indexed):
    log, images = _truth_log(tmp_path, compression=CompressionType.NONE)
    data = bytearray(log.read_bytes())
    if not indexed:
        data = data[:-40]  # no footer: the linear reader must check the CRCs too
    target = images[10]  # left image of pair 5: flip a byte inside its PNG data
    ok, buf = cv2.imencode(".png", target)
    at = bytes(data).index(buf.tobytes()[40:80]) + 10
    data[at] ^= 0x40
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    frames = []
    source = open_stereo_source(bad)
    assert ("linear read" in source.description) != indexed
    with pytest.raises(SourceTruncated, match="CRC|crc") as info:
        for frame in source:
            frames.append(frame)
    assert [f.index for f in frames] == [0, 1, 2, 3, 4] and info.value.pairs == 5
    # without CRC validation the damaged chunk would have been read as if it were fine
    if indexed:
        unchecked = [m for _s, _c, m in make_reader(bad.open("rb")).iter_messages()]
        assert len(unchecked) == 24


def test_damaged_summary_is_caught_by_its_crc_and_read_linearly(tmp_path):
    """A flipped byte inside the summary's Schema record: without the footer's summary CRC the
    indexed read trusts a garbled schema and every message decodes to garbage (all frames
    corrupt); with it the source reads the data section, whose own records are intact."""
    from mcap.reader import FOOTER_SIZE
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    log, images = _truth_log(tmp_path, compression=CompressionType.NONE)
    data = bytearray(log.read_bytes())
    f = log.open("rb")
    f.seek(-(FOOTER_SIZE + 8), 2)
    footer = next(StreamReader(f, skip_magic=True).records)
    assert isinstance(footer, Footer) and footer.summary_crc != 0
    schema = bytes(data).index(b"CompressedImage", footer.summary_start)
    data[schema + 3] ^= 0x20                       # the schema name, in the summary copy only
    bad = tmp_path / "summary_flip.mcap"
    bad.write_bytes(bytes(data))
    src = open_stereo_source(bad)
    assert "linear read" in src.description and "CRC" in src.description
    assert src.warning is not None and str(bad) in src.warning and "\n" not in src.warning
    frames = list(src)
    assert [f.index for f in frames] == list(range(12)) and all(f.error is None for f in frames)
    np.testing.assert_array_equal(frames[7].left, images[14])
    assert open_stereo_source(log).warning is None


def test_crc_error_names_the_damaged_chunk(tmp_path):
    log, images = _truth_log(tmp_path, compression=CompressionType.NONE)
    data = bytearray(log.read_bytes())
    ok, buf = cv2.imencode(".png", images[10])
    at = bytes(data).index(buf.tobytes()[40:80]) + 10
    data[at] ^= 0x40
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(SourceTruncated) as info:
        list(open_stereo_source(bad))
    offset = info.value.offset
    assert offset is not None and offset <= at
    # ~one message per chunk: the reported chunk starts after the data of the last pair read
    assert offset > bytes(data).index(cv2.imencode(".png", images[9])[1].tobytes()[40:80])
    assert f"byte {offset} of" in str(info.value)


@pytest.mark.parametrize("keep, words", [(10, "shorter than an MCAP footer"), (100, "ends inside a record")])
def test_cut_logs_are_described_in_plain_words(tmp_path, keep, words):
    log, _ = _truth_log(tmp_path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[:keep])
    with pytest.raises(InputError) as info:
        list(open_stereo_source(cut))
    text = str(info.value)
    assert words in text and "unpack requires" not in text and "Errno" not in text and "\n" not in text


def test_damage_after_data_end_loses_nothing(tmp_path):
    """A log cut inside its summary section (after DataEnd) still has every message: the
    linear read yields all pairs and reports no error; the time range still works."""
    log, images = _truth_log(tmp_path)
    data = log.read_bytes()
    cut = tmp_path / "cut_summary.mcap"
    cut.write_bytes(data[:-40])
    src = open_stereo_source(cut)
    assert "linear read" in src.description
    assert src.tolerance == open_stereo_source(log).tolerance == PERIOD / 2e9
    frames = list(src)
    assert [f.index for f in frames] == list(range(12)) and src.stats.stopped is None
    np.testing.assert_array_equal(frames[11].right, images[23])
    ranged = open_stereo_source(cut, start=0.15, end=0.45)
    assert len(list(ranged)) == 3 and ranged.stats.dropped == 18


@pytest.mark.parametrize("index_types", [IndexType.ALL, IndexType.CHUNK],
                         ids=["message-index", "chunk-index-only"])
def test_period_from_message_index_or_messages(tmp_path, index_types):
    """The default tolerance comes from the message indexes when there are some, else from
    the messages themselves: both give half the median period (33 ms here)."""
    img = png_fields(random_bgr(seed=2))
    period = 66_000_000
    msgs = [(topic, T0 + i * period + k * 1000, *img)
            for i in range(80) for k, topic in enumerate((LEFT, RIGHT))]
    log = write_json(tmp_path / "j.mcap", msgs, index_types=index_types, chunk_size=4096)
    src = open_stereo_source(log)
    assert src.tolerance == pytest.approx(0.033)
    assert len(list(src)) == 80


@pytest.mark.parametrize("content, message", [
    (b"", "not an MCAP file"),
    (b"hello, this is not an mcap log at all", "not an MCAP file"),
])
def test_not_mcap(tmp_path, content, message):
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    with pytest.raises(InputError, match=message):
        open_stereo_source(path)


def test_missing_log_and_bad_option_mix(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        open_stereo_source(tmp_path / "missing.mcap")
    log = _png_log(tmp_path, [LEFT, RIGHT])
    with pytest.raises(InputError, match="folders only"):
        open_stereo_source(log, fps=30)


def test_empty_log_has_no_image_topics(tmp_path):
    path = tmp_path / "empty.mcap"
    with path.open("wb") as f:
        w = McapWriter(f)
        w.start()
        w.finish()
    with pytest.raises(InputError, match="found 0 image topics"):
        open_stereo_source(path)


# ---------------------------------------------------------------------------------------------
# real data (a verbatim subset of /work/shared/data/opencv_stereo/opencv_stereo_jpeg.mcap)


def test_real_opencv_mcap_subset_matches_the_jpeg_files():
    log = DATA / "opencv_stereo_jpeg_2pairs.mcap"
    with open_stereo_source(log) as src:
        frames = list(src)
    assert (src.left_topic, src.right_topic) == (
        "/stereo/left/image_raw/compressed", "/stereo/right/image_raw/compressed")
    assert len(frames) == 2 and all(f.ok for f in frames)
    folder = list(open_stereo_source(DATA))
    for f, g in zip(frames, folder, strict=True):
        np.testing.assert_array_equal(f.left, g.left)
        np.testing.assert_array_equal(f.right, g.right)
        assert f.left.shape == (480, 640)
    assert frames[0].stamp == 1_700_000_000.0


def test_reads_logs_written_by_cgavs_own_writer(tmp_path):
    """Interop with cgavs.io.mcap_write (synth's writer)."""
    from cgavs.io import mcap_write
    images = [random_bgr(seed=i) for i in range(6)]
    path = tmp_path / "own.mcap"
    with mcap_write.open_image_mcap(path) as w:
        for i in range(3):
            w.write_raw("/cam/left", T0 + i * PERIOD, images[2 * i])
            w.write_compressed("/cam/right", T0 + i * PERIOD + 1000, images[2 * i + 1], fmt="png")
    frames = list(open_stereo_source(path))
    assert len(frames) == 3
    for f in frames:
        np.testing.assert_array_equal(f.left, images[2 * f.index])
        np.testing.assert_array_equal(f.right, images[2 * f.index + 1])


def test_random_damage_never_escapes_as_a_traceback(tmp_path):
    """Flipped bytes or cuts anywhere: the source opens and reads, or raises InputError
    (SourceTruncated is one); frames it yields before that are the true images or errors."""
    log, images = _truth_log(tmp_path, n=6, compression=CompressionType.NONE)
    data = log.read_bytes()
    rng = np.random.default_rng(5)
    truth = {img.tobytes() for img in images}
    bad = tmp_path / "bad.mcap"
    outcomes = {"read": 0, "error": 0}
    for trial in range(60):
        damaged = bytearray(data)
        if trial % 3 == 0:
            damaged = damaged[: int(rng.integers(8, len(data)))]
        else:
            for at in rng.integers(0, len(data), size=1 + trial % 4):
                damaged[at] ^= int(rng.integers(1, 256))
        bad.write_bytes(bytes(damaged))
        try:
            for f in open_stereo_source(bad):
                for image in (f.left, f.right):  # never silently wrong pixels
                    assert image is None or image.tobytes() in truth
            outcomes["read"] += 1
        except InputError:
            outcomes["error"] += 1
    assert outcomes["read"] > 0 and outcomes["error"] > 0
