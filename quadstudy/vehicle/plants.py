"""The simulated airframe: the exact linear model (default), the nonlinear one (SPEC section 4), or
rotorpy's (``rotorpy_``, the optional extra), as the case's ``plant`` says (``make_plant``).

Both advance one sample interval with the controller's input held, the external force held, and
(for a continuous-time controller) its ``ContinuousLaw`` integrated jointly with the airframe.
Impulses (a PID's derivative kick, an impulse disturbance) change velocities at the sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quadstudy.vehicle.model import (
    N_INPUTS,
    N_STATES,
    VELOCITY_INDEX,
    LinearModel,
    dynamics,
    force_input_matrix,
    rotation_zyx,
    rotor_torques,
    zoh,
)
from quadstudy.vehicle.plant_specs import PlantSpec, RotorpyPlantSpec

RATE_INDEX = np.array([9, 10, 11])
_VELOCITY = slice(int(VELOCITY_INDEX[0]), int(VELOCITY_INDEX[-1]) + 1)  # VELOCITY_INDEX as a slice: a view
RTOL, ATOL = 1e-10, 1e-12  # solve_ivp tolerances of the integrated plants


@dataclass(frozen=True)
class ContinuousLaw:
    """Feedback acting inside each sample interval, with a controller state c (nc,):

        u(t) = u_k + gain_x x(t) + gain_c c(t),     c'(t) = rate_k + rate_x x(t)

    u_k and rate_k are held over the interval (returned by ``step``); the matrices are constant.
    gain_x (4, 12), gain_c (4, nc), rate_x (nc, 12).
    """

    gain_x: np.ndarray
    gain_c: np.ndarray
    rate_x: np.ndarray

    #: The plant may discretise it exactly with the airframe; a law that is not linear (the position
    #: PID's ``CascadeLaw``) is integrated. bound: the |u_i| clip of such a law (N; it then counts
    #: ``rotors_at_bound(u)`` for the log), None here.
    linear: ClassVar[bool] = True
    bound: ClassVar[float | None] = None

    def input(self, u_k: np.ndarray, x: np.ndarray, c: np.ndarray) -> np.ndarray:
        """u(t) (4,) at state x (12,) and controller state c (nc,)."""
        return u_k + self.gain_x @ x + self.gain_c @ c


def integrate_interval(rate_of, law: ContinuousLaw | None, ts: float, state, u, rate) -> np.ndarray:
    """[x; c] after ts (s) from ``state`` with u (4,) and ``rate`` (nc,) held: xdot = rate_of(x, u_now),
    u_now = u, or the ContinuousLaw's u(t); c' = rate + rate_x x. DOP853 at tolerances RTOL, ATOL."""

    def rhs(_t, w):
        x, c = w[:N_STATES], w[N_STATES:]
        if law is None:
            return rate_of(x, u)
        return np.concatenate([rate_of(x, law.input(u, x, c)), rate + law.rate_x @ x])

    from scipy.integrate import (
        solve_ivp,  # here: scipy.integrate costs ~0.2 s to import, linear runs skip it
    )

    return solve_ivp(rhs, (0.0, ts), state, method="DOP853", rtol=RTOL, atol=ATOL).y[:, -1]


def interval_maps(model: LinearModel, law: ContinuousLaw | None) -> tuple[np.ndarray, np.ndarray]:
    """(a, b): one sample interval of the linear plant, [x; c]_{k+1} = a [x; c]_k + b [u_k; rate_k; f_k]:
    A_d (12, 12) and [B_d E_d] (12, 7) of the model, or with a linear ContinuousLaw the exact ZOH of
    the closed loop, (12 + nc, 12 + nc) and (12 + nc, 4 + nc + 3)."""
    if law is None or not law.linear:
        return model.ad, np.concatenate((model.bd, model.ed), axis=1)  # (np.hstack's, without its calls)
    nc = law.rate_x.shape[0]
    a = np.block([[model.a + model.b @ law.gain_x, model.b @ law.gain_c], [law.rate_x, np.zeros((nc, nc))]])
    e = np.vstack([force_input_matrix(model.params), np.zeros((nc, 3))])
    b = np.hstack(
        [
            np.vstack([model.b, np.zeros((nc, N_INPUTS))]),
            np.vstack([np.zeros((N_STATES, nc)), np.eye(nc)]),
            e,
        ]
    )
    return zoh(a, b, model.ts)


class LinearPlant:
    """x_{k+1} = A_d x_k + B_d u_k + E_d f_k (eq. 2.20), or its closed-loop ZOH with a ContinuousLaw
    (``interval_maps``); a law that is not linear (``ContinuousLaw.linear``) is integrated with the
    linear model instead."""

    def __init__(self, model: LinearModel, law: ContinuousLaw | None) -> None:
        self.model, self.law = model, law
        self._integrated = law is not None and not law.linear
        a, b = interval_maps(model, law)
        self._a, self._b = np.ascontiguousarray(a), np.ascontiguousarray(b)  # (``dot`` copies others)
        self._a_state, self._b_held = np.zeros(len(a)), np.zeros(len(a))  # the products' buffers
        self._held = np.zeros(b.shape[1])  # [u; rate; force], rewritten by every ``advance``
        nc = len(a) - N_STATES
        self._rates, self._forces = slice(N_INPUTS, N_INPUTS + nc), slice(N_INPUTS + nc, None)

    def advance(self, state: np.ndarray, u: np.ndarray, rate: np.ndarray, force: np.ndarray) -> np.ndarray:
        """Next augmented state [x; c] (a new array) from [x; c] (12 + nc,), held u (4,), rate (nc,)
        and force (3,) N: a [x; c] + b [u; rate; force] (``interval_maps``), the products by
        ``ndarray.dot``: the same BLAS dgemv as ``@``, to the bit, at a third of its call cost."""
        if self._integrated:
            model, push = self.model, force_input_matrix(self.model.params) @ force
            return integrate_interval(
                lambda x, u_now: model.a @ x + model.b @ u_now + push, self.law, model.ts, state, u, rate
            )
        held = self._held
        held[:N_INPUTS] = u
        if len(rate):  # (assigning an empty slice costs as much as a full one)
            held[self._rates] = rate
        held[self._forces] = force
        return self._a.dot(state, self._a_state) + self._b.dot(held, self._b_held)

    def kick(self, x: np.ndarray, rotor_impulse: np.ndarray | None, world_impulse: np.ndarray) -> None:
        """Apply rotor impulses (4,) N s through B and a world-frame impulse (3,) N s, in place."""
        if rotor_impulse is not None:
            x += self.model.b @ rotor_impulse
        x[_VELOCITY] += world_impulse / self.model.params.mass


class NonlinearPlant:
    """Integrates the nonlinear model (``model.dynamics``) over each interval (``integrate_interval``)."""

    def __init__(self, model: LinearModel, law: ContinuousLaw | None) -> None:
        self.model, self.law = model, law

    def advance(self, state, u, rate, force):
        params = self.model.params
        return integrate_interval(
            lambda x, u_now: dynamics(x, u_now, params, force), self.law, self.model.ts, state, u, rate
        )

    def kick(self, x, rotor_impulse, world_impulse):
        params = self.model.params
        if rotor_impulse is not None:
            thrust_axis = rotation_zyx(*x[3:6])[:, 2]
            x[VELOCITY_INDEX] += thrust_axis * np.sum(rotor_impulse) / params.mass
            x[RATE_INDEX] += rotor_torques(rotor_impulse, params)
        x[VELOCITY_INDEX] += world_impulse / params.mass


PLANTS = {"linear": LinearPlant, "nonlinear": NonlinearPlant}


def make_plant(spec: PlantSpec, model: LinearModel, law: ContinuousLaw | None):
    """The plant a case's ``plant`` names (``plant_specs``), for its model and controller law."""
    if isinstance(spec, RotorpyPlantSpec):
        from quadstudy.vehicle.rotorpy_ import (
            RotorpyPlant,  # imports rotorpy, the optional extra
        )

        return RotorpyPlant(model, spec)
    return PLANTS[spec](model, law)
