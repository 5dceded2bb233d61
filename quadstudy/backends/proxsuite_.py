"""proxsuite (ProxQP, dense) backend. Warm-starts from the controller's shifted previous plan (primal
and row multipliers; its active set is tried first, exactly); on an infeasible problem it reports
``infeasible`` or ``max_iter`` (bounded work, see ``DEFAULT_SETTINGS``) and the controller falls back.

The QP is initialised once per case (H, C and the preconditioner), when it is first needed; each
solve only updates ``g, l, u, lb, ub``. The answer is polished on its active set (``polish.py``), so
it is exact (round-off) instead of 1e-9-accurate, and it is the same answer whatever iterate ProxQP
stopped at: a step's outcome does not hinge on ProxQP's last bits (which vary from run to run with
memory alignment). ProxQP crashes if ``WARM_START_WITH_PREVIOUS_RESULT`` is set before the first
solve, so the ``previous`` warm-start mode solves cold once and switches after it. With box
constraints (the plain condensing) ProxQP 0.8 takes a given warm start's multipliers for the rows
only, then runs thousands of iterations to a wrong point and corrupts its heap (``munmap_chunk():
invalid pointer``); such QPs are solved cold.
"""

from __future__ import annotations

import time

import numpy as np
import proxsuite

from quadstudy.backends.base import (
    INACCURATE,
    INFEASIBLE,
    MAX_ITER,
    OPTIMAL,
    SOLVER_ERROR,
    Backend,
    BackendError,
    QPResult,
    QPStructure,
)
from quadstudy.backends.polish import ActiveSetPolish

_OUT = proxsuite.proxqp.QPSolverOutput
_GUESS = proxsuite.proxqp.InitialGuess
STATUS_MAP = {
    _OUT.PROXQP_SOLVED: OPTIMAL,
    _OUT.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: INACCURATE,
    _OUT.PROXQP_MAX_ITER_REACHED: MAX_ITER,
    _OUT.PROXQP_PRIMAL_INFEASIBLE: INFEASIBLE,
    _OUT.PROXQP_DUAL_INFEASIBLE: INFEASIBLE,
}
#: SPEC section 2: reference studies solve every QP to 1e-9 or tighter. At ProxQP's default
#: infeasibility thresholds (1e-4) it declares feasible MPC QPs primal infeasible after one or two
#: iterations (seen on the paper's path at m = 2 kg, both condensings; cvxpy/Clarabel solves them),
#: so the thresholds are tightened. The iteration caps bound the work on a QP that really is
#: infeasible (it then ends as max_iter, and the controller falls back).
DEFAULT_SETTINGS = {
    "eps_abs": 1e-9,
    "eps_rel": 0.0,
    "eps_primal_inf": 1e-12,
    "eps_dual_inf": 1e-12,
    "max_iter": 200,
    "max_iter_in": 50,
}
#: Our own settings (not ProxQP's): ``warm_start``: ``shifted`` (the controller's shifted plan and
#: multipliers), ``previous`` (ProxQP's last result as it is), ``none`` (cold every solve);
#: ``polish_active_set``: make the answer exact (see the module docstring); ``guess_active_set``:
#: before ProxQP, solve the KKT system of the previous answer's active set, then of the shifted
#: plan's, each with a few active-set repairs (``ActiveSetPolish.warm_start``), and keep the first
#: that verifies (the exact optimum; the step then reports 0 iterations), as an active-set solver
#: warm-starts. ProxQP dense costs about (n + m)^3 per solve (1 ms at N = 40, 3.5 ms at N = 80 for
#: 4 iterations here), so this is what keeps long horizons fast.
OWN_SETTINGS = {"warm_start": "shifted", "polish_active_set": True, "guess_active_set": True}
WARM_START_MODES = ("shifted", "previous", "none")


def apply_settings(target, settings: dict) -> None:
    """Set ProxQP ``settings`` on its settings object ``target``; a BackendError naming the key for
    an unknown setting or a value of the wrong type (instead of nanobind's signature dump)."""
    for key, value in settings.items():
        if not hasattr(target, key):
            raise BackendError(f"proxsuite has no setting {key!r}")
        try:
            setattr(target, key, value)
        except TypeError:
            expected = type(getattr(target, key)).__name__
            raise BackendError(
                f"proxsuite setting {key!r} must be of type {expected}, not {value!r}"
            ) from None


class ProxsuiteBackend(Backend):
    name = "proxsuite"
    defers_setup = True

    def __init__(self, structure: QPStructure, settings: dict | None = None) -> None:
        settings = {**OWN_SETTINGS, **DEFAULT_SETTINGS, **(settings or {})}
        self.warm_start = settings.pop("warm_start")
        self.polish = bool(settings.pop("polish_active_set"))
        self.guess = bool(settings.pop("guess_active_set"))
        if self.warm_start not in WARM_START_MODES:
            raise BackendError(
                f"proxsuite warm_start must be one of {WARM_START_MODES}, not {self.warm_start!r}"
            )
        super().__init__(structure, settings)
        checked = proxsuite.proxqp.Settings()
        apply_settings(checked, self.settings)  # a bad setting fails here, at once
        self._cold_guess = checked.initial_guess  # a cold solve's: ProxQP's default, or the one set
        self._qp = None  # ProxQP, set up when first needed (``_solver``)
        self._setup_ns = 0  # the time set-up took (ProxQP, the polisher), until ``take_setup_ns``
        self._polisher = None  # the active-set solves, built with the first solve
        self._solved_once = False
        self._no_equalities = np.zeros(0)

    def _solver(self):
        """The ProxQP object of this structure, initialised on first use (H, C, the preconditioner:
        0.1-1 ms, most of a short case's set-up, and many cases never solve a QP, or never need
        ProxQP when a guessed active set verifies); identical to one initialised at construction."""
        if self._qp is None:
            started = time.perf_counter_ns()
            structure = self.structure
            n, m = structure.n, structure.m
            qp = proxsuite.proxqp.dense.QP(n, 0, m, structure.box)
            apply_settings(qp.settings, self.settings)
            zeros_m = np.zeros(m)
            box = (np.full(n, -np.inf), np.full(n, np.inf)) if structure.box else ()
            qp.init(structure.hessian, np.zeros(n), None, None, structure.constraints, zeros_m, zeros_m, *box)
            self._qp = qp
            self._setup_ns += time.perf_counter_ns() - started
        return self._qp

    def take_setup_ns(self) -> int:
        taken, self._setup_ns = self._setup_ns, 0
        return taken

    def solve(self, g, lower, upper, lb, ub, warm_start=None) -> QPResult:
        if self._polisher is None and (self.polish or self.guess):  # set-up too (``take_setup_ns``)
            started = time.perf_counter_ns()
            self._polisher = ActiveSetPolish(self.structure)
            self._setup_ns += time.perf_counter_ns() - started
        if self.guess:
            answer = self._polisher.answer_without_solver(g, lower, upper, lb, ub, warm_start)
            if answer is not None:
                return answer
        qp = self._solver()
        if self.structure.box:
            qp.update(g=g, l=lower, u=upper, l_box=lb, u_box=ub)
        else:
            qp.update(g=g, l=lower, u=upper)
        try:
            self._run(warm_start)  # ValueError: ProxQP rejected the arguments
        except (RuntimeError, ValueError):
            return QPResult(np.zeros(self.structure.n), SOLVER_ERROR, 0)
        info, results = qp.results.info, qp.results
        status = STATUS_MAP.get(info.status, SOLVER_ERROR)
        z, duals = results.x.copy(), results.z[: self.structure.m].copy()  # ProxQP's arrays change next solve
        if self.polish and np.all(np.isfinite(z)):
            polished = self._polisher(g, lower, upper, lb, ub, z)
            if polished is not None:  # a verified KKT point: the optimum, whatever ProxQP's status
                (z, duals), status = polished, OPTIMAL
        return QPResult(z, status, int(info.iter), duals)

    def _run(self, warm_start) -> None:
        qp = self._solver()
        if self.warm_start == "shifted" and warm_start is not None and not self.structure.box:
            z, duals = warm_start
            multipliers = (
                np.zeros(self.structure.m) if duals is None else duals
            )  # ProxQP: rows only, not the box
            qp.settings.initial_guess = _GUESS.WARM_START
            qp.solve(z, self._no_equalities, multipliers)
            return
        if self.warm_start == "previous" and self._solved_once:
            qp.settings.initial_guess = _GUESS.WARM_START_WITH_PREVIOUS_RESULT
        else:
            qp.settings.initial_guess = self._cold_guess
        qp.solve()
        self._solved_once = True

    def effective_settings(self) -> dict:
        return {
            "solver": "ProxQP dense",
            "warm_start": self.warm_start,
            "polish_active_set": self.polish,
            "guess_active_set": self.guess,
            **self.settings,
        }
