"""A study's own tables (``study_tables``) for the report: titled display grids with their records.

Each ``FrameTable`` holds the grid a reader sees (text, one column per axis then per metric or axis
value) and the records a program reads (one per cell): for a study's case table the report's usual
record fields (``tables.RECORD_FIELDS``, table ``study``), for a pivot the statistics of each cell
(``study_tables.pivot_cells``), for a comparison each case pair and metric (``compare_cells``).
``render`` and ``html`` write them out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from quadstudy.report import study_tables
from quadstudy.report.render import fmt, fmt_percent
from quadstudy.report.study_tables import NOT_APPLICABLE, OK
from quadstudy.report.tables import RECORD_FIELDS

STUDY_TABLE = "study"  # the ``table`` field of a case table's records
CASES, PIVOT, COMPARE = "cases", "pivot", "compare"  # FrameTable.kind


@dataclass
class FrameTable:
    """One table of a study: ``grid`` (display text, axes first), ``records`` (one dict per cell)."""

    kind: str  # CASES (records: ``tables.RECORD_FIELDS``), PIVOT or COMPARE (records: their own fields)
    study: str
    profile: str
    title: str
    grid: pd.DataFrame
    records: list[dict]
    notes: list[str] = field(default_factory=list)
    axis_count: int = 0  # the first columns of ``grid`` that name the row (left-aligned)


def _text(value) -> str:
    """A grid entry: numbers as the report prints them (``render.fmt``), NaN and n/a as a dash."""
    if value is None or value is NOT_APPLICABLE or (isinstance(value, float) and np.isnan(value)):
        return NOT_APPLICABLE
    if isinstance(value, np.generic):
        value = value.item()
    return fmt(value)


def _axis_text(value) -> str:
    """An axis value as written in a study file: 1.5, 20, dare (no fixed decimals)."""
    if isinstance(value, np.generic):
        value = value.item()
    return fmt(value, table1=True) if isinstance(value, float) else _text(value)


def _axis_columns(grid: pd.DataFrame, count: int) -> pd.DataFrame:
    """``grid`` with its first ``count`` columns (the axes) as text, the rest already text."""
    return grid.apply(
        lambda column: (
            column.map(_axis_text)
            if grid.columns.get_loc(column.name) < count
            else column.map(lambda v: v if isinstance(v, str) else _text(v))
        )
    )


def _plain(value):
    """A record value as plain Python: numpy scalars unwrapped, NaN -> None, n/a -> None."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is NOT_APPLICABLE or (isinstance(value, float) and np.isnan(value)):
        return None
    return value


def _plain_records(frame: pd.DataFrame, **fields) -> list[dict]:
    return [
        {**fields, **{key: _plain(value) for key, value in record.items()}}
        for record in frame.to_dict(orient="records")
    ]


# --- the three kinds of table ---------------------------------------------------------------------


def case_frame(summary: pd.DataFrame, study: str, profile: str) -> FrameTable:
    """One row per case of ``study``: its axes, status and the metrics that apply."""
    table = study_tables.case_table(summary)
    axes = study_tables.varying_axes(summary)
    grid = _axis_columns(table.reset_index(), 1 + len(axes)).map(_text)
    records = [
        {
            **dict.fromkeys(RECORD_FIELDS),
            "table": STUDY_TABLE,
            "row": case_id,
            "column": column,
            "value": _plain(value),
            "profile": profile,
            "study": study,
            "case_id": case_id,
            "status": str(table.at[case_id, "status"]),
            "note": "",
        }
        for case_id in table.index
        for column, value in table.loc[case_id].items()
    ]
    notes = ["Metrics that no case of the study defines are left out; solve times measure this machine."]
    return FrameTable(
        CASES, study, profile, f"Study `{study}`: every case", grid, records, notes, 2 + len(axes)
    )


def _cell_text(cell: pd.Series, stat: str, statuses: list[str], usual_count: int) -> str:
    """``stat``'s value, then what it leaves out: "0.2414 (n = 2, 1 diverged)"."""
    text = _text(cell[stat])
    left_out = [f"{int(cell[status])} {status}" for status in statuses if cell[status]]
    if cell["count"] != usual_count:
        left_out.insert(0, f"n = {int(cell['count'])}")
    return text + (f" ({', '.join(left_out)})" if left_out else "")


def pivot_frame(
    summary: pd.DataFrame, study: str, profile: str, rows: str, columns: str, metric: str, stat: str = "mean"
) -> FrameTable:
    """The ``stat`` of ``metric`` per ``rows`` x ``columns`` cell (``study_tables.pivot_cells``)."""
    stat = study_tables.check_stat(stat)
    cells = study_tables.pivot_cells(summary, rows, columns, metric)
    usual = int(cells["count"].max())
    statuses = [c for c in cells.columns[cells.columns.get_loc("count") + 1 :] if c != "cases"]
    texts = cells.copy()
    texts["text"] = [_cell_text(cell, stat, statuses, usual) for _, cell in cells.iterrows()]
    grid = study_tables.wide(texts, "text").fillna(NOT_APPLICABLE)
    grid.columns = [f"{columns} = {_axis_text(value)}" for value in grid.columns]
    row_names = grid.index.nlevels
    grid = _axis_columns(grid.reset_index(), row_names)
    by_seed = "seed" in summary and summary["seed"].nunique() > 1 and study_tables.SEED not in (rows, columns)
    seeds = "cases that differ only by seed" if by_seed else "cases"
    notes = [
        f"Each cell: the {stat} of {metric} over its ok {seeds} (n = {usual} unless marked); "
        f"cases that did not finish ok are counted beside it ({', '.join(statuses)}), never in it."
    ]
    if stat == "std":
        notes.append("std: the sample standard deviation (n - 1); NaN (a dash) for a single case.")
    title = f"Study `{study}`: {stat} of {metric}, {rows} x {columns}"
    return FrameTable(
        PIVOT,
        study,
        profile,
        title,
        grid,
        _plain_records(cells, profile=profile, study=study),
        notes,
        row_names,
    )


def _difference_text(cell: pd.Series) -> str:
    if np.isfinite(cell["rel_diff"]):
        return fmt_percent(cell["rel_diff"])
    not_ok = [status for status in (cell["a_status"], cell["b_status"]) if status != OK]
    return not_ok[0] if not_ok else NOT_APPLICABLE


def compare_frame(summary: pd.DataFrame, study: str, profile: str, compare: str) -> FrameTable:
    """Relative difference (B - A) / |A| of every metric, per pair of cases (``compare_cells``)."""
    axis, a, b = study_tables.parse_compare(compare)
    cells = study_tables.compare_cells(summary, axis, a, b)
    grid = study_tables.compare_wide(cells.assign(text=cells.apply(_difference_text, axis=1)), "text")
    row_names = grid.index.nlevels
    grid = _axis_columns(grid.reset_index(), row_names)
    title = f"Study `{study}`: {axis} = {a} -> {axis} = {b}, relative difference (B - A) / |A|"
    notes = [
        f"A: the case with {axis} = {a}, B: with {axis} = {b}, all other axes equal; negative: B is smaller. "
        "A dash: A is 0 or a value is undefined; a status: that case did not finish ok."
    ]
    return FrameTable(
        COMPARE,
        study,
        profile,
        title,
        grid,
        _plain_records(cells, profile=profile, study=study),
        notes,
        row_names,
    )
