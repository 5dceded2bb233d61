"""cvxpy backend (Clarabel by default; any cvxpy QP solver by the ``solver`` setting).

Built once per case with Parameters for every vector that changes, so the problem is DPP and cvxpy
compiles it on the first solve only. The cost is written as ``0.5 ||L' z||^2 + g' z`` with the
Cholesky factor L of H, which needs no PSD check. Warm start is passed to solvers that support it.
The interior-point answer is polished on its active set (``polish.py``) so that it is exact.
On an infeasible problem it reports ``infeasible`` and the controller falls back.
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np

from quadstudy.backends.base import (
    INACCURATE,
    INFEASIBLE,
    MAX_ITER,
    OPTIMAL,
    SOLVER_ERROR,
    Backend,
    QPResult,
    QPStructure,
)
from quadstudy.backends.polish import ActiveSetPolish

STATUS_MAP = {
    cp.OPTIMAL: OPTIMAL,
    cp.OPTIMAL_INACCURATE: INACCURATE,
    cp.INFEASIBLE: INFEASIBLE,
    cp.INFEASIBLE_INACCURATE: INFEASIBLE,
    cp.UNBOUNDED: INFEASIBLE,
    cp.USER_LIMIT: MAX_ITER,
}
#: Tight tolerances (SPEC section 2: 1e-9 or tighter) per solver; other solvers run on their defaults
#: plus whatever the study's ``solver_settings`` give. Clarabel at 1e-10 missed ProxQP's inputs (and
#: cvxpy+PROXQP's, which agree with them to 1e-9) by 1e-4 N on the m = 2 path; at 1e-12 it stalls
#: (InsufficientProgress) on some chirp steps; 1e-11 agrees to ~2e-9 on both.
SOLVER_DEFAULTS = {
    "CLARABEL": {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11, "tol_ktratio": 1e-9},
    "OSQP": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200_000, "polishing": True},
    "PROXQP": {"eps_abs": 1e-10, "eps_rel": 0.0},
}


class CvxpyBackend(Backend):
    name = "cvxpy"

    def __init__(self, structure: QPStructure, settings: dict | None = None) -> None:
        settings = dict(settings or {})
        self.solver = str(settings.pop("solver", "CLARABEL")).upper()
        self.polish = bool(settings.pop("polish_active_set", True))
        super().__init__(structure, {**SOLVER_DEFAULTS.get(self.solver, {}), **settings})
        n, m = structure.n, structure.m
        self._z = cp.Variable(n)
        self._g = cp.Parameter(n)
        factor = np.linalg.cholesky(structure.hessian)
        objective = 0.5 * cp.sum_squares(factor.T @ self._z) + self._g @ self._z
        constraints = []
        if m:
            self._lower, self._upper = cp.Parameter(m), cp.Parameter(m)
            rows = structure.constraints @ self._z
            constraints += [rows >= self._lower, rows <= self._upper]
        if structure.box:
            self._lb, self._ub = cp.Parameter(n), cp.Parameter(n)
            constraints += [self._z >= self._lb, self._z <= self._ub]
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        # cvxpy 1.9's PROXQP interface passes an argument proxsuite 0.8 rejects when warm-starting.
        self.warm_start = self.solver != "PROXQP"
        assert self.problem.is_dpp(), "the MPC QP must be DPP so that cvxpy compiles it once"
        self._polisher = ActiveSetPolish(structure) if self.polish else None

    def solve(self, g, lower, upper, lb, ub, warm_start=None) -> QPResult:
        self._g.value = g
        if self.structure.m:
            self._lower.value, self._upper.value = lower, upper
        if self.structure.box:
            self._lb.value, self._ub.value = lb, ub
        try:
            with warnings.catch_warnings():  # an inaccurate solve is reported by its status instead
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self.solver, warm_start=self.warm_start, **self.settings)
        except (cp.error.SolverError, ArithmeticError, TypeError, ValueError):
            return QPResult(np.zeros(self.structure.n), SOLVER_ERROR, 0)
        status = STATUS_MAP.get(self.problem.status, SOLVER_ERROR)
        z = self._z.value.copy() if self._z.value is not None else np.zeros(self.structure.n)
        duals = None
        if status in (OPTIMAL, INACCURATE) and self._polisher is not None:
            polished = self._polisher(g, lower, upper, lb, ub, z)
            if polished is not None:
                (z, duals), status = polished, OPTIMAL
        iterations = self.problem.solver_stats.num_iters or 0
        return QPResult(z, status, int(iterations), duals)

    def effective_settings(self) -> dict:
        return {
            "solver": self.solver,
            "warm_start": self.warm_start,
            "polish_active_set": self.polish,
            **self.settings,
        }
