"""The one interface every QP backend implements, and the status vocabulary they share.

A backend solves the parametric QP of one MPC case many times:

    minimise   0.5 z' H z + g' z
    subject to l <= C z <= u          (general rows; m may be 0)
               lb <= z <= ub          (only when ``QPStructure.box`` is True)

``H`` and ``C`` are fixed for the whole case and handed over once (the constructor); each step only
the vectors ``g, l, u, lb, ub`` change (``solve``). Backends never rebuild what only changes its
vectors. ``solve`` may get a warm start (a primal guess and, when known, row multipliers: the
previous plan shifted by the controller): the pair (z, multipliers), as a tuple or as a
``WarmStart``, which shifts each on first access; a backend that cannot use one ignores it.

A controller that solves every step with vectors of the same arrays, written in place, binds them
once (``bind``): the closure it gets back solves one step and returns a ``Solution`` tuple, with no
``QPResult`` and no look-ups per step (a backend may override it with its own lean closure, as DAQP
does; by default it calls ``solve``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadstudy.errors import QuadstudyError

#: How a solve ended, shared by every backend so that summaries can count them across backends (the
#: controllers add their own step statuses: ``controllers/statuses.py``).
OPTIMAL = "optimal"  # solved to the requested tolerance
INACCURATE = "inaccurate"  # solver stopped with a solution of reduced accuracy
INFEASIBLE = "infeasible"  # no feasible point: the controller's fallback was applied
MAX_ITER = "max_iter"  # iteration limit reached: fallback applied
SOLVER_ERROR = "solver_error"  # the solver failed or raised: fallback applied
STATUSES = (OPTIMAL, INACCURATE, INFEASIBLE, MAX_ITER, SOLVER_ERROR)
#: Solves whose z is a solution the controller may apply.
USABLE = frozenset({OPTIMAL, INACCURATE})


class BackendError(QuadstudyError):
    """A backend could not be created (unknown name, missing package, bad settings)."""


@dataclass(frozen=True)
class QPStructure:
    """The fixed part of a case's QP. H: (n, n) symmetric positive definite. C: (m, n)."""

    hessian: np.ndarray
    constraints: np.ndarray
    box: bool

    @property
    def n(self) -> int:
        return self.hessian.shape[0]

    @property
    def m(self) -> int:
        return self.constraints.shape[0]


@dataclass
class QPResult:
    """One solve. z: (n,) primal solution (valid when status in ``USABLE``). iterations: solver's.
    duals: (m,) multipliers of the general rows (> 0 at an upper bound, < 0 at a lower one) or None.
    The arrays are the caller's: the backend does not write to them later (the controller keeps them
    as its plan)."""

    z: np.ndarray
    status: str
    iterations: int
    duals: np.ndarray | None = None

    def solution(self) -> Solution:
        """This answer as a ``Solution`` tuple (what a ``BoundSolve`` returns)."""
        return self.z, self.status, self.iterations, self.duals


#: One step's answer from a ``BoundSolve``: (z (n,), status, iterations, row multipliers (m,) or None),
#: as the fields of ``QPResult``.
Solution = tuple[np.ndarray, str, int, "np.ndarray | None"]
#: (warm start or None) -> the ``Solution`` of the QP whose vectors are in the arrays given to ``bind``.
BoundSolve = Callable[["WarmStart | None"], Solution]


class WarmStart:
    """A warm start computed on demand: a plan made ``shifts`` steps ago, its variables z (n,) and
    row multipliers (m,) (or None) moved on by one stage per step. ``shift_primal``, ``shift_dual``:
    one-stage shifts (callables returning a new array; ``source`` (len,) says where each entry comes
    from, ``new`` which entries are new, 0). It reads as the pair (z, multipliers): ``warm[0]``,
    ``warm[1]``, unpacking; each is shifted on first access, so a backend pays only for what it reads.
    ``plan_multipliers`` and ``shifts`` let a backend keep its own form of a plan (DAQP's senses).
    The controller reuses one object per case (``reset`` each step): valid during one solve only."""

    __slots__ = (
        "_multipliers",
        "_variables",
        "plan_multipliers",
        "plan_variables",
        "shift_dual",
        "shift_primal",
        "shifts",
    )

    def __init__(self, shift_primal, shift_dual) -> None:
        self.shift_primal, self.shift_dual = shift_primal, shift_dual
        self.reset(None, None, 0)

    def reset(self, variables: np.ndarray | None, multipliers: np.ndarray | None, shifts: int) -> WarmStart:
        """This warm start, now for the plan (variables, multipliers) made ``shifts`` steps ago."""
        self.plan_variables, self.plan_multipliers, self.shifts = variables, multipliers, shifts
        self._variables = self._multipliers = _UNSET
        return self

    def __len__(self) -> int:
        return 2

    def __getitem__(self, index: int) -> np.ndarray | None:
        if index == 0:
            if self._variables is _UNSET:
                self._variables = _shifted(self.unshifted_variables(), self.shift_primal, self.shifts)
            return self._variables
        if index == 1:
            if self._multipliers is _UNSET:
                self._multipliers = _shifted(self.plan_multipliers, self.shift_dual, self.shifts)
            return self._multipliers
        raise IndexError(index)

    def unshifted_variables(self) -> np.ndarray:
        """The plan's own z (n,) (a subclass may compute it only when asked)."""
        return self.plan_variables


_UNSET = object()


def _shifted(values: np.ndarray | None, shift, times: int) -> np.ndarray | None:
    for _ in range(times if values is not None else 0):
        values = shift(values)
    return values


class Backend(ABC):
    """A QP solver bound to one case's ``QPStructure``. Subclasses set ``name``."""

    name: str = ""

    def __init__(self, structure: QPStructure, settings: dict | None = None) -> None:
        self.structure = structure
        self.settings = dict(settings or {})

    @abstractmethod
    def solve(
        self,
        g: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        lb: np.ndarray | None,
        ub: np.ndarray | None,
        warm_start: tuple[np.ndarray, np.ndarray | None] | WarmStart | None = None,
    ) -> QPResult:
        """Solve with new vectors (shapes (n,), (m,), (m,), (n,), (n,)); lb/ub are None without box.
        warm_start: (z (n,), row multipliers (m,) or None) to start from (a tuple or a ``WarmStart``),
        or None."""

    def bind(self, g, lower, upper, lb, ub) -> BoundSolve:
        """The per-step form of ``solve`` for vectors that live in these arrays (shapes as in
        ``solve``): the caller writes each step's values into them in place, then calls the result
        with the step's warm start. This default calls ``solve`` on them (looked up per call)."""

        def solve(warm_start: WarmStart | None) -> Solution:
            return self.solve(g, lower, upper, lb, ub, warm_start=warm_start).solution()

        return solve

    def take_setup_ns(self) -> int:
        """The time (ns) spent since the last call setting up what ``solve`` set up when first
        needed (not a solve's own work), then 0; always 0 for a backend that sets up at once."""
        return 0

    #: Whether the backend sets some of its structure up when first needed (``take_setup_ns``).
    defers_setup = False

    @property
    def reads_warm_start(self) -> bool:
        """Whether ``solve`` reads its ``warm_start`` (False: the caller may pass None, for free)."""
        return True

    def effective_settings(self) -> dict:
        """The settings actually in force (defaults merged with overrides), for the logs."""
        return dict(self.settings)
