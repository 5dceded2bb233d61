"""The PID baseline (SPEC section 3): on the linear plant the continuous PID is exactly the ZOH
discretization of T(s) = 4 (K_d s + K_p) / (m s^2 + 4 K_d s + 4 K_p) driven by the sampled r_k."""

import numpy as np
import pytest
from scipy.signal import cont2discrete, dlsim

from quadstudy.run.simulate import simulate

REFERENCES = [{"kind": "step", "value": 1.0}, {"kind": "chirp"}, {"kind": "step", "value": -0.5, "time": 1.0}]


@pytest.mark.parametrize("reference", REFERENCES)
@pytest.mark.parametrize(("mass", "kp", "kd"), [(20.0, 20.0, 20.0), (2.0, 20.0, 20.0), (3.0, 7.0, 2.5)])
def test_continuous_pid_is_the_zoh_of_the_closed_loop(make_case, reference, mass, kp, kd):
    case = make_case(
        parameters={"mass": mass}, reference=reference, controller={"kind": "pid", "kp": kp, "kd": kd}
    )
    trajectory = simulate(case)
    numerator, denominator = [4 * kd, 4 * kp], [mass, 4 * kd, 4 * kp]
    num_d, den_d, ts = cont2discrete((numerator, denominator), case.sample_time, method="zoh")
    # Before t_0 the reference equals the initial altitude (0), as the simulator assumes.
    num_d = np.trim_zeros(num_d.ravel(), "f")  # ZOH adds a leading zero that dlsim warns about
    _, expected = dlsim((num_d, den_d, ts), trajectory.reference[:, 2], t=trajectory.time)
    np.testing.assert_allclose(trajectory.state[:, 2], expected.ravel(), atol=1e-10)


def test_pid_moves_altitude_only(make_case):
    trajectory = simulate(make_case(reference={"kind": "chirp"}, controller={"kind": "pid"}))
    assert np.all(np.isnan(trajectory.cost)) and set(trajectory.solver_status) == {"none"}
    np.testing.assert_allclose(trajectory.state[:, [0, 1, 3, 4, 5]], 0.0, atol=1e-9)
    np.testing.assert_allclose(trajectory.input, trajectory.input[:, [0]] * np.ones(4), rtol=1e-12)


def test_integral_action_removes_a_constant_disturbance(make_case):
    push = [{"kind": "step", "direction": "z", "magnitude": -0.1, "units": "weight"}]
    runs = [
        simulate(
            make_case(
                parameters={"mass": 2.0},
                reference={"kind": "hover", "position": [0, 0, 1]},
                initial_state={"z": 1.0},
                disturbances=push,
                duration=40.0,
                controller={"kind": "pid", "ki": ki},
            )
        )
        for ki in (0.0, 5.0)
    ]
    assert abs(runs[0].state[-1, 2] - 1.0) > 0.01  # proportional-derivative: a steady offset
    assert abs(runs[1].state[-1, 2] - 1.0) < 1e-3  # with integral action it vanishes


@pytest.mark.parametrize("derivative", ["error", "measurement"])
def test_discrete_pid_recursion(make_case, derivative):
    case = make_case(
        parameters={"mass": 2.0},
        duration=2.0,
        controller={"kind": "pid", "mode": "discrete", "ki": 3.0, "derivative": derivative},
    )
    trajectory = simulate(case)
    z, ts = trajectory.state[:, 2], case.sample_time
    error = trajectory.reference[:, 2] - z
    integral = np.cumsum(error) * ts
    if derivative == "error":
        slope = np.diff(np.concatenate([[0.0], error])) / ts
    else:
        slope = -np.diff(np.concatenate([[0.0], z])) / ts
    expected = 20.0 * error + 3.0 * integral + 20.0 * slope
    np.testing.assert_allclose(trajectory.input[:, 0], expected, rtol=1e-12, atol=1e-12)


def test_nonlinear_plant_agrees_with_the_linear_one_near_hover(make_case):
    settings = dict(parameters={"mass": 2.0}, reference={"kind": "step", "value": 0.01}, duration=4.0)
    for controller in ({"kind": "pid"}, {"kind": "mpc"}):
        linear = simulate(make_case(controller=controller, **settings))
        nonlinear = simulate(make_case(controller=controller, plant="nonlinear", **settings))
        np.testing.assert_allclose(nonlinear.state[:, 2], linear.state[:, 2], atol=1e-8)


def test_nonlinear_plant_differs_from_the_linear_one_on_large_tilts(make_case):
    """A sanity check that the nonlinear plant is really nonlinear: a 3-D path at m = 2 kg tilts the
    vehicle enough that the two plants part by more than a centimetre (the hover MPC loses the path on
    the nonlinear plant at t = 2.4 s: without a tracking limit the run goes on)."""
    settings = dict(
        parameters={"mass": 2.0},
        reference={"kind": "path3d"},
        duration=6.0,
        controller={"kind": "mpc"},
        tracking_limit="never",
    )
    linear, nonlinear = simulate(make_case(**settings)), simulate(make_case(plant="nonlinear", **settings))
    assert nonlinear.status == "ok"
    assert np.max(np.abs(nonlinear.state[:, :3] - linear.state[:, :3])) > 0.01
