"""rotorpy's ``Multirotor`` as the plant: a simulator no one here wrote (quaternions, motor lag, drag).

Every convention between the two is mapped in this module and nowhere else (tests/test_rotorpy.py
checks each one):

- world frame: both z up, gravity along -z; position and velocity are world-frame (m, m/s): copied.
- attitude: quadstudy's ZYX Euler angles, R = Rz(psi) Ry(theta) Rx(phi) body to world (eq. 2.10);
  rotorpy's unit quaternion q = [i, j, k, w] (scalar last, as scipy) of the same body-to-world
  rotation. Back from rotorpy, theta = -asin(R_31) in [-pi/2, pi/2] and phi, psi are continued from
  the state the interval started at (no 2 pi jumps: quadstudy's psi is unbounded).
- body rates [p, q, r] (rad/s, body frame) = rotorpy's w: copied.
- inputs: u_i, rotor i's thrust deviation from hover (N) -> ``cmd_motor_thrusts`` = u_i + m g / 4;
  rotorpy turns it into a rotor speed sqrt(T / k_eta) clipped to [0, rotor_speed_max].
- airframe: k_eta = K_f (N s^2), k_m = K_m (N m s^2), so each rotor's yaw torque per newton is
  K_m / K_f with the sign of its rotor direction; rotor positions and directions from ``QuadParams``
  (the paper's + configuration: rotor 1 at -x, 2 at +y, 3 at +x, 4 at -y, which gives its
  pdot = l (F2 - F4) / I, qdot = l (F1 - F3) / I); principal inertia on the diagonal.

rotorpy's ``Multirotor.step`` holds its command over the interval and integrates with scipy's
``solve_ivp``; it is given the same method and tolerances as quadstudy's ``NonlinearPlant``.
Without motor lag the rotors are set to the commanded speed at the start of each interval (the
command is held, so they stay there exactly, whatever rotorpy's time constant). rotorpy has no
external-force input and holds its command between samples: cases with force disturbances or a
continuous-time controller are refused when the study is read.
"""

from __future__ import annotations

import numpy as np

from quadstudy.vehicle.model import LinearModel
from quadstudy.vehicle.params import QuadParams
from quadstudy.vehicle.plant_specs import Aerodynamics, RotorpyPlantSpec

#: solve_ivp settings of ``Multirotor.step``: NonlinearPlant's. rotorpy's default (RK45 at solve_ivp's
#: rtol 1e-3, atol 1e-6) strays 2e-2 from it on the paper's path inputs; these agree to 2e-8.
INTEGRATOR = {"method": "DOP853", "rtol": 1e-10, "atol": 1e-12}
#: Index blocks of quadstudy's state (model.py order).
POSITION, ANGLES, VELOCITY, RATES = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)


def quaternion_from_euler(phi: float, theta: float, psi: float) -> np.ndarray:
    """[i, j, k, w] of R_ZYX(phi, theta, psi) (eq. 2.10), half-angle product form."""
    cf, sf = np.cos(phi / 2), np.sin(phi / 2)
    ct, st = np.cos(theta / 2), np.sin(theta / 2)
    cp, sp = np.cos(psi / 2), np.sin(psi / 2)
    return np.array(
        [
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp,
            cf * ct * cp + sf * st * sp,
        ]
    )


def euler_from_quaternion(quaternion: np.ndarray, near: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (phi, theta, psi) of a unit quaternion [i, j, k, w]; phi and psi are taken on
    the 2 pi branch nearest to ``near`` (3,), the angles the interval started from."""
    i, j, k, w = quaternion
    phi = np.arctan2(2 * (w * i + j * k), 1 - 2 * (i * i + j * j))
    theta = np.arcsin(np.clip(2 * (w * j - k * i), -1.0, 1.0))
    psi = np.arctan2(2 * (w * k + i * j), 1 - 2 * (j * j + k * k))
    return np.array([_nearest_branch(phi, near[0]), theta, _nearest_branch(psi, near[2])])


def _nearest_branch(angle: float, near: float) -> float:
    return angle + 2 * np.pi * np.round((near - angle) / (2 * np.pi))


def rotorpy_parameters(params: QuadParams, aero: Aerodynamics) -> dict:
    """rotorpy's vehicle dictionary (the keys of rotorpy/vehicles/hummingbird_params.py) for ``params``.

    The rotors give 0 to m g / 2 (rotor speeds 0 to sqrt(m g / (2 K_f))): hover +- m g / 4, the input
    bound of the paper's reading (SPEC section 2).
    """
    ixx, iyy, izz = params.principal_inertia
    positions = {f"r{i + 1}": np.array([x, y, 0.0]) for i, (x, y) in enumerate(params.rotor_positions)}
    max_thrust = 2.0 * params.hover_thrust_per_rotor
    return {
        "mass": params.mass,
        "Ixx": ixx,
        "Iyy": iyy,
        "Izz": izz,
        "Ixy": 0.0,
        "Iyz": 0.0,
        "Ixz": 0.0,
        "num_rotors": 4,
        "rotor_pos": positions,
        "rotor_directions": np.array(params.rotor_directions, dtype=float),
        "c_Dx": aero.frame_drag[0],
        "c_Dy": aero.frame_drag[1],
        "c_Dz": aero.frame_drag[2],
        "k_eta": params.thrust_coefficient,
        "k_m": params.moment_coefficient,
        "k_d": aero.rotor_drag,
        "k_z": aero.induced_inflow,
        "k_h": aero.translational_lift,
        "k_flap": aero.flapping,
        "tau_m": aero.motor_time_constant,
        "rotor_speed_min": 0.0,
        "rotor_speed_max": np.sqrt(max_thrust / params.thrust_coefficient),
        "motor_noise_std": 0.0,
    }


class RotorpyPlant:
    """One case's airframe simulated by rotorpy; ``advance`` and ``kick`` as the plants of plants.py.

    spec.aero: rotorpy's frame drag, rotor drag, induced inflow and translational lift on (with
    ``spec.aerodynamics``). spec.motor_lag: rotor speeds follow their command with rotorpy's
    first-order lag (``motor_time_constant``); off: the rotors reach it at once.
    """

    def __init__(self, model: LinearModel, spec: RotorpyPlantSpec) -> None:
        from rotorpy.vehicles.multirotor import Multirotor  # optional extra `rotorpy`

        params = model.params
        self.model, self.motor_lag = model, spec.motor_lag
        self.vehicle = Multirotor(
            rotorpy_parameters(params, spec.aerodynamics),
            control_abstraction="cmd_motor_thrusts",
            aero=spec.aero,
            integrator_kwargs=dict(INTEGRATOR),
        )
        # rotorpy fixes g = 9.81 in its constructor; the case's own gravity replaces it
        self.vehicle.g, self.vehicle.weight = (
            params.gravity,
            np.array([0.0, 0.0, -params.mass * params.gravity]),
        )
        hover_speed = np.sqrt(params.hover_thrust_per_rotor / params.thrust_coefficient)
        self.rotor_speeds = np.full(4, hover_speed)  # rad/s; the case starts at hover

    def advance(self, state: np.ndarray, u: np.ndarray, rate: np.ndarray, force: np.ndarray) -> np.ndarray:
        """The state (12,) one sample later, from ``state`` (12,) with rotor thrust deviations ``u``
        (4,) N held; ``rate`` is empty and ``force`` zero (checked when the study is read)."""
        thrusts = u + self.model.params.hover_thrust_per_rotor
        command = {"cmd_motor_thrusts": thrusts}
        if not self.motor_lag:
            self.rotor_speeds = self.vehicle.get_cmd_motor_speeds(None, command).clip(
                self.vehicle.rotor_speed_min, self.vehicle.rotor_speed_max
            )
        after = self.vehicle.step(to_rotorpy(state, self.rotor_speeds), command, self.model.ts)
        self.rotor_speeds = after["rotor_speeds"]
        return from_rotorpy(after, state[ANGLES])

    def kick(self, x: np.ndarray, rotor_impulse: np.ndarray | None, world_impulse: np.ndarray) -> None:
        """Impulses come from continuous-time controllers and disturbances, both refused with rotorpy."""


def to_rotorpy(x: np.ndarray, rotor_speeds: np.ndarray) -> dict:
    """rotorpy's state dictionary for quadstudy's state x (12,) and rotor speeds (4,) rad/s, no wind."""
    return {
        "x": x[POSITION].copy(),
        "v": x[VELOCITY].copy(),
        "q": quaternion_from_euler(*x[ANGLES]),
        "w": x[RATES].copy(),
        "wind": np.zeros(3),
        "rotor_speeds": np.array(rotor_speeds, dtype=float),
    }


def from_rotorpy(state: dict, near: np.ndarray) -> np.ndarray:
    """quadstudy's state (12,) of rotorpy's state dictionary; ``near``: angles to continue phi, psi from."""
    x = np.empty(12)
    x[POSITION], x[VELOCITY], x[RATES] = state["x"], state["v"], state["w"]
    x[ANGLES] = euler_from_quaternion(state["q"], near)
    return x


def open_loop_difference(params: QuadParams, inputs: np.ndarray, ts: float) -> tuple[float, float]:
    """The cross-check: quadstudy's NonlinearPlant and rotorpy (aero and motor lag off) driven from
    hover by the same inputs (K, 4) N held over ``ts`` s each. Returns (the largest absolute state
    difference over the run, the largest absolute state entry of our plant), in state units."""
    from quadstudy.vehicle.plants import NonlinearPlant

    model = LinearModel.at_hover(params, ts)
    ours, theirs = (
        NonlinearPlant(model, None),
        RotorpyPlant(model, RotorpyPlantSpec(kind="rotorpy", aero=False, motor_lag=False)),
    )
    x_ours, x_theirs, no_rate, no_force = np.zeros(12), np.zeros(12), np.zeros(0), np.zeros(3)
    difference = largest = 0.0
    for u in inputs:
        x_ours = ours.advance(x_ours, u, no_rate, no_force)
        x_theirs = theirs.advance(x_theirs, u, no_rate, no_force)
        difference = max(difference, float(np.max(np.abs(x_ours - x_theirs))))
        largest = max(largest, float(np.max(np.abs(x_ours))))
    return difference, largest
