"""One summary row per case (``summary.csv``): its axes, tracking and step metrics, solver counts."""

from __future__ import annotations

import json
import math

import numpy as np

from quadstudy.analysis import metrics
from quadstudy.controllers.statuses import NO_QP, STEP_STATUSES, USABLE_STEPS
from quadstudy.results.trajectory import Trajectory
from quadstudy.study.case import CaseSpec
from quadstudy.vehicle.plant_specs import plant_label

#: Columns that measure this machine's speed rather than the case; they differ between two runs.
TIMING_COLUMNS = ("solve_time_p50_us", "solve_time_p99_us")
#: Lyapunov decrease tolerance: relative to the largest V* of the case (SPEC section 5).
LYAPUNOV_RELATIVE_TOLERANCE = 1e-6


def case_columns(case: CaseSpec) -> dict:
    """What identifies the case: ids, axis labels and the resolved values the report selects on."""
    controller = case.controller
    is_mpc = controller.kind == "mpc"
    return {
        "case_id": case.id,
        "study": case.study,
        "profile": case.profile,
        "controller": controller.kind,
        "horizon": controller.horizon if is_mpc else None,
        "terminal": controller.terminal if is_mpc else None,
        "cost": controller.cost if is_mpc else None,
        "backend": controller.backend if is_mpc else None,
        "reference": case.reference.kind,
        "disturbance": case.axes.get("disturbance", "none" if not case.disturbances else "custom"),
        "plant": plant_label(case.plant),
        "mass": case.vehicle.mass,
        "model_mass": case.model_vehicle.mass,
        "seed": case.seed,
        "labels": ";".join(f"{axis}={label}" for axis, label in case.axes.items()),
    }


def summarize(case: CaseSpec, trajectory: Trajectory) -> dict:
    """The summary row of one case (SPEC section 5 metrics; NaN where a metric does not apply)."""
    row = case_columns(case)
    row.update(status=trajectory.status, message=trajectory.message, samples=trajectory.samples)
    outputs = trajectory.outputs  # once: each read copies the state's columns
    squares = metrics.squared_errors(outputs, trajectory.reference)
    row.update(metrics.tracking_rmse_of_squares(squares))
    row.update(step_columns(case, trajectory.time, outputs))
    row["max_abs_u"] = float(np.abs(trajectory.input).max()) if trajectory.samples else np.nan
    row.update(reference_columns(case, trajectory.time, squares, row["rmse_norm"]))
    row.update(solver_columns(trajectory))
    row.update(metrics.solve_time_percentiles(trajectory.solve_time_us))
    row.update(
        metrics.value_function_checks(trajectory.cost, trajectory.stage_cost, LYAPUNOV_RELATIVE_TOLERANCE)
    )
    return row


def reference_columns(case: CaseSpec, time: np.ndarray, squares: np.ndarray, rmse_norm: float) -> dict:
    """Where the reference asks for more than the vehicle has (``vehicle/flatness.py``): from when (s),
    which limit, and the peak thrust it needs (in m g), NaN, 'none' and NaN when it never does; and
    ``rmse_norm_feasible`` (m), the RMSE norm over the logged samples before that time (all of them
    when the reference never asks too much; NaN without one).

    time: (K,) sample times (s); squares: (4, K) ``metrics.squared_errors`` of the outputs; rmse_norm:
    the norm of their RMSEs over all K samples, which is ``rmse_norm_feasible`` when all are feasible.
    """
    short = case.reference_shortfall()
    feasible = time < (np.inf if short is None else short.first_s)
    rmse = (
        rmse_norm if feasible.all() else metrics.tracking_rmse_of_squares(squares[:, feasible])["rmse_norm"]
    )
    if short is None:
        return {
            "reference_short_from_s": np.nan,
            "reference_short_of": "none",
            "reference_peak_thrust_g": np.nan,
            "rmse_norm_feasible": rmse,
        }
    return {
        "reference_short_from_s": short.first_s,
        "reference_short_of": short.what,
        "reference_peak_thrust_g": short.peak_g,
        "rmse_norm_feasible": rmse,
    }


def step_columns(case: CaseSpec, time: np.ndarray, outputs: np.ndarray) -> dict:
    """Rise, settling, overshoot of the stepped axis (step references only; MATLAB stepinfo).

    time: (K,) sample times (s); outputs: (K, 4) ``Trajectory.outputs``.
    """
    names = ("rise_time_s", "settling_time_s", "overshoot_pct")
    reference = case.reference
    if reference.kind != "step" or len(time) < 2:
        return dict.fromkeys(names, np.nan)
    axis = {"x": 0, "y": 1, "z": 2, "psi": 3}[reference.axis]
    start = reference.initial[axis]
    info = metrics.step_info(time, outputs[:, axis], y_initial=start)
    return {name: getattr(info, name) for name in names}


def solver_columns(trajectory: Trajectory) -> dict:
    """How the controller's steps went: steps with an active constraint, steps that ran a QP, steps
    that applied a fallback (any status but a usable one or ``none``), and a count per step status."""
    statuses = list(trajectory.solver_status)  # list.count per known status: a C scan each, no Counter
    counts = {status: statuses.count(status) for status in STEP_STATUSES}
    answered = sum(counts[status] for status in USABLE_STEPS) + counts[NO_QP]
    return {
        "constraint_active_steps": int(np.count_nonzero(trajectory.active_constraints > 0)),
        "qp_steps": int(np.count_nonzero(trajectory.qp_solved)),
        "fallback_steps": len(statuses) - answered,
        **{f"n_{status}": n for status, n in counts.items()},
    }


def row_to_json(row: dict) -> str:
    """A summary row as standard JSON text: numpy scalars as numbers, NaN and None as null (CSV writes
    both as an empty cell), an infinity as {"float": "inf"} or {"float": "-inf"}."""
    return _STRICT_JSON.encode(_json_values(row))


def row_from_json(text: str) -> dict:
    """The row ``row_to_json`` wrote (null -> None)."""
    row = json.loads(text)
    if text.find("{", 1) < 0:  # no object inside the row's, so no infinity to restore
        return row
    return {key: float(value["float"]) if isinstance(value, dict) else value for key, value in row.items()}


def row_record(row: dict) -> tuple[str, dict]:
    """``row_to_json(row)`` and ``row_from_json`` of that text, the second without parsing the text when
    it can: JSON reads back str keys and str, int, float, bool and None values as they were written (a
    float's repr gives back its bits), so a row of only those is its own reading; one with another (an
    infinity's object, an instance of a subclass, a list) is read from the text."""
    values = _json_values(row)
    text = _STRICT_JSON.encode(values)
    if _KEY_TYPES.issuperset(map(type, values)) and _JSON_SCALARS.issuperset(map(type, values.values())):
        return text, values
    return text, row_from_json(text)


#: ``json.dumps(..., allow_nan=False)``'s encoder, made once rather than on every call.
_STRICT_JSON = json.JSONEncoder(allow_nan=False)
#: The types JSON writes and reads back as they are (a float only when finite).
_JSON_SCALARS = frozenset({str, int, float, bool, type(None)})
_KEY_TYPES = frozenset({str})  # JSON's only key type


def _json_values(row: dict) -> dict:
    """The row with each value as the JSON text holds it (``_plain``)."""
    return {key: _plain(value) for key, value in row.items()}


def _plain(value):
    kind = type(value)
    if kind in _JSON_SCALARS and (kind is not float or math.isfinite(value)):  # most values: by type first
        return value
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else {"float": str(value)}
    return value
