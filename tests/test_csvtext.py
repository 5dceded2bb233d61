"""The summary's CSV text without pandas is the text pandas writes for the same rows."""

from __future__ import annotations

import math
import random

import pandas as pd

from quadstudy.results.csvtext import csv_text

# the values a summary row can hold (JSON values, infinities) and the ones CSV must quote
VALUES = [None, 0, 1, -7, 10**15, 0.1, 1e-05, 1e16, 123456789012345.0, 2.0, -0.0, math.inf, -math.inf]
VALUES += [math.nan, True, False, "a", "b,c", 'q"x', "line\nbreak", "", " sp "]


def pandas_text(rows: list[dict]) -> str:
    frame = pd.DataFrame(rows)
    if "horizon" in frame:
        frame["horizon"] = frame["horizon"].astype("Int64")
    return frame.to_csv(index=False)


def test_tables_of_mixed_columns_with_gaps_are_written_as_pandas_writes_them():
    rng = random.Random(3)
    for _ in range(500):
        columns = [rng.sample(VALUES, rng.randint(1, 4)) for _ in range(rng.randint(1, 4))]
        rows = []
        for _ in range(rng.randint(0, 5)):
            row = {f"c{i}": rng.choice(kinds) for i, kinds in enumerate(columns) if rng.random() < 0.85}
            if rng.random() < 0.3:
                row["horizon"] = rng.choice([None, 3, 10])
            rows.append(row)
        assert csv_text(rows, integer_columns=("horizon",)) == pandas_text(rows), rows
