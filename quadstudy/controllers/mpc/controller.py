"""The condensed-QP MPC of SPEC section 2 (paper sections 4.1-4.2), calling a QP backend by name.

Per step it only evaluates vectors (``steps.py``), through the case's kernel (``kernel.py``, compiled
where it can be): the unconstrained minimiser's u_0 and constraint rows, and when a row leaves its
bounds, the QP's linear term and bounds, written in place into the case's arrays that the backend was
bound to at ``start`` (``Backend.bind``); the backend keeps its workspace, warm-started with the last
usable plan shifted (``plan.py``); without a usable solution, the fallback input (``fallback.py``).
V* and the active rows of every step are evaluated once the case is over (``finish``): a step needs
neither to find its input.

The QP's vectors are ``dgemv`` of a transposed map (the sums of b7f2f9c, to the bit), then ``daxpy``
of the step's offsets, called by position (a keyword costs f2py about 0.3 us, as much as a small
product). u_0 of a QP step is Mu_0 x + z[:4] (Nu_0 = [I 0])"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg.blas import daxpy as _daxpy
from scipy.linalg.blas import dgemv as _dgemv

from quadstudy.backends import make_backend
from quadstudy.backends.base import USABLE, BoundSolve, Solution, WarmStart
from quadstudy.controllers.base import ControlAction, Controller
from quadstudy.controllers.mpc.condensing import CondensedQP, condense_problem
from quadstudy.controllers.mpc.fallback import fallback_input
from quadstudy.controllers.mpc.kernel import compiled_kernel, python_kernel
from quadstudy.controllers.mpc.plan import Plan
from quadstudy.controllers.mpc.problem import MPCProblem
from quadstudy.controllers.mpc.soft import SoftQP
from quadstudy.controllers.mpc.steps import CaseRecord, StepMaps, case_maps
from quadstudy.controllers.specs import MPCSpec
from quadstudy.controllers.statuses import SOFT, UNCONSTRAINED
from quadstudy.vehicle.model import N_INPUTS, N_STATES

#: (k, x) -> None: writes step k's QP vectors at state x into the case's arrays (``qp_vectors_function``).
WriteVectors = Callable[[int, np.ndarray], None]


class MPCController(Controller):
    """The MPC of one spec. ``start`` builds the case's QP, backend and maps; the per-step function
    it binds to ``step`` is a closure over them (attribute look-ups would cost as much as the BLAS
    calls on this path). qp, backend (None without constraints), maps, record: the case's."""

    def __init__(self, spec: MPCSpec) -> None:
        self.spec = spec
        self.qp: CondensedQP | None = None
        self.backend = None
        self.maps: StepMaps | None = None
        self.record: CaseRecord | None = None
        self.write_vectors: WriteVectors | None = None
        self.vectors: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.qp_array: np.ndarray | None = None  # the case's q_k, of which ``vectors`` are views

    @property
    def solver_settings(self) -> dict:
        """The effective settings of the backend in use (empty without constraints: no QP)."""
        if self.backend is None:
            return {}
        return {"backend": self.backend.name, **self.backend.effective_settings()}

    @property
    def last_plan(self) -> Plan | None:
        """The last usable plan of the case (None before its first usable step)."""
        return self.record.plan()

    def start(self, model, reference, time, log, x0) -> None:
        spec = self.spec
        problem = MPCProblem.of(spec, model)
        self.qp = qp = condense_problem(problem)
        self.maps = case_maps(qp, reference, time, model.ts, spec.velocity_reference)
        self.record = CaseRecord(len(time), log, qp, self.maps)
        self.write_vectors, self.vectors, self.qp_array = qp_vectors_function(qp, self.maps)
        self.backend, solve = self._solver(problem, qp, self.maps.windows)
        if getattr(self.backend, "defers_setup", False):  # (the sparse solver is not a Backend)
            solve = _with_setup_reported(solve, self.backend, self.record.action)
        log.status[:] = UNCONSTRAINED  # every step is a shortcut step until it runs the QP
        self.step = self._step_function(solve)

    def step(self, k: int, x: np.ndarray) -> ControlAction:  # replaced by ``start``
        raise RuntimeError("MPCController.step before start")

    def _solver(self, problem: MPCProblem, qp: CondensedQP, windows: np.ndarray):
        """(the backend, the ``BoundSolve`` of the case's vector arrays), (None, None) when the QP has
        no constraints. The sparse formulation also reads the step's state and its reference
        gradient, which ``write_vectors`` then writes too (into arrays of its own)."""
        spec = self.spec
        if qp.constraints.shape[0] == 0 and qp.box_bound is None:
            return None, None
        lb, ub = (-qp.box_bound, qp.box_bound) if qp.box_bound is not None else (None, None)
        _, g, lower, upper = self.vectors
        if spec.formulation != "sparse":
            backend = make_backend(spec.backend, qp.structure, spec.solver_settings)
            return backend, backend.bind(g, lower, upper, lb, ub)
        backend, gradient_map = sparse_backend(problem, qp, spec.solver_settings)
        gradients = windows @ gradient_map.T  # the reference's part of the sparse QP's g, per step
        state, gradient, write_condensed = (
            np.zeros(N_STATES),
            np.zeros(gradients.shape[1]),
            self.write_vectors,
        )

        def write_vectors(k: int, x: np.ndarray) -> None:
            write_condensed(k, x)
            state[:], gradient[:] = x, gradients[k]

        def solve(warm: WarmStart | None) -> Solution:
            return backend.solve_at(state, gradient, g, lower, upper, lb, ub, warm_start=warm).solution()

        self.write_vectors = write_vectors
        return backend, solve

    def _step_function(self, solve: BoundSolve | None):
        """The per-step function: the kernel's step (``kernel.py``: compiled where it can be) takes
        the unconstrained minimiser when it is feasible (or there are no constraints), else writes the
        QP's vectors for ``solve``; a usable answer is logged, its u_0 = Mu_0 x + z[:4] taken
        (Nu_0 = [I 0]: u_0 = -K x_k + v_0, ``condensing.py``), and its plan recorded; otherwise the
        fallback input."""
        record = self.record
        applied, action = record.applied, record.action
        variables, multipliers = record.variables, record.multipliers
        shortcut = self.spec.shortcut or solve is None
        take_step, solved = self._kernel(shortcut)
        warm_start = record.warm_start
        reads_warm_start = self.backend is not None and self.backend.reads_warm_start

        def step(k: int, x: np.ndarray) -> ControlAction:
            u = take_step(k, x)
            if u is None:  # a QP step: its vectors are written
                z, outcome, iterations, duals = solve(warm_start(k) if reads_warm_start else None)
                if outcome in USABLE:
                    variables[k], multipliers[k], record.last_usable = z, duals, k
                    u = solved(k, z, outcome, iterations)  # a new array: the step's u_0 is kept
                else:
                    u = self._unusable(k, x, outcome, iterations)
            else:
                record.last_usable = k
            applied[k] = u
            action.u = u
            return action

        return step

    def _kernel(self, shortcut: bool):
        """(step, solved) of the case (``kernel.py``): compiled, or in Python for the sparse formulation
        (its vectors include its own) or without the compiled module."""
        if self.spec.formulation != "sparse":
            kernel = compiled_kernel(self.maps, self.record, self.qp_array, len(self.qp.bound_x), shortcut)
            if kernel is not None:
                return kernel
        return python_kernel(self.maps, self.record, self.write_vectors, self.vectors[0], shortcut)

    def _unusable(self, k: int, x: np.ndarray, outcome: str, iterations: int) -> np.ndarray:
        """The input of QP step k, whose answer is not usable (``outcome``), logged: the fallback."""
        log = self.record.log
        log.status[k], log.iterations[k], log.qp_solved[k] = outcome, iterations, True
        return self._fallback(k, x, self.vectors[1:], self.record.plan())

    def qp_vectors(self, k: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(g, l, u) of step k's QP at state x, as the step computes them (``qp_vectors_function``):
        new arrays (the case's own are rewritten at every QP step)."""
        self.write_vectors(k, x)
        return tuple(vector.copy() for vector in self.vectors[1:])

    def _fallback(self, k: int, x: np.ndarray, vectors, plan: Plan | None) -> np.ndarray:
        """The input of step k, whose QP has no usable solution (``fallback.py``); with ``soft``, the
        soft QP's first input when it has one (status ``soft``)."""
        spec, record, log = self.spec, self.record, self.record.log
        if spec.fallback == "soft":
            record.soft = record.soft or SoftQP.of(
                self.qp, spec.angle_bounds, spec.backend, spec.solver_settings
            )
            if record.soft is not None:
                u, iterations = record.soft.input_for(vectors, x)
                log.iterations[k] += iterations
                if u is not None:
                    log.status[k] = SOFT
                    return u
        return fallback_input(spec.fallback, plan, self.qp, k, record.action.u)

    def unconstrained_gain(self) -> tuple[np.ndarray, np.ndarray]:
        """(G (4, 12), F (K, 4)): the unconstrained MPC's u_0 = G x_k + F[k] (the LQR gain -K when
        the terminal weight is the DARE's, plus the reference feedforward), for the benchmark floor."""
        n_u, qp = N_INPUTS, self.qp
        return qp.mu[:n_u] + qp.nu[:n_u] @ qp.unc_x, self.maps.windows @ (qp.nu[:n_u] @ qp.unc_ref).T

    def finish(self) -> None:
        """V*(k) and the active rows of every step taken, and its stage cost (``StepMaps``, SPEC
        section 2): V(z*) = ||value_x x_k + value_offsets[k]||^2 on a shortcut step, V(z) = V(z*) +
        0.5 (z - z*)' H (z - z*) on a QP step; stage_cost(k-1) = e_k' Q_s e_k + u_{k-1}' R u_{k-1}."""
        record, maps, qp, log = self.record, self.maps, self.qp, self.record.log
        taken = [k for k, u in enumerate(record.applied) if u is not None]
        for k in taken:
            if record.variables[k] is not None:
                log.cost[k], log.active_constraints[k] = self._qp_step_value(k), self._count_active(k)
        qp_solved = log.qp_solved.tolist()
        shortcut = _step_index([k for k in taken if not qp_solved[k]])
        values = record.states[shortcut] @ qp.value_x.T + maps.value_offsets[shortcut]
        log.cost[shortcut] = np.einsum("ij,ij->i", values, values)
        last = len(taken) - 1  # the steps 0..last were taken (the simulator runs them in order)
        if taken != list(range(len(taken))) or last < 1:
            return
        errors = record.states[1 : last + 1] - maps.references[1 : last + 1]
        inputs = np.array(record.applied[:last])
        log.stage_cost[:last] = np.einsum("ij,jk,ik->i", errors, qp.stage_weight, errors) + np.einsum(
            "ij,jk,ik->i", inputs, qp.input_weight, inputs
        )

    def _qp_step_value(self, k: int) -> float:
        """V(z_k) of QP step k = V(z*) + 0.5 d'Hd, d = z_k - z*_k (no cancellation of large terms)."""
        qp, maps, x, z = self.qp, self.maps, self.record.states[k], self.record.variables[k]
        minimiser = qp.unc_x @ x + maps.minimiser_offsets[k]
        value = qp.value_x @ x + maps.value_offsets[k]
        deviation = z - minimiser
        return value @ value + 0.5 * deviation @ (qp.hessian @ deviation)

    def _count_active(self, k: int) -> int:
        """Rows of QP step k's plan within ACTIVE_TOLERANCE (relative to the bound) of a bound."""
        qp, x, z = self.qp, self.record.states[k], self.record.variables[k]
        rows = np.abs(qp.constraints @ z + qp.bound_x @ x) / qp.row_bound
        if qp.box_bound is not None:
            rows = np.concatenate([rows, np.abs(z) / qp.box_bound])
        return int(np.count_nonzero(rows >= self.maps.thresholds))


def _step_index(steps: list[int]) -> slice | np.ndarray:
    """Increasing step numbers as an index of the case's (K, ...) arrays: a slice when they are
    0..n-1 (every step a shortcut, the usual case: views, not copies; the same values), else an
    array (numpy converts a list at every use)."""
    if steps and steps[-1] == len(steps) - 1:
        return slice(0, len(steps))
    return np.array(steps, dtype=np.intp)


def _with_setup_reported(solve: BoundSolve, backend, action: ControlAction) -> BoundSolve:
    """``solve``, adding to ``action.setup_ns`` the time the backend spent setting itself up in it
    (``Backend.take_setup_ns``): the simulator leaves it out of the step's solve time, as it leaves
    out the set-up of a backend that sets up at ``start``."""
    take_setup_ns = backend.take_setup_ns

    def solve_reporting_setup(warm_start: WarmStart | None) -> Solution:
        solution = solve(warm_start)
        action.setup_ns += take_setup_ns()
        return solution

    return solve_reporting_setup


def qp_vectors_function(
    qp: CondensedQP, maps: StepMaps
) -> tuple[WriteVectors, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """(write, (Mu_0 x (4,), g (n,), l (m,), u (m,)), q): write(k, x) puts step k's QP vectors at state x
    into the four arrays, views of one case array q = q_k = [qp_rows' x; -L x] + qp_offsets[k]
    (``StepMaps``), by one BLAS product, one copy of its -L x rows and one axpy, in place (the backend
    is bound to the views once, ``Backend.bind``). The rows of -L come once, at the end of the
    product: BLAS sums the last rows of a product (beyond a multiple of 4) in another order, so a
    second copy of them below the first would change the upper bounds' last bits."""
    qp_rows, qp_offsets = maps.qp_rows, maps.qp_offsets
    n_u, n, m = N_INPUTS, qp.hessian.shape[0], len(qp.bound_x)
    upper_at, lower_at = n_u + n, n_u + n + m
    q = np.zeros(lower_at + m)
    bound_rows, lower_rows = q[upper_at:lower_at], q[lower_at:]

    def write(k: int, x: np.ndarray) -> None:
        _dgemv(1.0, qp_rows, x, 0.0, q, 0, 1, 0, 1, 1, 1)  # q[:lower_at] = qp_rows' x, in place
        lower_rows[...] = bound_rows  # -L x for the lower bounds too
        _daxpy(qp_offsets[k], q)

    return write, (q[:n_u], q[n_u:upper_at], q[lower_at:], q[upper_at:lower_at]), q


def sparse_backend(problem: MPCProblem, qp: CondensedQP, settings: dict):
    """(the sparse formulation's solver, the map X_ref -> its states' gradient (12N, N r))."""
    from quadstudy.backends.proxsuite_sparse import SparseProxsuite

    horizon = problem.horizon
    data = problem.sparse()
    ref_columns = (np.arange(horizon)[:, None] * N_STATES + qp.ref_index[None, :]).ravel()
    weights_full = np.zeros((N_STATES * horizon, N_STATES * horizon))
    for i, block in enumerate(data.state_weights):
        weights_full[i * N_STATES : (i + 1) * N_STATES, i * N_STATES : (i + 1) * N_STATES] = block
    return SparseProxsuite(data, qp, problem.condensing_gain, settings), -2.0 * weights_full[:, ref_columns]


__all__ = ["MPCController", "qp_vectors_function", "sparse_backend"]
