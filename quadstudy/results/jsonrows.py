"""JSON messages from templates and a table of JSON texts: every message of a log in one call.

A message template is its compact JSON with ``%s`` where each value goes (a %-template: a literal
``%`` is ``%%``). The values' JSON texts (tokens) live in a ``TokenTable``: orjson writes a whole int,
float or bool array in one C call (shortest round-trip floats, so every value reads back exactly;
``float.__repr__`` through a template costs ~0.25 us per number), and its tokens lie between its
commas. An int index per row and slot says which token fills the slot: numpy builds it for all rows
at once, and a token written once fills every slot of its value (a position in ``/state``, ``/tf``
and ``/body/pose``).

``fill`` writes the messages of every row in one C call (``_jsonfill.c``, built where pip finds a C
compiler) or, without it, in one ``bytes %`` over the templates repeated once per row (messages
separated by a newline, which compact JSON never holds), split into the messages: the same bytes.
Valid JSON only for finite numbers (callers check) and templates whose slots are in value positions.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import orjson

try:  # the compiled fill (setup.py builds it where it can)
    from quadstudy.results._jsonfill import fill as compiled_fill
except ImportError:  # installed without a C compiler: ``python_fill``, the same bytes
    compiled_fill = None

_ROW_END = b"\n"


class TokenTable:
    """The JSON texts (tokens) of a log's values, added array by array: token i is the i-th added.
    ``parts`` holds them as added: an orjson array text per array of numbers (its tokens between its
    commas), a tuple per list of texts."""

    def __init__(self) -> None:
        self.parts: list[bytes | tuple[bytes, ...]] = []
        self.count = 0

    def numbers(self, values: np.ndarray) -> np.ndarray:
        """The tokens of an int, float or bool array's entries: int64 indices of the array's shape."""
        values = np.asarray(values)
        text = orjson.dumps(np.ascontiguousarray(values).reshape(-1), option=orjson.OPT_SERIALIZE_NUMPY)
        return self._add(text, values.size).reshape(values.shape)

    def texts(self, texts: Sequence[bytes]) -> np.ndarray:
        """(n,) int64 indices of the tokens ``texts`` (each a JSON text, e.g. a string orjson wrote)."""
        return self._add(tuple(texts), len(texts))

    def _add(self, part: bytes | tuple[bytes, ...], count: int) -> np.ndarray:
        self.parts.append(part)
        first, self.count = self.count, self.count + count
        return np.arange(first, self.count, dtype=np.int64)

    def tokens(self) -> list[bytes]:
        """Every token, in order."""
        tokens: list[bytes] = []
        for part in self.parts:
            if isinstance(part, tuple):
                tokens += part
            elif not (len(part) >= 2 and part.startswith(b"[") and part.endswith(b"]")):
                raise ValueError("a part of numbers must be a JSON array")
            elif len(part) > 2:  # b"[]" holds none
                numbers = part[1:-1].split(b",")
                if b"" in numbers:
                    raise ValueError("a part of numbers holds an empty token")
                tokens += numbers
        return tokens


class TopicRows(NamedTuple):
    """A topic's messages, one per row: its %-template and the (K, slots) int indices of the tokens
    that fill it (``TokenTable``)."""

    topic: str
    template: bytes
    index: np.ndarray


def fill_topics(rows: int, topics: list[TopicRows], table: TokenTable) -> list[bytes]:
    """Every topic's message of each of ``rows`` rows, row by row (``rows * len(topics)`` messages)."""
    if rows == 0:
        return []
    index = np.concatenate([topic.index.reshape(rows, -1) for topic in topics], axis=1)
    return fill(tuple(topic.template for topic in topics), index, table)


def fill(templates: tuple[bytes, ...], index: np.ndarray, table: TokenTable) -> list[bytes]:
    """Row k's message of each template, row by row (``len(index) * len(templates)`` messages): the
    templates' slots in order take the tokens of row k of ``index`` (K, the templates' slots in all).
    ValueError for an index that is not a token's."""
    index = np.ascontiguousarray(index, dtype=np.int64)
    if compiled_fill is not None:
        return compiled_fill(template_pieces(templates), tuple(table.parts), index)
    return python_fill(templates, index, table)


def python_fill(templates: tuple[bytes, ...], index: np.ndarray, table: TokenTable) -> list[bytes]:
    """``fill`` in one ``bytes %`` (``compiled_fill``'s bytes, for installs without it)."""
    rows, tokens = len(index), table.tokens()
    slots = sum(len(pieces) - 1 for pieces in template_pieces(templates))
    if index.ndim != 2 or index.shape[1] != slots:
        raise ValueError(f"index has shape {index.shape}, the templates {slots} slots")
    if rows == 0 or not templates:
        return []
    if index.size and not 0 <= index.min() <= index.max() < len(tokens):
        raise ValueError(f"a token index is not one of the {len(tokens)} tokens")
    values = tuple(map(tokens.__getitem__, index.reshape(-1).tolist()))
    return (_repeated(templates, rows) % values).split(_ROW_END)


def fill_lists(template: bytes, indexes: tuple[np.ndarray, ...], table: TokenTable) -> list[bytes]:
    """Per (K_i, slots) index, the JSON array of ``template`` filled from each of its rows (in one
    ``fill``)."""
    messages = fill((template,), np.concatenate(indexes), table)
    ends = np.cumsum([len(index) for index in indexes]).tolist()
    return [
        b"[" + b",".join(messages[end - len(index) : end]) + b"]"
        for index, end in zip(indexes, ends, strict=True)
    ]


@functools.lru_cache(maxsize=64)
def template_pieces(templates: tuple[bytes, ...]) -> tuple[tuple[bytes, ...], ...]:
    """Each %-template's literal pieces (``%%`` read as ``%``), a slot between two: what
    ``compiled_fill`` takes. ValueError for a ``%`` that is neither ``%s`` nor ``%%``, or a newline."""
    return tuple(_pieces(template) for template in templates)


def _pieces(template: bytes) -> tuple[bytes, ...]:
    if _ROW_END in template:  # as ``python_fill`` refuses it
        raise ValueError("a message template must be compact JSON, without a newline")
    pieces = [b""]
    for i, part in enumerate(template.split(b"%%")):  # "%%s" is a literal "%" and "s"
        between = part.split(b"%s")
        if any(b"%" in piece for piece in between):
            raise ValueError(f"a template's % must be %s or %%: {template[:80]!r}")
        pieces[-1] += (b"%" if i else b"") + between[0]
        pieces += between[1:]
    return tuple(pieces)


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
