"""An MCAP file written in one pass from whole per-channel message lists (the bulk twin of
``mcap.writer.Writer``, which costs ~50 us of Python per ``add_message``).

The file has the layout ``mcap.writer.Writer(compression=ZSTD, enable_data_crcs=True).finish()``
gives: Header; zstd chunks of at most ``CHUNK_SIZE`` uncompressed bytes (the schema and channel
records inside the first one), each followed by one MessageIndex per channel; Metadata records;
DataEnd with the data-section CRC; a summary of schemas, channels, Statistics, ChunkIndexes, an
(empty) attachment-index group and MetadataIndexes, its SummaryOffsets and the Footer with the
summary CRC. Structural records go through ``mcap.records``; only Message and MessageIndex records,
the ones there are thousands of, are packed here, a few C calls per message.
"""

from __future__ import annotations

import struct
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
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
CHUNK_SIZE = 1024 * 1024  # the mcap Writer's default
_MESSAGE_HEADER = struct.Struct(
    "<BQHIQQ"
)  # opcode, record length, channel id, sequence, log and publish time
_MESSAGE_FIELDS = 2 + 4 + 8 + 8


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
    schemas = [Schema(i + 1, c.schema_data, c.schema_encoding, c.schema_name) for i, c in enumerate(channels)]
    records = [Channel(i + 1, c.topic, c.message_encoding, {}, i + 1) for i, c in enumerate(channels)]
    ids, times, sequences, payloads = _merged(channels)
    out = _Output()
    out.write(MAGIC)
    out.record(Header(profile="", library=library))
    preamble = RecordBuilder()
    for record in (*schemas, *records):
        record.write(preamble)
    chunk_indexes = [
        out.chunk(part, channels)
        for part in _chunks(ids, times, sequences, payloads, preamble.end(), chunk_size)
    ]
    metadata_indexes = [
        MetadataIndex(out.tell(), out.record(Metadata(name, dict(record))), name)
        for name, record in metadata.items()
    ]
    out.record(DataEnd(out.data_crc))
    statistics = Statistics(
        attachment_count=0,
        channel_count=len(records),
        channel_message_counts={i + 1: len(c.payloads) for i, c in enumerate(channels) if c.payloads},
        chunk_count=len(chunk_indexes),
        message_count=len(payloads),
        message_end_time=max(times, default=0),
        message_start_time=min(times, default=0),
        metadata_count=len(metadata_indexes),
        schema_count=len(schemas),
    )
    groups = [
        (Opcode.SCHEMA, schemas),
        (Opcode.CHANNEL, records),
        (Opcode.STATISTICS, [statistics]),
        (Opcode.CHUNK_INDEX, chunk_indexes),
        (Opcode.ATTACHMENT_INDEX, []),
        (Opcode.METADATA_INDEX, metadata_indexes),
    ]
    out.summary(groups)
    return out.getvalue()


def _merged(channels: list[ChannelMessages]) -> tuple[list[int], list[int], list[int], list[bytes]]:
    """Channel ids, log times, sequence numbers and payloads of every message in file order."""
    ids = np.concatenate(
        [np.full(len(c.payloads), i + 1, dtype=np.int64) for i, c in enumerate(channels)] or [[]]
    )
    times = np.concatenate([np.asarray(c.log_time_ns, dtype=np.int64) for c in channels] or [[]])
    order = np.lexsort((np.arange(len(times)), ids, times)).tolist()
    payloads = [p for c in channels for p in c.payloads]
    sequences = [s for c in channels for s in c.sequence]
    return (
        ids[order].tolist(),
        times[order].tolist(),
        [sequences[i] for i in order],
        [payloads[i] for i in order],
    )


@dataclass
class _ChunkPart:
    data: bytes  # the uncompressed records
    start: int
    end: int
    indexes: dict[int, tuple[list[int], list[int]]]  # channel id -> (log times, offsets in data)


def _chunks(ids, times, sequences, payloads, preamble: bytes, chunk_size: int):
    """Split the messages into chunks of about ``chunk_size`` uncompressed bytes."""
    pack = _MESSAGE_HEADER.pack
    headers = [
        pack(Opcode.MESSAGE, _MESSAGE_FIELDS + len(p), c, s, t, t)
        for c, s, t, p in zip(ids, sequences, times, payloads, strict=False)
    ]
    sizes = (
        np.fromiter((len(p) for p in payloads), dtype=np.int64, count=len(payloads)) + _MESSAGE_HEADER.size
    )
    first, offset0 = 0, len(preamble)
    while first < len(payloads):
        ends = offset0 + np.cumsum(sizes[first:])
        last = first + max(1, int(np.searchsorted(ends, chunk_size, side="right")))
        offsets = np.concatenate(([offset0], ends[: last - first - 1])).tolist()
        parts = [preamble] if first == 0 else []
        pairs = zip(headers[first:last], payloads[first:last], strict=False)
        parts += [piece for pair in pairs for piece in pair]
        indexes: dict[int, tuple[list[int], list[int]]] = {}
        for channel_id, t, offset in zip(ids[first:last], times[first:last], offsets, strict=False):
            entry = indexes.setdefault(channel_id, ([], []))
            entry[0].append(t)
            entry[1].append(offset)
        yield _ChunkPart(b"".join(parts), min(times[first:last]), max(times[first:last]), indexes)
        first, offset0 = last, 0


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

    def chunk(self, part: _ChunkPart, channels) -> ChunkIndex:
        compressed = zstandard.compress(part.data)
        start = self.tell()
        length = self.record(
            Chunk(
                compression="zstd",
                data=compressed,
                message_end_time=part.end,
                message_start_time=part.start,
                uncompressed_crc=zlib.crc32(part.data),
                uncompressed_size=len(part.data),
            )
        )
        index_start, offsets = self.tell(), {}
        for channel_id in sorted(part.indexes):
            offsets[channel_id] = self.tell()
            self.write(_message_index(channel_id, *part.indexes[channel_id]))
        return ChunkIndex(
            chunk_length=length,
            chunk_start_offset=start,
            compression="zstd",
            compressed_size=len(compressed),
            message_end_time=part.end,
            message_index_length=self.tell() - index_start,
            message_index_offsets=offsets,
            message_start_time=part.start,
            uncompressed_size=len(part.data),
        )

    def summary(self, groups) -> None:
        summary_start, builder, offsets = self.tell(), RecordBuilder(), []
        for opcode, group in groups:
            group_start = builder.count
            for record in group:
                record.write(builder)
            offsets.append(SummaryOffset(opcode, summary_start + group_start, builder.count - group_start))
        offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        data = builder.end()
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start), zlib.crc32(data)
        )
        self.write(data, crc=False)
        self.record(Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc))
        self.write(MAGIC, crc=False)

    def getvalue(self) -> bytes:
        return b"".join(self._parts)


def _message_index(channel_id: int, times: list[int], offsets: list[int]) -> bytes:
    """A MessageIndex record: (log time, offset) pairs as one little-endian uint64 array."""
    entries = np.empty((len(times), 2), dtype="<u8")
    entries[:, 0], entries[:, 1] = times, offsets
    body = entries.tobytes()
    return struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel_id, len(body)) + body
