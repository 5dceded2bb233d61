"""The position PID (``{kind: pid, loops: position}``): a cascade that flies x, y, z and heading.

- z: the paper's altitude PID (pid.py: same gains, same ``mode``) gives u_z, a per-rotor thrust
  deviation (N) asking the vertical acceleration 4 u_z / m; at a tilt the rotors give it divided by
  cos(phi) cos(theta) (thrust tilt compensation; none at hover, so the paper's z loop is unchanged).
- x, y: position PD to a desired acceleration, a = rddot + kp_xy (r - p) + kd_xy (rdot - pdot)
  (m/s^2; reference velocity analytic, ``references``; acceleration ``targets``), turned into the
  roll and pitch that produce it at
  hover, theta_d = a_x / g and phi_d = -a_y / g (the couplings A[6,4] = g, A[7,3] = -g of eq. 2.16;
  written for small yaw, which the yaw hold keeps), each limited to +-``max_tilt``.
- attitude and yaw hold: alpha = kp (angle_d - angle) - kd rate (rad/s^2) per axis, psi_d = psi_r.
- mixer: the rotor thrusts that give alpha with no net thrust, from the model's own input map (the
  rows pdot, qdot, rdot of B), so it follows the airframe's rotor positions.
- saturation: each rotor's input within +-``input_bound`` (an ESC cannot give more), attitude
  first (``attitude_first``), logged per step as active constraints (``StepLog.active_constraints``:
  rotors at their bound).

``continuous``: the cascade acts inside each interval as a ``CascadeLaw`` that the plant integrates
(the altitude PID's integral state too); a reference jump gives no derivative kick, which no
saturated ESC could deliver. ``discrete``: the discrete altitude PID and the cascade at the samples.
"""

from __future__ import annotations

import numpy as np

from quadstudy.controllers.base import ControlAction
from quadstudy.controllers.pid import ContinuousPID, DiscretePID
from quadstudy.vehicle.model import N_INPUTS, LinearModel
from quadstudy.vehicle.plants import ContinuousLaw

POSITION, VELOCITY, ANGLES, RATES, PSI = slice(0, 2), slice(6, 8), slice(3, 6), slice(9, 12), 5
ACCELERATION = slice(12, 14)  # of the targets: the reference state (12) then its x, y acceleration
TORQUE_ROWS = slice(9, 12)  # pdot, qdot, rdot rows of B
AT_BOUND = 1e-9
#: cos(phi) cos(theta) below this is taken as this in the tilt compensation (beyond ~60 degrees)
MIN_TILT_COSINE = 0.5


def torque_mixer(model: LinearModel) -> np.ndarray:
    """(4, 3): rotor thrust deviations (N) giving body angular accelerations [pdot, qdot, rdot] (rad/s^2)
    with zero net thrust (the torque rows of B completed by the thrust row, inverted)."""
    rows = np.vstack([np.ones(N_INPUTS), model.b[TORQUE_ROWS]])
    return np.linalg.inv(rows)[:, 1:]


def attitude_first(collective: np.ndarray, torque: np.ndarray, bound: float) -> np.ndarray:
    """Rotor inputs (4,) within +-bound: the torque part (4,) kept (scaled down only if its spread
    alone exceeds 2 bound), the collective part (4,) equal entries moved into the room left. A
    clip of the sum instead would lose roll and pitch control exactly when thrust runs short."""
    spread = torque.max() - torque.min()
    if spread > 2.0 * bound:
        torque = torque * (2.0 * bound / spread)
    room = np.clip(collective[0], -bound - torque.min(), bound - torque.max())
    return np.clip(room + torque, -bound, bound)


class Cascade:
    """The x/y, attitude and yaw loops, the tilt compensation and the clip, for one case's model."""

    def __init__(self, spec, model: LinearModel) -> None:
        params = model.params
        self.spec, self.gravity, self.hover = spec, params.gravity, params.hover_thrust_per_rotor
        self.mixer = torque_mixer(model)
        if spec.input_bound == "hover":
            raise ValueError(
                "input_bound 'hover' is resolved by the case (study.resolution): build the PID from a "
                "CaseSpec"
            )
        self.bound = spec.input_bound

    def input(self, x: np.ndarray, u_z: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """u (4,) N from the state x (12,), the altitude loop's per-rotor u_z (4,) and the target
        (14,): the reference state x_ref and its x, y acceleration (``targets``)."""
        spec = self.spec
        (kp_xy, kd_xy), (kp_att, kd_att), (kp_yaw, kd_yaw) = (
            spec.xy_gains,
            spec.attitude_gains,
            spec.yaw_gains,
        )
        accel = (
            x_ref[ACCELERATION]
            + kp_xy * (x_ref[POSITION] - x[POSITION])
            + kd_xy * (x_ref[VELOCITY] - x[VELOCITY])
        )
        wanted = np.clip([-accel[1] / self.gravity, accel[0] / self.gravity], -spec.max_tilt, spec.max_tilt)
        phi, theta, psi = x[ANGLES]
        p, q, r = x[RATES]
        alpha = [
            kp_att * (wanted[0] - phi) - kd_att * p,
            kp_att * (wanted[1] - theta) - kd_att * q,
            kp_yaw * (x_ref[PSI] - psi) - kd_yaw * r,
        ]
        tilt = max(np.cos(phi) * np.cos(theta), MIN_TILT_COSINE)
        collective, torque = (self.hover + u_z) / tilt - self.hover, self.mixer @ alpha
        if self.bound is None:
            return collective + torque
        return attitude_first(collective, torque, self.bound)

    def rotors_at_bound(self, u: np.ndarray) -> int:
        """How many of u (4,) are at the bound (within AT_BOUND, relative: rounding of the mixing)."""
        return 0 if self.bound is None else int(np.sum(np.abs(u) >= self.bound * (1.0 - AT_BOUND)))


def targets(reference, time: np.ndarray) -> np.ndarray:
    """(K, 14) per sample: the reference state (outputs and analytic velocities) and the reference's
    x, y acceleration, the change of its velocity across the sample interval around t_k."""
    half = 0.5 * (time[1] - time[0]) if len(time) > 1 else 0.0
    if half == 0.0:
        return np.hstack([reference.states(time, with_velocity=True), np.zeros((len(time), 2))])
    slope = (reference.velocities(time + half) - reference.velocities(time - half))[:, :2] / (2.0 * half)
    return np.hstack([reference.states(time, with_velocity=True), slope])


class CascadeLaw:
    """A ``ContinuousLaw`` whose input is the cascade: u(t) = cascade(x, altitude u(t), x_ref_k).

    gain_x, gain_c, rate_x: the altitude PID's (its integral state c is the plant's to integrate).
    ``target``: the reference state held over the interval, set at each sample.
    """

    linear = False

    def __init__(self, altitude: ContinuousLaw, cascade: Cascade) -> None:
        self.altitude, self.cascade = altitude, cascade
        self.gain_x, self.gain_c, self.rate_x = altitude.gain_x, altitude.gain_c, altitude.rate_x
        self.bound = cascade.bound
        self.target = np.zeros(14)

    def input(self, u_k: np.ndarray, x: np.ndarray, c: np.ndarray) -> np.ndarray:
        return self.cascade.input(x, self.altitude.input(u_k, x, c), self.target)

    def rotors_at_bound(self, u: np.ndarray) -> int:
        return self.cascade.rotors_at_bound(u)


class ContinuousPositionPID(ContinuousPID):
    """The cascade in continuous time (``CascadeLaw``); the simulator logs the rotors at their bound
    at t_k."""

    def __init__(self, spec) -> None:
        super().__init__(spec)
        self._altitude_law = self.law

    def start(self, model, reference, time, log, x0) -> None:
        super().start(model, reference, time, log, x0)
        self.law = CascadeLaw(self._altitude_law, Cascade(self.spec, model))
        self._targets = targets(reference, time)

    def step(self, k, x) -> ControlAction:
        action = super().step(k, x)
        action.impulse[:] = 0.0  # a reference jump's kick: no ESC delivers an impulse
        self.law.target = self._targets[k]
        return action


class DiscretePositionPID(DiscretePID):
    """The cascade at the samples on the discrete altitude PID's u_z."""

    def start(self, model, reference, time, log, x0) -> None:
        super().start(model, reference, time, log, x0)
        self._cascade, self._log = Cascade(self.spec, model), log
        self._targets = targets(reference, time)

    def step(self, k, x) -> ControlAction:
        action = super().step(k, x)
        action.u[:] = self._cascade.input(x, action.u, self._targets[k])
        self._log.active_constraints[k] = self._cascade.rotors_at_bound(action.u)
        return action
