"""A case log checked whole before anything trusts it (``run --resume``).

``check_log`` reads every record of the file in order: the header, each chunk (its CRC), the
data-section CRC, the summary (its CRC, which the mcap reader does not check) and the footer; it
counts the messages per channel and compares them with the file's own statistics record, and
requires every per-sample topic (``mcaplog.TOPIC_ORDER``) to hold the same number of messages.
What it cannot see (bytes the writer itself got wrong) is caught by the caller comparing the summary
row the log carries with the one recomputed from its data.
"""

from __future__ import annotations

import io
import zlib
from collections import Counter
from pathlib import Path

from mcap.records import Channel, Footer, Message, Statistics
from mcap.stream_reader import MAGIC_SIZE, StreamReader

from quadstudy.results.mcaplog import TOPIC_ORDER


class DamagedLog(ValueError):
    """The log is not whole (truncated, a CRC that does not match, counts that disagree)."""


def check_log(path: Path) -> None:
    """Raise ``DamagedLog`` (the reason in its message) unless the MCAP file at ``path`` is whole."""
    counts: Counter[int] = Counter()
    channels, statistics, footer = {}, None, None
    data = Path(path).read_bytes()
    try:
        for record in StreamReader(io.BytesIO(data), validate_crcs=True).records:
            if isinstance(record, Message):
                counts[record.channel_id] += 1
            elif isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Statistics):
                statistics = record
            elif isinstance(record, Footer):
                footer = record
    except Exception as error:
        raise DamagedLog(f"unreadable ({type(error).__name__}: {error})") from None
    if footer is None or statistics is None:
        raise DamagedLog("no footer or statistics: truncated")
    # the summary CRC covers the summary section and the footer up to the CRC field itself
    summary_end = len(data) - MAGIC_SIZE - 4
    if footer.summary_crc and zlib.crc32(data[footer.summary_start : summary_end]) != footer.summary_crc:
        raise DamagedLog("the summary section's CRC does not match")
    recorded = {channel: n for channel, n in statistics.channel_message_counts.items() if n}
    if dict(counts) != recorded or sum(counts.values()) != statistics.message_count:
        raise DamagedLog(f"message counts {dict(counts)} differ from its statistics {recorded}")
    per_topic = {channels.get(channel, channel): n for channel, n in counts.items()}
    if len({per_topic[topic] for topic in TOPIC_ORDER if topic in per_topic}) > 1:
        raise DamagedLog(f"the sample topics hold different numbers of messages: {per_topic}")
