"""The sparse (uncondensed) form of the MPC QP, for long horizons: states and inputs as variables,
the dynamics as equality rows, solved by ProxQP's sparse solver.

Variables w = (u_0, ..., u_{N-1}, x_1, ..., x_N) (16N). The same cost as the condensed QP (stage
weight Q_s for x_1..x_{N-1}, terminal P at x_N, R on every input; 0.5 w' H w + g' w with the
reference preview in g only), the dynamics x_{i+1} = A x_i + B u_i as ``dynamics @ w = b`` with
b = (A x_k, 0, ..., 0), and the bounds as constant rows ``-bound <= rows @ w <= bound`` (inputs,
then angles, stage-major: the condensed rows of the prestabilised condensing, so the row multipliers
are the same numbers). ``sparse_mpc`` builds the matrices (the benchmark's Clarabel reference uses
them too); ``SparseProxsuite`` solves them in the MPC loop and answers in the condensed variables
z, polished exactly on the condensed QP's active set like the dense backend, so V*, the plan, the
warm start and the fallback of ``mpc.py`` are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from quadstudy.backends.base import OPTIMAL, SOLVER_ERROR, QPResult


@dataclass(frozen=True)
class SparseMPC:
    """hessian (16N, 16N) csc; dynamics (12N, 16N) csc (rhs: A x_k in the first 12 entries, else 0);
    rows (m, 16N) csc with symmetric bounds ``bound`` (m,); state_weights (N, 12, 12): the weight of
    x_1..x_N, the reference's gradient being -2 W_i x_ref,i on x_i. n_u, n_x: input/state sizes."""

    horizon: int
    hessian: sparse.csc_matrix
    dynamics: sparse.csc_matrix
    rows: sparse.csc_matrix
    bound: np.ndarray
    state_weights: np.ndarray
    input_rows: int
    a: np.ndarray
    n_u: int
    n_x: int

    @property
    def n(self) -> int:
        return self.hessian.shape[0]

    def equality_rhs(self, x: np.ndarray) -> np.ndarray:
        rhs = np.zeros(self.dynamics.shape[0])
        rhs[: self.n_x] = self.a @ x  # x_1 - B u_0 = A x_k
        return rhs

    def gradient(self, state_reference: np.ndarray) -> np.ndarray:
        """g (16N,) for the full-state references x_ref,1..N as an (N, 12) array."""
        state_gradient = -2.0 * np.einsum("ijk,ik->ij", self.state_weights, state_reference).ravel()
        return np.concatenate([np.zeros(self.n_u * self.horizon), state_gradient])


def sparse_mpc(
    a, b, stage_weight, terminal_weight, input_weight, horizon, input_bound, angle_bound, angle_index
) -> SparseMPC:
    """The sparse QP of the module docstring. input_bound: |u_i| bound or None; angle_bound (3,) or None."""
    n_x, n_u = b.shape
    state_weights = [stage_weight] * (horizon - 1) + [terminal_weight]
    hessian = sparse.block_diag(
        [2.0 * input_weight] * horizon + [2.0 * w for w in state_weights], format="csc"
    )
    shift = sparse.kron(sparse.eye(horizon, k=-1), a)
    dynamics = sparse.hstack(
        [-sparse.kron(sparse.eye(horizon), b), sparse.eye(n_x * horizon) - shift], format="csc"
    )
    rows, bounds = [], []
    if input_bound is not None:
        rows.append(
            sparse.hstack([sparse.eye(n_u * horizon), sparse.csc_matrix((n_u * horizon, n_x * horizon))])
        )
        bounds.append(np.full(n_u * horizon, float(input_bound)))
    input_rows = n_u * horizon if input_bound is not None else 0
    if angle_bound is not None:
        angle_columns = (np.arange(horizon)[:, None] * n_x + np.asarray(angle_index)).ravel()
        select = sparse.csc_matrix(
            (np.ones(3 * horizon), (np.arange(3 * horizon), angle_columns)),
            shape=(3 * horizon, n_x * horizon),
        )
        rows.append(sparse.hstack([sparse.csc_matrix((3 * horizon, n_u * horizon)), select]))
        bounds.append(np.tile(np.asarray(angle_bound, dtype=float), horizon))
    matrix = sparse.vstack(rows, format="csc") if rows else sparse.csc_matrix((0, (n_u + n_x) * horizon))
    return SparseMPC(
        horizon,
        hessian,
        dynamics,
        matrix,
        np.concatenate(bounds) if bounds else np.zeros(0),
        np.stack(state_weights),
        input_rows,
        np.asarray(a),
        n_u,
        n_x,
    )


class SparseProxsuite:
    """ProxQP sparse on one case's ``SparseMPC``, answering for the condensed QP ``qp`` (variables z,
    u_i = -K x_i + v_i, K = ``gain``, zero for the plain condensing). Per solve: first the warm-start
    guesses of the dense backend's ``guess_active_set`` (exact, 0 iterations), else ProxQP
    warm-started from the shifted plan mapped to (U, X), then the active-set polish of the condensed
    QP (``backends/polish.py``) makes the answer exact. Same statuses as the dense backend."""

    name = "proxsuite"
    reads_warm_start = True  # as ``Backend.reads_warm_start``

    def __init__(self, data: SparseMPC, qp, gain: np.ndarray, settings: dict | None = None) -> None:
        import proxsuite

        from quadstudy.backends.polish import ActiveSetPolish
        from quadstudy.backends.proxsuite_ import (
            DEFAULT_SETTINGS,
            OWN_SETTINGS,
            STATUS_MAP,
            apply_settings,
        )

        settings = {**OWN_SETTINGS, **DEFAULT_SETTINGS, **(settings or {})}
        self.warm = settings.pop("warm_start") != "none"
        self.polish = bool(settings.pop("polish_active_set"))
        self.guess = bool(settings.pop("guess_active_set"))
        self.settings, self.data, self.qp = settings, data, qp
        self._status_map, self._warm_guess = STATUS_MAP, proxsuite.proxqp.InitialGuess.WARM_START
        n_eq, n_in = data.dynamics.shape[0], data.rows.shape[0]
        self._solver = proxsuite.proxqp.sparse.QP(data.n, n_eq, n_in)
        apply_settings(self._solver.settings, settings)
        self._solver.init(
            data.hessian, np.zeros(data.n), data.dynamics, np.zeros(n_eq), data.rows, -data.bound, data.bound
        )
        self._cold_guess = self._solver.settings.initial_guess
        self._polisher = ActiveSetPolish(qp.structure)
        self._k_bar = np.kron(np.eye(data.horizon), gain)  # v = U + Kbar (x_0..x_{N-1})
        self._plain = qp.box_bound is not None
        self._n_z = qp.hessian.shape[0]

    def solve_at(self, x, state_gradient, g, lower, upper, lb, ub, warm_start=None) -> QPResult:
        """Step at state x; state_gradient (12N,): the reference's part of the sparse g; (g, lower,
        upper, lb, ub): the condensed QP's vectors (for the exact polish); warm_start as a backend's."""
        if self.guess:
            answer = self._polisher.answer_without_solver(g, lower, upper, lb, ub, warm_start)
            if answer is not None:
                return answer
        data, solver, n_u = self.data, self._solver, self.data.n_u * self.data.horizon
        solver.update(g=np.concatenate([np.zeros(n_u), state_gradient]), b=data.equality_rhs(x))
        try:
            if self.warm and warm_start is not None:
                solver.settings.initial_guess = self._warm_guess
                solver.solve(
                    self._primal(x, warm_start[0]),
                    np.zeros(data.dynamics.shape[0]),
                    self._row_multipliers(warm_start[1]),
                )
            else:
                solver.settings.initial_guess = self._cold_guess
                solver.solve()
        except (RuntimeError, ValueError):
            return QPResult(np.zeros(self._n_z), SOLVER_ERROR, 0)
        info, w = solver.results.info, solver.results.x
        status = self._status_map.get(info.status, SOLVER_ERROR)
        z, duals = self._condensed(x, w), self._condensed_duals(solver.results.z)
        if self.polish and np.all(np.isfinite(z)):
            polished = self._polisher(g, lower, upper, lb, ub, z)
            if polished is not None:
                (z, duals), status = polished, OPTIMAL
        return QPResult(z, status, int(info.iter), duals)

    def _primal(self, x, z):
        """w = (U, X) of the condensed plan z at state x."""
        qp = self.qp
        return np.concatenate([qp.mu @ x + qp.nu @ z, qp.phi @ x + qp.gam @ z])

    def _condensed(self, x, w):
        """z = U + Kbar (x_k, x_1, ..., x_{N-1}) of the sparse solution w."""
        n_u, n_x = self.data.n_u * self.data.horizon, self.data.n_x
        starts = np.concatenate([x, w[n_u : n_u + n_x * (self.data.horizon - 1)]])
        return w[:n_u] + self._k_bar @ starts

    def _row_multipliers(self, duals):
        """The sparse rows' multipliers from the condensed ones (plain: the input rows are the box)."""
        n_in = self.data.rows.shape[0]
        if duals is None:
            return np.zeros(n_in)
        if self._plain:
            return np.concatenate([np.zeros(self.data.input_rows), duals])
        return duals

    def _condensed_duals(self, multipliers):
        return multipliers[self.data.input_rows :].copy() if self._plain else multipliers.copy()

    def effective_settings(self) -> dict:
        return {
            "solver": "ProxQP sparse",
            "formulation": "sparse",
            "warm_start": "shifted" if self.warm else "none",
            "polish_active_set": self.polish,
            "guess_active_set": self.guess,
            **self.settings,
        }
