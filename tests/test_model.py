"""The model: hover Jacobians equal SPEC's closed form; ZOH equals scipy and python-control."""

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from quadstudy.vehicle.model import LinearModel, dynamics, jacobians, zoh
from quadstudy.vehicle.params import VEHICLES, ParameterOverrides, QuadParams

PARAMS = [
    QuadParams(),
    QuadParams(mass=2.0),
    QuadParams(mass=1.3, arm_length=0.31, inertia=0.02, gravity=9.7),
]


def spec_matrices(p: QuadParams):
    """SPEC section 1, written out by hand."""
    a = np.zeros((12, 12))
    a[0:3, 6:9] = np.eye(3)
    a[3:6, 9:12] = np.eye(3)
    a[6, 4], a[7, 3] = p.gravity, -p.gravity
    b = np.zeros((12, 4))
    b[8] = 1.0 / p.mass
    b[9] = p.arm_length / p.inertia * np.array([0, 1, 0, -1])
    b[10] = p.arm_length / p.inertia * np.array([1, 0, -1, 0])
    b[11] = p.moment_coefficient / p.thrust_coefficient / p.inertia * np.array([1, -1, 1, -1])
    return a, b


@pytest.mark.parametrize("params", PARAMS)
def test_linearization_equals_spec(params):
    a, b = jacobians(params)
    a_spec, b_spec = spec_matrices(params)
    np.testing.assert_allclose(a, a_spec, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b, b_spec, rtol=1e-12, atol=1e-12)


def test_hover_is_an_equilibrium():
    np.testing.assert_allclose(dynamics(np.zeros(12), np.zeros(4), QuadParams()), 0.0, atol=1e-12)


def test_jacobian_agrees_with_finite_differences_away_from_hover():
    """Complex-step differentiation is exact only if ``dynamics`` is analytic; check one point by
    central differences (a different method) so a non-analytic operation cannot slip in."""
    params, rng = QuadParams(mass=2.0), np.random.default_rng(0)
    x, u = rng.normal(0, 0.3, 12), rng.normal(0, 1.0, 4)
    h = 1e-6
    numeric = np.column_stack(
        [(dynamics(x + h * e, u, params) - dynamics(x - h * e, u, params)) / (2 * h) for e in np.eye(12)]
    )
    complex_step = np.column_stack([np.imag(dynamics(x + 1e-20j * e, u, params)) / 1e-20 for e in np.eye(12)])
    np.testing.assert_allclose(complex_step, numeric, rtol=1e-6, atol=1e-7)


def test_gravity_and_thrust_in_world_frame():
    """Pitch theta > 0 with hover thrust accelerates along +x by g tan-free small-angle: xddot = g sin(theta)."""
    params = QuadParams(mass=2.0)
    x = np.zeros(12)
    x[4] = 0.1
    xdot = dynamics(x, np.zeros(4), params)
    assert xdot[6] == pytest.approx(params.gravity * np.sin(0.1))
    assert xdot[8] == pytest.approx(params.gravity * (np.cos(0.1) - 1.0))


@pytest.mark.parametrize("params", PARAMS)
@pytest.mark.parametrize("ts", [0.2, 0.05])
def test_discretization_equals_scipy_and_python_control(params, ts):
    a, b = jacobians(params)
    ad, bd = zoh(a, b, ts)
    c, d = np.eye(12), np.zeros((12, 4))
    scipy_ad, scipy_bd, *_ = cont2discrete((a, b, c, d), ts, method="zoh")
    np.testing.assert_allclose(ad, scipy_ad, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(bd, scipy_bd, rtol=1e-12, atol=1e-14)
    sys_d = control.c2d(control.ss(a, b, c, d), ts, method="zoh")
    np.testing.assert_allclose(ad, sys_d.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(bd, sys_d.B, rtol=1e-12, atol=1e-14)


def test_force_input_is_the_zoh_of_velocity_injection():
    model = LinearModel.at_hover(QuadParams(mass=2.0), 0.2)
    # A constant world force f over one interval from rest moves the vehicle by f Ts^2 / (2 m).
    step = model.ed @ np.array([1.0, 0.0, 0.0])
    assert step[0] == pytest.approx(0.2**2 / (2 * 2.0))
    assert step[6] == pytest.approx(0.2 / 2.0)


def airframe_torques(p: QuadParams) -> np.ndarray:
    """The torque rows of B from first principles: rotor i at (x_i, y_i) pushing F_i up gives the body
    moments (y_i F_i, -x_i F_i) (r x F), its drag torque s_i (K_m / K_f) F_i about z."""
    (xs, ys), ixx, iyy, izz = np.array(p.rotor_positions).T, *p.principal_inertia
    return np.vstack([ys / ixx, -xs / iyy, p.yaw_torque_per_thrust * np.array(p.rotor_directions) / izz])


@pytest.mark.parametrize("params", [*PARAMS, VEHICLES["hummingbird"], QuadParams(configuration="x")])
def test_input_map_follows_the_rotor_positions(params):
    _, b = jacobians(params)
    np.testing.assert_allclose(b[9:12], airframe_torques(params), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(b[8], np.full(4, 1.0 / params.mass), rtol=1e-15)


def test_hummingbird_is_rotorpys_x_airframe():
    """rotorpy's Hummingbird: rotor 1 front-left of its x axis at 45 degrees, arm 0.17 m, principal inertias."""
    p = VEHICLES["hummingbird"]
    np.testing.assert_allclose(p.rotor_positions[0], 0.17 * np.sqrt(0.5) * np.ones(2), rtol=1e-15)
    assert p.principal_inertia == (3.65e-3, 3.68e-3, 7.03e-3) and p.mass == 0.5


def test_a_study_selects_a_vehicle_and_overrides_on_top():
    p = ParameterOverrides(vehicle="hummingbird", mass=0.6).apply(QuadParams())
    assert p.configuration == "x" and p.mass == 0.6 and p.arm_length == 0.17
    isotropic = ParameterOverrides(vehicle="hummingbird", inertia=0.01).apply(QuadParams())
    assert isotropic.principal_inertia == (0.01, 0.01, 0.01)


def test_gyroscopic_coupling_of_an_anisotropic_airframe():
    """Euler's equations: rdot = (I_xx - I_yy) p q / I_zz with no rotor torque; zero when isotropic."""
    x = np.zeros(12)
    x[9:12] = [2.0, 3.0, 0.0]
    hummingbird = VEHICLES["hummingbird"]
    rdot = dynamics(x, np.zeros(4), hummingbird)[11]
    assert rdot == pytest.approx((3.65e-3 - 3.68e-3) * 6.0 / 7.03e-3, rel=1e-12)
    assert dynamics(x, np.zeros(4), QuadParams())[11] == 0.0
