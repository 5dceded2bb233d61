"""rotorpy as the plant: every convention of vehicle/rotorpy_.py, and the cross-check against
quadstudy's own nonlinear plant (same inputs, same start, 20 s, agreement to 1e-6 on the state)."""

import numpy as np
import pytest

pytest.importorskip("rotorpy", reason="rotorpy is the optional extra `rotorpy` (pip install -e .[rotorpy])")

from scipy.spatial.transform import Rotation

from quadstudy.run.simulate import simulate
from quadstudy.vehicle.model import LinearModel, rotation_zyx
from quadstudy.vehicle.params import VEHICLES, QuadParams
from quadstudy.vehicle.plant_specs import Aerodynamics, RotorpyPlantSpec
from quadstudy.vehicle.rotorpy_ import (
    RotorpyPlant,
    euler_from_quaternion,
    from_rotorpy,
    open_loop_difference,
    quaternion_from_euler,
    to_rotorpy,
)

NO_RATE, NO_FORCE = np.zeros(0), np.zeros(3)
ANGLES = np.random.default_rng(3).uniform([-3, -1.5, -3], [3, 1.5, 3], (50, 3))


def rotorpy_plant(params: QuadParams, aero: bool = False, motor_lag: bool = False) -> RotorpyPlant:
    spec = RotorpyPlantSpec(kind="rotorpy", aero=aero, motor_lag=motor_lag)
    return RotorpyPlant(LinearModel.at_hover(params, 0.2), spec)


@pytest.mark.parametrize("angles", ANGLES)
def test_quaternion_is_the_same_body_to_world_rotation(angles):
    """Euler (phi, theta, psi) -> rotorpy's scalar-last quaternion: scipy reads it as R_ZYX of eq. 2.10."""
    quaternion = quaternion_from_euler(*angles)
    np.testing.assert_allclose(Rotation.from_quat(quaternion).as_matrix(), rotation_zyx(*angles), atol=1e-14)
    np.testing.assert_allclose(euler_from_quaternion(quaternion, angles), angles, atol=1e-12)


def test_heading_and_roll_continue_across_pi():
    """quadstudy's psi is unbounded: back from a quaternion it stays on the branch it started from."""
    angles = np.array([0.1, 0.2, 2 * np.pi + 3.1])
    back = euler_from_quaternion(quaternion_from_euler(*angles), angles - [0.0, 0.0, 0.2])
    np.testing.assert_allclose(back, angles, atol=1e-12)


def test_state_round_trip():
    """Position, world velocity and body rates are copied; the attitude goes through the quaternion."""
    x = np.arange(1.0, 13.0) / 10
    rotor_speeds = np.array([1.0, 2.0, 3.0, 4.0])
    state = to_rotorpy(x, rotor_speeds)
    np.testing.assert_array_equal(state["x"], x[0:3])
    np.testing.assert_array_equal(state["v"], x[6:9])
    np.testing.assert_array_equal(state["w"], x[9:12])
    np.testing.assert_array_equal(state["rotor_speeds"], rotor_speeds)
    np.testing.assert_allclose(from_rotorpy(state, x[3:6]), x, atol=1e-14)


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
def test_rotorpy_allocation_is_the_models_input_map(vehicle):
    """rotorpy's own thrust/moment allocation (f_to_TM) from our rotor positions, directions and K_m/K_f
    equals the torque rows of our B times the principal inertia: same signs, arms and yaw coefficients."""
    params = VEHICLES[vehicle]
    plant = rotorpy_plant(params)
    b = LinearModel.at_hover(params, 0.2).b
    np.testing.assert_allclose(plant.vehicle.f_to_TM[0], b[8] * params.mass, rtol=1e-14)
    np.testing.assert_allclose(
        plant.vehicle.f_to_TM[1:], np.diag(params.principal_inertia) @ b[9:12], rtol=1e-14, atol=1e-18
    )


@pytest.mark.parametrize("motor_lag", [False, True])
def test_hover_stays_hover(motor_lag):
    """u = 0 is m g / 4 per rotor, the hover thrust: rotorpy's gravity and thrust mapping cancel."""
    plant = rotorpy_plant(QuadParams(mass=2.0), motor_lag=motor_lag)
    x = np.zeros(12)
    for _ in range(10):
        x = plant.advance(x, np.zeros(4), NO_RATE, NO_FORCE)
    np.testing.assert_allclose(x, 0.0, atol=1e-10)


def test_motor_lag_delays_the_thrust():
    """A thrust step through rotorpy's first-order motor: the climb rate after one sample falls short of
    the instantaneous motors' by about (climb acceleration) * tau_m."""
    params = QuadParams(mass=2.0)
    u = np.full(4, 0.5)
    rates = [
        rotorpy_plant(params, motor_lag=lag).advance(np.zeros(12), u, NO_RATE, NO_FORCE)[8]
        for lag in (False, True)
    ]
    shortfall = 4 * 0.5 / params.mass * Aerodynamics().motor_time_constant
    assert rates[1] < rates[0]
    assert rates[0] - rates[1] == pytest.approx(shortfall, rel=0.1)


def test_aero_drag_slows_the_vehicle():
    x = np.zeros(12)
    x[6] = 5.0  # xdot, m/s
    speeds = [
        rotorpy_plant(QuadParams(mass=2.0), aero=aero).advance(x, np.zeros(4), NO_RATE, NO_FORCE)[6]
        for aero in (False, True)
    ]
    assert speeds[0] == pytest.approx(5.0, abs=1e-9) and speeds[1] < 5.0 - 1e-3


@pytest.mark.parametrize(
    ("reference", "mass"), [({"kind": "step"}, 20.0), ({"kind": "path3d"}, 20.0), ({"kind": "path3d"}, 2.0)]
)
def test_rotorpy_agrees_with_the_nonlinear_plant(make_case, reference, mass):
    """Conversions exercised: Euler <-> quaternion (attitude), world position and velocity, body rates,
    u -> cmd_motor_thrusts = u + m g / 4 -> rotor speed sqrt(T / K_f), + configuration rotor positions
    and directions (roll, pitch, yaw torques), isotropic inertia, gravity. Inputs: the MPC's on the
    paper's step and path over 20 s (recorded on the linear plant), applied open loop from hover to
    both nonlinear plants, with aero and motor lag off; the path's inputs carry both plants hundreds
    of metres away, tumbling, which makes the check strict."""
    inputs = simulate(make_case(reference=reference, parameters={"mass": mass})).input[:-1]
    difference, largest = open_loop_difference(QuadParams(mass=mass), inputs, 0.2)
    assert difference < 1e-6
    assert largest > (100.0 if reference["kind"] == "path3d" else 0.9)
