"""JSON messages from %-templates and columns of values: every message of every row in one ``bytes %``.

``float.__repr__`` through a template costs ~0.25 us per number; orjson writes a whole float64 array
(shortest round-trip text, so every value reads back exactly, the same text as for Python floats) in
one C call. The numbers' texts (tokens) of every row, side by side, then fill the templates repeated
once per row (messages separated by a newline, which compact JSON never holds) in one ``%``, split
into the messages. Valid JSON only for finite numbers (callers check) and templates whose slots are
``%s`` in value positions.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
import orjson

_ROW_END = b"\n"


def number_tokens(values: np.ndarray) -> list[bytes]:
    """The JSON text of each entry of an int, float or bool array, in C order (K n entries for (K, n))."""
    values = np.ascontiguousarray(values).reshape(-1)
    if values.size == 0:
        return []
    return orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)[1:-1].split(b",")


def token_array(values: np.ndarray) -> np.ndarray:
    """An object array of ``values``' shape holding each entry's JSON text (``number_tokens``)."""
    values = np.asarray(values)
    return np.fromiter(number_tokens(values), dtype=object, count=values.size).reshape(values.shape)


class TopicRows(NamedTuple):
    """A topic's messages, one per row: its %-template and the (K, slots) object array of the JSON
    tokens that fill it."""

    topic: str
    template: bytes
    tokens: np.ndarray


def fill_topics(rows: int, topics: list[TopicRows]) -> list[bytes]:
    """Every topic's message of each of ``rows`` rows, row by row (``rows * len(topics)`` messages,
    row-major), in one ``%`` and one split."""
    if rows == 0:
        return []
    tokens = np.concatenate([topic.tokens.reshape(rows, -1) for topic in topics], axis=1)
    filled = _repeated(tuple(topic.template for topic in topics), rows) % tuple(tokens.reshape(-1).tolist())
    return filled.split(_ROW_END)


def fill_list(template: bytes, rows: int, tokens: list[bytes]) -> bytes:
    """The JSON array of ``template % row`` for each of ``rows`` consecutive rows of ``tokens``."""
    return b"[" + (b",".join([template] * rows) % tuple(tokens)) + b"]"


#: The longest repeated template kept (``_repeated``): a case of K samples needs ~3 kB x K.
CACHED_TEMPLATE_BYTES = 4 * 2**20


def _repeated(templates: tuple[bytes, ...], rows: int) -> bytes:
    """The templates of ``rows`` rows, one after the other, rows separated by ``_ROW_END``; kept per
    process for up to 16 sample counts when at most ``CACHED_TEMPLATE_BYTES`` (a sweep's cases share a
    few counts; 16 long cases would hold a gigabyte)."""
    if rows * sum(len(template) for template in templates) > CACHED_TEMPLATE_BYTES:
        return _joined(templates, rows)
    return _cached_joined(templates, rows)


def _joined(templates: tuple[bytes, ...], rows: int) -> bytes:
    if any(_ROW_END in template for template in templates):
        raise ValueError("a message template must be compact JSON, without a newline")
    return _ROW_END.join(templates * rows)


_cached_joined = functools.lru_cache(maxsize=16)(_joined)
