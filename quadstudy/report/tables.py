"""The report's tables for one profile: the paper's Tables 1-4, disturbance rejection, stability.

Every table is a list of ``Cell``: our value (from the summary rows, or from the case's MCAP log
where a table needs more), the published value beside it (``published``), and which case and study
it came from. A cell whose case is missing says which study to run; a table with no case at all
says it once (``Table.missing``). Which cases a table uses is written next to each table below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from pydantic import ValidationError

from quadstudy.analysis import metrics
from quadstudy.backends.base import INACCURATE, INFEASIBLE, MAX_ITER, SOLVER_ERROR
from quadstudy.controllers.statuses import SOFT
from quadstudy.report import published
from quadstudy.report.collect import ProfileResults, how_to_get
from quadstudy.results.mcaplog import to_trajectory
from quadstudy.results.trajectory import STOPPED_STATUSES, Trajectory
from quadstudy.study.case import CaseSpec
from quadstudy.vehicle.plant_specs import plant_label

Value = float | int | str | None
MISSING = "missing"  # Cell.status of a cell whose case is not in the results
#: Fields of one machine-readable record (``--format csv|json``), in order.
RECORD_FIELDS = (
    "table",
    "row",
    "column",
    "value",
    "paper_value",
    "rel_diff",
    "profile",
    "study",
    "case_id",
    "status",
    "note",
)
#: Summary columns that hold integers (read back as int even where pandas widened them to float).
INTEGER_COLUMNS = frozenset({"horizon", "samples", "vstar_increases", "lyapunov_violations"})


@dataclass(frozen=True)
class Cell:
    """One table cell. value: ours (None: missing or undefined). paper_value: published (None: the
    paper gives none). status: the case's status (ok, diverged, failed) or ``MISSING``."""

    table: str
    row: str
    column: str
    value: Value
    paper_value: Value
    profile: str
    study: str = ""
    case_id: str = ""
    status: str = "ok"
    note: str = ""

    @property
    def rel_diff(self) -> float | None:
        """(ours - paper) / |paper|, when both are finite numbers and the paper's is not 0."""
        ours, paper = self.value, self.paper_value
        if not (is_number(ours) and is_number(paper)) or paper == 0:
            return None
        return (ours - paper) / abs(paper)

    def record(self) -> dict:
        return {name: getattr(self, name) for name in RECORD_FIELDS}


@dataclass
class Table:
    """Cells in display order of ``rows`` x ``columns``; ``titles``: display names of rows/columns."""

    key: str
    title: str
    rows: list[str]
    columns: list[str]
    cells: list[Cell]
    notes: list[str] = field(default_factory=list)
    missing: str = ""  # non-empty when no case of the table was found: what to run
    titles: dict[str, str] = field(default_factory=dict)

    def cell(self, row: str, column: str) -> Cell | None:
        return next((c for c in self.cells if c.row == row and c.column == column), None)

    def title_of(self, name: str) -> str:
        return self.titles.get(name, name)


def is_number(value) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# --- picking cases --------------------------------------------------------------------------------


def _select(cases: pd.DataFrame, **criteria) -> pd.DataFrame:
    """The rows whose columns equal every criterion (a column the summary lacks matches nothing)."""
    mask = np.ones(len(cases), dtype=bool)
    for column, value in criteria.items():
        mask &= (cases[column] == value).to_numpy() if column in cases else False
    return cases[mask]


def _pick(cases: pd.DataFrame, **criteria) -> tuple[pd.Series | None, str]:
    """The one case matching ``criteria`` (None if none); with several, the first and a note."""
    matches = _select(cases, **criteria)
    if matches.empty:
        return None, ""
    note = (
        ""
        if len(matches) == 1
        else (f"{len(matches)} cases match ({', '.join(matches['case_id'])}); this cell uses the first")
    )
    return matches.iloc[0], note


def _number(value) -> Value:
    """A summary value as a plain Python value; NaN and missing -> None."""
    if value is None or (isinstance(value, float | np.floating) and not np.isfinite(value)):
        return None
    if isinstance(value, np.integer | int) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, np.floating | float):
        return float(value)
    return None if pd.isna(value) else str(value)


def _metric(case: pd.Series | None, column: str) -> Value:
    if case is None or column not in case:
        return None
    value = _number(case[column])
    return int(value) if column in INTEGER_COLUMNS and is_number(value) else value


def _case_note(case: pd.Series) -> str:
    """Why a value needs care: the case did not finish, or some QP steps fell back."""
    parts = []
    status = str(case["status"])
    if status != "ok":
        message = _number(case.get("message")) or ""
        parts.append(message if message.startswith(status) else f"{status}: {message}".rstrip(": "))
    for solver_status in (INACCURATE, INFEASIBLE, MAX_ITER, SOLVER_ERROR, SOFT):
        count = _metric(case, f"n_{solver_status}")
        if is_number(count) and count > 0:
            consequence = {INACCURATE: "", SOFT: " (the soft-constrained QP's input was applied)"}.get(
                solver_status, " (the MPC's fallback input was applied)"
            )
            parts.append(f"{int(count)} QP steps {solver_status}{consequence}")
    return "; ".join(parts)


def _join(*notes: str) -> str:
    return "; ".join(note for note in notes if note)


def _cell(
    results: ProfileResults,
    key: str,
    row: str,
    column: str,
    case: pd.Series | None,
    value: Value,
    paper_value: Value = None,
    study: str = "",
    note: str = "",
) -> Cell:
    """A cell of ``case``; for a missing case, what to run (``study``) instead of a value."""
    if case is None:
        return Cell(
            key,
            row,
            column,
            None,
            paper_value,
            results.profile,
            study,
            status=MISSING,
            note=f"missing: {how_to_get(results.profile, study, results.root)}",
        )
    return Cell(
        key,
        row,
        column,
        value,
        paper_value,
        results.profile,
        str(case["study"]),
        str(case["case_id"]),
        str(case["status"]),
        _join(note, _case_note(case)),
    )


def _finish(table: Table, results: ProfileResults, study: str) -> Table:
    """Mark a table without any case (no cell, or every cell missing): it prints what to run."""
    if all(cell.status == MISSING for cell in table.cells):
        hint = how_to_get(results.profile, study, results.root)
        table.missing = f"no `{study}` cases in profile `{results.profile}`: {hint}"
    return table


def _largest_differences(cells: list[Cell], rows: list[str]) -> str:
    parts = []
    for row in rows:
        diffs = [abs(c.rel_diff) for c in cells if c.row == row and c.rel_diff is not None]
        if diffs:
            parts.append(f"{row} {100 * max(diffs):.1f} %")
    return f"Largest |relative difference| per row: {', '.join(parts)}." if parts else ""


# --- Table 1 --------------------------------------------------------------------------------------

#: Rows beyond the printed Table 1 that a reader needs to interpret the numbers: symbol, name, unit.
EXTRA_TABLE1_ROWS = (
    ("P", "Terminal weight", "-"),
    ("u_max", "Input bound per rotor", "N"),
    ("plant", "Simulated plant", "-"),
)
#: Our reading of Table 1 (SPEC), shown beside it.
TABLE1_NOTES = {
    "I": "Table 1 prints the unit as m/s^2 (a typo)",
    "K_f": "the paper's K_s; enters the model only as K_m/K_f (SPEC 1)",
    "Q": "the cost is on the 4 outputs, Q_s = C'(q I_4)C (SPEC 2); Table 1's 1e3 x I_12 is `cost: state`",
    "P": "not in Table 1: dare = Riccati solution of (A_d, B_d, Q_s, R), eqs. 4.3-4.4",
    "u_max": "not in Table 1: |u_i| <= m g / 4 (the paper's m/(4g) is a typo, SPEC 2)",
    "plant": "not in Table 1: linear = the MPC's exact ZOH model (SPEC 4)",
}
_PHYSICAL = {
    "m": "mass",
    "l": "arm_length",
    "g": "gravity",
    "K_m": "moment_coefficient",
    "K_f": "thrust_coefficient",
    "I": "inertia",
}


def case_parameters(case: CaseSpec) -> dict[str, Value]:
    """The Table 1 quantities one case used (plus ``EXTRA_TABLE1_ROWS``), by symbol."""
    plant, model, controller = case.vehicle, case.model_vehicle, case.controller
    used: dict[str, Value] = {"T_s": case.sample_time, "T": case.duration}
    for symbol, name in _PHYSICAL.items():
        ours, theirs = getattr(plant, name), getattr(model, name)
        used[symbol] = ours if ours == theirs else f"{ours:g} (model {theirs:g})"
    if controller.kind == "mpc":
        used["N"] = controller.horizon
        used["Q"] = f"{controller.q:g} x " + ("C'C" if controller.cost == "output" else "I_12")
        used["R"] = "I_4" if controller.r == 1 else f"{controller.r:g} x I_4"
        used["P"] = controller.terminal
        used["u_max"] = "none" if case.input_bound is None else case.input_bound
    else:
        used.update({"K_p": controller.kp, "K_i": controller.ki, "K_d": controller.kd})
    used["plant"] = plant_label(case.plant)
    return used


def _distinct(values: list[Value]) -> Value:
    """One value if all agree, else the distinct ones in order, as text ("3, 4, 10")."""
    unique = sorted(
        set(values), key=lambda v: (isinstance(v, str), v if not isinstance(v, str) else 0, str(v))
    )
    if len(unique) == 1:
        return unique[0]
    return ", ".join(f"{v:g}" if is_number(v) else str(v) for v in unique)


def table1(results: ProfileResults) -> Table:
    """Parameters actually used, read from every case's definition in its MCAP log, per controller."""
    specs, unreadable = [], []
    for case_id in results.cases["case_id"]:
        log = results.log(case_id)
        if isinstance(log, str):
            unreadable.append(log)
            continue
        try:
            specs.append(CaseSpec.model_validate(log.definition))
        except ValidationError as error:
            unreadable.append(
                f"{case_id}: the logged case definition does not validate ({error.error_count()} errors)"
            )
    paper = {row.symbol: row.value for row in published.TABLE1}
    symbols = [row.symbol for row in published.TABLE1] + [symbol for symbol, _, _ in EXTRA_TABLE1_ROWS]
    cells = []
    for column, kind in (("PID", "pid"), ("MPC", "mpc")):
        used = [case_parameters(spec) for spec in specs if spec.controller.kind == kind]
        for symbol in symbols:
            values = [parameters[symbol] for parameters in used if symbol in parameters]
            if values:
                cells.append(
                    Cell(
                        "1",
                        symbol,
                        column,
                        _distinct(values),
                        paper.get(symbol),
                        results.profile,
                        note=TABLE1_NOTES.get(symbol, ""),
                    )
                )
    table = Table(
        "1",
        "Table 1: parameters used (every case of the profile, from its logged definition)",
        symbols,
        ["PID", "MPC"],
        cells,
    )
    if unreadable:
        table.notes.append(
            f"{len(unreadable)} case logs could not be read: "
            + "; ".join(unreadable[:3])
            + (" ..." if len(unreadable) > 3 else "")
        )
    if not specs:
        table.missing = (
            f"no readable MCAP case log (they hold the case definitions) beside the summaries of "
            f"profile `{results.profile}`: rerun its studies"
        )
    return table


# --- Tables 2 and 3: step and chirp, PID against MPC -------------------------------------------------

#: The Table 2-3 cases: the paper's PID, and the MPC with Table 1's horizon and the DARE terminal cost.
CONTROLLERS = {
    "PID": {"controller": "pid"},
    "MPC": {"controller": "mpc", "horizon": published.TABLE1_HORIZON, "terminal": "dare"},
}
STEP = {"study": "step_response", "reference": "step", "disturbance": "none", "plant": "linear"}
CHIRP = {"study": "chirp_tracking", "reference": "chirp", "disturbance": "none", "plant": "linear"}
STEP_TITLES = {
    "rise_time_s": "Rise time (s)",
    "settling_time_s": "Settling time (s)",
    "overshoot_pct": "Overshoot (%)",
}


def table2(results: ProfileResults) -> Table:
    """Rise time, settling time, overshoot of the altitude step (summary columns, MATLAB stepinfo)."""
    cells = []
    for name, criteria in CONTROLLERS.items():
        case, note = _pick(results.cases, **STEP, **criteria)
        cells += [
            _cell(results, "2", name, metric, case, _metric(case, metric), paper, STEP["study"], note)
            for metric, paper in published.TABLE2[name].items()
        ]
    table = Table(
        "2",
        "Table 2: altitude step z_r = 1, PID vs MPC",
        list(CONTROLLERS),
        list(STEP_TITLES),
        cells,
        titles=STEP_TITLES,
    )
    table.notes.append(_largest_differences(cells, table.rows))
    return _finish(table, results, STEP["study"])


def table3(results: ProfileResults) -> Table:
    """Altitude RMSE on the chirp z_r = 1 + sin(0.1 t^2), and how much the MPC reduces it."""
    cells, picked = [], {}
    for name, criteria in CONTROLLERS.items():
        picked[name], note = _pick(results.cases, **CHIRP, **criteria)
        cells.append(
            _cell(
                results,
                "3",
                name,
                "rmse",
                picked[name],
                _metric(picked[name], "rmse_z"),
                published.TABLE3[name],
                CHIRP["study"],
                note,
            )
        )
    pid, mpc = (cell.value for cell in cells)
    reduction = 100.0 * (pid - mpc) / pid if is_number(pid) and is_number(mpc) and pid else None
    both = [cell for cell in cells if cell.status != MISSING]
    cells.append(
        Cell(
            "3",
            "reduction_pct",
            "rmse",
            reduction,
            published.TABLE3_REDUCTION_PCT,
            results.profile,
            CHIRP["study"],
            "+".join(c.case_id for c in both),
            MISSING if len(both) < 2 else next((c.status for c in both if c.status != "ok"), "ok"),
            "100 (PID - MPC) / PID; the paper prints 71 % rounded",
        )
    )
    table = Table(
        "3",
        "Table 3: altitude RMSE on the chirp z_r = 1 + sin(0.1 t^2)",
        ["PID", "MPC", "reduction_pct"],
        ["rmse"],
        cells,
        titles={"rmse": "RMSE (m)", "reduction_pct": "Reduction (%)"},
    )
    table.notes.append(_largest_differences(cells, table.rows))
    return _finish(table, results, CHIRP["study"])


# --- Table 4: horizon sweep on the 3-D path ------------------------------------------------------------

SWEEP = {
    "study": "horizon_sweep",
    "controller": "mpc",
    "reference": "path3d",
    "terminal": "dare",
    "disturbance": "none",
    "plant": "linear",
}
TABLE4_METRICS = dict(zip(published.TABLE4_ROWS, ("rmse_x", "rmse_y", "rmse_z", "rmse_norm"), strict=False))


def table4(results: ProfileResults) -> Table:
    """RMSE per direction and their norm on the path of eqs. 6.2-6.4, for N = 10 ... 4."""
    cells = []
    for horizon, paper_values in published.TABLE4.items():
        case, note = _pick(results.cases, **SWEEP, horizon=horizon)
        cells += [
            _cell(
                results,
                "4",
                row,
                str(horizon),
                case,
                _metric(case, TABLE4_METRICS[row]),
                paper,
                SWEEP["study"],
                note,
            )
            for row, paper in zip(published.TABLE4_ROWS, paper_values, strict=False)
        ]
    columns = [str(horizon) for horizon in published.TABLE4]
    table = Table(
        "4",
        "Table 4: RMSE (m) per direction on the 3-D path, horizon N",
        list(published.TABLE4_ROWS),
        columns,
        cells,
        titles={column: f"N = {column}" for column in columns},
    )
    table.notes += [
        _largest_differences(cells, table.rows),
        "SPEC 6: no reading we found reproduces Table 4 (neither profile is expected to).",
    ]
    return _finish(table, results, SWEEP["study"])


# --- disturbance rejection --------------------------------------------------------------------------------

DISTURBANCE = {"study": "disturbance", "controller": "mpc", "reference": "hover"}
DISTURBANCE_TITLES = {
    "peak_deviation_m": "Peak deviation (m)",
    "peak_time_s": "at t (s)",
    "settling_time_s": "Settled at t (s)",
    "final_deviation_m": "Final deviation (m)",
    "max_abs_u": "max |u_i| (N)",
}


def disturbance_response(trajectory: Trajectory) -> dict[str, float]:
    """The position error e_k = ||p_k - p_ref_k|| (m) of a disturbed hover:

    - ``peak_deviation_m``: max e_k; ``peak_time_s``: the first sample time reaching it;
    - ``settling_time_s``: MATLAB stepinfo's settling time of e read as a step from its peak to its
      final value: the last exit from |e - e_final| <= 2 % (e_peak - e_final) (``metrics.step_info``);
    - ``final_deviation_m``: e at the last sample. All NaN for an empty trajectory.
    """
    error = np.linalg.norm(trajectory.outputs[:, :3] - trajectory.reference[:, :3], axis=1)
    if error.size == 0:
        return dict.fromkeys(
            ("peak_deviation_m", "peak_time_s", "settling_time_s", "final_deviation_m"), math.nan
        )
    k = int(np.argmax(error))
    settling = metrics.step_info(trajectory.time, error, y_initial=float(error[k])).settling_time_s
    return {
        "peak_deviation_m": float(error[k]),
        "peak_time_s": float(trajectory.time[k]),
        "settling_time_s": settling,
        "final_deviation_m": float(error[-1]),
    }


def disturbance_table(results: ProfileResults) -> Table:
    """Per disturbance of the ``disturbance`` study: error peak, recovery (from the MCAP log), max |u|."""
    cases = _select(results.cases, **DISTURBANCE)
    cells, rows = [], []
    for _, case in cases.iterrows():
        row = str(case["disturbance"])
        rows.append(row)
        log = results.log(case["case_id"])
        response = disturbance_response(to_trajectory(log)) if not isinstance(log, str) else {}
        note = "" if response else f"no log: {log}"
        for column in DISTURBANCE_TITLES:
            value = _metric(case, column) if column == "max_abs_u" else _number(response.get(column))
            cells.append(_cell(results, "disturbance", row, column, case, value, note=note))
    table = Table(
        "disturbance",
        "Disturbance rejection: hover at (0, 0, 1), force pulse for 5 s <= t < 6 s",
        rows,
        list(DISTURBANCE_TITLES),
        cells,
        titles=DISTURBANCE_TITLES,
        notes=["The paper shows this only as figure 8 (no numbers to compare)."],
    )
    return _finish(table, results, DISTURBANCE["study"])


# --- stability --------------------------------------------------------------------------------------------

STABILITY_TITLES = {
    "status": "status",
    "samples": "samples",
    "vstar_increases": "V* increases",
    "vstar_max_increase": "largest V* increase",
    "lyapunov_violations": "Lyapunov violations",
    "lyapunov_worst": "worst V*(k+1) - V*(k) + l",
}


def _stability_cases(results: ProfileResults) -> pd.DataFrame:
    return _select(results.cases, study="stability", controller="mpc")


def stability_table(results: ProfileResults) -> Table:
    """Per case of the ``stability`` study: status, V* increases and the Lyapunov decrease check."""
    cases = _stability_cases(results)
    cells, rows = [], []
    for _, case in cases.iterrows():
        row = f"{case['terminal']} {case['reference']} N={_metric(case, 'horizon')}"
        rows.append(row)
        cells += [
            _cell(results, "stability", row, column, case, _metric(case, column))
            for column in STABILITY_TITLES
        ]
    table = Table(
        "stability",
        "Stability: V*(k) and the Lyapunov decrease check (section 5)",
        rows,
        list(STABILITY_TITLES),
        cells,
        titles=STABILITY_TITLES,
        notes=[
            "V* increases: steps with V*(k+1) > V*(k). The Lyapunov check V*(k+1) - V*(k) + l <= tol "
            "certifies stability only for regulation to a fixed point (hover rows); on a path it "
            "counts tracking effort. Values of diverged cases stop at the divergence."
        ],
    )
    return _finish(table, results, "stability")


def diverged_table(results: ProfileResults) -> Table:
    """How many ``stability`` cases diverged (or were lost), per terminal weight and horizon."""
    cases = _stability_cases(results)
    terminals = list(dict.fromkeys(cases["terminal"].astype(str)))
    horizons = sorted({int(h) for h in cases["horizon"].dropna()})
    groups = {
        (terminal, horizon): group
        for terminal in terminals
        for horizon in horizons
        if not (group := cases[(cases["terminal"] == terminal) & (cases["horizon"] == horizon)]).empty
    }
    sizes = {len(group) for group in groups.values()}
    cells = []
    for (terminal, horizon), group in groups.items():
        diverged = group[group["status"].isin(STOPPED_STATUSES)]
        cells.append(
            Cell(
                "diverged",
                terminal,
                str(horizon),
                int(len(diverged)),
                None,
                results.profile,
                "stability",
                ";".join(diverged["case_id"]),
                note="" if len(sizes) == 1 else f"of {len(group)} cases",
            )
        )
    columns = [str(horizon) for horizon in horizons]
    references = ", ".join(dict.fromkeys(cases["reference"].astype(str)))
    table = Table(
        "diverged",
        "Diverged stability cases per terminal weight and horizon",
        terminals,
        columns,
        cells,
        titles={column: f"N = {column}" for column in columns},
        notes=[
            f"Each cell: diverged or lost cases out of {sizes.pop()} (references {references})."
            if len(sizes) == 1
            else ""
        ],
    )
    return _finish(table, results, "stability")


TABLE_BUILDERS = (table1, table2, table3, table4, disturbance_table, stability_table, diverged_table)


def build_tables(results: ProfileResults) -> list[Table]:
    return [build(results) for build in TABLE_BUILDERS]
