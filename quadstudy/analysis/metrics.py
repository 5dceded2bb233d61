"""Metrics of one trajectory: tracking RMSE, step characteristics, value-function and solver stats.

Pure numpy functions of sampled arrays (``Trajectory`` fields, SPEC section 5). NaN marks a metric
that is undefined for the data (no MPC cost, a flat step, ...); no function raises on such data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from quadstudy.results.trajectory import OUTPUT_NAMES

#: ``tracking_rmse``'s keys: the RMSE of each output, then the position norm.
OUTPUT_RMSE_COLUMNS = tuple(f"rmse_{name}" for name in OUTPUT_NAMES)
TRACKING_COLUMNS = (*OUTPUT_RMSE_COLUMNS, "rmse_norm")


def rmse(signal: np.ndarray, reference: np.ndarray) -> float:
    """Root mean square error sqrt(mean((signal - reference)^2)) over every sample.

    signal, reference: (K,) in the same unit; the result is in that unit. SPEC section 5 counts
    all samples k = 0..K-1, including k = 0 (101 samples for the paper). NaN when K = 0.
    """
    error = np.asarray(signal, dtype=float) - np.asarray(reference, dtype=float)
    return float(np.sqrt(np.mean(error**2))) if error.size else float("nan")


def squared_errors(signal: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(n, K) squared errors (signal - reference)^2 of (K, n) arrays, one C-contiguous row per column.

    numpy sums a contiguous row as it sums the same 1-D column (pairwise summation), so a row's mean
    (``tracking_rmse_of_squares``) has ``rmse``'s bits for that column.
    """
    error = np.subtract(np.asarray(signal, dtype=float).T, np.asarray(reference, dtype=float).T, order="C")
    return np.square(error, out=error)


def tracking_rmse(outputs: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """Per-output RMSE of a tracking case and its norm (paper Tables 3-4, SPEC section 5).

    outputs, reference: (K, 4) columns (x, y, z, psi) in m, m, m, rad (``Trajectory.outputs`` and
    ``Trajectory.reference``). The psi error is not wrapped. Returns:

    - ``rmse_x``, ``rmse_y``, ``rmse_z`` (m), ``rmse_psi`` (rad): ``rmse`` of each column.
    - ``rmse_norm`` (m): sqrt(rmse_x^2 + rmse_y^2 + rmse_z^2), Table 4's "Norm" (psi excluded).
    """
    return tracking_rmse_of_squares(squared_errors(outputs, reference))


def tracking_rmse_of_squares(squares: np.ndarray) -> dict[str, float]:
    """``tracking_rmse`` from the (4, K) ``squared_errors`` of the outputs, or of the K samples kept
    (``squares[:, kept]``); all NaN for K = 0."""
    samples = squares.shape[1]
    if samples == 0:
        return dict.fromkeys(TRACKING_COLUMNS, float("nan"))
    squares = np.ascontiguousarray(squares)  # C order: squares[:, mask] is not, and its rows sum otherwise
    rms = np.sqrt(np.add.reduce(squares, axis=1) / samples)  # np.mean's sum and division, per row
    position = rms[:3]
    result = dict(zip(OUTPUT_RMSE_COLUMNS, rms.tolist(), strict=True))
    result["rmse_norm"] = math.sqrt(position.dot(position))  # np.linalg.norm's sqrt(x . x), unchecked
    return result


@dataclass(frozen=True)
class StepInfo:
    """Step-response characteristics (MATLAB ``stepinfo`` fields; see ``step_info``).

    rise_time_s: RiseTime, s. settling_time_s: SettlingTime, s (absolute, on the axis of t).
    overshoot_pct, undershoot_pct: Overshoot, Undershoot, percent of |y_final - y_initial|.
    peak: Peak, max |y| (unit of y). peak_time_s: PeakTime, s (first sample reaching the peak).
    """

    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    undershoot_pct: float
    peak: float
    peak_time_s: float


def _first_reach(t: np.ndarray, e: np.ndarray, level: float) -> float:
    """Time e first reaches level (e[i-1] < level <= e[i]), interpolated linearly; NaN if never."""
    reached = np.flatnonzero(e >= level)
    if reached.size == 0:
        return float("nan")
    i = reached[0]
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (level - e[i - 1]) / (e[i] - e[i - 1]) * (t[i] - t[i - 1]))


SETTLING_THRESHOLD = 0.02  # step_info's settling band, a fraction of |y_final - y_initial|
RISE_LIMITS = (0.1, 0.9)  # step_info's rise levels, fractions of the step


def rise_interval(
    t: np.ndarray, y: np.ndarray, y_initial: float = 0.0, rise_limits: tuple[float, float] = RISE_LIMITS
) -> tuple[float, float]:
    """(t_lo, t_hi) s: the first times the normalised response (``step_info``) reaches
    rise_limits[0] and rise_limits[1]; rise_time_s = t_hi - t_lo. NaN where never reached or
    without a step (y[-1] == y_initial)."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    step = y[-1] - y_initial if y.size else 0.0
    if step == 0 or not np.isfinite(step):
        return float("nan"), float("nan")
    e = (y - y_initial) / step
    return _first_reach(t, e, rise_limits[0]), _first_reach(t, e, rise_limits[1])


def step_info(
    t: np.ndarray,
    y: np.ndarray,
    y_initial: float = 0.0,
    settling_threshold: float = SETTLING_THRESHOLD,
    rise_limits: tuple[float, float] = RISE_LIMITS,
) -> StepInfo:
    """Step characteristics of sampled data, MATLAB ``stepinfo(y, t)`` semantics (SPEC section 5).

    t: (K,) sample times, s, increasing. y: (K,) response. y_initial: the value before the step
    (MATLAB's yinit, default 0); y_final = y[-1] (MATLAB's default yfinal for data). Everything is
    computed on the normalised response e = (y - y_initial) / (y_final - y_initial), which goes
    from 0 towards 1 for a step of either sign:

    - rise_time_s = t_hi - t_lo, where t_lo (t_hi) is the first time e reaches rise_limits[0]
      (rise_limits[1]): the first sample i with e[i] >= level, linearly interpolated between
      samples i-1 and i (t[0] if e[0] is already there). NaN if a level is never reached.
    - settling_time_s: the last exit from the band |e - 1| <= settling_threshold, i.e.
      |y - y_final| <= settling_threshold |y_final - y_initial|: with j the last sample outside, the
      time the line from (t[j], e[j]) to (t[j+1], e[j+1]) crosses the band edge 1 +- threshold on
      e[j]'s side; t[0] if no sample is outside.
    - overshoot_pct = 100 max(0, max(e) - 1); for a rising step 100 (max y - y_final) /
      (y_final - y_initial).
    - undershoot_pct = 100 max(0, -min(e)): how far y first goes the wrong way.
    - peak = max |y| and peak_time_s its first time (MATLAB's Peak, PeakTime; not normalised).

    Older MATLAB releases (documentation up to R2021a) measured the settling band against the peak
    error max|y - y_final| instead of |y_final - y_initial|, and found a rise level as the first
    sign change of y - level; both agree with the above for a step that starts at y_initial with
    no undershoot. python-control's ``step_info`` does not interpolate: it takes the first sample
    at or past each level and the first sample after the last exit.

    If y_final == y_initial (or is not finite) every field except peak and peak_time_s is NaN;
    all are NaN for K = 0.
    """
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    nan = float("nan")
    if y.size == 0:
        return StepInfo(nan, nan, nan, nan, nan, nan)
    i_peak = int(np.argmax(np.abs(y)))
    peak, peak_time = float(abs(y[i_peak])), float(t[i_peak])
    step = y[-1] - y_initial
    if step == 0 or not np.isfinite(step):
        return StepInfo(nan, nan, nan, nan, peak, peak_time)
    e = (y - y_initial) / step
    low, high = rise_interval(t, y, y_initial, rise_limits)
    rise = high - low
    outside = np.flatnonzero(np.abs(e - 1.0) > settling_threshold)
    if outside.size == 0:
        settling = float(t[0])
    else:  # e[-1] == 1 is inside the band, so j + 1 exists and e[j + 1] != e[j]
        j = outside[-1]
        edge = 1.0 + np.sign(e[j] - 1.0) * settling_threshold
        settling = float(t[j] + (edge - e[j]) / (e[j + 1] - e[j]) * (t[j + 1] - t[j]))
    overshoot = 100.0 * max(0.0, float(e.max()) - 1.0)
    undershoot = 100.0 * max(0.0, -float(e.min()))
    return StepInfo(float(rise), settling, overshoot, undershoot, peak, peak_time)


class _ValueSteps(NamedTuple):  # not a frozen dataclass: made per case, a tuple costs a third
    """V*'s steps, found once for both value-function checks.

    magnitude: (K,) |V*(k)|. finite: (K,) V*(k) is finite. valid: (K-1,) both V*(k) and V*(k+1)
    are finite. increments: V*(k+1) - V*(k) on the valid pairs.
    """

    magnitude: np.ndarray
    finite: np.ndarray
    valid: np.ndarray
    increments: np.ndarray

    @classmethod
    def of(cls, cost: np.ndarray) -> _ValueSteps:
        cost = np.asarray(cost, dtype=float)
        finite = np.isfinite(cost)
        valid = finite[:-1] & finite[1:]
        return cls(np.abs(cost), finite, valid, (cost[1:] - cost[:-1])[valid])  # np.diff's subtraction


def value_function_stats(cost: np.ndarray) -> dict[str, float]:
    """How often and how much the optimal cost V*(k) increased (SPEC section 5, paper section 5).

    cost: (K,) V*(k) (``Trajectory.cost``), NaN where the controller has no cost. Only pairs
    (k, k+1) with both V* finite count. An increase is V*(k+1) > V*(k) + tol with
    tol = 1e-9 max_k |V*(k)| + 1e-12, so solver round-off is not counted. Returns:

    - ``vstar_increases``: the number of increases (0 when there is no cost).
    - ``vstar_max_increase``: the largest counted V*(k+1) - V*(k) (cost unit); 0.0 if none;
      NaN if there is no finite pair (no cost: a PID, or a case that stopped at once).
    """
    return _vstar_increases(_ValueSteps.of(cost))


def lyapunov_violations(cost: np.ndarray, stage_cost: np.ndarray, tol: float) -> dict[str, float]:
    """Lyapunov decrease check V*(k+1) - V*(k) + l(x_k, u_k) <= tol (paper eq. 5.2, SPEC section 5).

    cost: (K,) V*(k); stage_cost: (K,) l(x_k, u_k) (``Trajectory.stage_cost``); tol: absolute, in
    the cost unit. Checked for k = 0..K-2 where all three terms are finite. It is a stability
    certificate only for regulation to a fixed point. Returns:

    - ``lyapunov_violations``: the number of k with left-hand side > tol.
    - ``lyapunov_worst``: the largest left-hand side (cost unit); NaN if no k can be checked.
    """
    return _lyapunov_check(_ValueSteps.of(cost), stage_cost, tol)


def value_function_checks(
    cost: np.ndarray, stage_cost: np.ndarray, relative_tolerance: float
) -> dict[str, float]:
    """``value_function_stats`` and ``lyapunov_violations`` of one trajectory, V*'s steps found once.

    cost, stage_cost: (K,) as there. The Lyapunov tol is relative_tolerance max(1, max_k |V*(k)|),
    the max over the V* that are not NaN (an infinite V* makes tol infinite; tol = relative_tolerance
    when no V* is finite). Returns both functions' keys.
    """
    steps = _ValueSteps.of(cost)
    scale = float(np.fmax.reduce(steps.magnitude)) if steps.finite.any() else 0.0  # np.nanmax's reduction
    return {
        **_vstar_increases(steps),
        **_lyapunov_check(steps, stage_cost, relative_tolerance * max(scale, 1.0)),
    }


def _vstar_increases(steps: _ValueSteps) -> dict[str, float]:
    increments = steps.increments
    if increments.size == 0:
        return {"vstar_increases": 0, "vstar_max_increase": float("nan")}
    tol = 1e-9 * float(steps.magnitude[steps.finite].max()) + 1e-12
    increases = increments[increments > tol]
    return {
        "vstar_increases": int(increases.size),
        "vstar_max_increase": float(increases.max()) if increases.size else 0.0,
    }


def _lyapunov_check(steps: _ValueSteps, stage_cost: np.ndarray, tol: float) -> dict[str, float]:
    lhs = steps.increments + np.asarray(stage_cost, dtype=float)[:-1][steps.valid]
    lhs = lhs[np.isfinite(lhs)]
    return {
        "lyapunov_violations": int(np.count_nonzero(lhs > tol)),
        "lyapunov_worst": float(lhs.max()) if lhs.size else float("nan"),
    }


def solve_time_percentiles(solve_time_us: np.ndarray) -> dict[str, float]:
    """Median and 99th percentile of the controller's per-step wall time.

    solve_time_us: (K,) microseconds (``Trajectory.solve_time_us``); non-finite entries ignored.
    Percentiles use numpy's default linear interpolation between order statistics. Returns
    ``solve_time_p50_us`` and ``solve_time_p99_us`` (us), NaN when no time is finite.
    """
    times = np.asarray(solve_time_us, dtype=float)
    times = times[np.isfinite(times)]
    if times.size == 0:
        return {"solve_time_p50_us": float("nan"), "solve_time_p99_us": float("nan")}
    times.sort()  # in place: the mask made a copy
    p50, p99 = _percentiles(times.tolist(), (0.5, 0.99))  # Python floats: the same IEEE operations, cheaper
    return {"solve_time_p50_us": p50, "solve_time_p99_us": p99}


def _percentiles(ordered: list[float], quantiles: tuple[float, ...]) -> list[float]:
    """Quantiles of sorted data by linear interpolation between order statistics (numpy's default
    method; ``np.percentile`` costs 50 us of checks on a case's few values)."""
    values = []
    for q in quantiles:
        position = q * (len(ordered) - 1)
        below = int(position)
        above = min(below + 1, len(ordered) - 1)
        values.append(float(ordered[below] + (position - below) * (ordered[above] - ordered[below])))
    return values
