"""JSON messages from a %-template and columns of values: all rows of a topic in one ``bytes %``.

``float.__repr__`` through a template costs ~0.25 us per number; orjson writes a whole float64 array
(shortest round-trip text, so every value reads back exactly) in one C call. The numbers' texts
(tokens) of every row, side by side, then fill the template repeated once per row (rows separated by
a newline, which compact JSON never holds) in one ``%``, split into the messages. Valid JSON only for
finite numbers (callers check) and templates whose slots are ``%s`` in value positions.
"""

from __future__ import annotations

import functools

import numpy as np
import orjson

_ROW_END = b"\n"


def number_tokens(values: np.ndarray) -> list[bytes]:
    """The JSON text of each entry of an int, float or bool array, in C order (K n entries for (K, n))."""
    values = np.ascontiguousarray(values).reshape(-1)
    if values.size == 0:
        return []
    return orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)[1:-1].split(b",")


def value_tokens(values: list) -> list[bytes]:
    """The JSON text of each of a list of numbers, booleans and None (null)."""
    return orjson.dumps(values)[1:-1].split(b",") if values else []


def side_by_side(rows: int, *columns: list[bytes] | np.ndarray) -> list[bytes]:
    """Row-major tokens of ``columns`` side by side: each holds ``rows`` rows of its own width (tokens
    in row-major order, or an object array of shape (rows, width))."""
    if rows == 0:
        return []
    blocks = [np.asarray(column, dtype=object).reshape(rows, -1) for column in columns]
    return np.concatenate(blocks, axis=1).reshape(-1).tolist()


def fill_rows(template: bytes, rows: int, tokens: list[bytes]) -> list[bytes]:
    """``template % row`` for each of ``rows`` consecutive rows of ``tokens`` (row-major)."""
    if rows == 0:
        return []
    return (_repeated(template, rows) % tuple(tokens)).split(_ROW_END)


def json_rows(template: bytes, *arrays: np.ndarray) -> list[bytes]:
    """``template % row`` for each row k of the (K, n_i) numeric ``arrays`` side by side (K messages)."""
    rows = len(arrays[0])
    columns = [number_tokens(array) for array in arrays if array.size]
    tokens = columns[0] if len(columns) == 1 else side_by_side(rows, *columns) if columns else []
    return fill_rows(template, rows, tokens)


@functools.lru_cache(maxsize=128)
def _repeated(template: bytes, rows: int) -> bytes:
    if _ROW_END in template:
        raise ValueError("a message template must be compact JSON, without a newline")
    return _ROW_END.join([template] * rows)
