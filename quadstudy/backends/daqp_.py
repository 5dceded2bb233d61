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
STATUS_MAP = {
    1: OPTIMAL,
    2: OPTIMAL,
    -1: INFEASIBLE,
    -2: SOLVER_ERROR,
    -3: INFEASIBLE,
    -4: MAX_ITER,
    -5: SOLVER_ERROR,
    -6: SOLVER_ERROR,
    -7: MAX_ITER,
}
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
        self._sense, self._cold = np.zeros(size, dtype=np.int32), np.zeros(size, dtype=np.int32)
        self._row_sense = self._sense[self._simple :]  # the general rows' part (the box rows start free)
        self._model = daqp.Model()
        known = self._model.settings
        unknown = set(self.settings) - set(known)
        if unknown:
            raise BackendError(f"daqp has no setting(s) {sorted(unknown)}; known: {sorted(known)}")
        self._model.settings = {**known, **self.settings}
        self._model.setup(
            np.array(structure.hessian),
            np.zeros(n),
            np.array(structure.constraints),
            self._upper.copy(),
            self._lower.copy(),
            self._sense.copy(),
        )

    def solve(self, g, lower, upper, lb, ub, warm_start=None) -> QPResult:
        simple = self._simple
        if simple:  # DAQP's simple bounds (the box) come first
            low, high = self._lower, self._upper
            low[:simple], high[:simple], low[simple:], high[simple:] = lb, ub, lower, upper
        else:  # DAQP keeps a pointer to the arrays (until the next update), no copy
            low, high = lower, upper
        try:
            if self.warm_start == "shifted":
                self._model.update(f=g, bupper=high, blower=low, sense=self._warm_sense(warm_start))
            else:
                self._model.update(f=g, bupper=high, blower=low)
            z, _, flag, info = self._model.solve()
        except (RuntimeError, ValueError):
            return QPResult(np.zeros(self.structure.n), SOLVER_ERROR, 0)
        status = STATUS_MAP.get(flag, SOLVER_ERROR)
        duals = (info["lam"][simple:] if simple else info["lam"]) if status == OPTIMAL else None
        return QPResult(z, status, info["iterations"], duals)

    def _warm_sense(self, warm_start) -> np.ndarray:
        """DAQP's constraint senses for a warm start: the rows with a multiplier in the shifted plan
        start active, at their upper bound (> 0) or lower one (< 0); all free without multipliers.
        (DAQP copies the senses in ``update``: the array may be reused.)"""
        if warm_start is None or warm_start[1] is None:
            return self._cold
        duals, rows = warm_start[1], self._row_sense
        np.not_equal(duals, 0.0, out=rows)  # _ACTIVE = 1
        rows[duals < 0] = _ACTIVE | _LOWER
        return self._sense

    def effective_settings(self) -> dict:
        return {"solver": "DAQP", "warm_start": self.warm_start, **self._model.settings}
