"""One JSON message per row of numeric arrays, the numbers formatted by orjson in one call per array.

``float.__repr__`` through a %-template costs ~0.25 us per number; orjson writes a whole float64
array (shortest round-trip text, so every value reads back exactly) in one C call, and each row is
then one ``bytes.split`` and one ``bytes %``. Valid JSON only for finite numbers (callers check) and
templates whose slots are ``%s`` in value positions.
"""

from __future__ import annotations

import numpy as np
import orjson


def number_rows(values: np.ndarray) -> list[list[bytes]]:
    """The JSON text of each entry of a (K, n) int or float array, row by row."""
    values = np.ascontiguousarray(values)
    if values.shape[0] == 0:
        return []
    if values.shape[1] == 0:
        return [[] for _ in range(values.shape[0])]
    text = orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)
    return [row.split(b",") for row in text[2:-2].split(b"],[")]


def json_rows(template: bytes, *arrays: np.ndarray) -> list[bytes]:
    """``template % row`` for each row k of the (K, n_i) ``arrays`` side by side (K messages)."""
    columns = [number_rows(array) for array in arrays]
    if len(columns) == 1:
        return [template % tuple(row) for row in columns[0]]
    return [template % tuple(part for row in rows for part in row) for rows in zip(*columns, strict=False)]
