"""A case log checked whole before anything trusts it (``run --resume``).

``check_log`` reads the file in one pass (``mcapscan.scan``: the magic at both ends, the footer, the
summary CRC, the data-section CRC over every byte before DataEnd, each chunk decompressed to its size
and its CRC), counts the messages per channel and compares them with the file's own statistics
record, and requires every per-sample topic (``mcaplog.TOPIC_ORDER``) to hold the same number of
messages. What it cannot see (bytes the writer itself got wrong) is caught by the caller comparing
the summary row the log carries with the one recomputed from its data (docs/failure-modes.md).
"""

from __future__ import annotations

from pathlib import Path

from quadstudy.results.mcaplog import TOPIC_ORDER
from quadstudy.results.mcapscan import DamagedLog, Scan, scan

__all__ = ["DamagedLog", "check_log"]


def check_log(path: Path) -> Scan:
    """The MCAP file at ``path`` read whole; ``DamagedLog`` (the reason in its message) unless it is."""
    found = scan(Path(path).read_bytes())
    if found.channel_counts is None or found.message_count is None:
        raise DamagedLog("no statistics record: truncated")
    counts = {channel: len(times) for channel, (times, _) in found.messages.items()}
    recorded = {channel: n for channel, n in found.channel_counts.items() if n}
    if counts != recorded or sum(counts.values()) != found.message_count:
        raise DamagedLog(f"message counts {counts} differ from its statistics {recorded}")
    per_topic = {found.channels.get(channel, (channel,))[0]: n for channel, n in counts.items()}
    if len({per_topic[topic] for topic in TOPIC_ORDER if topic in per_topic}) > 1:
        raise DamagedLog(f"the sample topics hold different numbers of messages: {per_topic}")
    return found
