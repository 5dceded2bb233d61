"""DAQP backend (dual active set, exact: the answer solves the KKT system of its final active set).
Warm-starts from its own last working set (``previous``, the default: DAQP keeps it between solves
when ``update`` gets no senses) or from the controller's shifted plan (``shifted``: its active rows,
from the shifted multipliers); on an infeasible problem it reports ``infeasible`` and the
controller falls back.

One ``daqp.Model`` workspace per case: ``setup`` factorises H once, each solve only updates
``f`` and the bounds. DAQP takes the box of the plain condensing as its simple bounds (the first n
entries of the bound vectors).

``bind`` (the per-step form, ``Backend.bind``): without a box and with ``previous`` warm starts, a
closure over the model's own ``update`` and ``solve``, with no ``QPResult``. DAQP's ``update``
keeps pointers to the arrays it gets (no copy) and rebuilds its bound terms from both whenever one
is passed, so once it holds the caller's ``lower`` array, each step passes only ``f`` and the upper
bounds: the lower ones are read in place.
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
    BoundSolve,
    QPResult,
    QPStructure,
    Solution,
    WarmStart,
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
#: ``previous`` needs about half the iterations of ``shifted`` on the m = 2 bench path at N = 5-20
#: (481 vs 1046 at N = 5; 1220 vs 1847 at N = 20) and no Python per step; 10 % more at N = 40.
#: A backend's first solve has no working set of its own: with ``previous`` it starts from the warm
#: start it is given (the trajectory MPC builds a backend per step, so each of its solves does).
OWN_SETTINGS = {"warm_start": "previous"}
WARM_START_MODES = ("shifted", "previous")
_ACTIVE, _LOWER = 1, 2  # DAQP's constraint sense bits
#: sign(multiplier) & _SENSE_BITS is DAQP's sense of a row: 1 -> _ACTIVE, -1 -> _ACTIVE | _LOWER, 0 -> free.
_SENSE_BITS = _ACTIVE | _LOWER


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
        self._cold = np.zeros(size, dtype=np.int32)
        # The senses of the last warm start's plan, by row, and 0 at index m (where new rows point):
        self._signs, self._signed_plan = np.zeros(m + 1, dtype=np.int32), None
        self._shift, self._shift_maps = None, {}  # the warm starts' one-stage shift; shifts -> index
        self._model = daqp.Model()
        self._held_lower = None  # the lower-bound array DAQP points to (``bind``)
        self._has_working_set = False  # whether DAQP has solved once (``previous`` starts from it)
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
            self._cold.copy(),
        )

    def solve(self, g, lower, upper, lb, ub, warm_start=None) -> QPResult:
        simple = self._simple
        if simple:  # DAQP's simple bounds (the box) come first
            low, high = self._lower, self._upper
            low[:simple], high[:simple], low[simple:], high[simple:] = lb, ub, lower, upper
        else:  # DAQP keeps a pointer to the arrays (until the next update), no copy
            low, high = lower, upper
        model, self._held_lower = self._model, low
        try:
            if self.warm_start == "shifted" or not self._has_working_set:
                model.update(None, g, None, high, low, self._warm_sense(warm_start))
            else:
                model.update(None, g, None, high, low)
            z, _, flag, info = model.solve()
            self._has_working_set = True
        except (RuntimeError, ValueError):
            return QPResult(np.zeros(self.structure.n), SOLVER_ERROR, 0)
        status = STATUS_MAP.get(flag, SOLVER_ERROR)
        duals = (info["lam"][simple:] if simple else info["lam"]) if status == OPTIMAL else None
        return QPResult(z, status, info["iterations"], duals)

    def bind(self, g, lower, upper, lb, ub) -> BoundSolve:
        if self._simple or self.warm_start == "shifted":  # the box's copies, the senses: ``solve``'s
            return super().bind(g, lower, upper, lb, ub)
        model = self._model
        update, solve_model, status_of = model.update, model.solve, STATUS_MAP.get
        self._has_working_set = True  # the bound solves start from DAQP's own (they get no warm start)

        def solve(warm_start: WarmStart | None) -> Solution:
            try:
                if self._held_lower is lower:  # DAQP reads ``lower`` where it is
                    update(None, g, None, upper)
                else:  # the first step, or ``solve`` handed DAQP other arrays since
                    update(None, g, None, upper, lower)
                    self._held_lower = lower
                z, _, flag, info = solve_model()
            except (RuntimeError, ValueError):
                return np.zeros(len(g)), SOLVER_ERROR, 0, None
            status = status_of(flag, SOLVER_ERROR)
            return z, status, info["iterations"], info["lam"] if status == OPTIMAL else None

        return solve

    def _warm_sense(self, warm_start) -> np.ndarray:
        """DAQP's constraint senses for a warm start: the rows with a multiplier in the shifted plan
        start active, at their upper bound (> 0) or lower one (< 0); all free without multipliers
        (the box rows always start free). Per plan, the signs once; per step, one take through the
        shift's index map (DAQP copies the senses in ``update``: the arrays may be reused)."""
        if warm_start is None:
            return self._cold
        if isinstance(warm_start, WarmStart):
            plan, shifts, shift = warm_start.plan_multipliers, warm_start.shifts, warm_start.shift_dual
        else:
            plan, shifts, shift = warm_start[1], 0, None
        if plan is None:
            return self._cold
        if plan is not self._signed_plan:
            signs = self._signs
            np.sign(plan, out=signs[:-1], casting="unsafe")
            np.bitwise_and(signs, _SENSE_BITS, out=signs)
            self._signed_plan = plan
        return self._signs.take(self._shift_map(shift, shifts))

    def _shift_map(self, shift, shifts: int) -> np.ndarray:
        """(simple + m,) where each sense comes from in ``_signs`` after ``shifts`` one-stage shifts
        (``shift.source``/``shift.new``; None: no shift), index m (a 0) for the box and new rows."""
        if shift is not self._shift:
            self._shift, self._shift_maps = shift, {}
        if shifts not in self._shift_maps:
            m = self.structure.m
            rows = np.arange(m)
            if shifts:
                step = shift.source.copy()
                step[shift.new] = m
                step = np.append(step, m)  # a new row stays new
                for _ in range(shifts):
                    rows = step[rows]
            self._shift_maps[shifts] = np.concatenate([np.full(self._simple, m), rows])
        return self._shift_maps[shifts]

    @property
    def reads_warm_start(self) -> bool:
        return self.warm_start == "shifted"  # ``previous``: DAQP's own working set

    def effective_settings(self) -> dict:
        return {"solver": "DAQP", "warm_start": self.warm_start, **self._model.settings}
