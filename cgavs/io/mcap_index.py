"""A compact reading of an MCAP summary section and log-time-ordered reading of its chunks.

mcap's ``SeekingReader`` keeps every ``ChunkIndex`` record as a Python object (about 1 kB
each, and a second copy per reader), so its memory grows with the length of the log. Here
the summary section is streamed once for channels, schemas and statistics, and once more
to keep, for the chunks that hold the wanted channels, just three integers each (start time,
end time, file offset) in numpy arrays: 24 bytes per chunk. Messages are then produced in
log-time order by the same merge as mcap's reader (a heap over the messages of the chunks
that overlap in time), decompressing one chunk at a time, with chunk CRCs validated. Records
are read with mcap's own record classes, except inside a chunk (:func:`chunk_records`): there
a Message record (``channel_id u16, sequence u32, log_time u64, publish_time u64, data``, little
endian, MCAP spec) is split by hand, because mcap's ``breakup_chunk`` reads it through a
``BytesIO`` stream field by field (~10 % of a raw image's decoding time); Schema and Channel
records still go to mcap's classes. The chunk CRC (CRC-32, as ``zlib.crc32``) is computed with
zlib-ng's SIMD implementation when the ``zlib-ng`` package is installed (3.6x faster here:
0.14 against 0.51 ms per 1.8 MB chunk of two raw 640x480 images), else with ``zlib``. The
summary section is checked against the footer's ``summary_crc`` (when the writer set one) before
it is trusted: a damaged summary makes the source read the log linearly.
"""

from __future__ import annotations

import heapq
import io
import struct
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.reader import FOOTER_SIZE
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    Footer,
    Message,
    MessageIndex,
    Schema,
    Statistics,
)
from mcap.stream_reader import MAGIC_SIZE, CRCValidationError, StreamReader

try:  # the same CRC-32 as zlib.crc32 (tests/test_io_mcap_chunks.py), SIMD-accelerated
    from zlib_ng.zlib_ng import crc32
except ImportError:  # pragma: no cover - zlib-ng is a dependency; plain zlib still works
    from zlib import crc32

try:
    import zstandard
except ImportError:  # pragma: no cover - a dependency of mcap's reader
    zstandard = None
try:
    import lz4.frame as lz4_frame
except ImportError:  # pragma: no cover - optional, as in mcap
    lz4_frame = None

Record = tuple[Schema | None, Channel, Message]

_RECORD_HEAD = struct.Struct("<BQ")  # opcode, record length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time
_LOCAL = threading.local()  # one zstd decompression context per thread (they are not thread-safe)


@dataclass
class McapIndex:
    """What the summary section says: channels, schemas, statistics, where the summary is."""

    summary_start: int
    channels: dict[int, Channel] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    statistics: Statistics | None = None
    chunk_count: int = 0
    first_time: int | None = None  # earliest chunk start time


def _summary_records(f: BinaryIO, start: int, size: int) -> Iterator[object]:
    f.seek(start, io.SEEK_SET)
    for record in StreamReader(f, skip_magic=True, record_size_limit=size).records:
        if isinstance(record, Footer):
            return
        yield record


def read_index(f: BinaryIO, size: int) -> McapIndex | None:
    """The summary of an MCAP file, or ``None`` when it has none (``summary_start == 0``).

    Raises an mcap/struct error when the end of the file is not a valid footer (a
    truncated file) or the summary is damaged.
    """
    f.seek(-(FOOTER_SIZE + MAGIC_SIZE), io.SEEK_END)
    footer = next(StreamReader(f, skip_magic=True, record_size_limit=size).records)
    if not isinstance(footer, Footer):
        raise McapError(f"expected a footer at the end of the file, found {type(footer).__name__}")
    if footer.summary_start == 0:
        return None
    if not 0 < footer.summary_start < size:
        raise McapError(f"summary offset {footer.summary_start} is outside the file")
    if footer.summary_crc != 0:
        crc = summary_crc(f, footer.summary_start, size)
        if crc != footer.summary_crc:
            raise McapError(f"summary section CRC mismatch (footer {footer.summary_crc:#010x}, "
                            f"bytes {crc:#010x}): the summary is damaged")
    index = McapIndex(footer.summary_start)
    for record in _summary_records(f, footer.summary_start, size):
        if isinstance(record, Schema):
            index.schemas[record.id] = record
        elif isinstance(record, Channel):
            index.channels[record.id] = record
        elif isinstance(record, Statistics):
            index.statistics = record
        elif isinstance(record, ChunkIndex):
            index.chunk_count += 1
            t = record.message_start_time
            index.first_time = t if index.first_time is None else min(index.first_time, t)
    return index


def summary_crc(f: BinaryIO, start: int, size: int, block: int = 1 << 20) -> int:
    """CRC32 of the bytes the footer's ``summary_crc`` covers: from the start of the summary
    section through the footer's ``summary_offset_start`` field, i.e. up to the last 4 + 8
    bytes of the file (the CRC itself and the closing magic), read in ``block``-sized pieces."""
    end = size - MAGIC_SIZE - 4
    f.seek(start, io.SEEK_SET)
    crc, left = 0, end - start
    while left > 0:
        data = f.read(min(block, left))
        if not data:
            raise McapError("the file ended inside its summary section")
        crc = crc32(data, crc)
        left -= len(data)
    return crc


def chunk_table(
    f: BinaryIO,
    index: McapIndex,
    size: int,
    channel_ids: set[int],
    start_ns: int | None,
    end_ns: int | None,
) -> np.ndarray:
    """``(n, 4)`` int64 array ``[start_time, end_time, offset, message_index_offset]`` of the
    chunks that may hold messages of ``channel_ids`` in ``[start_ns, end_ns)``, sorted by
    start time (``message_index_offset`` is -1 when the chunk has no message index). A chunk
    without message indexes is kept (it may hold anything)."""
    table = np.empty((index.chunk_count, 4), dtype=np.int64)
    n = 0
    for record in _summary_records(f, index.summary_start, size):
        if not isinstance(record, ChunkIndex):
            continue
        offsets = record.message_index_offsets
        if offsets and not channel_ids.intersection(offsets):
            continue
        if start_ns is not None and record.message_end_time < start_ns:
            continue
        if end_ns is not None and record.message_start_time >= end_ns:
            continue
        if record.chunk_start_offset + record.chunk_length > size:
            raise McapError(f"chunk at byte {record.chunk_start_offset} runs past the end")
        if n == len(table):
            raise McapError("the summary section changed while it was being read")
        message_index = (
            record.chunk_start_offset + record.chunk_length if record.message_index_length else -1
        )
        table[n] = (record.message_start_time, record.message_end_time,
                    record.chunk_start_offset, message_index)
        n += 1
    table = table[:n]
    return table[np.argsort(table[:, 0], kind="stable")]


def iter_indexed(
    f: BinaryIO,
    index: McapIndex,
    table: np.ndarray,
    channel_ids: set[int],
    start_ns: int | None,
    end_ns: int | None,
    progress: list[int] | None = None,
) -> Iterator[Record]:
    """Messages of ``channel_ids`` within ``[start_ns, end_ns)`` in log-time order (ties in
    file order). ``progress[0]`` is set to the offset of the chunk being read."""
    heap: list[tuple[int, int, int, Message]] = []
    for k in range(len(table)):
        chunk_start, offset = int(table[k, 0]), int(table[k, 2])
        while heap and heap[0][0] < chunk_start:  # nothing later can come before these
            yield _record(index, heapq.heappop(heap)[3])
        if progress is not None:
            progress[0] = offset
        f.seek(offset + 1 + 8, io.SEEK_SET)  # opcode and record length
        chunk = Chunk.read(ReadDataStream(f))
        for i, record in enumerate(chunk_records(chunk, channel_ids)):
            if not isinstance(record, Message):
                continue
            if start_ns is not None and record.log_time < start_ns:
                continue
            if end_ns is not None and record.log_time >= end_ns:
                continue
            heapq.heappush(heap, (record.log_time, k, i, record))
    while heap:
        yield _record(index, heapq.heappop(heap)[3])


def chunk_data(chunk: Chunk) -> bytes:
    """The decompressed records of ``chunk`` (``zstd``, ``lz4`` or none), CRC-checked against
    its ``uncompressed_crc`` unless that is 0 (no CRC written): raises mcap's
    ``CRCValidationError`` on a mismatch, as its ``breakup_chunk(validate_crc=True)`` does, and
    ``UnsupportedCompressionError`` for another compression or a missing decompressor."""
    if chunk.compression == "zstd":
        if zstandard is None:
            raise UnsupportedCompressionError("zstandard")
        context = getattr(_LOCAL, "zstd", None)
        if context is None:
            context = _LOCAL.zstd = zstandard.ZstdDecompressor()
        data = context.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        if lz4_frame is None:
            raise UnsupportedCompressionError("lz4")
        data = lz4_frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise UnsupportedCompressionError(chunk.compression)
    if chunk.uncompressed_crc != 0:
        actual = crc32(data)
        if actual != chunk.uncompressed_crc:
            raise CRCValidationError(expected=chunk.uncompressed_crc, actual=actual, record=chunk)
    return data


def chunk_records(chunk: Chunk, channel_ids: set[int] | None = None) -> list[Schema | Channel | Message]:
    """The Schema, Channel and Message records of ``chunk`` in file order (Messages only of
    ``channel_ids`` when given; other record types skipped), like mcap's ``breakup_chunk``.

    Each record is ``opcode u8, length u64, content``; a Message's content is its 22-byte head
    and then its data (:data:`_MESSAGE_HEAD`). A record that runs past the end of the chunk raises
    ``McapError`` (possible only in a chunk written without a CRC)."""
    data = chunk_data(chunk)
    view = memoryview(data)
    end = len(data)
    out: list[Schema | Channel | Message] = []
    pos = 0
    head = _RECORD_HEAD.size
    while pos < end:
        if pos + head > end:
            raise McapError(f"a record head runs past the end of the chunk ({end - pos} bytes left)")
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        start, pos = pos + head, pos + head + length
        if pos > end:
            raise McapError(f"a record of {length} bytes runs past the end of the chunk")
        if opcode == Opcode.MESSAGE:
            if length < _MESSAGE_HEAD.size:
                raise McapError(f"a message record of {length} bytes is shorter than its head")
            channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, start)
            if channel_ids is None or channel_id in channel_ids:
                out.append(Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                                   publish_time=publish_time,
                                   data=bytes(view[start + _MESSAGE_HEAD.size:pos])))
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            stream = ReadDataStream(io.BytesIO(view[start:pos]))
            out.append(Schema.read(stream) if opcode == Opcode.SCHEMA else Channel.read(stream))
    return out


def sample_times(
    f: BinaryIO,
    table: np.ndarray,
    channel_ids: set[int],
    count: int,
    start_ns: int | None,
    end_ns: int | None,
) -> dict[int, list[int]] | None:
    """Log times of (at least) the first ``count`` messages of each channel, from the message
    index records that follow each chunk, without decompressing any chunk; ``None`` when a
    chunk has no message index."""
    times: dict[int, list[int]] = {c: [] for c in channel_ids}
    lo = -(2**63) if start_ns is None else start_ns
    hi = 2**63 - 1 if end_ns is None else end_ns
    for k in range(len(table)):
        position = int(table[k, 3])
        if position < 0:
            return None
        f.seek(position, io.SEEK_SET)
        stream = ReadDataStream(f)
        while True:
            opcode = f.read(1)
            if opcode != bytes([Opcode.MESSAGE_INDEX]):
                break
            stream.read8()  # record length
            record = MessageIndex.read(stream)
            if record.channel_id in times:
                times[record.channel_id].extend(t for t, _ in record.records if lo <= t < hi)
        if all(len(v) > count for v in times.values()):
            break
    return times


def _record(index: McapIndex, message: Message) -> Record:
    channel = index.channels[message.channel_id]
    return index.schemas.get(channel.schema_id), channel, message
