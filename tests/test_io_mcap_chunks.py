"""Chunk decoding of :mod:`cgavs.io.mcap_index` against mcap's own ``breakup_chunk`` (oracle).

``chunk_records`` splits Message records by hand and computes the CRC with zlib-ng: the
records, their fields and bytes, and the errors on damage must be those of mcap's reader.
"""

from __future__ import annotations

import dataclasses
import io
import os
import struct
import zlib

import pytest
from mcap.exceptions import McapError, UnsupportedCompressionError
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from cgavs.io.mcap_index import chunk_records, crc32


def _log(compression: CompressionType, sizes: list[int]) -> bytes:
    """An MCAP log with two channels; one message per size, random payloads, small chunks."""
    buf = io.BytesIO()
    w = Writer(buf, compression=compression, chunk_size=3000)
    w.start()
    sid = w.register_schema("s", "jsonschema", b"{}")
    chans = [w.register_channel(f"/t{k}", "json", sid) for k in range(2)]
    for i, n in enumerate(sizes):
        w.add_message(chans[i % 2], log_time=1000 + i, publish_time=2000 + 3 * i,
                      data=os.urandom(n), sequence=i)
    w.finish()
    return buf.getvalue()


def _chunks(log: bytes) -> list[Chunk]:
    records = StreamReader(io.BytesIO(log), skip_magic=False, emit_chunks=True).records
    return [r for r in records if isinstance(r, Chunk)]


def _fields(record: object) -> tuple:
    return (type(record).__name__, *(bytes(v) if isinstance(v, bytes | memoryview) else v
                                     for v in dataclasses.astuple(record)))


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
def test_chunk_records_equal_mcaps_breakup_chunk(compression: CompressionType) -> None:
    sizes = [0, 1, 21, 22, 100, 2500, 7000, 5, 900, 0, 64]
    chunks = _chunks(_log(compression, sizes))
    assert len(chunks) >= 2
    kinds = set()
    for chunk in chunks:
        ours = [_fields(r) for r in chunk_records(chunk)]
        theirs = [_fields(r) for r in breakup_chunk(chunk, validate_crc=True)
                  if isinstance(r, Message | Schema | Channel)]
        assert ours == theirs
        kinds.update(f[0] for f in ours)
    assert kinds == {"Message", "Schema", "Channel"}


def test_chunk_records_filters_messages_by_channel() -> None:
    chunk = _chunks(_log(CompressionType.ZSTD, [10] * 8))[0]
    every = chunk_records(chunk)
    ids = {r.channel_id for r in every if isinstance(r, Message)}
    keep = min(ids)
    some = chunk_records(chunk, {keep})
    expected = [r for r in every if not isinstance(r, Message) or r.channel_id == keep]
    assert [_fields(r) for r in some] == [_fields(r) for r in expected]


def test_crc32_is_zlibs() -> None:
    for n in (0, 1, 7, 4096, 1 << 20):
        data = os.urandom(n)
        assert crc32(data) == zlib.crc32(data)
        assert crc32(data[n // 2:], crc32(data[: n // 2])) == zlib.crc32(data)


def test_flipped_byte_fails_the_crc_like_mcap() -> None:
    chunk = _chunks(_log(CompressionType.NONE, [500, 500]))[0]
    data = bytearray(chunk.data)
    data[len(data) // 2] ^= 0x01
    bad = dataclasses.replace(chunk, data=bytes(data))
    with pytest.raises(CRCValidationError) as ours:
        chunk_records(bad)
    with pytest.raises(CRCValidationError) as theirs:
        breakup_chunk(bad, validate_crc=True)
    assert str(ours.value) == str(theirs.value)


def test_record_past_the_end_of_an_unchecked_chunk_is_an_error() -> None:
    chunk = _chunks(_log(CompressionType.NONE, [500]))[0]
    cut = dataclasses.replace(chunk, data=chunk.data[:-10], uncompressed_crc=0,
                              uncompressed_size=len(chunk.data) - 10)
    with pytest.raises(McapError, match="past the end of the chunk"):
        chunk_records(cut)
    short = struct.pack("<BQ", 0x05, 10) + b"\0" * 10  # a message record shorter than its head
    with pytest.raises(McapError, match="shorter than its head"):
        chunk_records(dataclasses.replace(chunk, data=short, uncompressed_crc=0))


def test_unknown_compression_is_named() -> None:
    chunk = _chunks(_log(CompressionType.NONE, [10]))[0]
    with pytest.raises(UnsupportedCompressionError, match="brotli"):
        chunk_records(dataclasses.replace(chunk, compression="brotli"))


def test_chunks_decoded_in_several_threads_at_once() -> None:
    """zstd decompression contexts are not thread-safe: each thread gets its own."""
    from concurrent.futures import ThreadPoolExecutor

    chunks = _chunks(_log(CompressionType.ZSTD, [2000] * 40))
    expected = [[_fields(r) for r in chunk_records(c)] for c in chunks]
    with ThreadPoolExecutor(4) as pool:
        for _ in range(5):
            got = list(pool.map(lambda c: [_fields(r) for r in chunk_records(c)], chunks * 4))
            assert got == expected * 4
