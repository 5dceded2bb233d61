"""Flying the nonlinear model: the trajectory-linearised MPC, the ``lost`` status, the flatness check."""

import textwrap

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from quadstudy.analysis.metrics import tracking_rmse
from quadstudy.analysis.summary import summarize
from quadstudy.cli import app
from quadstudy.controllers.mpc.ltv import affine_stage, jacobians_at, rates
from quadstudy.run.simulate import simulate
from quadstudy.vehicle.flatness import demand, shortfall
from quadstudy.vehicle.model import LinearModel, dynamics, rotation_zyx
from quadstudy.vehicle.params import VEHICLES, QuadParams

PARAMS = QuadParams(mass=2.0)
#: A tilted, turning, moving state and a non-hover input.
POINT = np.array([1.0, -2.0, 3.0, 0.3, -0.4, 0.7, 2.0, -1.0, 0.5, 0.8, -0.6, 0.3])
INPUT = np.array([1.0, -0.5, 0.3, 2.0])
TRAJECTORY_MPC = {"kind": "mpc", "linearization": "trajectory"}


def complex_step(fun, point, step=1e-20):
    return np.column_stack([np.imag(fun(point + 1j * step * e)) / step for e in np.eye(len(point))])


@pytest.mark.parametrize("params", [PARAMS, VEHICLES["hummingbird"]], ids=["paper", "hummingbird"])
def test_closed_form_jacobians_match_complex_steps_away_from_hover(params):
    """Also for rotorpy's Hummingbird: X rotor positions and unequal inertias (gyroscopic coupling)."""
    a, b = jacobians_at(POINT, INPUT, params)
    np.testing.assert_allclose(
        a, complex_step(lambda x: dynamics(x, INPUT, params), POINT), rtol=1e-13, atol=1e-13
    )
    np.testing.assert_allclose(
        b, complex_step(lambda u: dynamics(POINT, u, params), INPUT), rtol=1e-13, atol=1e-13
    )


@pytest.mark.parametrize("params", [PARAMS, VEHICLES["hummingbird"]], ids=["paper", "hummingbird"])
def test_batched_rates_are_the_model_at_every_point(params):
    points = np.random.default_rng(3).normal(size=(5, 12))
    inputs = np.random.default_rng(4).normal(size=(5, 4))
    f, a, _ = rates(points, inputs, params)
    for i in range(5):
        np.testing.assert_allclose(f[i], dynamics(points[i], inputs[i], params), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(
            a[i], jacobians_at(points[i], inputs[i], params)[0], rtol=1e-13, atol=1e-13
        )


def test_stage_at_hover_is_the_hover_zoh_model():
    model = LinearModel.at_hover(PARAMS, 0.2)
    a, b, d = affine_stage(np.zeros(12), np.zeros(4), PARAMS, 0.2)
    np.testing.assert_allclose(a, model.ad, atol=1e-12)
    np.testing.assert_allclose(b, model.bd, atol=1e-12)
    np.testing.assert_allclose(d, 0.0, atol=1e-12)


def held_input_flight(x, u, ts=0.2):
    solution = solve_ivp(
        lambda _t, w: dynamics(w, u, PARAMS), (0.0, ts), x, method="DOP853", rtol=1e-12, atol=1e-12
    )
    return solution.y[:, -1]


def test_stage_away_from_hover_predicts_the_held_input_flight_and_its_sensitivities():
    """At a tilted, moving point the stage's affine model gives the nonlinear flight over Ts at the
    point itself (the trim is in d), and its matrices are that flight's derivatives."""
    a, b, d = affine_stage(POINT, INPUT, PARAMS, 0.2)
    np.testing.assert_allclose(a @ POINT + b @ INPUT + d, held_input_flight(POINT, INPUT), atol=1e-6)
    step = 1e-6
    for i in (3, 4, 10):  # roll, pitch, pitch rate
        dx = np.eye(12)[i] * step
        column = (held_input_flight(POINT + dx, INPUT) - held_input_flight(POINT - dx, INPUT)) / (2 * step)
        np.testing.assert_allclose(a[:, i], column, atol=1e-5)
    du = np.eye(4)[0] * step
    column = (held_input_flight(POINT, INPUT + du) - held_input_flight(POINT, INPUT - du)) / (2 * step)
    np.testing.assert_allclose(b[:, 0], column, atol=1e-5)


def test_near_hover_the_trajectory_mpc_is_the_hover_mpc(make_case):
    settings = dict(
        parameters={"mass": 2.0}, reference={"kind": "hover", "position": [0.01, -0.01, 0.02]}, duration=2.0
    )
    hover = simulate(make_case(controller={"kind": "mpc"}, **settings))
    trajectory = simulate(make_case(controller=TRAJECTORY_MPC, **settings))
    assert trajectory.status == "ok"
    scale = np.abs(hover.input).max()
    np.testing.assert_allclose(
        trajectory.input[0], hover.input[0], atol=1e-9 * scale
    )  # no plan yet: at hover
    # Later the points move with the plan: thrust 4 % off hover changes the input map by as much.
    np.testing.assert_allclose(trajectory.input, hover.input, atol=2e-2 * scale)
    assert np.all(np.isfinite(trajectory.cost)) and np.all(trajectory.solve_time_us > 0)


def test_on_the_nonlinear_plant_the_trajectory_mpc_flies_the_path_the_hover_mpc_loses():
    from quadstudy.study.case import CaseSpec

    def case(controller):
        return CaseSpec.model_validate(
            {
                "id": "t",
                "study": "t",
                "parameters": {"mass": 2.0},
                "plant": "nonlinear",
                "reference": {"kind": "path3d"},
                "duration": 6.0,
                "controller": controller,
            }
        )

    hover, trajectory = simulate(case({"kind": "mpc"})), simulate(case(TRAJECTORY_MPC))
    assert hover.status == "lost" and hover.message.startswith("lost at t = ")
    assert "tracking_limit 5 m" in hover.message
    assert trajectory.status == "ok"
    error = np.linalg.norm(trajectory.outputs[:, :3] - trajectory.reference[:, :3], axis=1)
    assert error.max() < 2.5 and error[-10:].max() < 0.5
    assert set(trajectory.solver_status) <= {"optimal", "unconstrained"}
    assert np.all(np.isfinite(trajectory.cost))


def test_tracking_limit_defaults_off_only_in_the_paper_setting_and_applies_when_given(make_case):
    far = dict(
        reference={"kind": "hover", "position": [8.0, 0.0, 0.0]}, duration=2.0, parameters={"mass": 2.0}
    )
    assert simulate(make_case(**far)).status == "ok"  # linear plant, hover MPC: no limit by default
    assert make_case(controller={"kind": "pid"}).position_limit is None
    assert make_case(controller=TRAJECTORY_MPC).position_limit == 5.0  # its model is not the linear plant
    flown_to = simulate(make_case(tracking_limit=7.5, **far))  # starts 8 m away: not lost before it is within
    assert flown_to.status == "ok" and flown_to.samples == 11
    assert make_case(plant="nonlinear").position_limit == 5.0
    assert make_case(plant="nonlinear", tracking_limit="never").position_limit is None


@pytest.mark.parametrize("angles", [(0.3, -0.4, 0.7), (-1.0, 0.2, -2.5), (0.0, 0.0, 0.0)])
def test_flatness_recovers_the_attitude_and_thrust_of_a_held_acceleration(angles):
    """Thrust T along the body z axis of attitude (phi, theta, psi) accelerates the vehicle by
    T R e_z / m - g e_z (eq. 2.1-2.3): from that acceleration and psi the check gives back T, phi, theta."""
    thrust, mass, gravity = 30.0, 2.0, 9.81
    acceleration = thrust * rotation_zyx(*angles)[:, 2] / mass - [0.0, 0.0, gravity]
    need = demand(np.zeros(1), acceleration[None, :], np.array([angles[2]]), mass, gravity)
    np.testing.assert_allclose(
        [need.thrust[0], need.phi[0], need.theta[0]], [thrust, angles[0], angles[1]], atol=1e-12
    )


def test_the_paper_path_asks_for_more_than_two_g_from_about_18_5_s(make_case):
    """Table 1's rotor bound m g / 4 gives 2 g at most; the path needs more from t = 18.52 s to 19.45 s,
    2.19 g at t = 19.02 s (checked here against the closed form |a + g e_z| / g)."""
    short = make_case(reference={"kind": "path3d"}, controller={"kind": "mpc"}).reference_shortfall()
    assert short.what == "thrust above the rotors' sum" and short.first_s == pytest.approx(18.525, abs=0.01)
    assert short.peak_g == pytest.approx(2.189, abs=1e-3) and short.peak_s == pytest.approx(19.02, abs=0.01)
    assert short.available_g == 2.0
    assert make_case(reference={"kind": "path3d"}, duration=18.0).reference_shortfall() is None
    assert make_case(reference={"kind": "hover", "position": [1.0, 2.0, 3.0]}).reference_shortfall() is None
    roomy = make_case(reference={"kind": "path3d"}, controller={"kind": "mpc", "input_bound": 100.0})
    assert roomy.reference_shortfall() is None


def test_a_reference_falling_faster_than_g_is_short_of_thrust_of_any_size():
    need = demand(
        np.array([0.0, 1.0]), np.array([[0.0, 0.0, -5.0], [0.0, 0.0, -12.0]]), np.zeros(2), 2.0, 9.81
    )
    short = shortfall(need, 2.0, 9.81, None, None)
    assert short.first_s == 1.0 and short.what.startswith("falls faster than g")


def test_summary_and_validate_say_where_the_reference_asks_too_much(make_case, tmp_path):
    case = make_case(
        reference={"kind": "path3d"}, duration=19.0, parameters={"mass": 2.0}, controller={"kind": "pid"}
    )
    trajectory = simulate(case)
    row = summarize(case, trajectory)
    assert row["reference_short_from_s"] == pytest.approx(18.525, abs=0.01)
    feasible = tracking_rmse(trajectory.outputs[:93], trajectory.reference[:93])  # t_92 = 18.4 s < 18.53 s
    assert row["rmse_norm_feasible"] == pytest.approx(feasible["rmse_norm"]) != row["rmse_norm"]
    assert (
        row["reference_short_of"] == "thrust above the rotors' sum" and row["reference_peak_thrust_g"] > 2.0
    )
    study = tmp_path / "path.yaml"
    study.write_text(
        textwrap.dedent("""
        study: path
        base: {reference: {kind: path3d}}
        matrix: {horizon: [4, 5]}
    """)
    )
    result = CliRunner().invoke(app, ["validate", str(study)])
    notes = [line for line in result.output.splitlines() if line.startswith("note:")]
    assert result.exit_code == 0 and len(notes) == 1
    assert "2 case(s)" in notes[0] and "from t = 18.53 s" in notes[0] and "2.19 g at t = 19.02 s" in notes[0]


def test_the_trajectory_mpc_applies_the_bound_the_case_resolved_and_refuses_an_unresolved_hover(make_case):
    from quadstudy.controllers.base import StepLog
    from quadstudy.controllers.specs import MPCSpec

    case = make_case(plant="nonlinear", parameters={"mass": 2.0}, controller=TRAJECTORY_MPC)
    model, time = LinearModel.at_hover(case.model_vehicle, case.sample_time), 0.2 * np.arange(3)
    controller = case.controller.build()
    controller.start(model, case.reference, time, StepLog.empty(3), np.zeros(12))
    assert controller._input_bound == case.controller.input_bound == 2.0 * 9.81 / 4
    unresolved = MPCSpec(kind="mpc", linearization="trajectory").build()
    with pytest.raises(ValueError, match="input_bound 'hover' is resolved by the case"):
        unresolved.start(model, case.reference, time, StepLog.empty(3), np.zeros(12))


def test_a_reference_that_starts_beyond_the_limit_is_flown_to_and_a_runaway_after_it_is_still_lost(make_case):
    step = simulate(
        make_case(
            plant="nonlinear",
            parameters={"mass": 2.0},
            reference={"kind": "step", "value": 6.0},
            controller={**TRAJECTORY_MPC, "horizon": 10},
        )
    )
    assert step.status == "ok" and step.samples == 101  # 6 m > the 5 m limit at t = 0
    assert abs(step.outputs[-1, 2] - 6.0) < 0.05
    runaway = simulate(
        make_case(
            tracking_limit=0.5,
            duration=4.0,
            reference={"kind": "hover", "position": [1.0, 0, 0]},
            disturbances=[{"kind": "step", "direction": "y", "magnitude": 100.0, "start": 2.0}],
        )
    )
    # 1 m > 0.5 m at t = 0, within by t = 0.8 s; from 2 s a push of 100 N the bounded rotors cannot hold
    assert runaway.status == "lost" and runaway.time[-1] > 2.0 and "> tracking_limit 0.5 m" in runaway.message


def test_validate_notes_a_reference_that_starts_beyond_the_tracking_limit():
    from quadstudy.study.definition import load_study

    def notes(base):
        study = load_study({"study": "far", "base": base, "matrix": {"controller": [{"kind": "pid"}]}})
        return [note for note in study.advisories() if "tracking_limit" in note]

    far = notes({"plant": "nonlinear", "reference": {"kind": "step", "value": 6.0}})
    assert (
        len(far) == 1
        and "1 case(s) (first: far-pid)" in far[0]
        and "from the first sample within it" in far[0]
    )
    assert notes({"plant": "nonlinear", "reference": {"kind": "step", "value": 4.0}}) == []
    assert notes({"reference": {"kind": "step", "value": 6.0}}) == []  # the paper's setting: no limit
