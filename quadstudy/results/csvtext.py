"""CSV text of a table given as row dicts, written as ``pandas.DataFrame(rows).to_csv(index=False)``
writes it, without pandas (its import is ~0.3 s of every ``quadstudy run``).

The rows hold JSON values (str, int, float, bool, None). Columns are the keys in order of first
appearance; a row without a key has no value there. Each column is written as pandas infers its type:

- only integers: as integers; integers and floats, or numbers with missing values: as float64 (``5.0``),
  by numpy's shortest round-trip text (``0.1``, ``1e-05``, ``inf``), missing or NaN as an empty cell;
- only booleans: ``True``/``False``;
- anything else (strings, a mix of kinds, booleans with gaps): each value's ``str``, missing or NaN empty;
- ``integer_columns`` (e.g. the horizon, with gaps for PID rows): integers, missing empty (pandas' Int64).

Cells are quoted only when they need it (``csv.QUOTE_MINIMAL``), lines end with ``\\n``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable

import numpy as np

_MISSING = object()


def csv_text(rows: Iterable[dict], integer_columns: tuple[str, ...] = ()) -> str:
    """The CSV text, header line first (rows without any column: one empty line each, as pandas)."""
    rows = list(rows)
    names = list(dict.fromkeys(name for row in rows for name in row))
    columns = [_texts([row.get(name, _MISSING) for row in rows], name in integer_columns) for name in names]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(names)
    writer.writerows(zip(*columns, strict=True))
    return out.getvalue() if names else "\n" * (len(rows) + 1)


def _texts(values: list, integers: bool) -> list[str]:
    present = [value for value in values if value is not _MISSING and value is not None]
    if integers:
        return ["" if _missing(value) else str(int(value)) for value in values]
    kinds = _kinds(present)
    if kinds == {"int"} and len(present) == len(values):
        return [str(value) for value in values]
    if kinds and kinds <= {"int", "float"}:  # (a NaN is a float: missing too)
        numbers = np.array(
            [math.nan if value is None or value is _MISSING else float(value) for value in values]
        )
        texts = numbers.astype(str)
        texts[np.isnan(numbers)] = ""
        return texts.tolist()
    if kinds == {"bool"} and len(present) == len(values):
        return [str(value) for value in values]
    return ["" if _missing(value) else str(value) for value in values]


#: The kind of a value of these exact types (a summary's JSON values), found by type: ``_kind``'s answer.
_KIND_OF_TYPE = {bool: "bool", int: "int", float: "float", str: "other"}


def _kinds(values: list) -> set[str]:
    """The kinds (``_kind``) among ``values``: by their types when all are exactly ``_KIND_OF_TYPE``'s
    (no call per value), else value by value."""
    types = set(map(type, values))
    if types <= _KIND_OF_TYPE.keys():
        return {_KIND_OF_TYPE[kind] for kind in types}
    return {_kind(value) for value in values}


def _kind(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    return "other"


def _missing(value) -> bool:
    return value is _MISSING or value is None or (isinstance(value, float) and math.isnan(value))
