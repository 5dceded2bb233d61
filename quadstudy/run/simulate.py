"""Closed-loop simulation of one case: sample, measure, control, advance (SPEC section 4).

At every sample k = 0..K-1 the controller sees the (possibly noisy) state x_k and returns the input
held over [t_k, t_k+1); the plant applies any impulse at t_k and advances. A state that turns
non-finite or exceeds the case's divergence limit stops the case with status ``diverged``; a position
error beyond the case's tracking limit (the state itself still within bounds) stops it as ``lost``,
once the error has been within the limit: a reference that starts farther away is flown to first.
"""

from __future__ import annotations

import math
import time as clock
from collections.abc import Callable

import numpy as np

from quadstudy.controllers.base import Controller, StepLog
from quadstudy.results.trajectory import STATE_NAMES, Trajectory
from quadstudy.signals.disturbances import sampled_forces
from quadstudy.study.case import CaseSpec
from quadstudy.vehicle.model import N_INPUTS, N_STATES, LinearModel
from quadstudy.vehicle.plants import make_plant

NO_RATE = np.zeros(0)  # the controller-state input of a controller without a ContinuousLaw
#: |x|^2 below this share of limit^2 puts every entry within the divergence limit, round-off included.
_SURELY_WITHIN = 1.0 - 1e-12


def case_models(case: CaseSpec) -> tuple[LinearModel, LinearModel]:
    """(plant model, controller model) at hover: the case's resolved vehicle and model vehicle."""
    vehicle, model_vehicle = case.vehicle, case.model_vehicle
    plant_model = LinearModel.at_hover(vehicle, case.sample_time)
    if model_vehicle is vehicle or model_vehicle == vehicle:  # (usually one object; pydantic's == is slow)
        return plant_model, plant_model
    return plant_model, LinearModel.at_hover(model_vehicle, case.sample_time)


def measurement_noise(case: CaseSpec, samples: int) -> np.ndarray | None:
    """w(k) (K, 12) drawn from the case seed (eq. 2.21), or None without noise."""
    if case.noise is None:
        return None
    columns = [STATE_NAMES.index(name) for name in case.noise.states]
    noise = np.zeros((samples, N_STATES))
    noise[:, columns] = np.random.default_rng(case.seed).normal(0.0, case.noise.std, (samples, len(columns)))
    return noise


def simulate(case: CaseSpec, controller: Controller | None = None) -> Trajectory:
    """The closed loop of ``case``, with its own controller or, for the benchmark, another one."""
    samples = case.samples
    plant_model, controller_model = case_models(case)
    times = case.sample_time * np.arange(samples)
    forces, impulses = sampled_forces(
        case.disturbances, times, plant_model.params.mass * plant_model.params.gravity
    )
    noise = measurement_noise(case, samples)
    controller = case.controller.build() if controller is None else controller
    log = StepLog.empty(samples)
    x0 = np.asarray(case.initial_vector())
    controller.start(controller_model, case.reference, times, log, x0)
    plant = make_plant(case.plant, plant_model, controller.law)
    law = controller.law
    kicks = kick_steps(impulses)

    states, inputs = np.zeros((samples, N_STATES)), np.zeros((samples, N_INPUTS))
    solve_time = np.zeros(samples)
    augmented = np.concatenate([x0, controller.initial_controller_state()])
    measured = None if noise is None else np.zeros((samples, N_STATES))
    reached, status, message = samples, "ok", ""
    reference = case.reference.outputs(times)
    reference_positions = reference[:, :3]
    position_limit, divergence_limit = case.position_limit, case.divergence_limit
    within = not _lost(x0[:3], reference_positions[0], position_limit)  # lost only after being within
    diverged = divergence_check(divergence_limit)
    bad = diverged(x0)
    if bad:  # the start is already past the limit: nothing to simulate
        reached, status, message = 0, "diverged", f"diverged at t = 0 s: the initial state has {bad}"
    step, kick, advance, now = controller.step, plant.kick, plant.advance, clock.perf_counter_ns
    counts_bound = law is not None and law.bound is not None
    last, x = samples - 1, augmented[:N_STATES]
    for k in range(samples if not bad else 0):
        states[k] = x
        seen = x if noise is None else x + noise[k]
        if measured is not None:
            measured[k] = seen
        started = now()
        action = step(k, seen)
        solve_time[k] = (now() - started - action.setup_ns) * 1e-3
        if action.setup_ns:
            action.setup_ns = 0
        if kicks[k] or action.impulse is not None:
            kick(x, action.impulse, impulses[k])
        inputs[k] = action.u if law is None else law.input(action.u, x, augmented[N_STATES:])
        if counts_bound:  # the plant clips inside the interval: count it at t_k
            log.active_constraints[k] = law.rotors_at_bound(inputs[k])
        if k == last:
            break
        augmented = advance(augmented, action.u, NO_RATE if action.rate is None else action.rate, forces[k])
        x = augmented[:N_STATES]
        bad = diverged(x)
        if bad:
            reached, status = k + 1, "diverged"
            message = f"diverged at t = {_seconds(times[k + 1])} s: {bad}"
            break
        if position_limit is None:  # (no call for a case without a tracking limit)
            continue
        error = _lost(x[:3], reference_positions[k + 1], position_limit)
        if error and within:
            reached, status = k + 1, "lost"
            message = f"lost at t = {_seconds(times[k + 1])} s: {error}"
            break
        within = within or not error
    controller.finish()
    trajectory = _trajectory(
        times, states, inputs, forces, measured, log, solve_time, reference, reached, status, message
    )
    if status == "ok" and not _error_is_finite(trajectory, divergence_limit):  # an RMSE of inf is no result
        trajectory.status = "failed"
        trajectory.message = (
            "the tracking error overflows (its square is not a finite float): the reference is "
            "beyond what the simulation can compare"
        )
    trajectory.solver_settings = controller.solver_settings
    return trajectory


def kick_steps(impulses: np.ndarray) -> list[bool]:
    """Whether the loop kicks the plant at step k (K,), for world impulses (K, 3) N s: at step 0 and
    where the impulse is not zero. A zero impulse changes no velocity but a -0.0 (into +0.0), which
    only the initial state can hold: the plants' next velocities are sums, -0.0 only if every term
    is, which products summed from +0.0 (BLAS, numpy) never are, nor an integrator's x + h k of an x
    that is not -0.0 (rotorpy's kick does nothing). So the kicks skipped change no bit."""
    kicks = impulses.any(axis=1)
    kicks[:1] = True
    return kicks.tolist()  # (a list's item costs less to read than an array's)


def _error_is_finite(trajectory: Trajectory, divergence_limit: float) -> bool:
    """Whether the squared tracking error of every sample is a finite float (what the RMSE needs), for
    a trajectory whose states are all within ``divergence_limit`` (status ok). Each error is then at
    most the limit plus the reference's peak (rounding is monotone): when the square of that bound is
    finite, so are the errors' (one reduction instead of five calls under ``np.errstate``)."""
    bound = divergence_limit + float(np.abs(trajectory.reference).max())
    if bound * bound < math.inf:  # (Python floats overflow to inf without a warning; NaN fails)
        return True
    with np.errstate(all="ignore"):
        return bool(np.isfinite(np.square(trajectory.outputs - trajectory.reference)).all())


def _seconds(t: float) -> str:
    """A time for a message: three decimals, or six significant digits for a huge one."""
    return f"{t:.3f}" if abs(t) < 1e6 else f"{t:.6g}"


def divergence_check(limit: float) -> Callable[[np.ndarray], str]:
    """(x (12,)) -> why x counts as diverged past ``limit``, or '' if it does not (``_divergence``). A
    state within bounds costs one BLAS dot product: a finite |x|^2 below limit^2 (by more than its
    round-off) bounds every entry (a NaN fails the comparison, an infinite entry or an overflowing
    square makes it infinite: both go to the entry-wise checks). BLAS, not numpy: an overflowing
    square raises no floating-point warning, which a case would log."""
    from scipy.linalg.blas import ddot  # loaded with the case's model already

    surely_within = _SURELY_WITHIN * limit * limit

    def check(x: np.ndarray) -> str:
        square = ddot(x, x)
        if square <= surely_within and square != math.inf:
            return ""
        return _divergence(x, limit)

    return check


def _divergence(x: np.ndarray, limit: float) -> str:
    """Why x counts as diverged, or '' if it does not (one reduction for a state within bounds: a
    NaN or infinite peak fails the comparison)."""
    peak = float(np.abs(x).max())
    if peak <= limit and peak != math.inf:
        return ""
    if not np.all(np.isfinite(x)):
        return "non-finite state"
    worst = int(np.argmax(np.abs(x)))
    if abs(x[worst]) > limit:
        return f"|{STATE_NAMES[worst]}| = {abs(x[worst]):.3g} > divergence_limit {limit:g}"
    return ""


def _lost(position: np.ndarray, reference: np.ndarray, limit: float | None) -> str:
    """Why a position (3,) m counts as lost from its reference (3,), or '' if it does not."""
    if limit is None:
        return ""
    offset = position - reference
    error = math.sqrt(offset.dot(offset))  # np.linalg.norm's expression for a vector, without its checks
    if error <= limit:
        return ""
    return f"position error {error:.3g} m > tracking_limit {limit:g} m"


def _trajectory(
    times, states, inputs, forces, measured, log, solve_time, reference, reached, status, message
):
    keep = slice(0, reached)
    return Trajectory(
        time=times[keep],
        state=states[keep],
        reference=reference[keep],
        input=inputs[keep],
        disturbance=forces[keep],
        measurement=None if measured is None else measured[keep],
        solver_status=[str(s) for s in log.status[keep]],
        solver_iterations=log.iterations[keep],
        solve_time_us=solve_time[keep],
        cost=log.cost[keep],
        qp_solved=log.qp_solved[keep],
        active_constraints=log.active_constraints[keep],
        stage_cost=log.stage_cost[keep],
        status=status,
        message=message,
    )
