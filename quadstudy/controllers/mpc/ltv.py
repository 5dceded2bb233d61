"""The MPC of ``linearization: trajectory``: the QP of SPEC section 2 on the nonlinear model linearised
along the previous plan shifted (successive linearisation, one QP per step, as real-time iteration).

At step k, stage i = 0..N-1 is linearised at a point (xb_i, ub_i): xb_0 = x_k (the measured state),
xb_i and ub_i the last usable plan's state and input of the same time (the plan shifted; past its end
its last state and input; before the first plan: x_k and hover thrust). The stage model is the
linearisation at that point of the exact zero-order-hold map F(x, u) (the nonlinear model flown over
Ts with u held, SPEC section 4):

    x_{i+1} = A_i x_i + B_i u_i + d_i,   A_i = dF/dx,  B_i = dF/du,
    d_i = F(xb_i, ub_i) - A_i xb_i - B_i ub_i,

the sensitivities integrated with the flight (``affine_stage``). So the trim (the thrust that holds a
tilted, moving vehicle) is in d_i, and the stage is exact at its point whatever the attitude; at hover
with ub = 0 it is the hover ZOH model of ``vehicle/model.py`` (d = 0). Linearising the continuous model
at the point and discretising that instead was tried first: at m = 20 kg the rotors turn the vehicle by
about a radian within one 0.2 s sample, the held-point model misses that, and the loop tumbled at once.

The QP is condensed as ``condensing.py`` does for the hover model (same variables z = (v_0..v_{N-1}),
u_i = -K x_i + v_i with the hover LQR gain K, or K = 0 for ``condensing: plain``), with time-varying
blocks and affine offsets:

    X = Phi x_k + Gam z + W,   U = Mu x_k + Nu z + Wu,   V(z) = (X - X_ref)' Qbar (X - X_ref) + U' Rbar U

with the same weights, the same bounds (inputs |u_i| <= b, angles on x_{k+1..k+N}) and the same backends.
H and the rows change every step, so the backend is set up anew each step (``make_backend``) and
warm-started with the previous plan shifted; the unconstrained minimiser is taken when it satisfies
every bound (``shortcut``), as for the hover model. A step without a usable QP solution applies the
spec's fallback (``shift``, ``hold``, ``zero``; ``soft``: the soft-constrained QP of ``soft.py``).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from quadstudy.backends import make_backend
from quadstudy.backends.base import SOLVER_ERROR, USABLE, QPStructure
from quadstudy.controllers.base import ControlAction, Controller
from quadstudy.controllers.mpc.problem import resolved_input_bound, weights
from quadstudy.controllers.mpc.soft import SoftQP
from quadstudy.controllers.mpc.steps import ACTIVE_TOLERANCE
from quadstudy.controllers.statuses import SOFT, UNCONSTRAINED
from quadstudy.vehicle.model import (
    ANGLE_INDEX,
    N_INPUTS,
    N_STATES,
    gyroscopic_coefficients,
    torque_matrix,
)

#: Largest |theta| (rad) of a linearisation point (``_regular_point``).
POINT_PITCH_LIMIT = 1.45
#: Runge-Kutta steps per sample interval of ``affine_stage``.
SUBSTEPS = 8
#: A stage whose A_i or B_i has an entry beyond this crossed the Euler singularity (``_regular_stage``).
REGULAR_LIMIT = 1e4
RATE_INDEX = np.array([9, 10, 11])


def jacobians_at(x: np.ndarray, u: np.ndarray, params) -> tuple[np.ndarray, np.ndarray]:
    """(A_c (12, 12), B_c (12, 4)): the Jacobians of ``model.dynamics`` at one (x, u) (``rates``)."""
    _, a, b = rates(x[None, :], u[None, :], params)
    return a[0], b[0]


def rates(x: np.ndarray, u: np.ndarray, params) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f (n, 12), A_c (n, 12, 12), B_c (n, 12, 4)): ``model.dynamics`` and its Jacobians at n points
    x (n, 12), u (n, 4) at once, in closed form (eqs. 2.1-2.10 differentiated; tested against
    ``model.dynamics`` and complex steps)."""
    n = len(x)
    phi, theta, psi = x[:, 3], x[:, 4], x[:, 5]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    p, q, r = x[:, 9], x[:, 10], x[:, 11]
    thrust = (np.sum(u, axis=1) + 4.0 * params.hover_thrust_per_rotor) / params.mass  # per unit mass
    a, b = np.zeros((n, N_STATES, N_STATES)), np.zeros((n, N_STATES, N_INPUTS))
    a[:, 0:3, 6:9] = np.eye(3)
    euler = np.zeros((n, 3, 3))  # T_phithetapsi (eq. 2.9)
    euler[:, 0, 0], euler[:, 0, 1], euler[:, 0, 2] = 1.0, sf * st / ct, cf * st / ct
    euler[:, 1, 1], euler[:, 1, 2] = cf, -sf
    euler[:, 2, 1], euler[:, 2, 2] = sf / ct, cf / ct
    a[:, 3:6, 9:12] = euler
    a[:, 3, 3], a[:, 4, 3], a[:, 5, 3] = (cf * q - sf * r) * st / ct, -sf * q - cf * r, (cf * q - sf * r) / ct
    pitch_rate = (sf * q + cf * r) / ct**2
    a[:, 3, 4], a[:, 5, 4] = pitch_rate, pitch_rate * st
    axis = np.stack([cf * cp * st + sf * sp, cf * sp * st - cp * sf, cf * ct], axis=1)  # R_ZYX e_z (eq. 2.10)
    a[:, 6, 3], a[:, 7, 3], a[:, 8, 3] = cf * sp - sf * cp * st, -cf * cp - sf * sp * st, -sf * ct
    a[:, 6, 4], a[:, 7, 4], a[:, 8, 4] = cf * cp * ct, cf * sp * ct, -cf * st
    a[:, 6, 5], a[:, 7, 5] = sf * cp - cf * sp * st, sf * sp + cf * cp * st
    a[:, 6:9, 3:6] *= thrust[:, None, None]
    b[:, 6:9, :] = axis[:, :, None] / params.mass
    torque = torque_matrix(params)  # the airframe's rotor positions and principal inertias
    b[:, 9:12, :] = torque
    kx, ky, kz = gyroscopic_coefficients(params)  # Euler's coupling, zero for an isotropic airframe
    a[:, 9, 10], a[:, 9, 11], a[:, 10, 9], a[:, 10, 11], a[:, 11, 9], a[:, 11, 10] = (
        kx * r,
        kx * q,
        ky * r,
        ky * p,
        kz * q,
        kz * p,
    )
    angular = u @ torque.T + np.stack([kx * q * r, ky * p * r, kz * p * q], axis=1)
    f = np.concatenate(
        [
            x[:, 6:9],
            np.einsum("nij,nj->ni", euler, np.stack([p, q, r], axis=1)),
            axis * thrust[:, None] - [0.0, 0.0, params.gravity],
            angular,
        ],
        axis=1,
    )
    return f, a, b


def affine_stage(
    x: np.ndarray, u: np.ndarray, params, ts: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_i (12, 12), B_i (12, 4), d_i (12,)) at one point (``affine_stages``)."""
    a, b, d = affine_stages(x[None, :], u[None, :], params, ts)
    return a[0], b[0], d[0]


def affine_stages(
    x: np.ndarray, u: np.ndarray, params, ts: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (n, 12, 12), B (n, 12, 4), d (n, 12)): at n points x (n, 12), u (n, 4) at once, the
    linearisation of the exact ZOH map F(x, u) (the nonlinear model integrated over ``ts`` with u
    held): A = dF/dx, B = dF/du and d = F(x, u) - A x - B u, from the variational equations
    integrated with the state by ``SUBSTEPS`` classical Runge-Kutta steps."""
    n, n_x, n_u = len(x), N_STATES, N_INPUTS
    h = ts / SUBSTEPS

    def derivatives(state, sens):
        f, a, b = rates(state, u, params)
        gradient = a @ sens
        gradient[:, :, n_x:] += b
        return f, gradient

    state = x.astype(float)
    sens = np.zeros((n, n_x, n_x + n_u))
    sens[:, :, :n_x] = np.eye(n_x)
    for _ in range(SUBSTEPS):
        k1, s1 = derivatives(state, sens)
        k2, s2 = derivatives(state + 0.5 * h * k1, sens + 0.5 * h * s1)
        k3, s3 = derivatives(state + 0.5 * h * k2, sens + 0.5 * h * s2)
        k4, s4 = derivatives(state + h * k3, sens + h * s3)
        state = state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        sens = sens + h / 6.0 * (s1 + 2 * s2 + 2 * s3 + s4)
    a_d, b_d = sens[:, :, :n_x], sens[:, :, n_x:]
    return a_d, b_d, state - np.einsum("nij,nj->ni", a_d, x) - np.einsum("nij,nj->ni", b_d, u)


class TimeVaryingQP:
    """One step's condensed QP (module docstring). n = 4N variables. Rows: input rows (4N, only with a
    gain K) then angle rows (3N), stage-major, each ``-bound <= rows z + offset <= bound``; with K = 0
    the inputs are the box |z| <= b instead.

    phi (12N, 12), gam (12N, n), w (12N,); mu (4N, 12), nu (4N, n), wu (4N,); hessian (n, n);
    rows (m, n), row_offset_x (m, 12), row_offset (m,), row_bound (m,); box (n,) or None."""

    def __init__(self, stages, gain, weights, input_bound, angle_bound, horizon: int) -> None:
        stage_weight, terminal_weight, input_weight = weights
        n_x, n_u = N_STATES, N_INPUTS
        n = n_u * horizon
        state_x, state_z, state_w = np.eye(n_x), np.zeros((n_x, n)), np.zeros(n_x)
        phi, gam, w, mu, nu, wu = [], [], [], [], [], []
        # Invariant: x_{k+i} = state_x x_k + state_z z + state_w (i = 0: x_k itself).
        for i, (a, b, d) in enumerate(stages):
            select = np.zeros((n_u, n))
            select[:, i * n_u : (i + 1) * n_u] = np.eye(n_u)
            mu.append(-gain @ state_x), nu.append(select - gain @ state_z), wu.append(-gain @ state_w)
            state_x, state_z, state_w = (
                a @ state_x + b @ mu[-1],
                a @ state_z + b @ nu[-1],
                a @ state_w + b @ wu[-1] + d,
            )
            phi.append(state_x), gam.append(state_z), w.append(state_w)
        self.phi, self.gam, self.w = np.vstack(phi), np.vstack(gam), np.concatenate(w)
        self.mu, self.nu, self.wu = np.vstack(mu), np.vstack(nu), np.concatenate(wu)
        self.q_bar = np.kron(np.diag([1.0] * (horizon - 1) + [0.0]), stage_weight)
        self.q_bar[-n_x:, -n_x:] = terminal_weight
        self.r_bar = np.kron(np.eye(horizon), input_weight)
        hessian = 2.0 * (self.gam.T @ self.q_bar @ self.gam + self.nu.T @ self.r_bar @ self.nu)  # eq. 4.7
        self.hessian = 0.5 * (hessian + hessian.T)
        self._build_rows(gain, input_bound, angle_bound, horizon)

    def _build_rows(self, gain, input_bound, angle_bound, horizon) -> None:
        rows, offset_x, offset, bound = [], [], [], []
        plain = not np.any(gain)
        if input_bound is not None and not plain:
            rows.append(self.nu), offset_x.append(self.mu), offset.append(self.wu)
            bound.append(np.full(len(self.wu), input_bound))
        if angle_bound is not None:
            select = (np.arange(horizon)[:, None] * N_STATES + ANGLE_INDEX[None, :]).ravel()
            rows.append(self.gam[select]), offset_x.append(self.phi[select]), offset.append(self.w[select])
            bound.append(np.tile(angle_bound, horizon))
        n = self.hessian.shape[0]
        self.rows = np.vstack(rows) if rows else np.zeros((0, n))
        self.row_offset_x = np.vstack(offset_x) if rows else np.zeros((0, N_STATES))
        self.row_offset = np.concatenate(offset) if rows else np.zeros(0)
        self.row_bound = np.concatenate(bound) if rows else np.zeros(0)
        self.box = np.full(n, input_bound) if (input_bound is not None and plain) else None
        self.input_rows = n if (input_bound is not None and not plain) else 0

    @property
    def structure(self) -> QPStructure:
        return QPStructure(self.hessian, self.rows, self.box is not None)

    def vectors(self, x: np.ndarray, x_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(g, l, u) at state x (12,) and the full-state preview X_ref (12N,) (eq. 4.8 with offsets)."""
        state_error = self.phi @ x + self.w - x_ref
        gradient = 2.0 * (
            self.gam.T @ (self.q_bar @ state_error) + self.nu.T @ (self.r_bar @ (self.mu @ x + self.wu))
        )
        shifted = self.row_offset_x @ x + self.row_offset
        return gradient, -self.row_bound - shifted, self.row_bound - shifted

    def value(self, x: np.ndarray, x_ref: np.ndarray, z: np.ndarray) -> float:
        """V(z) of SPEC section 2 (no i = 0 state term), evaluated from the plan's own residuals."""
        error = self.phi @ x + self.gam @ z + self.w - x_ref
        inputs = self.inputs(x, z)
        return float(error @ self.q_bar @ error + inputs @ self.r_bar @ inputs)

    def inputs(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """U (4N,) of the plan z from x."""
        return self.mu @ x + self.nu @ z + self.wu

    def states(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """X = (x_{k+1}, ..., x_{k+N}) (12N,) of the plan z from x."""
        return self.phi @ x + self.gam @ z + self.w

    def feasible(self, z: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[bool, int]:
        """(every bound holds, how many rows are within ACTIVE_TOLERANCE of a bound) at z."""
        values, low, high = self.rows @ z, lower, upper
        if self.box is not None:
            values, low, high = (
                np.concatenate([values, z]),
                np.concatenate([low, -self.box]),
                np.concatenate([high, self.box]),
            )
        scale = np.maximum(1.0, np.abs(high - low) / 2)
        slack = np.minimum(values - low, high - values) / scale
        return bool(np.all(slack >= -ACTIVE_TOLERANCE)), int(np.count_nonzero(slack <= ACTIVE_TOLERANCE))


class TrajectoryMPC(Controller):
    """The MPC of ``{kind: mpc, linearization: trajectory}`` (module docstring). Uses the MPCSpec's
    horizon, weights, bounds, condensing, backend, solver settings, shortcut and fallback."""

    def __init__(self, spec) -> None:
        self.spec = spec
        self.backend_settings: dict = {}

    @property
    def solver_settings(self) -> dict:
        return self.backend_settings

    def start(self, model, reference, time, log, x0) -> None:
        spec, horizon = self.spec, self.spec.horizon
        stage, terminal, r, gain = weights(spec, model)
        self._weights = (stage, terminal, r)
        self._gain = np.zeros_like(gain) if spec.condensing == "plain" else gain
        self._input_bound = resolved_input_bound(spec)
        self._angle_bound = None if spec.angle_bounds is None else np.asarray(spec.angle_bounds)
        self._params, self._ts, self._log = model.params, model.ts, log
        preview_time = time[0] + model.ts * np.arange(len(time) + horizon)
        self._reference = reference.states(preview_time, spec.velocity_reference)  # (K + N, 12)
        self._states = np.zeros((len(time), N_STATES))
        self._applied: list[np.ndarray | None] = [None] * len(time)
        self._plan: _Plan | None = None
        self._action = ControlAction(np.zeros(N_INPUTS))
        log.status[:] = UNCONSTRAINED

    def step(self, k: int, x: np.ndarray) -> ControlAction:
        horizon = self.spec.horizon
        self._states[k] = x
        qp = TimeVaryingQP(
            self._stages(k, x), self._gain, self._weights, self._input_bound, self._angle_bound, horizon
        )
        x_ref = self._reference[k + 1 : k + 1 + horizon].ravel()
        gradient, lower, upper = qp.vectors(x, x_ref)
        z = self._solve(k, qp, gradient, lower, upper)
        if z is None:
            u = self._fallback_input(k, x, qp, gradient, lower, upper)
        else:
            self._log.cost[k] = qp.value(x, x_ref, z)
            self._log.active_constraints[k] = qp.feasible(z, lower, upper)[1]
            self._plan = _Plan(
                k,
                qp.states(x, z).reshape(horizon, N_STATES),
                qp.inputs(x, z).reshape(horizon, N_INPUTS),
                z,
                self._duals,
            )
            u = self._plan.inputs[0]
        self._applied[k] = u
        self._action.u = u
        return self._action

    def _stages(self, k: int, x: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The N stage models at the points of the module docstring."""
        horizon, plan = self.spec.horizon, self._plan
        points, inputs = np.tile(x, (horizon, 1)), np.zeros((horizon, N_INPUTS))
        if plan is not None:
            ahead = np.minimum(k - plan.step + np.arange(horizon), horizon)  # stage i's time in the plan
            points[1:] = plan.states[ahead[1:] - 1]
            inputs[:] = plan.inputs[np.minimum(ahead, horizon - 1)]
        return list(zip(*_regular_stages(points, inputs, self._params, self._ts), strict=False))

    def _solve(self, k, qp: TimeVaryingQP, gradient, lower, upper) -> np.ndarray | None:
        """The plan z of step k (None: no usable one); logs the step's status, iterations, QP use."""
        spec, log = self.spec, self._log
        self._duals = None
        try:  # a stage model from a wild plan may leave H indefinite in floating point
            minimiser = -cho_solve(cho_factor(qp.hessian), gradient)
        except (np.linalg.LinAlgError, ValueError):
            log.status[k] = SOLVER_ERROR
            return None
        if spec.shortcut and qp.feasible(minimiser, lower, upper)[0]:
            return minimiser
        backend = make_backend(spec.backend, qp.structure, spec.solver_settings)
        self.backend_settings = {"backend": backend.name, **backend.effective_settings()}
        box = (-qp.box, qp.box) if qp.box is not None else (None, None)
        result = backend.solve(gradient, lower, upper, *box, warm_start=self._warm_start(k, qp))
        log.status[k], log.iterations[k], log.qp_solved[k] = result.status, result.iterations, True
        if result.status not in USABLE:
            return None
        self._duals = result.duals
        return result.z

    def _warm_start(self, k: int, qp: TimeVaryingQP):
        """The last plan's inputs and row multipliers shifted to step k (new stages: v = 0, multiplier 0)."""
        plan = self._plan
        if plan is None:
            return None
        shift = k - plan.step
        horizon = self.spec.horizon
        z = _shift_stages(plan.z, horizon, shift)
        duals = None
        if plan.duals is not None and len(plan.duals) == len(qp.rows):
            blocks = [(0, qp.input_rows), (qp.input_rows, len(qp.rows))]
            duals = np.concatenate(
                [_shift_stages(plan.duals[a:b], horizon, shift) for a, b in blocks if b > a]
            )
        return z, duals

    def _fallback_input(self, k, x, qp, gradient, lower, upper) -> np.ndarray:
        """Input of a step without a usable QP solution (``MPCSpec.fallback``; see ``mpc.py``)."""
        fallback = self.spec.fallback
        if fallback == "soft" and self._angle_bound is not None:
            soft = SoftQP(_SoftView(qp), 3 * self.spec.horizon, self.spec.backend, self.spec.solver_settings)
            z, iterations = soft.solve(gradient, lower, upper)
            self._log.iterations[k] += iterations
            if z is not None:
                self._log.status[k] = SOFT
                return qp.inputs(x, z)[:N_INPUTS]
        plan = self._plan
        if fallback in ("shift", "soft"):
            return (
                np.zeros(N_INPUTS) if plan is None else plan.inputs[min(k - plan.step, self.spec.horizon - 1)]
            )
        if fallback == "hold":
            return self._action.u.copy()
        return np.zeros(N_INPUTS)

    def finish(self) -> None:
        """Stage costs of the steps taken, stage_cost(k-1) = e_k' Q_s e_k + u_{k-1}' R u_{k-1}."""
        taken = [k for k, u in enumerate(self._applied) if u is not None]
        last = len(taken) - 1
        if taken != list(range(len(taken))) or last < 1:
            return
        stage, _, r = self._weights
        errors = self._states[1 : last + 1] - self._reference[1 : last + 1]
        inputs = np.array(self._applied[:last])
        self._log.stage_cost[:last] = np.einsum("ij,jk,ik->i", errors, stage, errors) + np.einsum(
            "ij,jk,ik->i", inputs, r, inputs
        )


def _regular_stages(x: np.ndarray, u: np.ndarray, params, ts: float):
    """``affine_stages`` at (x, u) kept off the Euler singularity: the Euler-rate matrix (eq. 2.9) is
    singular at theta = +-pi/2, where a plan on the bound |theta| <= pi/2 may end. Any point is a
    valid point to linearise at (the model is exact there), so theta is clipped to
    +-POINT_PITCH_LIMIT, and a stage whose flight from there still crosses the singularity
    (non-finite or exploding sensitivities) is linearised at rest at that attitude (rates and input
    deviations 0: the flight then keeps its attitude)."""
    points = x.copy()
    points[:, 4] = np.clip(x[:, 4], -POINT_PITCH_LIMIT, POINT_PITCH_LIMIT)
    a, b, d = affine_stages(points, u, params, ts)
    with np.errstate(invalid="ignore"):
        wild = ~(
            np.all(np.abs(a) < REGULAR_LIMIT, axis=(1, 2)) & np.all(np.abs(b) < REGULAR_LIMIT, axis=(1, 2))
        )
    if wild.any():
        rest = points[wild]
        rest[:, RATE_INDEX] = 0.0
        a[wild], b[wild], d[wild] = affine_stages(rest, np.zeros((len(rest), N_INPUTS)), params, ts)
    return a, b, d


class _Plan:
    """The last usable plan: its step, states x_{k+1..k+N} (N, 12), inputs (N, 4), z (4N,), row
    multipliers."""

    def __init__(self, step, states, inputs, z, duals) -> None:
        self.step, self.states, self.inputs, self.z, self.duals = step, states, inputs, z, duals


class _SoftView:
    """What ``SoftQP`` reads of a condensed QP: H, the rows (input rows first), the box, u_0's map."""

    def __init__(self, qp: TimeVaryingQP) -> None:
        self.hessian, self.constraints, self.box_bound = qp.hessian, qp.rows, qp.box
        self.nu, self.mu = qp.nu, qp.mu


def _shift_stages(values: np.ndarray, horizon: int, shift: int) -> np.ndarray:
    """A stage-major vector (horizon blocks) moved ``shift`` stages earlier, new stages 0."""
    width = len(values) // horizon
    out = np.zeros_like(values)
    keep = max(horizon - shift, 0) * width
    out[:keep] = values[len(values) - keep :] if keep else out[:0]
    return out
