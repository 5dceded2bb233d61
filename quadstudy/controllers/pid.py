"""The altitude PID baseline of SPEC section 3 (paper section 3.1, eq. 3.1, Table 1 gains).

u = K_p e + K_i int(e) + K_d de/dt on e = z_r - z, applied to each rotor (total 4u).
``continuous`` (default): the PID acts in continuous time between samples while the reference is
held, so a reference jump dr at a sample kicks each rotor by the impulse K_d dr (N s) -- with the
derivative on the measurement there is no kick. ``discrete``: the PID runs at the sample time with
a backward-difference derivative and its output is held.
"""

from __future__ import annotations

import numpy as np

from quadstudy.controllers.base import ControlAction, Controller
from quadstudy.controllers.specs import PIDSpec
from quadstudy.vehicle.model import N_INPUTS, N_STATES
from quadstudy.vehicle.plants import ContinuousLaw

Z, ZDOT = 2, 8
ONES = np.ones((N_INPUTS, 1))


class _AltitudePID(Controller):
    def __init__(self, spec: PIDSpec) -> None:
        self.spec = spec

    def start(self, model, reference, time, log, x0) -> None:
        self._z_ref = reference.outputs(time)[:, 2]
        self._previous_ref = x0[Z]  # before t_0 the vehicle was held where it starts
        self._action = ControlAction(np.zeros(N_INPUTS))


class ContinuousPID(_AltitudePID):
    def __init__(self, spec: PIDSpec) -> None:
        super().__init__(spec)
        gain_x = np.zeros((1, N_STATES))
        gain_x[0, Z], gain_x[0, ZDOT] = -spec.kp, -spec.kd
        rate_x = np.zeros((1, N_STATES))
        rate_x[0, Z] = -1.0  # c' = z_r - z: the integral of the error
        self.law = ContinuousLaw(ONES @ gain_x, ONES * spec.ki, rate_x)

    def start(self, model, reference, time, log, x0) -> None:
        super().start(model, reference, time, log, x0)
        self._action.impulse = np.zeros(N_INPUTS)
        self._action.rate = np.zeros(1)

    def step(self, k, x) -> ControlAction:
        z_ref = self._z_ref[k]
        if self.spec.derivative == "error":  # d/dt of a held reference jump: an impulse
            self._action.impulse[:] = self.spec.kd * (z_ref - self._previous_ref)
        self._previous_ref = z_ref
        self._action.u[:] = self.spec.kp * z_ref
        self._action.rate[0] = z_ref
        return self._action

    def initial_controller_state(self) -> np.ndarray:
        return np.zeros(1)


class DiscretePID(_AltitudePID):
    def start(self, model, reference, time, log, x0) -> None:
        super().start(model, reference, time, log, x0)
        self._ts, self._integral = model.ts, 0.0
        self._previous_error, self._previous_z = self._previous_ref - x0[Z], x0[Z]

    def step(self, k, x) -> ControlAction:
        spec, z = self.spec, x[Z]
        error = self._z_ref[k] - z
        self._integral += error * self._ts
        if spec.derivative == "error":
            derivative = (error - self._previous_error) / self._ts
        else:
            derivative = -(z - self._previous_z) / self._ts
        self._previous_error, self._previous_z = error, z
        self._action.u[:] = spec.kp * error + spec.ki * self._integral + spec.kd * derivative
        return self._action
