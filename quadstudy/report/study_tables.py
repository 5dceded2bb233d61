"""Tables of any study's own results, built with pandas from its summary rows (``summary.csv``).

    study_table(summary)                                                   # one row per case
    study_table(summary, pivot=("horizon", "mass"), metric="rmse_norm")   # the published grid
    study_table(summary, compare="controller=pid,mpc")                     # relative differences
    pivot_cells(summary, "horizon", "mass", "rmse_norm")   # one record per cell, every statistic
    compare_cells(summary, "controller", "pid", "mpc")     # one record per case pair and metric

Axes of a case: the matrix axes of its study (the summary's ``labels`` column, in the file's order;
the label, except ``horizon`` and ``seed``, which read as their numbers) and the resolved case
columns of ``CASE_COLUMNS`` (``mass``, ``model_mass``, ``terminal``, ...); a matrix axis wins over a
case column of the same name (``controller``: the label, not the kind). An axis that does not apply
to a case (a PID's horizon) reads ``NOT_APPLICABLE``.

Statistics are taken over the ``ok`` cases only; every other status (diverged, failed, lost, ...)
is counted in a column of its own, so no unfinished case is ever averaged in.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence

import numpy as np
import pandas as pd

from quadstudy.report.collect import ReportError

#: The metrics of a study table, in display order (summary columns; units in their names).
METRICS = (
    "rmse_x",
    "rmse_y",
    "rmse_z",
    "rmse_psi",
    "rmse_norm",
    "rise_time_s",
    "settling_time_s",
    "overshoot_pct",
    "max_abs_u",
    "qp_steps",
    "fallback_steps",
    "vstar_increases",
    "solve_time_p50_us",
    "solve_time_p99_us",
)
#: Resolved case columns that identify a case (``summary.case_columns``), usable as axes.
CASE_COLUMNS = (
    "controller",
    "horizon",
    "terminal",
    "cost",
    "backend",
    "reference",
    "disturbance",
    "plant",
    "mass",
    "model_mass",
    "seed",
)
#: Matrix axes whose label is a number with a prefix (N5, s3): the axis reads as the number.
NUMERIC_AXES = ("horizon", "seed")
#: The aggregates of ``pivot_cells`` (``--stat``); std is the sample standard deviation (n - 1).
STATS = ("mean", "std", "min", "max", "count")
OK = "ok"
#: Statuses counted apart in every pivot cell, also when no case has them (``lost``: a run that ended
#: without the case's result).
COUNTED_STATUSES = ("diverged", "failed", "lost")
NOT_APPLICABLE = "—"
SEED = "seed"


def matrix_axes(summary: pd.DataFrame) -> list[str]:
    """The matrix axes named in the ``labels`` column, in the study file's order (the cases with the
    most axes first: a PID case has no horizon label)."""
    rows = [
        [pair.split("=", 1)[0] for pair in str(labels).split(";") if "=" in pair]
        for labels in summary.get("labels", pd.Series(dtype=object)).dropna()
    ]
    return list(dict.fromkeys(name for names in sorted(rows, key=len, reverse=True) for name in names))


def axis_values(summary: pd.DataFrame) -> pd.DataFrame:
    """Every axis of every case (see the module docstring), aligned with ``summary``'s index."""
    axes = {}
    for axis in matrix_axes(summary):
        if axis in NUMERIC_AXES and axis in summary:
            axes[axis] = summary[axis]
        else:
            axes[axis] = summary["labels"].map(lambda labels, axis=axis: _label_of(labels, axis))
    for column in CASE_COLUMNS:
        if column in summary and column not in axes:
            axes[column] = summary[column]
    frame = pd.DataFrame(axes, index=summary.index)
    return frame.apply(_readable)


def _label_of(labels, axis: str):
    for pair in str(labels).split(";") if isinstance(labels, str) else ():
        name, _, label = pair.partition("=")
        if name == axis:
            return label
    return None


def _readable(values: pd.Series) -> pd.Series:
    """Whole numbers as int (pandas widened them to float around NaN), NaN as ``NOT_APPLICABLE``."""
    numbers = pd.to_numeric(values, errors="coerce")
    if values.notna().any() and numbers[values.notna()].notna().all():
        whole = numbers.dropna()
        if (whole == whole.round()).all():
            return numbers.map(lambda v: NOT_APPLICABLE if pd.isna(v) else int(v)).astype(object)
        return numbers.map(lambda v: NOT_APPLICABLE if pd.isna(v) else float(v)).astype(object)
    return values.map(lambda v: NOT_APPLICABLE if pd.isna(v) else v).astype(object)


def varying_axes(summary: pd.DataFrame) -> list[str]:
    """The axes that tell these cases apart: every matrix axis, then the case columns with more than one
    value where they apply (a terminal weight that is ``dare`` for the MPCs and n/a for a PID is not one)."""
    axes = axis_values(summary)
    named = matrix_axes(summary)
    return [
        *named,
        *(
            column
            for column in axes
            if column not in named and axes[column][axes[column] != NOT_APPLICABLE].nunique() > 1
        ),
    ]


def applicable_metrics(summary: pd.DataFrame) -> list[str]:
    """``METRICS`` that have a finite value in at least one case (rise time only for steps, ...)."""
    return [
        m for m in METRICS if m in summary and np.isfinite(pd.to_numeric(summary[m], errors="coerce")).any()
    ]


def case_table(summary: pd.DataFrame) -> pd.DataFrame:
    """One row per case (indexed by ``case_id``): its varying axes, status, and the metrics that apply."""
    axes = axis_values(summary)[varying_axes(summary)]
    table = pd.concat([axes, summary[["status", *applicable_metrics(summary)]]], axis=1)
    return table.set_axis(summary["case_id"], axis=0).rename_axis("case_id")


# --- pivot ------------------------------------------------------------------------------------------


def _check_axes(summary: pd.DataFrame, axes: pd.DataFrame, names: Sequence[str], option: str) -> None:
    unknown = [name for name in names if name not in axes]
    if unknown:
        raise ReportError(
            [
                f"{option}: {', '.join(map(repr, unknown))} is not an axis of study "
                f"{_study_name(summary)}; its axes: {', '.join(varying_axes(summary)) or 'none'}"
            ]
        )


def _check_metric(summary: pd.DataFrame, metric: str | None) -> str:
    if metric is None:
        raise ReportError(["--metric: needed with --pivot; one of " + ", ".join(applicable_metrics(summary))])
    check_metric_known([summary], metric)
    return metric


def _is_metric(summary: pd.DataFrame, metric: str) -> bool:
    return metric in summary and pd.api.types.is_numeric_dtype(summary[metric]) and metric not in CASE_COLUMNS


def check_metric_known(summaries: Sequence[pd.DataFrame], metric: str) -> None:
    """``ReportError``, one line for all ``summaries`` (summary rows of one or more studies), when
    ``metric`` is a metric of none of them; it names the closest metrics (difflib) and lists them all."""
    if any(_is_metric(summary, metric) for summary in summaries):
        return
    known = list(dict.fromkeys(name for summary in summaries for name in applicable_metrics(summary)))
    close = difflib.get_close_matches(metric, known)
    hint = f"did you mean {' or '.join(map(repr, close))}? " if close else ""
    studies = ", ".join(dict.fromkeys(_study_name(summary) for summary in summaries))
    raise ReportError(
        [f"--metric: {metric!r} is not a metric of study {studies}; {hint}one of {', '.join(known)}"]
    )


def _study_name(summary: pd.DataFrame) -> str:
    return ", ".join(dict.fromkeys(summary["study"].astype(str))) if "study" in summary else "?"


def cell_axes(summary: pd.DataFrame, rows: str, columns: str) -> list[str]:
    """The row axes of a ``rows`` x ``columns`` pivot: ``rows``, then every other axis (seed aside) that
    still varies inside a cell, so that only cases differing by seed share a cell."""
    axes = axis_values(summary)
    _check_axes(summary, axes, (rows, columns), "--pivot")
    index = [rows]
    for axis in varying_axes(summary):
        if axis in (rows, columns, SEED):
            continue
        if axes.groupby([*index, columns], sort=False)[axis].nunique().max() > 1:
            index.append(axis)
    return index


def pivot_cells(summary: pd.DataFrame, rows: str, columns: str, metric: str) -> pd.DataFrame:
    """One record per cell of the ``rows`` x ``columns`` pivot of ``metric``, in the study's order.

    Columns: the row axes (``cell_axes``), ``columns``, ``metric`` (its name), ``STATS`` over the
    cell's ok cases with a finite value, one count per status other than ok (``COUNTED_STATUSES`` and
    any other found), and ``cases`` (the case ids, ';'-joined).
    """
    metric = _check_metric(summary, metric)
    index = [*cell_axes(summary, rows, columns), columns]
    frame = pd.concat([axis_values(summary)[index], summary[["case_id", "status", metric]]], axis=1)
    statuses = [*COUNTED_STATUSES, *sorted(set(frame["status"]) - {OK, *COUNTED_STATUSES})]
    records = []
    for key, group in frame.groupby(index, sort=False):
        values = pd.to_numeric(group.loc[group["status"] == OK, metric], errors="coerce").dropna()
        stats = (
            values.agg(list(STATS))
            if len(values)
            else pd.Series({**dict.fromkeys(STATS, np.nan), "count": 0})
        )
        records.append(
            {
                **dict(zip(index, key, strict=False)),
                "metric": metric,
                **stats.to_dict(),
                **{status: int((group["status"] == status).sum()) for status in statuses},
                "cases": ";".join(group["case_id"]),
            }
        )
    cells = pd.DataFrame.from_records(records)
    return cells.astype({"count": int})


def study_table(
    summary: pd.DataFrame,
    pivot: Sequence[str] | str | None = None,
    metric: str | None = None,
    stat: str = "mean",
    compare: str | None = None,
) -> pd.DataFrame:
    """The report's table of one study as a DataFrame.

    Without ``pivot``: ``case_table`` (one row per case). With ``pivot=(ROWS, COLUMNS)`` (or
    ``"ROWS,COLUMNS"``): ``stat`` (one of ``STATS``) of ``metric`` per cell, indexed by the row axes
    (``cell_axes``), one column per value of ``COLUMNS``, in the study's order. NaN where a cell has no
    ok case; how many cases it left out is in ``pivot_cells``. With ``compare="AXIS=A,B"``:
    ``compare_wide`` (the relative differences, one row per pair of cases). Raises ``ReportError``
    on a bad name.
    """
    if compare is not None:
        if pivot is not None:
            raise ReportError(["--compare: not with --pivot"])
        return compare_wide(compare_cells(summary, *parse_compare(compare)))
    if pivot is None:
        if metric is not None:
            raise ReportError(["--metric: only with --pivot ROWS,COLUMNS"])
        return case_table(summary)
    rows, columns = parse_pivot(pivot)
    return wide(pivot_cells(summary, rows, columns, metric), check_stat(stat))


def check_stat(stat: str) -> str:
    if stat not in STATS:
        raise ReportError([f"--stat: {stat!r} is not one of {', '.join(STATS)}"])
    return stat


def parse_pivot(pivot: Sequence[str] | str) -> tuple[str, str]:
    """``"ROWS,COLUMNS"`` or a pair -> (rows, columns)."""
    names = [name.strip() for name in pivot.split(",")] if isinstance(pivot, str) else list(pivot)
    if len(names) != 2 or not all(names):
        raise ReportError([f"--pivot: expected ROWS,COLUMNS (two axis names), got {pivot!r}"])
    return names[0], names[1]


def wide(cells: pd.DataFrame, value: str) -> pd.DataFrame:
    """``pivot_cells`` records as a grid of ``value``: the row axes as index, the last axis as columns."""
    axes = list(cells.columns[: cells.columns.get_loc("metric")])
    index, columns = axes[:-1], axes[-1]
    grid = cells.pivot(index=index, columns=columns, values=value)
    row_order = (
        pd.MultiIndex.from_frame(cells[index].drop_duplicates())
        if len(index) > 1
        else pd.Index(cells[index[0]].drop_duplicates(), name=index[0])
    )
    return grid.reindex(index=row_order, columns=list(dict.fromkeys(cells[columns])))


# --- compare ----------------------------------------------------------------------------------------


def parse_compare(text: str) -> tuple[str, str, str]:
    """``"AXIS=A,B"`` -> (axis, a, b)."""
    axis, _, values = text.partition("=")
    pair = [value.strip() for value in values.split(",")]
    if not axis.strip() or len(pair) != 2 or not all(pair) or pair[0] == pair[1]:
        raise ReportError([f"--compare: expected AXIS=A,B (two different values of one axis), got {text!r}"])
    return axis.strip(), pair[0], pair[1]


def _matches(values: pd.Series, labels: pd.Series, text: str) -> pd.Series:
    """Cases whose axis value reads ``text``: as its label (N5), its value (5) or an equal number
    (2 = 2.0)."""
    number = pd.to_numeric(pd.Series([text]), errors="coerce").iloc[0]
    numeric = pd.to_numeric(values.where(values != NOT_APPLICABLE), errors="coerce")
    return (
        (values.astype(str) == text)
        | (labels == text)
        | (np.isclose(numeric, number) if pd.notna(number) else False)
    )


def compare_cells(summary: pd.DataFrame, axis: str, a: str, b: str) -> pd.DataFrame:
    """The relative difference (B - A) / |A| of every applicable metric between the cases with ``axis``
    = ``a`` and = ``b`` whose other axes are equal (axes that only follow ``axis``, such as a PID's
    missing horizon, are not matched on). One record per pair and metric: the matched axes,
    ``metric``, ``a``, ``b`` (the values), ``rel_diff`` (NaN when a case is not ok or A is 0),
    ``a_case``, ``b_case``, ``a_status``, ``b_status``. Raises ``ReportError`` when nothing pairs."""
    axes = axis_values(summary)
    _check_axes(summary, axes, (axis,), "--compare")
    labels = summary.get("labels", pd.Series(None, index=summary.index)).map(
        lambda text: _label_of(text, axis)
    )
    side = pd.Series(
        np.select([_matches(axes[axis], labels, a), _matches(axes[axis], labels, b)], ["a", "b"], ""),
        index=summary.index,
    )
    for value, name in ((a, "a"), (b, "b")):
        if not (side == name).any():
            raise ReportError(
                [
                    f"--compare: no case of study {_study_name(summary)} has {axis} = {value}; its values: "
                    + ", ".join(map(str, dict.fromkeys(axes[axis])))
                ]
            )
    chosen = side != ""
    key = _pairing_axes(axes[chosen][varying_axes(summary[chosen])], axis)
    metrics = applicable_metrics(summary[chosen])
    frame = pd.concat(
        [
            axes[chosen][key],
            side[chosen].rename("_side"),
            summary.loc[chosen, ["case_id", "status", *metrics]],
        ],
        axis=1,
    )
    records = []
    for values, group in frame.groupby(key, sort=False) if key else [((), frame)]:
        records += _group_records(dict(zip(key, values, strict=False)), group, axes.loc[group.index], metrics)
    if not records:
        raise ReportError(
            [
                f"--compare: no case with {axis} = {a} has a case with {axis} = {b} and the same other "
                f"axes ({', '.join(key)})"
            ]
        )
    return pd.DataFrame.from_records(records)


def _pairing_axes(axes: pd.DataFrame, axis: str) -> list[str]:
    """The axes a pair must share: every varying one except ``axis`` and those it determines."""
    key = []
    for other in axes.columns:
        if other == axis or axes[other].nunique() < 2:
            continue
        if axes.groupby(other, sort=False)[axis].nunique().max() > 1:
            key.append(other)
    return key


def _group_records(key: dict, group: pd.DataFrame, axes: pd.DataFrame, metrics: list[str]) -> list[dict]:
    """The pairs of one group of equal axes: its one A case with each B case, or each A case with its
    one B case (a PID has no horizon: it pairs with the MPC of every horizon, named in the record)."""
    cases_a, cases_b = (group[group["_side"] == name] for name in ("a", "b"))
    if len(cases_a) != 1 and len(cases_b) != 1:
        return []
    many = cases_b if len(cases_a) == 1 else cases_a
    extra = [axis for axis in axes if axes.loc[many.index, axis].nunique() > 1]
    records = []
    for index in many.index:
        case_a = cases_a.loc[index] if len(cases_a) > 1 else cases_a.iloc[0]
        case_b = cases_b.loc[index] if len(cases_a) == 1 else cases_b.iloc[0]
        records += _pair_records({**key, **axes.loc[index, extra].to_dict()}, case_a, case_b, metrics)
    return records


def _pair_records(key: dict, case_a: pd.Series, case_b: pd.Series, metrics: list[str]) -> list[dict]:
    both_ok = case_a["status"] == OK and case_b["status"] == OK
    records = []
    for metric in metrics:
        value_a, value_b = float(case_a[metric]), float(case_b[metric])
        usable = both_ok and np.isfinite(value_a) and np.isfinite(value_b) and value_a != 0
        records.append(
            {
                **key,
                "metric": metric,
                "a": value_a,
                "b": value_b,
                "rel_diff": (value_b - value_a) / abs(value_a) if usable else np.nan,
                "a_case": case_a["case_id"],
                "b_case": case_b["case_id"],
                "a_status": case_a["status"],
                "b_status": case_b["status"],
            }
        )
    return records


def compare_wide(cells: pd.DataFrame, value: str = "rel_diff") -> pd.DataFrame:
    """``compare_cells`` records as a grid of ``value``: one row per pair (its axes; the two case ids
    when no axis is left to match), one column per metric, in the study's order."""
    key = list(cells.columns[: cells.columns.get_loc("metric")])
    index = key or ["a_case", "b_case"]
    grid = cells.pivot(index=index, columns="metric", values=value)
    return grid.reindex(
        index=cells[index].drop_duplicates().set_index(index).index,
        columns=list(dict.fromkeys(cells["metric"])),
    )
