"""An MCAP file written in one pass from all its messages at once (the bulk twin of
``mcap.writer.Writer``, which costs ~50 us of Python per ``add_message``).

The file has the layout ``mcap.writer.Writer(compression=ZSTD, enable_data_crcs=True).finish()``
gives: Header; zstd chunks of at most ``CHUNK_SIZE`` uncompressed bytes (the schema and channel
records inside the first one), each followed by one MessageIndex per channel; Metadata records;
DataEnd with the data-section CRC; a summary of schemas, channels, Statistics, ChunkIndexes, an
(empty) attachment-index group and MetadataIndexes, its SummaryOffsets and the Footer with the
summary CRC. Channels with the same schema (name, encoding and data) share one Schema record, as
``Writer.register_schema`` lets them.

Per message the work is a few numpy operations over all messages at once (their headers are one
structured array, the message indexes one sorted array); the schema and channel records, the same in
every file with the same channels, are encoded once per process (``_layout``), as are the Header and
any Metadata record seen before (the versions). The other records are packed by ``struct`` to the
bytes ``mcap.records`` writes. CRCs are ISA-L's (``isal``, the same CRC-32 as zlib's, ~15x faster)
when it is installed.
"""

from __future__ import annotations

import functools
import struct
import threading
from dataclasses import dataclass

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, Schema

try:
    from isal.isal_zlib import crc32  # the same CRC-32 as zlib's, ~15x faster (PCLMUL)
except ImportError:  # installed without isal: zlib's own
    from zlib import crc32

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
_ID_PAIR = np.dtype([("id", "<u2"), ("value", "<u8")])  # an entry of a uint16 -> uint64 map
_ZSTD = b"zstd"
_RECORD_HEADER = struct.Struct("<BQ")  # opcode, length of the rest
_U4 = struct.Struct("<I")
_MESSAGE_INDEX = struct.Struct("<BQHI")  # opcode, length, channel id, byte length of the entries
_METADATA_INDEX = struct.Struct("<QQ")  # offset, length (the name follows)
_STATISTICS = struct.Struct("<QHIIIIQQI")  # counts, start and end times, byte length of the channel counts
_CHUNK = struct.Struct("<QQQII4sQ")  # times, uncompressed size and CRC, compression, compressed size
_CHUNK_INDEX = struct.Struct("<QQQQI")  # times, chunk offset and length, byte length of the index offsets
_CHUNK_INDEX_TAIL = struct.Struct("<QI4sQQ")  # message index length, compression, compressed/uncompressed
_SUMMARY_OFFSET = struct.Struct("<BQQ")  # group opcode, start, length
_FOOTER_HEAD = struct.Struct("<BQQQ")  # opcode, length 20, summary start, summary offset start


@dataclass(frozen=True)
class ChannelDefinition:
    """What a channel's Schema and Channel records hold."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str


@dataclass(frozen=True)
class Messages:
    """The messages of a file, in any order: the file holds them sorted by log time, ties in channel
    order, then in this order (a file's messages are usually given channel by channel, or sample by
    sample, already in file order).

    channel: (M,) ints, the channel's id (its place in the file's channel list, from 1);
    log_time_ns: (M,) int ns (also the publish time); sequence: (M,) ints; payloads: M encoded messages.
    """

    channel: np.ndarray
    log_time_ns: np.ndarray
    sequence: np.ndarray
    payloads: list[bytes]


@dataclass(frozen=True)
class _Layout:
    """The Schema and Channel records of a list of channels (channel i has id i + 1), as bytes."""

    records: bytes  # the schema records, then the channel records
    schema_bytes: int  # where the channel records start in ``records``
    schema_count: int


@functools.lru_cache(maxsize=32)
def _layout(channels: tuple[ChannelDefinition, ...]) -> _Layout:
    schema_ids: dict[tuple[str, str, bytes], int] = {}
    schemas, builder = RecordBuilder(), RecordBuilder()
    for channel in channels:
        schema = channel.schema_name, channel.schema_encoding, channel.schema_data
        if schema not in schema_ids:
            schema_ids[schema] = len(schema_ids) + 1
            Schema(len(schema_ids), channel.schema_data, channel.schema_encoding, channel.schema_name).write(
                schemas
            )
    for i, channel in enumerate(channels):
        schema_id = schema_ids[channel.schema_name, channel.schema_encoding, channel.schema_data]
        Channel(i + 1, channel.topic, channel.message_encoding, {}, schema_id).write(builder)
    schema_records = schemas.end()
    return _Layout(schema_records + builder.end(), len(schema_records), len(schema_ids))


def mcap_bytes(
    channels: tuple[ChannelDefinition, ...],
    messages: Messages,
    metadata: dict[str, dict[str, str]],
    library: str,
    chunk_size: int = CHUNK_SIZE,
) -> bytes:
    """The whole MCAP file of ``channels`` (ids 1, 2, ...) and ``messages`` (in file order: see
    ``Messages``), ``metadata`` records in their order. ValueError when the messages' arrays differ in
    length or name a channel that is not there."""
    layout = _layout(tuple(channels))
    ids, times, sequences, payloads = _file_order(messages)
    counts = _message_counts(ids, len(channels))
    out = _Output()
    out.write(MAGIC)
    out.write(_header_record(library))
    chunk_indexes = [out.chunk(part) for part in _chunks(ids, times, sequences, payloads, layout, chunk_size)]
    metadata_indexes = []
    for name, record in metadata.items():
        offset = out.tell()
        out.write(_metadata_record(name, record))
        metadata_indexes.append(
            _record(Opcode.METADATA_INDEX, _METADATA_INDEX.pack(offset, out.tell() - offset), _string(name))
        )
    out.write(_record(Opcode.DATA_END, _U4.pack(out.data_crc)))
    present = np.flatnonzero(counts)
    statistics = _record(
        Opcode.STATISTICS,
        _STATISTICS.pack(
            len(payloads),
            layout.schema_count,
            len(channels),
            0,  # attachments
            len(metadata_indexes),
            len(chunk_indexes),
            int(times[0]) if len(times) else 0,  # in file order: the earliest first
            int(times[-1]) if len(times) else 0,
            10 * len(present),
        ),
        _id_pairs(present, counts[present]),
    )
    groups = [
        (Opcode.STATISTICS, [statistics]),
        (Opcode.CHUNK_INDEX, chunk_indexes),
        (Opcode.ATTACHMENT_INDEX, []),
        (Opcode.METADATA_INDEX, metadata_indexes),
    ]
    out.summary(layout, groups)
    return out.getvalue()


def _file_order(messages: Messages):
    """Channel ids, log times, sequence numbers (int64 arrays) and payloads of ``messages`` in file
    order: a stable sort by log time, then channel id."""
    ids = np.asarray(messages.channel, dtype=np.int64).reshape(-1)
    times = np.asarray(messages.log_time_ns, dtype=np.int64).reshape(-1)
    sequences = np.asarray(messages.sequence, dtype=np.int64).reshape(-1)
    payloads = messages.payloads
    if not len(ids) == len(times) == len(sequences) == len(payloads):
        raise ValueError(
            "the messages' channel ids, log times, sequence numbers and payloads differ in length"
        )
    order = np.lexsort((ids, times))
    if (np.diff(order) == 1).all():  # given in file order: nothing to move
        return ids, times, sequences, list(payloads)
    return ids[order], times[order], sequences[order], [payloads[i] for i in order.tolist()]


def _message_counts(ids: np.ndarray, channel_count: int) -> np.ndarray:
    """(channel_count + 1,) messages per channel id (none for 0); ValueError for an id that is not a
    channel's."""
    try:
        counts = np.bincount(ids, minlength=channel_count + 1)
    except ValueError:  # a negative id
        counts = None
    if counts is None or counts[0] or len(counts) > channel_count + 1:
        raise ValueError(f"a message's channel id is not one of the {channel_count} channels' (1, 2, ...)")
    return counts


@dataclass
class _ChunkPart:
    data: bytes  # the uncompressed records: schema and channel records (first chunk only), messages
    start: int
    end: int
    indexes: list[tuple[int, bytes]]  # (channel id, its MessageIndex record), in id order


def _chunks(ids, times, sequences, payloads, layout: _Layout, chunk_size: int):
    """Split the messages into chunks of about ``chunk_size`` uncompressed bytes."""
    sizes = np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads)) + _MESSAGE_HEADER.itemsize
    headers = _message_headers(ids, times, sequences, sizes)
    first, preamble = 0, layout.records
    while first < len(payloads):
        ends = len(preamble) + np.cumsum(sizes[first:])
        last = first + max(1, int(np.searchsorted(ends, chunk_size, side="right")))
        parts: list[bytes] = [preamble] * (2 * (last - first) + 1)
        parts[1::2], parts[2::2] = headers[first:last], payloads[first:last]
        yield _ChunkPart(
            b"".join(parts),
            int(times[first]),  # in file order: the chunk's earliest and latest
            int(times[last - 1]),
            _message_indexes(ids[first:last], times[first:last], ends[: last - first] - sizes[first:last]),
        )
        first, preamble = last, b""


def _message_headers(ids, times, sequences, sizes) -> list[bytes]:
    """The header bytes of each Message record (its data follows)."""
    headers = np.empty(len(ids), dtype=_MESSAGE_HEADER)
    headers["opcode"] = Opcode.MESSAGE
    headers["length"] = sizes - 1 - 8  # the record length excludes opcode and length
    headers["channel"], headers["sequence"] = ids, sequences
    headers["log"] = headers["publish"] = times
    return headers.view(f"V{_MESSAGE_HEADER.itemsize}").tolist()  # void items are bytes


def _message_indexes(ids: np.ndarray, times: np.ndarray, offsets: np.ndarray) -> list[tuple[int, bytes]]:
    """Per channel in the chunk, in id order, its MessageIndex record: its messages' little-endian
    uint64 (log time, offset in the chunk) pairs in file order."""
    order = np.argsort(ids, kind="stable")
    entries = np.empty((len(ids), 2), dtype="<u8")
    entries[:, 0], entries[:, 1] = times[order], offsets[order]
    data, counts = entries.tobytes(), np.bincount(ids).tolist()
    indexes, start = [], 0
    for channel, count in enumerate(counts):
        if count:
            body = data[start : start + 16 * count]
            header = _MESSAGE_INDEX.pack(Opcode.MESSAGE_INDEX, 6 + len(body), channel, len(body))
            indexes.append((channel, header + body))
            start += len(body)
    return indexes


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
            self.data_crc = crc32(data, self.data_crc)

    def chunk(self, part: _ChunkPart) -> bytes:
        """Write one Chunk record and its MessageIndex records; its ChunkIndex record."""
        compressed = _compressor().compress(part.data)
        start, size = self.tell(), len(part.data)
        head = _CHUNK.pack(part.start, part.end, size, crc32(part.data), len(_ZSTD), _ZSTD, len(compressed))
        self.write(_record_header(Opcode.CHUNK, len(head) + len(compressed)) + head)
        self.write(compressed)
        length, index_start, offsets = self.tell() - start, self.tell(), []
        for channel_id, index in part.indexes:
            offsets.append((channel_id, self.tell()))
            self.write(index)
        ids, positions = zip(*offsets, strict=True) if offsets else ((), ())
        return _record(
            Opcode.CHUNK_INDEX,
            _CHUNK_INDEX.pack(part.start, part.end, start, length, 10 * len(offsets)),
            _id_pairs(ids, positions),
            _CHUNK_INDEX_TAIL.pack(self.tell() - index_start, len(_ZSTD), _ZSTD, len(compressed), size),
        )

    def summary(self, layout: _Layout, groups: list[tuple[int, list[bytes]]]) -> None:
        """The summary section: ``layout``'s schema and channel groups, then ``groups`` (opcode,
        records), the SummaryOffsets and the Footer with the summary CRC."""
        summary_start = self.tell()
        channels_start = summary_start + layout.schema_bytes
        offsets = [
            (Opcode.SCHEMA, summary_start, layout.schema_bytes),
            (Opcode.CHANNEL, channels_start, len(layout.records) - layout.schema_bytes),
        ]
        records, position = [layout.records], summary_start + len(layout.records)
        for opcode, group in groups:
            length = sum(map(len, group))
            offsets.append((opcode, position, length))
            records += group
            position += length
        records += [_record(Opcode.SUMMARY_OFFSET, _SUMMARY_OFFSET.pack(*offset)) for offset in offsets]
        footer_head = _FOOTER_HEAD.pack(Opcode.FOOTER, 20, summary_start, position)
        summary = b"".join(records)
        self.write(summary, crc=False)
        self.write(footer_head + _U4.pack(crc32(footer_head, crc32(summary))), crc=False)
        self.write(MAGIC, crc=False)

    def getvalue(self) -> bytes:
        return b"".join(self._parts)


@functools.lru_cache(maxsize=8)
def _header_record(library: str) -> bytes:
    """The Header record (empty profile), the same in every file this process writes."""
    return _record(Opcode.HEADER, _string(""), _string(library))


def _record(opcode: int, *body: bytes) -> bytes:
    """A record: opcode, uint64 length, the ``body`` parts."""
    data = b"".join(body)
    return _record_header(opcode, len(data)) + data


def _record_header(opcode: int, length: int) -> bytes:
    return _RECORD_HEADER.pack(opcode, length)


def _id_pairs(ids, values) -> bytes:
    """A uint16 -> uint64 map's entries (its byte length written before it by the caller)."""
    pairs = np.empty(len(ids), dtype=_ID_PAIR)
    pairs["id"], pairs["value"] = ids, values
    return pairs.tobytes()


def _metadata_record(name: str, record: dict[str, str]) -> bytes:
    """A Metadata record: its name, then its str -> str map (each string length-prefixed, UTF-8)."""
    return _packed_metadata(name, tuple(record.items()))


@functools.lru_cache(maxsize=16)  # the records every file of a process holds (versions) packed once
def _packed_metadata(name: str, items: tuple[tuple[str, str], ...]) -> bytes:
    entries = b"".join(_string(text) for pair in items for text in pair)
    return _record(Opcode.METADATA, _string(name), _U4.pack(len(entries)), entries)


def _string(text: str) -> bytes:
    data = text.encode()
    return _U4.pack(len(data)) + data


def _compressor() -> zstandard.ZstdCompressor:
    """This thread's zstd compressor (``ZSTD_LEVEL``)."""
    if not hasattr(_COMPRESSORS, "zstd"):
        _COMPRESSORS.zstd = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
    return _COMPRESSORS.zstd
