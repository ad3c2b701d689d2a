"""Stereo frames from an MCAP log, streamed in constant memory.

Reading. A log with a summary section and chunk index is read chunk by chunk in log-time
order (:mod:`cgavs.io.mcap_index`, a compact version of mcap's ``SeekingReader`` whose
memory does not grow with the number of chunks); a log without one, or whose end is missing
or damaged (truncated recording: mcap's indexed reader then fails before the first message),
is read linearly from the start with mcap's ``StreamReader``, in file order. Chunk CRCs are
validated in both modes, so a flipped byte inside a chunk is detected instead of decoding
wrong pixels. When reading fails part-way (truncation, CRC mismatch, garbage), the frames
paired from what was read are yielded and then
:class:`~cgavs.io.source_types.SourceTruncated` is raised, saying how many frames and how
far (stamp, byte offset) it got; ``stats.stopped`` says the
same. Only two queues of not-yet-paired raw messages are held (see
:mod:`cgavs.io.stamp_pairing`) and each image is decoded once it is paired, so memory does
not grow with the log.

Messages. ``sensor_msgs/msg/Image`` and ``sensor_msgs/msg/CompressedImage`` in CDR (decoded by
``mcap-ros2-support``), ``foxglove.RawImage`` and ``foxglove.CompressedImage`` in protobuf
(``mcap-protobuf-support``) or JSON (Foxglove's JSON schemas, ``data`` in base64). The pixel
conversions are in :mod:`cgavs.io.image_messages`.

Topics. ``left_topic``/``right_topic``; when not given and the log has exactly two image
topics, they are assigned by the words ``left``/``right`` in their names, or else in sorted
order (first = left, said in :attr:`description`); any other number is an error listing
the image topics.

Times. ``pair_by`` chooses the time of a message: ``'log'`` (the default) its MCAP log time
(receive time at the recorder), ``'header'`` its own capture stamp (``header.stamp`` of ROS 2
images, ``timestamp`` of Foxglove ones; see "Pairing by header stamp" below). ``stamp`` is the
left message's time in Unix seconds (``right_stamp`` the right one's). ``start``/``end`` are
seconds of that time: relative to the log start (log time: the summary's first message time,
or the first message read; header stamp: the earliest header stamp among the first
34 messages of the two topics) or, when ``>= 1e9``, absolute
Unix seconds; the range is ``[start, end)``. ``tolerance`` (seconds) defaults to half the
median frame period, the median of the intervals between the first 64 messages of each
image topic (infinite when a topic has a single message).

Pairing by header stamp. Every message of the two topics is decoded (CDR, protobuf or JSON:
the well-kept decoders, which read the whole message) when it is read, to get its stamp; the
decoded message, not the raw record, waits for its partner, and its pixels are converted once
it is paired, so no message is decoded twice. The stamps of a topic are put back in order
within :data:`HEADER_REORDER_WINDOW` messages of that topic
(:func:`cgavs.io.stamp_pairing.reorder_sides`); a message more out of order than that is not
paired (counted unpaired, one warning line). A message whose stamp is zero or missing (a driver
that does not set it), or that cannot be decoded, has no time: not paired, counted, one
warning line per topic suggesting ``--pair-by log``; when the first messages of a topic have
no stamp at all, opening the log is an :class:`~cgavs.errors.InputError`. The range
``start``/``end`` is on header stamps, so the index cannot skip to it: every message before
``start`` is read and decoded. The period is the median interval of the first 17 stamps of
each topic (``_HEADER_PERIOD_SAMPLES``; 65 log times otherwise, which the index gives without
decoding).

Ambiguous pairing. When the right messages of those first 64 are a median of more than a
quarter of the frame period from their nearest left message
(:func:`cgavs.io.stamp_pairing.ambiguous_offset`), :attr:`McapStereoSource.warnings` has a line
saying so (the cameras are not synchronised, or the topics are not one stereo pair): a pair
then joins images up to half a frame apart and jitter can swap partners. An explicit
``tolerance`` of at most that quarter period (which forms no such pair) silences it. Every pass
counts its pairs more than a quarter period apart in ``stats.ambiguous_pairs``.
"""

from __future__ import annotations

import dataclasses
import heapq
import json
import math
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.exceptions import RecordLengthLimitExceeded
from mcap.records import Channel, DataEnd, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from cgavs.errors import InputError
from cgavs.io.image_messages import (
    IMAGE_SCHEMAS,
    ImageMessage,
    UnsupportedImage,
    check_supported,
    header_stamp_ns,
    image_message,
    message_to_array,
    stamp_field,
)
from cgavs.io.mcap_index import (
    McapIndex,
    chunk_table,
    iter_indexed,
    read_index,
    sample_times,
)
from cgavs.io.source_types import MAX_TIME_S, SourceTruncated, StereoFrame, StereoSource, combine_errors
from cgavs.io.stamp_pairing import (
    AMBIGUOUS_FRACTION,
    LEFT,
    RIGHT,
    Paired,
    ambiguous_offset,
    median_period,
    pair_stream,
    reorder_sides,
)
from cgavs.text import counted, exception_text

MCAP_MAGIC = b"\x89MCAP0\r\n"
ABSOLUTE_TIME = 1e9  # start/end at or above this are Unix seconds
_PERIOD_SAMPLES = 64
#: pairing by header stamp: intervals per topic sampled for the period (each sampled stamp costs
#: a decoded message, ~2 ms for a raw 640x480 image, where log times come from the index)
_HEADER_PERIOD_SAMPLES = 16
#: linear reads: messages of the two topics held to put them back in log-time order (each is
#: an undecoded message, ~1 MB for a 640x480 raw image)
REORDER_WINDOW = 8
#: pairing by header stamp: decoded messages held per topic to put its stamps back in order
HEADER_REORDER_WINDOW = 8
#: what ``pair_by`` may be: the MCAP log time or the messages' own capture stamps
PAIR_BY = ("log", "header")
_SCAN_MESSAGES = 256  # messages read to discover topics when a log has no summary


def describe_damage(exc: BaseException) -> str:
    """A reader's exception as a short reason: the low-level errors a damaged or cut file
    raises (``struct.error`` from a record cut short, mcap's ``RecordLengthLimitExceeded`` for a
    record longer than the rest of the file, ``OSError`` from a seek before the start of a file
    shorter than a footer, ``EOFError``) in plain words, anything else as ``Type: message``."""
    if isinstance(exc, struct.error | EOFError | RecordLengthLimitExceeded):
        return "the file ends inside a record"
    if isinstance(exc, OSError) and getattr(exc, "errno", None) == 22:
        return "the file is shorter than an MCAP footer"
    return exception_text(exc)


def _round_down(value: float, digits: int = 3) -> float:
    """``value > 0`` rounded down to ``digits`` significant digits (a bound printed for the
    user to type back must not be above the true one)."""
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(value)))
    return math.floor(value * scale) / scale


@dataclass(frozen=True)
class ImageTopic:
    """An image topic of a log: name, schema, message encoding, count (``None`` if unknown)."""

    topic: str
    schema: str
    encoding: str
    count: int | None


Record = tuple[Schema | None, Channel, Message]


@dataclass(frozen=True)
class StampedImage:
    """A message read by header stamp: its topic, its log time and its decoded image fields
    (pixels not converted yet)."""

    topic: str
    log_time: int
    image: ImageMessage


def _summary_gap(index: McapIndex) -> str | None:
    """Why the summary cannot give the channels (``None``: it can): it lists none, or not the
    schema of one of them."""
    if not index.channels:
        return NO_SUMMARY_CHANNELS
    if any(c.schema_id != 0 and c.schema_id not in index.schemas for c in index.channels.values()):
        return NO_SUMMARY_SCHEMAS
    return None


#: :attr:`_Log.index_problem` of a valid log whose summary leaves out the channel or schema
#: records (read linearly, no warning: the records are in the data section)
NO_SUMMARY_CHANNELS = "the summary lists no channels"
NO_SUMMARY_SCHEMAS = "the summary lacks a channel's schema"


class _Log:
    """An MCAP file opened for reading: index (if usable), channels, message iteration."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise InputError(self.path, "no such file")
        if not self.path.is_file():
            raise InputError(self.path, "not a file")
        with self.path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise InputError(self.path, "not an MCAP file (bad magic bytes)")
        self.size = self.path.stat().st_size
        self.index: McapIndex | None = None
        self.index_problem: str | None = None
        try:
            with self.path.open("rb") as f:
                self.index = read_index(f, self.size)
        except Exception as exc:  # noqa: BLE001 - any damage to the summary: read linearly
            self.index_problem = describe_damage(exc)
        if self.index is None and self.index_problem is None:
            self.index_problem = "no summary section"
        self.indexed = self.index is not None and self.index.chunk_count > 0
        if self.index is not None and not self.indexed:
            self.index_problem = "no chunk index"
        #: the summary lists every channel and its schema (writers may leave them out:
        #: ``repeat_channels``/``repeat_schemas`` false, rosbag2's ``noRepeatedChannels``); if
        #: not, the channels are taken from the data section and the log is read linearly
        self.summary_channels = self.index is not None and _summary_gap(self.index) is None
        if self.indexed and not self.summary_channels:
            self.indexed = False
            self.index_problem = _summary_gap(self.index)
        self.offset: int | None = None  # byte offset reached by the last read
        self.data_complete = False  # linear read: the DataEnd record was reached
        self.dropped = 0  # linear read: messages on the topics outside the time range
        self.scan_problem: str | None = None  # linear topic scan: why it stopped early
        self.other_topics: list[tuple[str, str, str]] = []  # see image_topics
        self.image_topic_names: set[str] = set()  # the image topics image_topics found
        #: linear read: image topics first seen after image_topics' scan (a late third camera)
        self.late_image_topics: set[str] = set()
        self._table: tuple[tuple, Any] | None = None  # the last chunk table and its key

    def _chunk_table(self, f: Any, ids: set[int], start_ns: int | None, end_ns: int | None) -> Any:
        """:func:`chunk_table` of the summary, kept for the next call with the same arguments
        (opening a source and reading it ask for the same table up to three times; each asks
        mcap to parse the whole summary, ~15 us per chunk)."""
        key = (frozenset(ids), start_ns, end_ns)
        if self._table is None or self._table[0] != key:
            table = chunk_table(f, self.index, self.size, ids, start_ns, end_ns)
            table.setflags(write=False)  # shared by the callers
            self._table = (key, table)
        return self._table[1]

    def start_ns(self) -> int | None:
        """Log time of the first message according to the summary, if there is one."""
        index = self.index
        if index is None:
            return None
        if index.statistics is not None and index.statistics.message_count:
            return index.statistics.message_start_time
        return index.first_time

    def image_topics(self, wanted: tuple[str | None, str | None] = (None, None)
                     ) -> list[tuple[ImageTopic, Channel, Schema | None]]:
        """The topics whose channels have one of the supported image schemas, by name (a topic
        on several channels, as after merging recordings, is one topic: its counts are added;
        a channel the summary counts no message on is left out).

        From the summary when it lists the channels; otherwise from the messages read from
        the start (:meth:`_scan_channels`): until both ``wanted`` topics have appeared, or two
        image topics and :data:`_SCAN_MESSAGES` messages after them (a camera that starts
        later than that is not seen: name it), or the data ends or breaks."""
        counts: dict[int, int] | None = None
        if self.summary_channels:
            channels, schemas = self.index.channels, self.index.schemas
            if self.index.statistics is not None:  # (an empty table: counts not written)
                counts = dict(self.index.statistics.channel_message_counts) or None
        else:
            channels, schemas = self._scan_channels(wanted)
        by_topic: dict[str, tuple[ImageTopic, Channel, Schema | None]] = {}
        others: set[tuple[str, str, str]] = set()
        for channel in channels.values():
            schema = schemas.get(channel.schema_id)
            if schema is None or schema.name not in IMAGE_SCHEMAS:
                others.add((channel.topic, schema.name if schema else "no schema",
                            schema.encoding if schema else ""))
                continue
            count = None if counts is None else counts.get(channel.id, 0)
            if count == 0:
                continue  # declared, never published (ros2 bag record -a of a silent camera)
            got = by_topic.get(channel.topic)
            if got is not None:  # another channel of the same topic
                old = got[0].count
                count = None if old is None or count is None else old + count
                by_topic[channel.topic] = (dataclasses.replace(got[0], count=count), *got[1:])
                continue
            by_topic[channel.topic] = (
                ImageTopic(channel.topic, schema.name, channel.message_encoding, count), channel, schema)
        #: the other channels' ``(topic, schema name, schema encoding)``, for error messages
        self.other_topics = sorted(o for o in others if o[0] not in by_topic)
        self.image_topic_names = set(by_topic)
        return [by_topic[t] for t in sorted(by_topic)]

    def _scan_channels(self, wanted: tuple[str | None, str | None]
                       ) -> tuple[dict[int, Channel], dict[int, Schema]]:
        """Channels and schemas of the messages read from the start (see :meth:`image_topics`);
        a damaged log: those found before the damage (``scan_problem`` says why it stopped)."""
        channels: dict[int, Channel] = {}
        schemas: dict[int, Schema] = {}
        named = {t for t in wanted if t is not None}
        images: set[str] = set()
        after = None  # the message count when the second image topic appeared
        try:
            for n, (schema, channel, _msg) in enumerate(self.records()):
                if channel.id not in channels:
                    channels[channel.id] = channel
                    if schema is not None:
                        schemas[schema.id] = schema
                        if schema.name in IMAGE_SCHEMAS:
                            images.add(channel.topic)
                if len(named) == 2:
                    if named <= images:
                        break
                    continue
                if len(images) >= 2 and named <= images:
                    after = n if after is None else after
                    if n - after >= _SCAN_MESSAGES:
                        break
        except Exception as exc:  # noqa: BLE001 - a damaged log: use what was found so far
            self.scan_problem = describe_damage(exc)
        return channels, schemas

    def sample_times(
        self, topics: set[str], count: int, start_ns: int | None, end_ns: int | None
    ) -> dict[str, list[int]] | None:
        """Log times of the first ``count`` messages per topic from the message indexes
        (no chunk is decompressed); ``None`` without an index or on any problem."""
        if not self.indexed:
            return None
        index = self.index
        ids = {c.id: c.topic for c in index.channels.values() if c.topic in topics}
        try:
            with self.path.open("rb") as f:
                table = self._chunk_table(f, set(ids), start_ns, end_ns)
                by_id = sample_times(f, table, set(ids), count, start_ns, end_ns)
        except Exception:  # noqa: BLE001 - fall back to reading the messages
            return None
        if by_id is None:
            return None
        out: dict[str, list[int]] = {t: [] for t in topics}
        for cid, values in by_id.items():
            out[ids[cid]].extend(values)
        return out

    def records(
        self,
        topics: set[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[Record]:
        """Messages (with schema and channel) on ``topics`` within ``[start_ns, end_ns)``.

        Indexed logs: in log-time order; others: in file order. Exceptions from damaged data
        propagate (the caller reports them).
        """
        with self.path.open("rb") as f:
            if self.indexed:
                index = self.index
                ids = {c.id for c in index.channels.values() if topics is None or c.topic in topics}
                table = self._chunk_table(f, ids, start_ns, end_ns)
                progress = [0]
                try:
                    for record in iter_indexed(f, index, table, ids, start_ns, end_ns, progress):
                        self.offset = progress[0]
                        yield record
                finally:
                    self.offset = progress[0]  # on damage: the chunk that could not be read
                return
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            stream = StreamReader(f, skip_magic=False, validate_crcs=True,
                                  record_size_limit=self.size)
            self.data_complete = False
            self.dropped = 0
            for record in stream.records:
                self.offset = f.tell()
                if isinstance(record, DataEnd):
                    self.data_complete = True  # later damage is in the summary only
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        raise ValueError(f"message on unknown channel {record.channel_id}")
                    if topics is not None and channel.topic not in topics:
                        if channel.topic not in self.image_topic_names:
                            schema = schemas.get(channel.schema_id)
                            if schema is not None and schema.name in IMAGE_SCHEMAS:
                                self.late_image_topics.add(channel.topic)
                        continue
                    if (start_ns is not None and record.log_time < start_ns) or (
                        end_ns is not None and record.log_time >= end_ns
                    ):
                        self.dropped += 1
                        continue
                    yield schemas.get(channel.schema_id), channel, record


def list_image_topics(path: str | Path) -> list[tuple[str, str, int | None]]:
    """``(topic, schema name, message count or None)`` for each image topic of a log."""
    return [(t.topic, t.schema, t.count) for t, _c, _s in _Log(path).image_topics()]


class _Decoders:
    """Message decoders per channel: CDR (ROS 2), protobuf, JSON."""

    def __init__(self) -> None:
        self._factories = (Ros2DecoderFactory(), ProtobufDecoderFactory())
        self._cache: dict[int, Callable[[bytes], Any]] = {}

    def decoder(self, schema: Schema | None, channel: Channel) -> Callable[[bytes], Any]:
        found = self._cache.get(channel.id)
        if found is not None:
            return found
        if channel.message_encoding == "json":
            found = json.loads
        elif schema is not None and schema.encoding in ("ros2msg", "ros2idl", "protobuf") and not schema.data:
            # decoded anyway it gave 'unsupported image encoding ""' (every field empty)
            raise UnsupportedImage(f"its schema {schema.name} ({schema.encoding}) "
                                   "has an empty definition (the recorder did not find the message "
                                   "type); the messages cannot be decoded")
        else:
            for factory in self._factories:
                found = factory.decoder_for(channel.message_encoding, schema)
                if found is not None:
                    break
        if found is None:
            schema_text = f"{schema.name} ({schema.encoding})" if schema else "no schema"
            raise UnsupportedImage(
                f"cannot decode message encoding "
                f"{channel.message_encoding!r} with {schema_text}"
            )
        self._cache[channel.id] = found
        return found

    def image(self, schema: Schema | None, channel: Channel, message: Message) -> ImageMessage:
        """Decode a message to its image fields (raises on damaged or unsupported data)."""
        name = schema.name if schema is not None else ""
        return image_message(name, self.decoder(schema, channel)(message.data))

    def stamped(self, schema: Schema | None, channel: Channel, message: Message
                ) -> tuple[ImageMessage, int | None]:
        """Decode a message once to its image fields and its header stamp in ns
        (:func:`~cgavs.io.image_messages.header_stamp_ns`; raises as :meth:`image`)."""
        name = schema.name if schema is not None else ""
        decoded = self.decoder(schema, channel)(message.data)
        return image_message(name, decoded), header_stamp_ns(decoded)


def _side_of(topic: str) -> str | None:
    low = topic.lower()
    has_l, has_r = "left" in low, "right" in low
    return "left" if has_l and not has_r else "right" if has_r and not has_l else None


class McapStereoSource(StereoSource):
    """Stereo pairs from two image topics of an MCAP log (see the module docstring)."""

    def __init__(
        self,
        path: str | Path,
        *,
        left_topic: str | None = None,
        right_topic: str | None = None,
        start: float | None = None,
        end: float | None = None,
        tolerance: float | None = None,
        pair_by: str = "log",
    ) -> None:
        self.path = Path(path)
        if pair_by not in PAIR_BY:
            raise InputError(self.path, f"pair_by must be one of {', '.join(PAIR_BY)}, got {pair_by!r}")
        #: ``'log'`` or ``'header'``: the time that pairs, selects and stamps the messages
        self.pair_by = pair_by
        self.log = _Log(self.path)
        self._decoders = _Decoders()
        #: per topic, over the last pass: ``[decoded, failed, first error]``
        self._decoded: dict[str, list] = {}
        #: last pass, linear read: messages earlier than one of their topic already yielded
        self._late = 0
        #: last pass, by header stamp: per topic ``[no stamp, out of order, outside the range]``
        self._stampless: dict[str, list[int]] = {}
        topics = self.log.image_topics((left_topic, right_topic))
        self._auto_topics = left_topic is None or right_topic is None
        self.left_topic, self.right_topic, how = self._choose_topics(topics, left_topic, right_topic)
        self._topic_info = {t.topic: t for t, _c, _s in topics}
        if pair_by == "header":
            self._sample_header_stamps(start, end)
        else:
            self._resolve_range(start, end)
            self._check_encodings_and_period()
        if tolerance is not None:
            if not tolerance >= 0:
                raise InputError(self.path, f"tolerance must be >= 0 s, got {tolerance}")
            self.tolerance = float(tolerance)
        mode = "indexed" if self.log.indexed else f"linear read ({self.log.index_problem})"
        text = (
            f"{self.path}: MCAP, left {self.left_topic}, right {self.right_topic}{how}, "
            f"{'pairing by header stamp, ' if pair_by == 'header' else ''}"
            f"pairing tolerance {self._tolerance_text()}, {mode}"
        )
        super().__init__(text)

    def _tolerance_text(self) -> str:
        if math.isfinite(self.tolerance):
            return f"{self.tolerance * 1e3:.3g} ms"
        return "any (no frame period: fewer than two messages in the range)"

    @property
    def warning(self) -> str | None:
        """One line when the log has a summary section that could not be trusted (damaged,
        e.g. a CRC mismatch) and was read linearly instead; ``None`` otherwise (an indexed
        read, or a log written without a summary)."""
        problem = self.log.index_problem
        if problem is None or problem in ("no summary section", "no chunk index", NO_SUMMARY_CHANNELS,
                                          NO_SUMMARY_SCHEMAS):
            return None
        return f"{self.path}: summary section unusable ({problem}); read the log linearly"

    @property
    def pairing_warning(self) -> str | None:
        """One line when pairing by log time is ambiguous: the sampled right messages are a
        median of more than :data:`~cgavs.io.stamp_pairing.AMBIGUOUS_FRACTION` of the frame
        period from the nearest left message (see the module docstring); ``None`` otherwise,
        and when an explicit tolerance is at most that fraction of the period (no such pair
        is formed)."""
        offset, period = self.pair_offset_ns, self.period_ns
        if offset is None or period is None or self.tolerance * 1e9 <= AMBIGUOUS_FRACTION * period:
            return None
        return (f"{self.path}: right messages are {offset / 1e6:.3g} ms (median) from the nearest "
                f"left message, {offset / period:.2f} of the {period / 1e6:.3g} ms frame period: "
                f"pairing by {self._time_name} is ambiguous and a pair may join images from different "
                "instants (a wrong 3D line marked ok); check the cameras' synchronisation, give "
                "--left-topic/--right-topic if these topics are not one stereo pair, or a "
                f"--tolerance of at most {_round_down(AMBIGUOUS_FRACTION * period / 1e9):g} s to keep "
                "only close pairs")

    @property
    def _time_name(self) -> str:
        return "header stamp" if self.pair_by == "header" else "log time"

    @property
    def warnings(self) -> tuple[str, ...]:
        """:attr:`warning` (summary section), :attr:`pairing_warning` and, after a pass,
        :attr:`decode_warnings`, :attr:`late_warning`, :attr:`stamp_warnings` and
        :attr:`late_topic_warning`; those that apply."""
        return tuple(w for w in (self.warning, self.pairing_warning, *self.decode_warnings,
                                 self.late_warning, *self.stamp_warnings, self.late_topic_warning)
                     if w)

    @property
    def stamp_warnings(self) -> tuple[str, ...]:
        """After a pass by header stamp: one line per topic with messages that were not paired
        for want of a usable stamp (zero or missing; out of order by more than
        :data:`HEADER_REORDER_WINDOW` messages of the topic); empty otherwise."""
        lines = []
        for topic, (zero, late, _outside) in sorted(self._stampless.items()):
            field = stamp_field(self._topic_info[topic].schema)
            if zero:
                lines.append(f"{self.path}: topic {topic}: {counted(zero, 'message')} with a zero or "
                             f"missing {field} not paired (does the driver set it?); pair by log time "
                             "with --pair-by log")
            if late:
                lines.append(f"{self.path}: topic {topic}: {counted(late, 'message')} whose {field} "
                             f"is more than {HEADER_REORDER_WINDOW} messages of the topic out of order "
                             "not paired (--pair-by log pairs by receive time)")
        return tuple(lines)

    @property
    def late_topic_warning(self) -> str | None:
        """After a linear pass with topics chosen automatically: one line when another image
        topic appeared only after the scan that chose them (a log with a summary would have
        been refused with "found 3 image topics")."""
        late = sorted(self.log.late_image_topics)
        if not late or not self._auto_topics:
            return None
        return (f"{self.path}: image topic(s) {', '.join(late)} appear only later in the log; the "
                f"stereo pair was chosen among the topics seen first ({self.left_topic}, "
                f"{self.right_topic}): name the pair with --left-topic/--right-topic if it is not")

    @property
    def late_warning(self) -> str | None:
        """After a linear pass: one line when messages were out of log-time order beyond
        :data:`REORDER_WINDOW` (the pairing may have lost them), else ``None``."""
        if not self._late:
            return None
        return (f"{self.path}: {counted(self._late, 'message')} of the two topics were written more "
                f"than {REORDER_WINDOW} places out of log-time order (linear read): their pairs may "
                "be lost and later frames renumbered")

    # -- opening ---------------------------------------------------------------------------
    def _choose_topics(
        self, topics: list, left: str | None, right: str | None
    ) -> tuple[str, str, str]:
        names = [t.topic for t, _c, _s in topics]
        listing = ", ".join(f"{t.topic} ({t.schema})" for t, _c, _s in topics) or "none"
        for given in (left, right):
            if given is not None and given not in names:
                raise InputError(
                    self.path, f"no image topic {given!r} (image topics: {listing})"
                )
        if left is not None and right is not None:
            if left == right:
                raise InputError(self.path, f"left and right topic are the same: {left}")
            return left, right, ""
        if len(names) < 2 and self.log.scan_problem is not None:
            raise InputError(
                self.path,
                f"truncated or corrupt MCAP: {counted(len(names), 'image topic')} found before the damage "
                f"(index: {self.log.index_problem}; reading stopped: {self.log.scan_problem})",
            )
        if len(names) != 2:
            raise InputError(
                self.path,
                f"found {counted(len(names), 'image topic')}, expected exactly 2; choose with "
                f"--left-topic/--right-topic (image topics: {listing}){self._other_topics_hint(names)}",
            )
        if left is not None or right is not None:
            other = names[1] if (left or right) == names[0] else names[0]
            return (left, other, "") if left is not None else (other, right, "")
        sides = [_side_of(n) for n in names]
        if sides == ["right", "left"]:
            return names[1], names[0], ""
        if sides == ["left", "right"]:
            return names[0], names[1], ""
        return names[0], names[1], " (assigned in sorted order)"

    def _other_topics_hint(self, names: list[str]) -> str:
        """With no image topic at all: the log's other topics (up to 6), and a word on ROS 1
        messages (``ros1msg`` schemas, e.g. ``sensor_msgs/Image``), which are not read."""
        if names or not self.log.other_topics:
            return ""
        others = self.log.other_topics
        text = "; other topics: " + ", ".join(f"{t} ({n})" for t, n, _e in others[:6])
        text += f" and {len(others) - 6} more" if len(others) > 6 else ""
        if any(e == "ros1msg" for _t, _n, e in others):
            text += "; ROS 1 messages (ros1msg) are not read: convert the log to ROS 2 first"
        return text

    def _resolve_range(self, start: float | None, end: float | None) -> None:
        origin = self.log.start_ns()
        if origin is None and any(v is not None and v < ABSOLUTE_TIME for v in (start, end)):
            origin = next((m.log_time for _s, _c, m in self._safe_records(None)), 0)
        self._set_range(start, end, origin)

    def _set_range(self, start: float | None, end: float | None, origin: int | None) -> None:
        """``start_ns``/``end_ns`` from seconds: absolute when ``>= 1e9``, else from ``origin``
        (ns, ``None`` = 0); a value with no uint64 nanosecond count is an ``InputError``."""
        def to_ns(value: float | None) -> int | None:
            if value is None:
                return None
            if not (math.isfinite(value) and abs(value) <= MAX_TIME_S):
                # (1e300 s has no nanosecond count: int(inf) was an OverflowError)
                raise InputError(self.path, f"start/end {value:g} s is outside the MCAP log-time range "
                                            f"(uint64 ns: |value| <= {MAX_TIME_S:.4g} s)")
            base = 0 if value >= ABSOLUTE_TIME else origin
            return int(round(value * 1e9)) + int(base or 0)

        self.start_ns, self.end_ns = to_ns(start), to_ns(end)

    def _in_time_range(self, t: int) -> bool:
        """``t`` (ns) inside ``[start_ns, end_ns)``."""
        return (self.start_ns is None or t >= self.start_ns) and (self.end_ns is None or t < self.end_ns)

    def _sample_stamp(self, record: Record) -> int | None:
        """Open by header stamp: a message's stamp (0 when zero or missing) after checking its
        encoding (unsupported: an ``InputError``); ``None`` when it cannot be decoded."""
        schema, channel, message = record
        try:
            image, stamp = self._decoders.stamped(schema, channel, message)
            check_supported(image)
        except UnsupportedImage as exc:
            raise InputError(self.path, f"topic {channel.topic}: {exc}") from None
        except Exception:  # noqa: BLE001 - a corrupt message: the pass reports it
            return None
        return stamp if stamp is not None and stamp > 0 else 0

    def _sample_header_stamps(self, start: float | None, end: float | None) -> None:
        """Open by header stamp: read the two topics from the log start, decoding each message,
        to check their encodings, find the origin of a relative ``start``/``end`` (the earliest
        stamp among the first ``2 * (_HEADER_PERIOD_SAMPLES + 1)`` messages) and sample the
        stamps of the first ``_HEADER_PERIOD_SAMPLES + 1`` messages of each topic in the range
        for the period.
        A topic whose messages in that head all have a zero or missing stamp is an
        ``InputError`` (the driver does not set it: pair by log time)."""
        need = _HEADER_PERIOD_SAMPLES + 1
        topics = (self.left_topic, self.right_topic)
        head: list[tuple[str, int | None]] = []  # (topic, stamp) until the origin is known
        kept: dict[str, list[int]] = {t: [] for t in topics}

        def keep(topic: str, stamp: int | None) -> None:
            if stamp and self._in_time_range(stamp) and len(kept[topic]) < need:
                kept[topic].append(stamp)

        def settle() -> None:
            self._check_head_stamps(head)
            origin = min((st for _t, st in head if st), default=None)
            self._set_range(start, end, origin)
            for topic, stamp in head:
                keep(topic, stamp)

        settled = False
        for record in self._safe_records(set(topics)):
            stamp = self._sample_stamp(record)
            if settled:
                keep(record[1].topic, stamp)
                if all(len(v) >= need for v in kept.values()):
                    break
                continue
            head.append((record[1].topic, stamp))
            if len(head) >= 2 * need:
                settle()
                settled = True
                if all(len(v) >= need for v in kept.values()):
                    break
        if not settled:
            settle()
        self._set_period(kept)

    def _check_head_stamps(self, head: list[tuple[str, int | None]]) -> None:
        """An ``InputError`` for the first topic of ``head`` whose decodable messages all have a
        zero or missing stamp."""
        for topic in (self.left_topic, self.right_topic):
            stamps = [st for t, st in head if t == topic and st is not None]
            if stamps and not any(stamps):
                field = stamp_field(self._topic_info[topic].schema)
                raise InputError(self.path, f"topic {topic}: {field} is zero or missing in the first "
                                            f"{counted(len(stamps), 'message')} (the driver does not "
                                            "set it?): pair by log time with --pair-by log")

    def _safe_records(
        self, topics: set[str] | None, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[Record]:
        try:
            yield from self.log.records(topics, start_ns, end_ns)
        except Exception:  # noqa: BLE001 - the main pass reports damage properly
            return

    def _check_encodings_and_period(self) -> None:
        """Read the first messages of each topic: check that their encoding is supported
        (so an unsupported one is an error at open time) and estimate the frame period."""
        times: dict[str, list[int]] = {self.left_topic: [], self.right_topic: []}
        tries = dict.fromkeys(times, 0)
        checked: set[str] = set()
        indexed_times = self.log.sample_times(set(times), _PERIOD_SAMPLES + 1, self.start_ns,
                                              self.end_ns)
        if indexed_times is not None:
            times = indexed_times
        for schema, channel, message in self._safe_records(set(times), self.start_ns,
                                                           self.end_ns):
            topic = channel.topic
            tries[topic] += 1
            if indexed_times is None and len(times[topic]) <= _PERIOD_SAMPLES:
                times[topic].append(message.log_time)
            if topic not in checked:
                try:
                    check_supported(self._decoders.image(schema, channel, message))
                    checked.add(topic)
                except UnsupportedImage as exc:
                    raise InputError(self.path, f"topic {topic}: {exc}") from None
                except Exception:  # noqa: BLE001 - a corrupt first message: try the next
                    pass
            enough_times = all(len(v) > _PERIOD_SAMPLES for v in times.values())
            tried = all(t in checked or tries[t] > _PERIOD_SAMPLES for t in times)
            if (indexed_times is not None or enough_times) and tried:
                break
        self._set_period(times)

    def _set_period(self, times: dict[str, list[int]]) -> None:
        """Frame period (the larger of the two topics' median intervals over their first
        ``_PERIOD_SAMPLES + 1`` sorted times), default tolerance and ambiguous offset from the
        sampled times of the two topics."""
        firsts = {t: sorted(v)[: _PERIOD_SAMPLES + 1] for t, v in times.items()}
        periods = [p for p in (median_period(v) for v in firsts.values()) if p is not None]
        self.period_ns = max(periods) if periods else None
        self.tolerance = self.period_ns / 2e9 if self.period_ns is not None else float("inf")
        self._first_times = times
        #: median distance (ns) of the sampled right messages from the nearest left one when
        #: it makes the pairing ambiguous, else ``None`` (see :attr:`pairing_warning`)
        self.pair_offset_ns = ambiguous_offset(firsts[self.left_topic], firsts[self.right_topic],
                                               self.period_ns)

    def _tolerance_ns(self) -> float:
        """:attr:`tolerance` in ns; the default exactly half the period (``tolerance * 1e9``
        can round a hair below it, and a gap of exactly half a period would then not pair)."""
        if self.period_ns is not None and self.tolerance == self.period_ns / 2e9:
            return self.period_ns / 2
        return self.tolerance * 1e9

    @property
    def length_hint(self) -> int | None:
        if self.start_ns is not None or self.end_ns is not None:
            return None
        counts = [self._topic_info[t].count for t in (self.left_topic, self.right_topic)]
        return None if None in counts else min(counts)

    # -- reading ---------------------------------------------------------------------------
    def _decode(self, item: Record | StampedImage) -> tuple[Any, str | None]:
        """The pixels of a paired message (a raw record, or a :class:`StampedImage` decoded
        already by :meth:`_stamped`): ``(array, None)`` or ``(None, 'corrupt')``."""
        if isinstance(item, StampedImage):
            return self._convert(item.topic, lambda: message_to_array(item.image))
        schema, channel, message = item
        return self._convert(channel.topic,
                             lambda: message_to_array(self._decoders.image(schema, channel, message)))

    def _convert(self, topic: str, convert: Callable[[], Any]) -> tuple[Any, str | None]:
        """Run ``convert`` for a message of ``topic``, tallied in :attr:`_decoded`: an
        unsupported encoding is an ``InputError``, any other failure a ``'corrupt'`` image."""
        tally = self._decoded.setdefault(topic, [0, 0, None])
        try:
            image = convert()
        except UnsupportedImage as exc:
            raise InputError(self.path, f"topic {topic}: {exc}") from None
        except (MemoryError, RecursionError):
            raise
        except Exception as exc:  # noqa: BLE001 - image, protobuf and CDR errors alike
            self._tally_failure(tally, exc)
            return None, "corrupt"
        tally[0] += 1
        return image, None

    @staticmethod
    def _tally_failure(tally: list, exc: BaseException) -> None:
        """Count a failed message in a topic's ``[decoded, failed, first error]`` tally."""
        tally[1] += 1
        if tally[2] is None:
            tally[2] = exception_text(exc)  # one line (OpenCV's messages end in a newline)

    def _read_stamped(self, schema: Schema | None, channel: Channel, message: Message
                      ) -> tuple[ImageMessage, int | None] | None:
        """Pairing by header stamp: decode a message once (:meth:`_Decoders.stamped`); a failure
        is tallied in :attr:`_decoded` and gives ``None`` (a success is tallied when the paired
        message's pixels are converted)."""
        try:
            return self._decoders.stamped(schema, channel, message)
        except UnsupportedImage as exc:
            raise InputError(self.path, f"topic {channel.topic}: {exc}") from None
        except (MemoryError, RecursionError):
            raise
        except Exception as exc:  # noqa: BLE001 - protobuf, CDR and JSON errors alike
            self._tally_failure(self._decoded.setdefault(channel.topic, [0, 0, None]), exc)
            return None

    @property
    def decode_warnings(self) -> tuple[str, ...]:
        """One line per topic of which no message of the last pass could be decoded: the log
        (its schema, its encoding), not the images, is then the likely problem."""
        result = ("none was paired (no header stamp)" if self.pair_by == "header"
                  else "every row of it is corrupt")
        return tuple(f"{self.path}: none of the {counted(bad, 'message')} of topic {topic} could be "
                     f"decoded (first error: {first}); {result}"
                     for topic, (good, bad, first) in sorted(self._decoded.items()) if bad and not good)

    def _tagged(self, failure: list[BaseException]) -> Iterator[tuple[int, int, Record]]:
        """``(side, log time, record)`` of the two topics' messages: in log-time order when
        indexed; in file order otherwise, put back in log-time order within a window of
        :data:`REORDER_WINDOW` messages (a recorder may write a topic's messages slightly out
        of order; the pairing assumes each topic in time order: a message written 2 places
        late lost its pair and renumbered every later frame). Ties keep the file order."""
        sides = {self.left_topic: LEFT, self.right_topic: RIGHT}
        window = 0 if self.log.indexed else REORDER_WINDOW
        heap: list[tuple[int, int, Record]] = []
        last = [-1, -1]  # per side, the log time last yielded

        def out(t: int, rec: Record) -> tuple[int, int, Record]:
            side = sides[rec[1].topic]
            if t < last[side]:  # beyond the window: the pairing may lose it (counted, warned)
                self._late += 1
            last[side] = max(last[side], t)
            return side, t, rec

        try:
            for n, record in enumerate(self.log.records(set(sides), self.start_ns, self.end_ns)):
                self._in_range += 1
                heapq.heappush(heap, (record[2].log_time, n, record))
                if len(heap) > window:
                    t, _n, rec = heapq.heappop(heap)
                    yield out(t, rec)
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - damaged log: stop, report below
            if not (self.log.data_complete and not self.log.indexed):
                failure.append(exc)
            # else: every message was read; only the summary after DataEnd is damaged
        while heap:  # the window's last messages (also those read before damage)
            t, _n, rec = heapq.heappop(heap)
            yield out(t, rec)

    def _stamped(self, failure: list[BaseException]) -> Iterator[tuple[int, int, StampedImage]]:
        """``(side, header stamp, decoded message)`` of the two topics' messages in read order,
        each decoded once here; those without a usable stamp (undecodable: tallied in
        :attr:`_decoded`; zero or missing) or outside the range are counted in
        :attr:`_stampless` and left out. Damage stops it as in :meth:`_tagged`."""
        sides = {self.left_topic: LEFT, self.right_topic: RIGHT}
        try:
            for schema, channel, message in self.log.records(set(sides)):
                topic = channel.topic
                counts = self._stampless.setdefault(topic, [0, 0, 0])
                decoded = self._read_stamped(schema, channel, message)
                if decoded is None:
                    self._no_time[sides[topic]] += 1
                    continue
                image, stamp = decoded
                if stamp is None or stamp <= 0:
                    counts[0] += 1
                    self._no_time[sides[topic]] += 1
                elif not self._in_time_range(stamp):
                    counts[2] += 1
                else:
                    yield sides[topic], stamp, StampedImage(topic, message.log_time, image)
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - damaged log: stop, report in __iter__
            if not (self.log.data_complete and not self.log.indexed):
                failure.append(exc)

    def _tagged_by_header(self, failure: list[BaseException]
                          ) -> Iterator[tuple[int, int, StampedImage]]:
        """:meth:`_stamped` with each topic's stamps put back in order within
        :data:`HEADER_REORDER_WINDOW` messages; those beyond are counted and left out."""
        def late(side: int, _time: int, item: StampedImage) -> None:
            self._stampless[item.topic][1] += 1
            self._no_time[side] += 1

        return reorder_sides(self._stamped(failure), HEADER_REORDER_WINDOW, late)

    def __iter__(self) -> Iterator[StereoFrame]:
        c = self._counters
        c.paired = c.unpaired_left = c.unpaired_right = c.dropped = c.decode_errors = 0
        c.ambiguous_pairs = 0
        c.stopped = None
        self._decoded = {}
        self._late = 0
        self._stampless = {}
        self._no_time = [0, 0]  # per side: messages left out of the pairing (no usable stamp)
        failure: list[BaseException] = []
        self._in_range = 0
        tol_ns = self._tolerance_ns()
        far_ns = AMBIGUOUS_FRACTION * self.period_ns if self.period_ns is not None else math.inf
        by_header = self.pair_by == "header"
        ordered = self.log.indexed and not by_header  # header stamps have no global order
        tagged = self._tagged_by_header(failure) if by_header else self._tagged(failure)
        last_stamp: float | None = None
        last_ns: int | None = None
        for event in pair_stream(tagged, tol_ns, ordered=ordered):
            if not isinstance(event, Paired):
                if event.side == LEFT:
                    c.unpaired_left += 1
                else:
                    c.unpaired_right += 1
                continue
            left, left_err = self._decode(event.left)
            right, right_err = self._decode(event.right)
            c.decode_errors += (left_err is not None) + (right_err is not None)
            c.ambiguous_pairs += abs(event.right_time - event.left_time) > far_ns
            last_ns, last_stamp = event.left_time, event.left_time / 1e9
            frame = StereoFrame(
                index=c.paired,
                stamp=last_stamp,
                left=left,
                right=right,
                left_name=f"{self.left_topic}@{event.left_time}",
                right_name=f"{self.right_topic}@{event.right_time}",
                error=combine_errors(left_err, right_err),
                right_stamp=event.right_time / 1e9,
                left_path=str(self.path),
                right_path=str(self.path),
            )
            c.paired += 1
            yield frame
        counts = [self._topic_info[t].count for t in (self.left_topic, self.right_topic)]
        if by_header:
            c.dropped = sum(v[2] for v in self._stampless.values())
            c.unpaired_left += self._no_time[LEFT]
            c.unpaired_right += self._no_time[RIGHT]
        elif not failure and None not in counts:
            c.dropped = sum(counts) - self._in_range
        elif not self.log.indexed:
            c.dropped = self.log.dropped
        if failure:
            exc = failure[0]
            reason = describe_damage(exc)
            where = f", byte {self.log.offset} of {self.log.size} read" if self.log.offset else ""
            at = (f"last stamp {last_ns // 10**9}.{last_ns % 10**9:09d} s" if last_ns is not None
                  else "no frame read")
            c.stopped = f"truncated or corrupt log ({reason}) after {counted(c.paired, 'frame')}"
            raise SourceTruncated(
                str(self.path),
                f"truncated or corrupt MCAP: read stopped after {counted(c.paired, 'frame')} ({at}{where}"
                f"{', linear read' if not ordered else ''}): {reason}",
                pairs=c.paired,
                stamp=last_stamp,
                offset=self.log.offset,
            )
