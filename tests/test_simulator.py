"""The closed loop: seeded measurement noise, disturbance injection, divergence detection."""

import math
import sys
import warnings
from dataclasses import replace

import numpy as np
import pytest
from pydantic import TypeAdapter

from quadstudy.run.simulate import _error_is_finite, case_models, divergence_check, simulate
from quadstudy.signals.disturbances import AXIS_VECTORS, Disturbance, sampled_forces
from quadstudy.vehicle.plants import make_plant


def test_noise_is_seeded_and_only_on_the_named_states(make_case):
    settings = dict(
        reference={"kind": "hover", "position": [0, 0, 1]},
        duration=4.0,
        controller={"kind": "mpc"},
        noise={"std": 0.01, "states": ["x", "z"]},
    )
    first, again = simulate(make_case(seed=3, **settings)), simulate(make_case(seed=3, **settings))
    other = simulate(make_case(seed=4, **settings))
    np.testing.assert_array_equal(first.measurement, again.measurement)
    assert not np.allclose(first.measurement, other.measurement)
    noise = first.measurement - first.state
    assert np.all(noise[:, [1, 3, 4, 5, 6, 7, 8, 9, 10, 11]] == 0.0)
    assert 0.005 < np.std(noise[:, [0, 2]]) < 0.02
    assert simulate(make_case(**{**settings, "noise": None})).measurement is None


def test_a_force_pulse_moves_the_vehicle_only_while_and_after_it_acts(make_case):
    pulse = [
        {"kind": "pulse", "start": 1.0, "end": 1.4, "direction": "x", "magnitude": 0.1, "units": "weight"}
    ]
    trajectory = simulate(
        make_case(
            parameters={"mass": 2.0},
            reference={"kind": "hover"},
            duration=3.0,
            controller={"kind": "mpc"},
            disturbances=pulse,
        )
    )
    acting = (trajectory.time >= 1.0) & (trajectory.time < 1.4)
    np.testing.assert_allclose(trajectory.disturbance[acting, 0], 0.1 * 2.0 * 9.81)
    assert np.all(trajectory.disturbance[~acting] == 0.0)
    assert np.all(trajectory.state[trajectory.time <= 1.0, 0] == 0.0)
    assert trajectory.state[6, 0] > 0.0  # t = 1.2 s, one interval after the pulse began


def test_an_impulse_changes_velocity_by_impulse_over_mass(make_case):
    kick = [{"kind": "impulse", "time": 1.0, "direction": "y", "magnitude": 0.5}]
    trajectory = simulate(
        make_case(
            parameters={"mass": 2.0},
            reference={"kind": "hover"},
            duration=1.2,
            controller={"kind": "pid"},
            disturbances=kick,
        )
    )
    # the PID does not act on y: between samples the velocity stays at J / m
    assert trajectory.state[-1, 7] == np.float64(0.5 / 2.0)


def test_sampled_forces_are_the_plain_sums_of_every_disturbance_to_the_bit():
    """``sampled_forces`` adds only the forces' forces and the impulses' impulses, each by cheaper
    calls: the bits (signed zeros included) of zeros plus every disturbance's np.outer(profile,
    unit direction / np.linalg.norm * magnitude) and np.outer(hit, ...), for all four kinds, negative
    directions, two impulses at one sample and one after the last."""
    adapter = TypeAdapter(list[Disturbance])
    disturbances = adapter.validate_python(
        [
            {"kind": "pulse", "start": 0.4, "end": 1.0, "direction": [-0.3, 0.2, -0.9], "magnitude": 1.7},
            {"kind": "step", "start": 0.6, "direction": "z", "magnitude": -0.05, "units": "weight"},
            {"kind": "sine", "frequency": 1.3, "phase": 0.4, "direction": [0.1, -1.0, 0.3], "magnitude": 0.9},
            {"kind": "impulse", "time": 0.8, "direction": [-0.5, 0.25, -1.0], "magnitude": 0.3},
            {"kind": "impulse", "time": 0.79, "direction": "y", "magnitude": 0.1, "units": "weight"},
            {"kind": "impulse", "time": 9.0, "direction": "x", "magnitude": 1.0},
        ]
    )
    t, weight = 0.2 * np.arange(11), 2.0 * 9.81
    forces, impulses = np.zeros((11, 3)), np.zeros((11, 3))
    for disturbance in disturbances:
        direction = np.asarray(AXIS_VECTORS.get(disturbance.direction, disturbance.direction))
        scale = disturbance.magnitude * (weight if disturbance.units == "weight" else 1.0)
        vector = scale * direction / np.linalg.norm(direction)
        hit = np.zeros(11)
        if disturbance.kind == "impulse" and disturbance.time <= t[-1]:
            hit[np.searchsorted(t, disturbance.time - 1e-9)] = 1.0
        forces += np.outer(disturbance.profile(t), vector)
        impulses += np.outer(hit, vector)
    sampled = sampled_forces(disturbances, t, weight)
    assert sampled[0].tobytes() == forces.tobytes() and sampled[1].tobytes() == impulses.tobytes()
    assert np.flatnonzero(impulses.any(axis=1)).tolist() == [4]  # both at 0.8 s, none past the end


@pytest.mark.parametrize("plant_kind", ["linear", "nonlinear"])
def test_skipping_the_zero_kicks_changes_no_bit(make_case, plant_kind):
    """The loop kicks only at step 0 and where an impulse acts (``kick_steps``): its states equal,
    bit for bit, those of the plant kicked at every step, from -0.0 initial velocities (which a zero
    kick turns into +0.0) through an impulse at t = 0.4 s."""
    kick = [{"kind": "impulse", "time": 0.4, "direction": [0.0, 1.0, 1.0], "magnitude": 0.5}]
    case = make_case(
        parameters={"mass": 2.0},
        plant=plant_kind,
        duration=1.0,
        initial_state={"x": -0.0, "phi": -0.0, "xdot": -0.0, "ydot": -0.0, "zdot": -0.0},
        controller={"kind": "mpc"},
        disturbances=kick,
    )
    trajectory = simulate(case)
    model, _ = case_models(case)
    forces, impulses = sampled_forces(case.disturbances, trajectory.time, 2.0 * model.params.gravity)
    plant, x = make_plant(case.plant, model, None), np.array(case.initial_vector())
    for k in range(case.samples):
        assert trajectory.state[k].tobytes() == x.tobytes(), k
        plant.kick(x, None, impulses[k])
        x = plant.advance(x, trajectory.input[k], np.zeros(0), forces[k])


def test_divergence_stops_the_case_at_the_last_good_sample(make_case):
    trajectory = simulate(
        make_case(
            initial_state={"q": 1.0},
            reference={"kind": "hover"},
            divergence_limit=2.0,
            controller={"kind": "pid", "kp": 0.0, "kd": 0.0},
        )
    )
    assert trajectory.status == "diverged" and "divergence_limit 2" in trajectory.message
    assert trajectory.samples < 101 and np.all(np.abs(trajectory.state) <= 2.0)


@pytest.mark.parametrize("limit", [1.0, 100.0, 1e4, 1e200])
def test_a_state_diverges_exactly_when_an_entry_is_past_the_limit_or_not_finite(limit):
    """The one-dot-product test of a state within bounds decides as the entry-wise one: at the limit,
    one ulp past it, with entries whose squares overflow, NaN and infinities; and it warns of nothing
    (a case logs its numerical warnings)."""
    rng = np.random.default_rng(7)
    states = [rng.uniform(-1, 1, 12) * limit * scale for scale in (0.01, 0.5, 0.999, 1.0, 1.001, 3.0)]
    for edge in (limit, np.nextafter(limit, np.inf), np.nextafter(limit, 0), 1e160, np.nan, np.inf, -np.inf):
        state = np.full(12, limit / 4)
        state[5] = edge
        states.append(state)
    states.append(np.full(12, limit / np.sqrt(12)))  # |x|^2 = limit^2, every entry well within
    for alone in (limit, np.nextafter(limit, np.inf), limit * (1 + 1e-6)):  # one entry, the rest 0
        state = np.zeros(12)
        state[2] = alone
        states.append(state)
    check = divergence_check(limit)
    for state in states:
        beyond = not np.all(np.isfinite(state)) or np.abs(state).max() > limit
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert (check(state) != "") == beyond, state


@pytest.mark.parametrize("limit", [1.0, 1e4, 1e150, 1e300])
def test_the_tracking_error_bound_decides_as_the_squared_errors_do(make_case, limit):
    """``_error_is_finite`` of a trajectory within its divergence limit (status ok) answers as the
    squares of its errors do: errors around the square root of the largest float (one ulp apart),
    states at the limit of either sign, references infinite or NaN; and it warns of nothing."""
    trajectory = simulate(make_case(reference={"kind": "hover"}, duration=1.0, controller={"kind": "pid"}))
    rng = np.random.default_rng(5)
    root = math.sqrt(sys.float_info.max)
    edges = [root - limit, root, root + limit, 2 * root, 1e308, np.inf, np.nan]
    for value in [0.0, 1.0, *edges, *(np.nextafter(edge, np.inf) for edge in edges[:3])]:
        for sign in (1.0, -1.0):
            state = rng.uniform(-limit, limit, trajectory.state.shape)
            state[2, :6] = -sign * limit
            reference = rng.uniform(-1.0, 1.0, trajectory.reference.shape)
            reference[2, :] = sign * value
            case = replace(trajectory, state=state, reference=reference)
            with np.errstate(all="ignore"):
                expected = bool(np.isfinite(np.square(case.outputs - reference)).all())
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                assert _error_is_finite(case, limit) == expected, (value, sign)


class _Clock:
    """A clock whose every reading is 1,000 ns after the last."""

    def __init__(self) -> None:
        self.now = 0

    def perf_counter_ns(self) -> int:
        self.now += 1000
        return self.now


def test_a_steps_setup_time_is_left_out_of_its_solve_time(make_case, monkeypatch):
    """What a step spent setting up for the case (``ControlAction.setup_ns``: a solver set up when
    first needed) is not counted as its solve time, and counts only once."""
    from quadstudy.run import simulate as simulation

    case = make_case(
        reference={"kind": "hover", "position": [0, 0, 1]}, duration=1.0, controller={"kind": "mpc"}
    )
    controller = case.controller.build()
    start = controller.start

    def start_reporting(*args):
        start(*args)
        step = controller.step

        def step_with_setup(k, x):
            action = step(k, x)
            action.setup_ns += 400 if k == 2 else 0
            return action

        controller.step = step_with_setup

    controller.start = start_reporting
    monkeypatch.setattr(simulation, "clock", _Clock())
    times = simulate(case, controller).solve_time_us
    np.testing.assert_array_equal(times, [1.0, 1.0, 0.6, 1.0, 1.0, 1.0])  # 6 samples in 1 s


def test_proxsuite_reports_its_setup_once_when_it_sets_up(make_case):
    """ProxQP is set up when a solve first needs it (4076472), and the backend says how long that
    took once (``take_setup_ns``)."""
    from quadstudy.backends import make_backend
    from quadstudy.controllers.base import StepLog
    from quadstudy.run.simulate import case_models

    case = make_case(controller={"kind": "mpc", "horizon": 4, "backend": "proxsuite"})
    controller = case.controller.build()
    _, model = case_models(case)
    controller.start(model, case.reference, 0.2 * np.arange(case.samples), StepLog.empty(case.samples), None)
    backend = make_backend("proxsuite", controller.qp.structure, {"guess_active_set": False})
    assert backend.take_setup_ns() == 0
    g, lower, upper = controller.qp_vectors(0, np.zeros(12))
    backend.solve(g, lower - 1.0, upper + 1.0, None, None)
    assert backend.take_setup_ns() > 0 and backend.take_setup_ns() == 0
    backend.solve(g, lower - 1.0, upper + 1.0, None, None)
    assert backend.take_setup_ns() == 0
