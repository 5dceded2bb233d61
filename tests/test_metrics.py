"""Metrics: hand-computed cases, paper Table 4, closed-form 2nd-order steps, python-control."""

import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from quadstudy.analysis import metrics
from quadstudy.analysis.metrics import step_info
from quadstudy.report.published import (
    TABLE4,  # the paper's Table 4: N -> (X, Y, Z, Norm), three decimals
)

# --- RMSE -----------------------------------------------------------------------------------------


def test_rmse_counts_every_sample_including_k0():
    t = np.arange(101) * 0.2
    error = np.zeros(101)
    error[0] = 2.0  # only the initial sample is off: it must count, and count once in 101
    assert metrics.rmse(t + error, t) == pytest.approx(2.0 / math.sqrt(101), rel=1e-12)
    assert metrics.rmse([1.0, 2.0, 3.0], [1.0, 2.0, 5.0]) == pytest.approx(math.sqrt(4 / 3))
    assert math.isnan(metrics.rmse([], []))


@pytest.mark.parametrize("horizon", TABLE4)
def test_tracking_rmse_norm_matches_table4(horizon):
    ex, ey, ez, norm = TABLE4[horizon]
    rng = np.random.default_rng(horizon)
    reference = rng.normal(size=(101, 4))
    signs = rng.choice([-1.0, 1.0], size=(101, 4))  # |error| constant per axis: RMSE = that value
    outputs = reference + signs * np.array([ex, ey, ez, 0.3])
    result = metrics.tracking_rmse(outputs, reference)
    assert set(result) == {"rmse_x", "rmse_y", "rmse_z", "rmse_psi", "rmse_norm"}
    assert [result["rmse_x"], result["rmse_y"], result["rmse_z"]] == pytest.approx([ex, ey, ez])
    assert result["rmse_psi"] == pytest.approx(0.3)  # psi is reported but not in the norm
    assert result["rmse_norm"] == pytest.approx(norm, abs=6e-4)  # the paper rounds to 3 decimals


# --- step_info ------------------------------------------------------------------------------------


def test_step_info_hand_computed_interpolation():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    y = np.array([0.0, 0.5, 1.2, 0.9, 1.0])
    info = step_info(t, y)
    # 10 %: between (0, 0) and (1, 0.5) at 0.2; 90 %: between (1, 0.5) and (2, 1.2) at 1 + 4/7.
    assert info.rise_time_s == pytest.approx(1 + 4 / 7 - 0.2, rel=1e-12)
    # Last sample outside |y - 1| <= 0.02 is (3, 0.9); the line to (4, 1.0) meets 0.98 at 3.8.
    assert info.settling_time_s == pytest.approx(3.8, rel=1e-12)
    assert info.overshoot_pct == pytest.approx(20.0)
    assert info.undershoot_pct == 0.0
    assert (info.peak, info.peak_time_s) == (1.2, 2.0)


def test_step_info_is_invariant_to_offset_scale_and_sign():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    y = np.array([0.0, 0.5, 1.2, 0.9, 1.0])
    base = step_info(t, y)
    for offset, scale in [(2.0, 3.0), (-1.0, -0.5)]:
        info = step_info(t, offset + scale * y, y_initial=offset)
        assert info.rise_time_s == pytest.approx(base.rise_time_s)
        assert info.settling_time_s == pytest.approx(base.settling_time_s)
        assert info.overshoot_pct == pytest.approx(base.overshoot_pct)


def test_step_info_undershoot_and_settled_from_start():
    t = np.arange(5.0)
    assert step_info(t, [0.0, -0.3, 0.4, 1.0, 1.0]).undershoot_pct == pytest.approx(30.0)
    info = step_info(t, [1.0, 1.01, 0.99, 1.0, 1.0])  # inside the 2 % band throughout
    assert (info.settling_time_s, info.rise_time_s) == (0.0, 0.0)
    assert info.overshoot_pct == pytest.approx(1.0)


def test_step_info_degenerate_signals_give_nan():
    t = np.arange(4.0)
    flat = step_info(t, np.zeros(4))  # y_final == y_initial
    assert all(math.isnan(v) for v in (flat.rise_time_s, flat.settling_time_s, flat.overshoot_pct))
    assert (flat.peak, flat.peak_time_s) == (0.0, 0.0)
    unreached = step_info(t, [0.0, 0.5, 0.8, 1.0], rise_limits=(0.1, 1.1))
    assert math.isnan(unreached.rise_time_s)
    assert math.isnan(step_info([], []).peak)


def _second_order_step(zeta, wn, t):
    """Closed-form unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1."""
    wd = wn * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + math.acos(zeta))


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.5, 0.7, 0.9])
def test_step_info_second_order_closed_form(zeta):
    wn = 2.0
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 40.0 / (zeta * wn), 40001)  # long enough to settle to 1e-17
    info = step_info(t, _second_order_step(zeta, wn, t))
    dt = t[1]

    overshoot = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert info.overshoot_pct == pytest.approx(overshoot, rel=1e-5)  # peak between samples
    assert info.peak_time_s == pytest.approx(math.pi / wd, abs=dt)

    def y_minus(level):
        return lambda s: _second_order_step(zeta, wn, np.array(s)) - level

    # y rises monotonically on (0, pi/wd): each level has one crossing there.
    rise = brentq(y_minus(0.9), 0.0, math.pi / wd) - brentq(y_minus(0.1), 0.0, math.pi / wd)
    assert info.rise_time_s == pytest.approx(rise, abs=dt**2)

    # The true last exit from the 2 % band, bracketed by the samples and refined by root finding.
    j = np.flatnonzero(np.abs(_second_order_step(zeta, wn, t) - 1) > 0.02)[-1]
    side = np.sign(_second_order_step(zeta, wn, t[j]) - 1)
    settling = brentq(y_minus(1 + side * 0.02), t[j], t[j + 1])
    assert info.settling_time_s == pytest.approx(settling, abs=dt**2)


def test_step_info_matches_python_control_where_crossings_are_samples():
    # Levels 10 % and 90 % are hit exactly at samples, so interpolation changes nothing.
    t = np.arange(8) * 0.5
    y = np.array([0.0, 0.1, 0.5, 0.9, 1.3, 0.95, 1.05, 1.0])
    ours, theirs = step_info(t, y), control.step_info(y, T=t)
    assert ours.rise_time_s == pytest.approx(theirs["RiseTime"])
    assert ours.overshoot_pct == pytest.approx(theirs["Overshoot"])
    assert (ours.peak, ours.peak_time_s) == (theirs["Peak"], theirs["PeakTime"])
    # python-control takes the first sample inside the band; we interpolate inside that interval.
    assert theirs["SettlingTime"] - 0.5 < ours.settling_time_s <= theirs["SettlingTime"]


@pytest.mark.parametrize(
    "sys",
    [
        control.tf([4, 4], [1, 4, 4]),  # the paper's PID altitude loop (SPEC section 3)
        control.tf([1, 5, 5], [1, 1.65, 5, 6.5, 2]),  # MATLAB's stepinfo documentation example
        control.tf([-1, 1], [1, 1, 1]),  # non-minimum phase: undershoot
        -control.tf([1], [1, 0.6, 1]),  # negative step
    ],
)
def test_step_info_matches_python_control_on_dense_samples(sys):
    t = np.linspace(0.0, 60.0, 120001)
    _, y = control.step_response(sys, t)
    dt = t[1]
    ours, theirs = step_info(t, y), control.step_info(y, T=t)
    assert ours.rise_time_s == pytest.approx(theirs["RiseTime"], abs=dt)
    assert ours.settling_time_s == pytest.approx(theirs["SettlingTime"], abs=dt)
    assert ours.overshoot_pct == pytest.approx(theirs["Overshoot"], rel=1e-6, abs=1e-9)
    assert ours.undershoot_pct == pytest.approx(theirs["Undershoot"], rel=1e-6, abs=1e-9)
    assert (ours.peak, ours.peak_time_s) == (theirs["Peak"], theirs["PeakTime"])


# --- value function, Lyapunov check, solve times --------------------------------------------------


def test_value_function_stats_counts_increases_and_skips_nan():
    cost = np.array([10.0, 8.0, 9.0, 9.0, np.nan, 12.0, 7.0, 7.5, 7.0])
    # Pairs with a NaN (9 -> NaN -> 12) are not compared; increases: 8 -> 9 and 7 -> 7.5.
    assert metrics.value_function_stats(cost) == {"vstar_increases": 2, "vstar_max_increase": 1.0}


def test_value_function_stats_tolerance_and_edge_cases():
    roundoff = np.array([1e6, 1e6 * (1 + 1e-12), 5e5])  # below 1e-9 relative: not an increase
    expected = {"vstar_increases": 0, "vstar_max_increase": 0.0}
    assert metrics.value_function_stats(roundoff) == expected
    assert metrics.value_function_stats([3.0, 2.0, 1.0])["vstar_max_increase"] == 0.0
    no_cost = metrics.value_function_stats(np.full(5, np.nan))  # a PID has no V*
    assert no_cost["vstar_increases"] == 0 and math.isnan(no_cost["vstar_max_increase"])


def test_lyapunov_violations():
    cost = np.array([10.0, 7.0, 6.5, 6.6, np.nan, 1.0])
    stage = np.array([2.0, 0.5, 0.2, 0.1, 0.1, 0.0])
    # k = 0: -3 + 2 = -1; k = 1: -0.5 + 0.5 = 0; k = 2: 0.1 + 0.2 = 0.3; k = 3, 4 touch the NaN.
    result = metrics.lyapunov_violations(cost, stage, tol=1e-9)
    assert result["lyapunov_violations"] == 1
    assert result["lyapunov_worst"] == pytest.approx(0.3)
    assert metrics.lyapunov_violations(cost, stage, tol=0.5)["lyapunov_violations"] == 0
    empty = metrics.lyapunov_violations(np.full(3, np.nan), np.zeros(3), tol=0.0)
    assert empty["lyapunov_violations"] == 0 and math.isnan(empty["lyapunov_worst"])


def test_value_function_checks_scale_the_lyapunov_tolerance_by_the_largest_cost():
    # tol = 1e-6 * 2e6 = 2: k = 0 gives -1 + 2.5 = 1.5, within it (an absolute 1e-6 would count it)
    big = metrics.value_function_checks([2e6, 2e6 - 1.0, 2e6 - 3.0], [2.5, 1.5, np.nan], 1e-6)
    assert big == {
        "vstar_increases": 0,
        "vstar_max_increase": 0.0,
        "lyapunov_violations": 0,
        "lyapunov_worst": 1.5,
    }
    small = metrics.value_function_checks([0.5, 0.25], [0.25 + 1e-5, 0.0], 1e-6)  # tol = 1e-6 * max(1, 0.5)
    assert small["lyapunov_violations"] == 1 and small["lyapunov_worst"] == pytest.approx(1e-5)
    # an infinite V* makes the tolerance infinite; its pairs are not checked, the finite one is
    infinite = metrics.value_function_checks([1.0, np.inf, 2.0, 1.0], [0.0, 0.0, 5.0, np.nan], 1e-6)
    assert (infinite["lyapunov_violations"], infinite["lyapunov_worst"]) == (0, 4.0)
    assert (infinite["vstar_increases"], infinite["vstar_max_increase"]) == (0, 0.0)


def test_solve_time_percentiles():
    times = np.append(np.arange(1.0, 101.0), np.nan)  # 1..100 us and one missing entry
    result = metrics.solve_time_percentiles(times)
    assert result == pytest.approx({"solve_time_p50_us": 50.5, "solve_time_p99_us": 99.01})
    assert all(math.isnan(v) for v in metrics.solve_time_percentiles([]).values())
