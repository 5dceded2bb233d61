"""The condensed-QP MPC of SPEC section 2 (paper sections 4.1-4.2), calling a QP backend by name.

Per step it only evaluates vectors: the unconstrained minimiser (a cached gain), and when that
violates a constraint, the QP's linear term and bounds for the backend, which keeps its workspace.
The per-step path calls BLAS (scipy.linalg.blas) directly: numpy's dispatch costs as much as the
small products themselves.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.linalg import solve_discrete_are
from scipy.linalg.blas import daxpy as _daxpy
from scipy.linalg.blas import dgemv as _dgemv
from scipy.linalg.blas import idamax as _idamax

from quadstudy.backends import make_backend
from quadstudy.backends.base import UNCONSTRAINED, USABLE
from quadstudy.controllers.base import ControlAction, Controller
from quadstudy.controllers.mpc.condensing import CondensedQP, condense
from quadstudy.controllers.mpc.soft import soft_fallback
from quadstudy.controllers.specs import MPCSpec
from quadstudy.vehicle.model import (
    ANGLE_INDEX,
    N_INPUTS,
    N_STATES,
    OUTPUT_INDEX,
    VELOCITY_INDEX,
    LinearModel,
)

ACTIVE_TOLERANCE = 1e-7


def weights(spec: MPCSpec, model: LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Q_s, P, R, K): stage and terminal weights (eqs. 4.1, 4.3-4.4), input weight, LQR gain."""
    if spec.cost == "output":
        stage = model.c.T @ (spec.q * np.eye(len(OUTPUT_INDEX))) @ model.c
    else:
        stage = spec.q * np.eye(N_STATES)
    r = spec.r * np.eye(N_INPUTS)
    riccati, gain = _riccati(model.ad, model.bd, stage, r)
    terminal = {"dare": riccati, "stage": stage, "none": np.zeros_like(stage)}[spec.terminal]
    return stage, terminal, r, gain


_RICCATI: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}


def _riccati(a: np.ndarray, b: np.ndarray, stage: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, K): the DARE's solution (eq. 4.4) and its LQR gain, cached per data (a study's cases share
    a few models, and one DARE costs milliseconds)."""
    key = b"".join(m.tobytes() + repr(m.shape).encode() for m in (a, b, stage, r))
    if key not in _RICCATI:
        if len(_RICCATI) >= 64:
            _RICCATI.clear()
        riccati = solve_discrete_are(a, b, stage, r)
        gain = np.linalg.solve(r + b.T @ riccati @ b, b.T @ riccati @ a)
        riccati.setflags(write=False)
        gain.setflags(write=False)
        _RICCATI[key] = riccati, gain
    return _RICCATI[key]


class MPCController(Controller):
    """Per step: one matrix-vector product gives u_0, every constraint row (scaled by its bound) and
    the V* factor of the unconstrained minimiser; the reference's share of each is precomputed for
    the whole case at ``start`` (the preview is known then). Only when a row leaves [-1, 1] does it
    build the QP's vectors and call the backend, warm-started with the previous plan shifted."""

    def __init__(self, spec: MPCSpec) -> None:
        self.spec = spec
        self.qp: CondensedQP | None = None
        self.backend = None

    @property
    def solver_settings(self) -> dict:
        """The effective settings of the backend in use (empty without constraints: no QP)."""
        if self.backend is None:
            return {}
        return {"backend": self.backend.name, **self.backend.effective_settings()}

    def start(self, model, reference, time, log, x0) -> None:
        spec, horizon = self.spec, self.spec.horizon
        stage, terminal, r, gain = weights(spec, model)
        prestabilize = spec.condensing != "plain"
        input_bound = spec.input_bound
        if input_bound == "hover":
            raise ValueError("input_bound 'hover' is resolved by the case (study.resolution): build the MPC from a CaseSpec")
        ref_index = np.concatenate([OUTPUT_INDEX, VELOCITY_INDEX]) if spec.velocity_reference else OUTPUT_INDEX
        self.qp = qp = condense(
            model.ad, model.bd, stage, terminal, r, horizon, gain if prestabilize else np.zeros_like(gain),
            input_bound, None if spec.angle_bounds is None else np.asarray(spec.angle_bounds), ANGLE_INDEX, ref_index)
        has_constraints = qp.constraints.shape[0] > 0 or qp.box_bound is not None
        sparse_gradient_map = None
        if has_constraints and spec.formulation == "sparse":
            self.backend, sparse_gradient_map = self._sparse_backend(
                model, stage, terminal, r, gain if prestabilize else np.zeros_like(gain), input_bound, horizon)
        else:
            self.backend = make_backend(spec.backend, qp.structure, spec.solver_settings) if has_constraints else None
        self._shortcut = spec.shortcut or self.backend is None
        preview_time = time[0] + model.ts * np.arange(len(time) + horizon)
        full_reference = reference.states(preview_time, spec.velocity_reference)
        self._reference_now = full_reference[: len(time)]
        preview = np.ascontiguousarray(full_reference[:, ref_index])
        # windows[k] = X_ref of step k = x_ref(t_{k+1..k+N}) (SPEC section 2), flattened stage-major.
        windows = sliding_window_view(preview[1:], (horizon, len(ref_index)))[:, 0].reshape(len(time), -1)
        self._windows = windows
        self._build_step_maps(qp, windows)
        # The reference's part of the sparse QP's g, per step (None: the condensed formulation).
        self._sparse_gradients = None if sparse_gradient_map is None else windows @ sparse_gradient_map.T
        self._log = log
        log.status[:] = UNCONSTRAINED  # every step is a shortcut step until it runs the QP
        self._states = np.zeros((len(time), N_STATES))
        self._applied: list[np.ndarray | None] = [None] * len(time)  # u_k as applied
        self._plan = (-1, None, None)  # the last usable plan: (step, z or None for z*, row multipliers)
        self._action = ControlAction(np.zeros(N_INPUTS))
        self._soft = None  # the soft-constrained QP, built on the first fallback (fallback: soft)
        self.step = self._shortcut_step()

    def _sparse_backend(self, model, stage, terminal, r, gain, input_bound, horizon):
        """(the sparse formulation's solver, the map X_ref -> its states' gradient (12N, N r))."""
        from quadstudy.backends.proxsuite_sparse import (
            SparseProxsuite,
            sparse_mpc,
        )

        spec, qp = self.spec, self.qp
        data = sparse_mpc(model.ad, model.bd, stage, terminal, r, horizon, input_bound,
                          None if spec.angle_bounds is None else np.asarray(spec.angle_bounds), ANGLE_INDEX)
        ref_columns = (np.arange(horizon)[:, None] * N_STATES + qp.ref_index[None, :]).ravel()
        weights_full = np.zeros((N_STATES * horizon, N_STATES * horizon))
        for i, block in enumerate(data.state_weights):
            weights_full[i * N_STATES:(i + 1) * N_STATES, i * N_STATES:(i + 1) * N_STATES] = block
        return SparseProxsuite(data, qp, gain, spec.solver_settings), -2.0 * weights_full[:, ref_columns]

    def _build_step_maps(self, qp: CondensedQP, windows: np.ndarray) -> None:
        """y = maps_x x + offsets[k]: rows [u_0 (4) | constraint rows / bound (m')] at the
        unconstrained minimiser; m' includes the box rows of the plain condensing. The V* factor
        value_x x + value_offsets[k] (p,) is apart: the step does not need it to find u_0 (``finish``
        evaluates it for the shortcut steps, ``_qp_step`` for the others)."""
        n_u = N_INPUTS
        u0_x, u0_r = qp.mu[:n_u] + qp.nu[:n_u] @ qp.unc_x, qp.nu[:n_u] @ qp.unc_ref
        scale = 1.0 / qp.row_bound
        rows_x = [(qp.constraints @ qp.unc_x + qp.bound_x) * scale[:, None]]
        rows_r = [(qp.constraints @ qp.unc_ref) * scale[:, None]]
        thresholds = [1.0 - ACTIVE_TOLERANCE * np.maximum(1.0, qp.row_bound) * scale]
        if qp.box_bound is not None:
            rows_x.append(qp.unc_x / qp.box_bound[:, None])
            rows_r.append(qp.unc_ref / qp.box_bound[:, None])
            thresholds.append(1.0 - ACTIVE_TOLERANCE * np.maximum(1.0, qp.box_bound) / qp.box_bound)
        maps_x = np.vstack([u0_x, *rows_x])
        maps_r = np.vstack([u0_r, *rows_r])
        self._maps_x = np.asfortranarray(maps_x)  # BLAS dgemv takes it without a copy
        self._offsets = windows @ maps_r.T
        self._n_rows = sum(len(block) for block in rows_x)
        self._value_x, self._value_offsets = qp.value_x, windows @ qp.value_ref.T
        self._thresholds = np.concatenate(thresholds)
        self._first_threshold = float(self._thresholds.min(initial=1.0))
        # The QP's vectors, for the steps that need it: g = Gx x + Gr X_ref, z* = Zx x + Zr X_ref.
        self._gradient_offsets = windows @ qp.grad_ref.T
        self._minimiser_offsets = windows @ qp.unc_ref.T

    def step(self, k: int, x: np.ndarray) -> ControlAction:
        """u_0 for sample k (``start`` binds ``step`` to the closure of ``_shortcut_step``)."""
        return self._shortcut_step()(k, x)

    def _shortcut_step(self):
        """The per-step function, a closure over the case's arrays: on this path attribute look-ups
        would cost as much as the BLAS calls themselves."""
        maps_x, offsets, n_rows = self._maps_x, self._offsets, self._n_rows
        states, applied, action, log = self._states, self._applied, self._action, self._log
        shortcut, first_threshold, thresholds = self._shortcut, self._first_threshold, self._thresholds
        qp_step, n_u = self._qp_step, N_INPUTS

        def step(k: int, x: np.ndarray) -> ControlAction:
            y = _dgemv(1.0, maps_x, x)  # a new array each step: its u_0 view can be kept
            _daxpy(offsets[k], y)
            states[k] = x
            worst = abs(y[n_u + _idamax(y, n_rows, n_u)]) if n_rows else 0.0  # max |row| (n, offx)
            if worst <= 1.0 and shortcut:  # the unconstrained minimiser is feasible: the optimum
                u = y[:n_u]
                if worst >= first_threshold:
                    log.active_constraints[k] = int(np.count_nonzero(np.abs(y[n_u:]) >= thresholds))
                self._plan = (k, None, None)
            else:
                u = qp_step(k, x)
            applied[k] = u
            action.u = u
            return action

        return step

    def _qp_step(self, k: int, x: np.ndarray) -> np.ndarray:
        """u_0 of step k through the QP (or the fallback input); logs V*, the active rows, the plan."""
        qp, log = self.qp, self._log
        minimiser = qp.unc_x @ x + self._minimiser_offsets[k]
        z, duals = self._solve_qp(k, x)
        if z is None:  # no usable plan: the fallback input; V*(k) does not exist
            return np.array(self._fallback_input(k, x))
        u = qp.nu[:N_INPUTS] @ z + qp.mu[:N_INPUTS] @ x
        value = self._value_x @ x + self._value_offsets[k]
        deviation = z - minimiser
        log.cost[k] = value @ value + 0.5 * deviation @ (qp.hessian @ deviation)  # V(z) = V(z*) + 0.5 d'Hd
        log.active_constraints[k] = self._count_active(x, z)
        self._plan = (k, z.copy(), duals)
        return u

    def qp_vectors(self, k: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(g, l, u) of step k's QP at state x (the box, if any, is constant: +-box_bound)."""
        qp = self.qp
        gradient = qp.grad_x @ x + self._gradient_offsets[k]  # eq. 4.8
        shifted = qp.bound_x @ x
        return gradient, qp.lower0 - shifted, qp.upper0 - shifted

    def unconstrained_gain(self) -> tuple[np.ndarray, np.ndarray]:
        """(G (4, 12), F (K, 4)): the unconstrained MPC's u_0 = G x_k + F[k] (the LQR gain -K when
        the terminal weight is the DARE's, plus the reference feedforward), for the benchmark floor."""
        n_u, qp = N_INPUTS, self.qp
        return qp.mu[:n_u] + qp.nu[:n_u] @ qp.unc_x, self._windows @ (qp.nu[:n_u] @ qp.unc_ref).T

    def _solve_qp(self, k: int, x: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(the QP's solution, its row multipliers), z None when the backend gives no usable one."""
        qp, log = self.qp, self._log
        gradient, lower, upper = self.qp_vectors(k, x)
        box = (-qp.box_bound, qp.box_bound) if qp.box_bound is not None else (None, None)
        if self._sparse_gradients is not None:
            result = self.backend.solve_at(x, self._sparse_gradients[k], gradient, lower, upper, *box,
                                           warm_start=self._warm_start(k))
        else:
            result = self.backend.solve(gradient, lower, upper, *box, warm_start=self._warm_start(k))
        log.status[k], log.iterations[k], log.qp_solved[k] = result.status, result.iterations, True
        if result.status not in USABLE:
            return None, None
        return result.z, result.duals

    def _warm_start(self, k: int) -> tuple[np.ndarray, np.ndarray | None] | None:
        """The last usable plan shifted by the steps since it (new stages: v = 0, the LQR tail), and
        its row multipliers shifted alike; None without a plan."""
        plan_step, _, duals = self._plan
        if plan_step < 0:
            return None
        qp = self.qp
        z = self._plan_input_variables()
        for _ in range(k - plan_step):
            z = _shifted(z, qp.shift_primal)
            duals = None if duals is None else _shifted(duals, qp.shift_dual)
        return z, duals

    def _plan_input_variables(self) -> np.ndarray:
        """z of the last usable plan (the unconstrained minimiser is rebuilt from its state)."""
        k, z, _ = self._plan
        if z is not None:
            return z
        return self.qp.unc_x @ self._states[k] + self._minimiser_offsets[k]

    def finish(self) -> None:
        """V*(k) of the shortcut steps (V(z*) = ||value_x x_k + value_offsets[k]||^2, SPEC section 2)
        and the stage costs of the steps taken: stage_cost(k-1) = e_k' Q_s e_k + u_{k-1}' R u_{k-1}."""
        taken = [k for k, u in enumerate(self._applied) if u is not None]
        shortcut = [k for k in taken if not self._log.qp_solved[k]]
        values = self._states[shortcut] @ self._value_x.T + self._value_offsets[shortcut]
        self._log.cost[shortcut] = np.einsum("ij,ij->i", values, values)
        last, qp = len(taken) - 1, self.qp  # the steps 0..last were taken (the simulator runs them in order)
        if taken != list(range(len(taken))) or last < 1:
            return
        errors = self._states[1:last + 1] - self._reference_now[1:last + 1]
        inputs = np.array(self._applied[:last])
        self._log.stage_cost[:last] = (np.einsum("ij,jk,ik->i", errors, qp.stage_weight, errors)
                                       + np.einsum("ij,jk,ik->i", inputs, qp.input_weight, inputs))

    def planned_inputs(self) -> np.ndarray:
        """(N, 4) input sequence u_0..u_{N-1} (N) of the last usable plan, U = Mu x + Nu z."""
        qp, plan_step = self.qp, self._plan[0]
        if plan_step < 0:
            return np.zeros((qp.horizon, N_INPUTS))
        return (qp.mu @ self._states[plan_step] + qp.nu @ self._plan_input_variables()).reshape(qp.horizon, N_INPUTS)

    def _fallback_input(self, k: int, x: np.ndarray) -> np.ndarray:
        """Input applied at step k when the QP gives no usable solution (the step's status says so):
        ``shift`` plays the last usable plan on open loop (then holds its last input), ``hold``
        repeats the last applied input, ``zero`` applies hover thrust, ``soft`` takes the first
        input of the soft-constrained QP (status ``soft``) and shifts if that fails too."""
        if self.spec.fallback == "soft" and (u := soft_fallback(self, k, x)) is not None:
            return u
        if self.spec.fallback in ("shift", "soft"):
            return self.planned_inputs()[min(k - self._plan[0], self.qp.horizon - 1)]
        if self.spec.fallback == "hold":
            return self._action.u.copy()
        return np.zeros(N_INPUTS)

    def _count_active(self, x: np.ndarray, z: np.ndarray) -> int:
        """Rows within ACTIVE_TOLERANCE (relative to the bound) of a bound at the plan z."""
        qp = self.qp
        rows = np.abs(qp.constraints @ z + qp.bound_x @ x) / qp.row_bound
        if qp.box_bound is not None:
            rows = np.concatenate([rows, np.abs(z) / qp.box_bound])
        return int(np.count_nonzero(rows >= self._thresholds))


def _shifted(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """values moved by a one-stage shift map (-1: a new entry, 0)."""
    out = np.where(index >= 0, values[np.maximum(index, 0)], 0.0)
    return out


__all__ = ["MPCController", "weights"]
