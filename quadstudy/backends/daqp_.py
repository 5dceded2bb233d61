"""DAQP backend (dual active set, exact: the answer solves the KKT system of its final active set).
Warm-starts from the controller's shifted plan (its active rows, from the shifted multipliers); on
an infeasible problem it reports ``infeasible`` and the controller falls back.

One ``daqp.Model`` workspace per case: ``setup`` factorises H once, each solve only updates
``f`` and the bounds. DAQP takes the box of the plain condensing as its simple bounds (the first n
entries of the bound vectors).
"""

from __future__ import annotations

import daqp
import numpy as np

from quadstudy.backends.base import (
    INFEASIBLE,
    MAX_ITER,
    OPTIMAL,
    SOLVER_ERROR,
    Backend,
    BackendError,
    QPResult,
    QPStructure,
)

#: DAQP exit flags (https://darnstrom.github.io/daqp/parameters) -> shared statuses.
STATUS_MAP = {1: OPTIMAL, 2: OPTIMAL, -1: INFEASIBLE, -2: SOLVER_ERROR, -3: INFEASIBLE, -4: MAX_ITER,
              -5: SOLVER_ERROR, -6: SOLVER_ERROR, -7: MAX_ITER}
#: SPEC section 2 (1e-9 or tighter): DAQP's default primal tolerance (1e-6) accepts rows violated by
#: up to 1e-6; 1e-10 keeps the active set exact for these well-scaled rows.
DEFAULT_SETTINGS = {"primal_tol": 1e-10, "iter_limit": 1000}
OWN_SETTINGS = {"warm_start": "shifted"}
WARM_START_MODES = ("shifted", "previous")
_ACTIVE, _LOWER = 1, 2  # DAQP's constraint sense bits


class DaqpBackend(Backend):
    name = "daqp"

    def __init__(self, structure: QPStructure, settings: dict | None = None) -> None:
        settings = {**OWN_SETTINGS, **DEFAULT_SETTINGS, **(settings or {})}
        self.warm_start = settings.pop("warm_start")
        if self.warm_start not in WARM_START_MODES:
            raise BackendError(f"daqp warm_start must be one of {WARM_START_MODES}, not {self.warm_start!r}")
        super().__init__(structure, settings)
        n, m = structure.n, structure.m
        self._simple = n if structure.box else 0
        size = self._simple + m
        self._upper, self._lower = np.zeros(size), np.zeros(size)
        self._sense = np.zeros(size, dtype=np.int32)
        self._model = daqp.Model()
        known = self._model.settings
        unknown = set(self.settings) - set(known)
        if unknown:
            raise BackendError(f"daqp has no setting(s) {sorted(unknown)}; known: {sorted(known)}")
        self._model.settings = {**known, **self.settings}
        self._model.setup(np.array(structure.hessian), np.zeros(n), np.array(structure.constraints),
                          self._upper.copy(), self._lower.copy(), self._sense.copy())

    def solve(self, g, lower, upper, lb, ub, warm_start=None) -> QPResult:
        simple = self._simple
        if simple:
            self._lower[:simple], self._upper[:simple] = lb, ub
        self._lower[simple:], self._upper[simple:] = lower, upper
        update = {"f": g, "bupper": self._upper, "blower": self._lower}
        if self.warm_start == "shifted":
            self._sense[:] = 0
            if warm_start is not None and warm_start[1] is not None:
                duals = warm_start[1]
                self._sense[simple:][duals > 0] = _ACTIVE
                self._sense[simple:][duals < 0] = _ACTIVE | _LOWER
            update["sense"] = self._sense
        try:
            self._model.update(**update)
            z, _, flag, info = self._model.solve()
        except (RuntimeError, ValueError):
            return QPResult(np.zeros(self.structure.n), SOLVER_ERROR, 0)
        status = STATUS_MAP.get(int(flag), SOLVER_ERROR)
        duals = np.asarray(info["lam"])[simple:] if status == OPTIMAL else None
        return QPResult(np.asarray(z), status, int(info["iterations"]), duals)

    def effective_settings(self) -> dict:
        return {"solver": "DAQP", "warm_start": self.warm_start, **self._model.settings}
