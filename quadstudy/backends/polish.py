"""Exact KKT solves on guessed active sets: the polish of an approximate QP solution (as OSQP's
``polish``), and the warm start that lets a backend skip its solver when a guess verifies.

A guess is a set of rows held at one of their bounds. Solving the equality-constrained QP on it is
cheap; the result is kept only if it is primal feasible and its multipliers have the right signs,
i.e. if it satisfies the KKT conditions, and then it is the exact optimum (the QP is strictly
convex, so a KKT point is its unique solution, whatever produced the guess).

- ``__call__`` (polish): from an iterative solver's approximate z, the rows within a tolerance of a
  bound, from the tightest tolerance to the loosest.
- ``warm_start``: from the last answer this object verified (unshifted: an active row at the end
  of the horizon often stays there), then from row multipliers (the controller's shifted plan),
  each repaired a few times when it fails: rows with a multiplier of the wrong sign leave, rows
  that the guess's point violates join (a bounded number of active-set moves; no convergence
  promise, the backend's solver runs when they do not verify).

The KKT solve uses the Schur complement on the rows: with z0 = -H^-1 g, the multipliers solve
(A H^-1 A') lam = A z0 - b_A and z = z0 - H^-1 A' lam. H^-1 C' and C H^-1 C' are computed once per
structure, so a solve costs O(m a + a^3) for a active rows of m instead of a KKT factorisation.
Box rows (``QPStructure.box``) are handled as the identity rows after the general ones.

A guess is tried many times per step (up to 2 (1 + ``WARM_START_REPAIRS``) active sets), on rows
that number tens: each try is a handful of numpy calls on small arrays, no Python objects.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.blas import dtrsv
from scipy.linalg.lapack import dposv, dpotrf, dpotrs

from quadstudy.backends.base import OPTIMAL, QPResult, QPStructure

GUESS_TOLERANCES = (1e-7, 1e-6, 1e-5, 1e-4)
CHECK_TOLERANCE = 1e-9
#: Active-set moves tried on a warm-start guess that does not verify (on the 3-D path at N = 80 the
#: shifted and the previous active set verify on 20 of 46 QP steps as they are, on all 46 within
#: three moves).
WARM_START_REPAIRS = 8


class ActiveSetPolish:
    """Exact KKT solves on guessed active sets of one structure (built once, reused every step)."""

    def __init__(self, structure: QPStructure) -> None:
        n = structure.n
        self.structure = structure
        self.rows = np.vstack([structure.constraints, np.eye(n)]) if structure.box else structure.constraints
        self.general = structure.m
        self._cholesky, info = dpotrf(structure.hessian, lower=False, clean=True)  # H = R'R
        if info != 0:
            raise np.linalg.LinAlgError("the QP's Hessian is not positive definite")
        self.inverse_rows = dpotrs(self._cholesky, self.rows.T, lower=False)[0]  # H^-1 C' (n, m')
        self.schur = self.rows @ self.inverse_rows  # C H^-1 C' (m', m'), symmetric
        self.previous: np.ndarray | None = None  # row multipliers (m,) of the last verified answer

    def __call__(self, g, lower, upper, lb, ub, z) -> tuple[np.ndarray, np.ndarray] | None:
        """(exact optimum, row multipliers (m,)) near ``z`` (n,): the first active-set guess, from the
        tightest tolerance to the loosest, that verifies; None when none does."""
        problem = self._problem(g, lower, upper, lb, ub)
        row_values = self.rows @ z
        gap_upper = np.abs(row_values - problem.high) / problem.scale_high
        gap_lower = np.abs(row_values - problem.low) / problem.scale_low
        tried = None
        for guess_tol in GUESS_TOLERANCES:
            at_upper = gap_upper <= guess_tol
            active = np.flatnonzero(at_upper | (gap_lower <= guess_tol))
            upper_active = at_upper[active]
            key = (active.tobytes(), upper_active.tobytes())
            if key == tried:
                continue
            tried = key
            point = self._kkt_point(problem, active, upper_active)
            if point is not None and _verified(problem, active, upper_active, *point):
                return self._solution(problem, active, point[0])
        return None

    def warm_start(
        self, g, lower, upper, lb, ub, shifted: np.ndarray | None, repairs: int = WARM_START_REPAIRS
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(exact optimum, row multipliers (m,)) from ``previous``, then the guess ``shifted``, each
        tried as it is and then after up to ``repairs`` active-set moves; None when none verifies.
        A guess: row multipliers (m,) of the general rows (> 0: held at the upper bound, < 0: at the
        lower one, 0: free; box rows start free), or None (skipped). ``previous`` first: on the m = 2
        path at N = 5 it takes 3.8 KKT solves per step instead of 8.4 (shifted first), the same steps
        verify."""
        problem = None
        for duals in (self.previous, shifted):
            if duals is None:
                continue
            problem = problem or self._problem(g, lower, upper, lb, ub)
            active = np.flatnonzero(duals)
            upper_active = duals[active] > 0
            for _ in range(repairs + 1):
                point = self._kkt_point(problem, active, upper_active)
                if point is None:
                    break
                multipliers, row_values = point
                right_sign = _right_sign(problem, active, upper_active, multipliers)
                if right_sign.all() and _feasible(problem, row_values):
                    return self._solution(problem, active, multipliers)
                moved = _repaired(problem, active, upper_active, right_sign, row_values)
                if moved is None:
                    break
                active, upper_active = moved
        return None

    def answer_without_solver(self, g, lower, upper, lb, ub, warm_start) -> QPResult | None:
        """A backend's answer from ``warm_start`` ((z, row multipliers or None), or None) alone: the
        verified optimum, reported as 0 iterations, or None when no guess verifies."""
        guessed = self.warm_start(g, lower, upper, lb, ub, None if warm_start is None else warm_start[1])
        return None if guessed is None else QPResult(guessed[0], OPTIMAL, 0, guessed[1])

    def _solution(self, problem: _Problem, active: np.ndarray, multipliers: np.ndarray):
        """(z (n,), the general rows' multipliers (m,)) of a verified point, remembered as ``previous``."""
        z = problem.free - self.inverse_rows[:, active] @ multipliers if len(active) else problem.free
        duals = np.zeros(len(self.rows))
        duals[active] = multipliers
        self.previous = duals[: self.general]
        return z, self.previous

    def _problem(self, g, lower, upper, lb, ub) -> _Problem:
        low, high = (
            (np.concatenate([lower, lb]), np.concatenate([upper, ub]))
            if self.structure.box
            else (lower, upper)
        )
        free = dtrsv(
            self._cholesky, dtrsv(self._cholesky, -g, trans=1)
        )  # R'R z0 = -g (dpotrs: 3x slower here)
        return _Problem(free, low, high, self.rows @ free)

    def _kkt_point(self, problem: _Problem, active: np.ndarray, upper_active: np.ndarray):
        """(multipliers (a,), every row's value (m',)) of the QP with the ``active`` rows held at
        their bounds (upper where ``upper_active``); None if those rows are dependent."""
        if len(active) > self.structure.n:  # more rows than variables: dependent (an unpolished guess)
            return None
        if len(active) == 0:
            return _NO_MULTIPLIERS, problem.free_rows
        schur_rows = self.schur.take(active, 0)
        bounds = np.where(upper_active, problem.high.take(active), problem.low.take(active))
        _, multipliers, info = dposv(
            schur_rows.take(active, 1),
            problem.free_rows.take(active) - bounds,
            lower=False,
            overwrite_a=True,
            overwrite_b=True,
        )
        if info != 0 or not np.isfinite(multipliers).all():
            return None
        return multipliers, problem.free_rows - multipliers @ schur_rows  # symmetric: rows, not columns


_NO_MULTIPLIERS = np.zeros(0)


class _Problem:
    """One QP's vectors as the polish needs them: the unconstrained minimiser z0 = -H^-1 g (n,), row
    bounds low/high (m',), the rows at the minimiser C z0 (m',), each bound's scale for the
    tolerances (max(1, |bound|), 1 for an infinite bound: its own, so that a large or infinite bound
    on one side does not loosen the check of the other), the bounds widened by the check's
    tolerance, and which rows are equalities (low = high: their multiplier may have either sign)."""

    __slots__ = (
        "equality",
        "free",
        "free_rows",
        "has_equality",
        "high",
        "high_limit",
        "low",
        "low_limit",
        "scale_high",
        "scale_low",
    )

    def __init__(self, free, low, high, free_rows) -> None:
        self.free, self.low, self.high, self.free_rows = free, low, high, free_rows
        self.scale_low, self.scale_high = _bound_scale(low), _bound_scale(high)
        self.low_limit = low - CHECK_TOLERANCE * self.scale_low
        self.high_limit = high + CHECK_TOLERANCE * self.scale_high
        self.equality = low == high
        self.has_equality = bool(self.equality.any())


def _bound_scale(bound: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(bound), np.maximum(1.0, np.abs(bound)), 1.0)


def _right_sign(problem: _Problem, active, upper_active, multipliers) -> np.ndarray:
    """(a,) whether each active row's multiplier pushes the right way (> 0 at an upper bound, < 0 at
    a lower one, either for an equality), to the tolerance relative to the largest multiplier."""
    signed = np.where(upper_active, multipliers, -multipliers)
    right = signed >= -CHECK_TOLERANCE * max(1.0, float(np.maximum.reduce(np.abs(multipliers), initial=0.0)))
    return right | problem.equality.take(active) if problem.has_equality else right


def _feasible(problem: _Problem, row_values) -> bool:
    """Every row within its bounds, to the tolerance relative to each bound."""
    return not ((row_values > problem.high_limit).any() or (row_values < problem.low_limit).any())


def _verified(problem, active, upper_active, multipliers, row_values) -> bool:
    return bool(_right_sign(problem, active, upper_active, multipliers).all()) and _feasible(
        problem, row_values
    )


def _repaired(problem: _Problem, active, upper_active, right_sign, row_values):
    """The next active set: the rows of the right sign stay and the most violated row (relative to
    its scale) joins at the bound it crosses (one at a time: rows violated together are often
    dependent); None when that changes nothing."""
    keep, keep_upper = active[right_sign], upper_active[right_sign]
    violation = np.maximum(
        (row_values - problem.high) / problem.scale_high, (problem.low - row_values) / problem.scale_low
    )
    worst = int(violation.argmax())
    if violation[worst] <= CHECK_TOLERANCE:
        return None if len(keep) == len(active) else (keep, keep_upper)
    at = int(keep.searchsorted(worst, side="right"))  # keep is sorted (worst, violated, is not in it)
    above = bool(row_values[worst] > problem.high_limit[worst])
    return _inserted(keep, at, worst), _inserted(keep_upper, at, above)


def _inserted(values: np.ndarray, at: int, value) -> np.ndarray:
    """``values`` with ``value`` inserted before index ``at`` (np.insert costs ten times as much)."""
    out = np.empty(len(values) + 1, values.dtype)
    out[:at], out[at], out[at + 1 :] = values[:at], value, values[at:]
    return out
