"""One pass over the bytes of a whole MCAP file: every CRC checked, the records a case log is read from.

``scan`` walks the data section record by record (the Header, Schema, Channel, Chunk, Metadata and
DataEnd records; others are skipped), decompresses each chunk and walks its records, then reads the
summary section's Schema, Channel and Statistics records. It checks, and raises ``DamagedLog``
naming what failed otherwise: the magic at both ends, the Footer, the summary CRC (which the mcap
reader does not check), the data-section CRC (every byte from the file's start to DataEnd: every
chunk and metadata record as written), each chunk's size and uncompressed CRC, and that every
record lies inside its section. A few struct calls per message: reading a case log this way costs a
fraction of the ``mcap`` package's reader, which builds an object per record.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field

import zstandard

MAGIC = b"\x89MCAP0\r\n"
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
STATISTICS, METADATA, DATA_END = 0x0B, 0x0C, 0x0F
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, summary_crc
_RECORD = struct.Struct("<BQ")  # opcode, length
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed CRC


class DamagedLog(ValueError):
    """The log is not whole (truncated, a CRC that does not match, counts that disagree)."""


@dataclass
class Scan:
    """What a file holds. schemas: id -> (name, encoding, data); channels: id -> (topic, schema id);
    messages: channel id -> ([log times], [payloads]) in file order; metadata: name -> str -> str;
    counts: the Statistics record's per-channel message counts and its message count (None without
    one)."""

    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[str, int]] = field(default_factory=dict)
    messages: dict[int, tuple[list[int], list[bytes]]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    channel_counts: dict[int, int] | None = None
    message_count: int | None = None


def scan(data: bytes) -> Scan:
    """Check and read the whole MCAP file ``data`` (see the module docstring)."""
    view = memoryview(data)
    if len(data) < 2 * len(MAGIC) + _FOOTER.size or data[:8] != MAGIC or data[-8:] != MAGIC:
        raise DamagedLog("no MCAP magic at both ends: truncated or not an MCAP file")
    footer_at = len(data) - len(MAGIC) - _FOOTER.size
    opcode, length, summary_start, _, summary_crc = _FOOTER.unpack_from(data, footer_at)
    if opcode != FOOTER or length != _FOOTER.size - _RECORD.size or summary_start > footer_at:
        raise DamagedLog("no footer: truncated")
    # the summary CRC covers the summary section and the footer up to the CRC field itself
    if (
        summary_crc
        and zlib.crc32(view[summary_start or footer_at : len(data) - len(MAGIC) - 4]) != summary_crc
    ):
        raise DamagedLog("the summary section's CRC does not match")
    found = Scan()
    try:
        _data_section(view, found, summary_start or footer_at)
        if summary_start:
            _summary_section(view, found, summary_start, footer_at)
    except struct.error as error:
        raise DamagedLog(f"a record is shorter than its fields ({error})") from None
    return found


def _records(view: memoryview, start: int, end: int):
    """(opcode, body start, body end) of the records in view[start:end]; DamagedLog past ``end``."""
    position = start
    while position < end:
        if position + _RECORD.size > end:
            raise DamagedLog(f"a record header at byte {position} runs past its section")
        opcode, length = _RECORD.unpack_from(view, position)
        body = position + _RECORD.size
        if body + length > end:
            raise DamagedLog(f"a record at byte {position} runs past its section")
        yield opcode, body, body + length
        position = body + length


def _data_section(view: memoryview, found: Scan, end: int) -> None:
    """Read the data section up to ``end``, its CRC checked first (the DataEnd record's)."""
    records = list(_records(view, len(MAGIC), end))
    if not records or records[-1][0] != DATA_END:
        raise DamagedLog("no DataEnd record before the summary: truncated")
    (crc,) = struct.unpack_from("<I", view, records[-1][1])
    if crc and zlib.crc32(view[: records[-1][1] - _RECORD.size]) != crc:
        raise DamagedLog("the data section's CRC does not match")
    for opcode, body, stop in records:
        if opcode == CHUNK:
            _chunk(view[body:stop], found)
        elif opcode in (SCHEMA, CHANNEL):
            _definition(opcode, view[body:stop], found)
        elif opcode == METADATA:
            name, at = _string(view, body)
            found.metadata[name] = _string_map(view, at)


def _summary_section(view: memoryview, found: Scan, start: int, end: int) -> None:
    for opcode, body, stop in _records(view, start, end):
        if opcode in (SCHEMA, CHANNEL):
            _definition(opcode, view[body:stop], found)
        elif opcode == STATISTICS:
            found.message_count = struct.unpack_from("<Q", view, body)[0]
            (size,) = struct.unpack_from("<I", view, body + 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8)
            entries = body + 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8 + 4
            found.channel_counts = dict(struct.iter_unpack("<HQ", view[entries : entries + size]))


def _chunk(chunk: memoryview, found: Scan) -> None:
    _, _, size, crc = _CHUNK.unpack_from(chunk, 0)
    compression, at = _string(chunk, _CHUNK.size)
    (length,) = struct.unpack_from("<Q", chunk, at)
    compressed = chunk[at + 8 : at + 8 + length]
    try:
        records = zstandard.decompress(compressed, size) if compression == "zstd" else bytes(compressed)
    except zstandard.ZstdError as error:
        raise DamagedLog(f"a chunk does not decompress ({error})") from None
    if compression not in ("zstd", "") or len(records) != size:
        raise DamagedLog(f"a chunk's records are not {size} bytes of {compression or 'uncompressed'} data")
    if crc and zlib.crc32(records) != crc:
        raise DamagedLog("a chunk's CRC does not match")
    position, end, header, message = 0, len(records), _RECORD.unpack_from, _MESSAGE.unpack_from
    while position < end:  # the records inline: this loop runs once per message
        opcode, length = header(records, position)
        body = position + _RECORD.size
        position = body + length
        if position > end:
            raise DamagedLog("a record runs past the end of its chunk")
        if opcode == MESSAGE:
            channel, _, log_time, _ = message(records, body)
            times, payloads = found.messages.setdefault(channel, ([], []))
            times.append(log_time)
            payloads.append(records[body + _MESSAGE.size : position])
        elif opcode in (SCHEMA, CHANNEL):
            _definition(opcode, memoryview(records)[body:position], found)


def _definition(opcode: int, body: memoryview, found: Scan) -> None:
    """A Schema or Channel record."""
    (record_id,) = struct.unpack_from("<H", body, 0)
    if opcode == SCHEMA:
        name, at = _string(body, 2)
        encoding, at = _string(body, at)
        (size,) = struct.unpack_from("<I", body, at)
        found.schemas[record_id] = (name, encoding, bytes(body[at + 4 : at + 4 + size]))
    else:
        (schema_id,) = struct.unpack_from("<H", body, 2)
        topic, _ = _string(body, 4)
        found.channels[record_id] = (topic, schema_id)


def _string(view: memoryview, at: int) -> tuple[str, int]:
    """The length-prefixed UTF-8 string at ``at`` and the offset after it."""
    (size,) = struct.unpack_from("<I", view, at)
    try:
        return str(view[at + 4 : at + 4 + size], "utf-8"), at + 4 + size
    except UnicodeDecodeError:
        raise DamagedLog("a string is not UTF-8") from None


def _string_map(view: memoryview, at: int) -> dict[str, str]:
    (size,) = struct.unpack_from("<I", view, at)
    entries, position, end = {}, at + 4, at + 4 + size
    while position < end:
        key, position = _string(view, position)
        entries[key], position = _string(view, position)
    return entries
