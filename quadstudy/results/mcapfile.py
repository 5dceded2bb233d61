"""An MCAP file written in one pass from whole per-channel message lists (the bulk twin of
``mcap.writer.Writer``, which costs ~50 us of Python per ``add_message``).

The file has the layout ``mcap.writer.Writer(compression=ZSTD, enable_data_crcs=True).finish()``
gives: Header; zstd chunks of at most ``CHUNK_SIZE`` uncompressed bytes (the schema and channel
records inside the first one), each followed by one MessageIndex per channel; Metadata records;
DataEnd with the data-section CRC; a summary of schemas, channels, Statistics, ChunkIndexes, an
(empty) attachment-index group and MetadataIndexes, its SummaryOffsets and the Footer with the
summary CRC. Channels with the same schema (name, encoding and data) share one Schema record, as
``Writer.register_schema`` lets them.

Per message the work is a few numpy operations over all messages at once (their headers are one
structured array); the schema and channel records, the same in every file with the same channels,
are encoded once per process (``_layout``). Structural records go through ``mcap.records``.
"""

from __future__ import annotations

import functools
import struct
import threading
import zlib
from dataclasses import dataclass

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
CHUNK_SIZE = 1024 * 1024  # the mcap Writer's default
#: zstd level of the chunks: on case logs level 1 compresses as well as the default 3 (15.0 vs 15.2 kB
#: for a 26-sample log) in 70% of the time.
ZSTD_LEVEL = 1
_COMPRESSORS = threading.local()  # a ZstdCompressor is not thread-safe (Dask workers run threads)
#: A Message record's header: opcode, record length, channel id, sequence, log and publish time (packed).
_MESSAGE_HEADER = np.dtype(
    [
        ("opcode", "u1"),
        ("length", "<u8"),
        ("channel", "<u2"),
        ("sequence", "<u4"),
        ("log", "<u8"),
        ("publish", "<u8"),
    ]
)


@dataclass(frozen=True)
class ChannelMessages:
    """One channel and all its messages. log_time_ns: (M,) int ns (also the publish time);
    sequence: (M,) ints; payloads: M encoded messages."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    log_time_ns: list[int]
    sequence: list[int]
    payloads: list[bytes]

    def definition(self) -> tuple[str, str, str, bytes, str]:
        """What the channel's Schema and Channel records hold (topic, schema name, schema encoding,
        schema data, message encoding)."""
        return self.topic, self.schema_name, self.schema_encoding, self.schema_data, self.message_encoding


@dataclass(frozen=True)
class _Layout:
    """The Schema and Channel records of a list of channels (channel i has id i + 1), as bytes."""

    records: bytes  # the schema records, then the channel records
    schema_bytes: int  # where the channel records start in ``records``
    schema_count: int


@functools.lru_cache(maxsize=32)
def _layout(definitions: tuple[tuple[str, str, str, bytes, str], ...]) -> _Layout:
    schema_ids: dict[tuple[str, str, bytes], int] = {}
    schemas, builder = RecordBuilder(), RecordBuilder()
    for _, name, encoding, data, _ in definitions:
        if (name, encoding, data) not in schema_ids:
            schema_ids[name, encoding, data] = len(schema_ids) + 1
            Schema(len(schema_ids), data, encoding, name).write(schemas)
    for i, (topic, name, encoding, data, message_encoding) in enumerate(definitions):
        Channel(i + 1, topic, message_encoding, {}, schema_ids[name, encoding, data]).write(builder)
    schema_records = schemas.end()
    return _Layout(schema_records + builder.end(), len(schema_records), len(schema_ids))


def mcap_bytes(
    channels: list[ChannelMessages],
    metadata: dict[str, dict[str, str]],
    library: str,
    chunk_size: int = CHUNK_SIZE,
) -> bytes:
    """The whole MCAP file: messages of every channel merged in log-time order (ties in channel
    order, then message order), ``metadata`` records in their order."""
    for channel in channels:
        if not len(channel.log_time_ns) == len(channel.sequence) == len(channel.payloads):
            raise ValueError(f"{channel.topic}: log times, sequence numbers and payloads differ in length")
    layout = _layout(tuple(channel.definition() for channel in channels))
    ids, times, sequences, payloads = _merged(channels)
    out = _Output()
    out.write(MAGIC)
    out.record(Header(profile="", library=library))
    chunk_indexes = [out.chunk(part) for part in _chunks(ids, times, sequences, payloads, layout, chunk_size)]
    metadata_indexes = []
    for name, record in metadata.items():
        offset = out.tell()
        out.write(_metadata_record(name, record))
        metadata_indexes.append(MetadataIndex(offset, out.tell() - offset, name))
    out.record(DataEnd(out.data_crc))
    counts = np.bincount(ids, minlength=len(channels) + 1)
    statistics = Statistics(
        attachment_count=0,
        channel_count=len(channels),
        channel_message_counts={i: int(n) for i, n in enumerate(counts.tolist()) if n},
        chunk_count=len(chunk_indexes),
        message_count=len(payloads),
        message_end_time=int(times.max()) if len(times) else 0,
        message_start_time=int(times.min()) if len(times) else 0,
        metadata_count=len(metadata_indexes),
        schema_count=layout.schema_count,
    )
    groups = [
        (Opcode.STATISTICS, [statistics]),
        (Opcode.CHUNK_INDEX, chunk_indexes),
        (Opcode.ATTACHMENT_INDEX, []),
        (Opcode.METADATA_INDEX, metadata_indexes),
    ]
    out.summary(layout, groups)
    return out.getvalue()


def _merged(channels: list[ChannelMessages]) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[bytes]]:
    """Channel ids, log times, sequence numbers (int64 arrays) and payloads of every message in file
    order (a stable sort by log time, then channel id)."""
    counts = [len(c.payloads) for c in channels]
    ids = np.repeat(np.arange(1, len(channels) + 1, dtype=np.int64), counts)
    times = np.concatenate([np.asarray(c.log_time_ns, dtype=np.int64) for c in channels] or [[]])
    sequences = np.concatenate([np.asarray(c.sequence, dtype=np.int64) for c in channels] or [[]])
    order = np.lexsort((ids, times))
    payloads = [p for c in channels for p in c.payloads]
    return ids[order], times[order], sequences[order], [payloads[i] for i in order.tolist()]


@dataclass
class _ChunkPart:
    preamble: bytes  # schema and channel records at its start (the first chunk only)
    messages: bytes  # the Message records
    start: int
    end: int
    indexes: list[tuple[int, np.ndarray]]  # (channel id, (n, 2) log times and offsets in the chunk)


def _chunks(ids, times, sequences, payloads, layout: _Layout, chunk_size: int):
    """Split the messages into chunks of about ``chunk_size`` uncompressed bytes."""
    sizes = np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads)) + _MESSAGE_HEADER.itemsize
    headers = _message_headers(ids, times, sequences, sizes)
    first, preamble = 0, layout.records
    while first < len(payloads):
        ends = len(preamble) + np.cumsum(sizes[first:])
        last = first + max(1, int(np.searchsorted(ends, chunk_size, side="right")))
        parts: list[bytes] = [b""] * (2 * (last - first))
        parts[0::2], parts[1::2] = headers[first:last], payloads[first:last]
        offsets = ends[: last - first] - sizes[first:last]
        yield _ChunkPart(
            preamble,
            b"".join(parts),
            int(times[first:last].min()),
            int(times[first:last].max()),
            _message_indexes(ids[first:last], times[first:last], offsets),
        )
        first, preamble = last, b""


def _message_headers(ids, times, sequences, sizes) -> list[bytes]:
    """The header bytes of each Message record (its data follows)."""
    headers = np.empty(len(ids), dtype=_MESSAGE_HEADER)
    headers["opcode"] = Opcode.MESSAGE
    headers["length"] = sizes - 1 - 8  # the record length excludes opcode and length
    headers["channel"], headers["sequence"] = ids, sequences
    headers["log"] = headers["publish"] = times
    blob, size = headers.tobytes(), _MESSAGE_HEADER.itemsize
    return [blob[i : i + size] for i in range(0, len(blob), size)]


def _message_indexes(ids: np.ndarray, times: np.ndarray, offsets: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """Per channel in the chunk, in id order: its messages' (log time, offset) pairs."""
    entries = np.column_stack((times, offsets)).astype("<u8")
    return [(int(channel), entries[ids == channel]) for channel in np.unique(ids).tolist()]


class _Output:
    """The file being built, with the running data-section CRC."""

    def __init__(self) -> None:
        self._parts: list[bytes] = []
        self._size = 0
        self.data_crc = 0

    def tell(self) -> int:
        return self._size

    def write(self, data: bytes, crc: bool = True) -> None:
        self._parts.append(data)
        self._size += len(data)
        if crc:
            self.data_crc = zlib.crc32(data, self.data_crc)

    def record(self, record) -> int:
        """Write one ``mcap.records`` record; its length in bytes."""
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self.write(data)
        return len(data)

    def chunk(self, part: _ChunkPart) -> ChunkIndex:
        data = part.preamble + part.messages
        compressed = _compressor().compress(data)
        start = self.tell()
        length = self.record(
            Chunk(
                compression="zstd",
                data=compressed,
                message_end_time=part.end,
                message_start_time=part.start,
                uncompressed_crc=zlib.crc32(data),
                uncompressed_size=len(data),
            )
        )
        index_start, offsets = self.tell(), {}
        for channel_id, entries in part.indexes:
            offsets[channel_id] = self.tell()
            self.write(_message_index(channel_id, entries))
        return ChunkIndex(
            chunk_length=length,
            chunk_start_offset=start,
            compression="zstd",
            compressed_size=len(compressed),
            message_end_time=part.end,
            message_index_length=self.tell() - index_start,
            message_index_offsets=offsets,
            message_start_time=part.start,
            uncompressed_size=len(data),
        )

    def summary(self, layout: _Layout, groups) -> None:
        """The summary section: ``layout``'s schema and channel groups, then ``groups`` (opcode,
        records), the SummaryOffsets and the Footer with the summary CRC."""
        summary_start, builder = self.tell(), RecordBuilder()
        channels_start = summary_start + layout.schema_bytes
        offsets = [
            SummaryOffset(Opcode.SCHEMA, summary_start, layout.schema_bytes),
            SummaryOffset(Opcode.CHANNEL, channels_start, len(layout.records) - layout.schema_bytes),
        ]
        rest_start = summary_start + len(layout.records)
        for opcode, group in groups:
            group_start = builder.count
            for record in group:
                record.write(builder)
            offsets.append(SummaryOffset(opcode, rest_start + group_start, builder.count - group_start))
        offset_start = rest_start + builder.count
        for offset in offsets:
            offset.write(builder)
        rest = builder.end()
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start),
            zlib.crc32(rest, zlib.crc32(layout.records)),
        )
        self.write(layout.records, crc=False)
        self.write(rest, crc=False)
        self.record(Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc))
        self.write(MAGIC, crc=False)

    def getvalue(self) -> bytes:
        return b"".join(self._parts)


def _metadata_record(name: str, record: dict[str, str]) -> bytes:
    """A Metadata record: its name, then its str -> str map (each string length-prefixed, UTF-8)."""
    entries = b"".join(_string(text) for pair in record.items() for text in pair)
    body = _string(name) + struct.pack("<I", len(entries)) + entries
    return struct.pack("<BQ", Opcode.METADATA, len(body)) + body


def _string(text: str) -> bytes:
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def _compressor() -> zstandard.ZstdCompressor:
    """This thread's zstd compressor (``ZSTD_LEVEL``)."""
    if not hasattr(_COMPRESSORS, "zstd"):
        _COMPRESSORS.zstd = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
    return _COMPRESSORS.zstd


def _message_index(channel_id: int, entries: np.ndarray) -> bytes:
    """A MessageIndex record: (n, 2) little-endian uint64 (log time, offset) pairs."""
    body = entries.tobytes()
    return struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel_id, len(body)) + body
