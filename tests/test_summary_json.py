"""A summary row's JSON text (the log's run record) and the row read back from it."""

from __future__ import annotations

import math

import numpy as np

from quadstudy.analysis.summary import row_from_json, row_record, row_to_json


class Label(str):
    pass


# what a row can hold: JSON's own values, NaN and infinities, numpy scalars, text JSON escapes
VALUES = [None, True, 0, -7, 10**20, 0.1, 1e-05, -0.0, 5e-324, math.nan, math.inf, -math.inf]
VALUES += [np.float64(0.1), np.float64("nan"), np.float64("-inf"), np.int64(3), np.bool_(True)]
VALUES += [np.float32(0.1), "", "a{b}", '{"float": "inf"}', 'q"\\', "é\u2028\ud800", Label("mpc")]


def typed(row: dict) -> list:
    return [(key, type(value), repr(value)) for key, value in row.items()]


def test_row_text_writes_nan_as_null_and_infinities_as_objects():
    row = {"x": 1e-05, "n": np.float64("nan"), "i": -math.inf, "k": np.int64(3), "s": "a{"}
    assert row_to_json(row) == '{"x": 1e-05, "n": null, "i": {"float": "-inf"}, "k": 3, "s": "a{"}'
    assert row_from_json(row_to_json(row)) == {"x": 1e-05, "n": None, "i": -math.inf, "k": 3, "s": "a{"}


def test_row_record_is_the_text_and_the_row_read_back_from_it():
    for i, value in enumerate(VALUES):
        for other in (None, math.inf, Label("x"), 2.5):
            row = {"case_id": "c", "value": value, "other": other, "message": VALUES[-1 - i]}
            text, read = row_record(row)
            assert text == row_to_json(row)
            assert typed(read) == typed(row_from_json(text)), row
