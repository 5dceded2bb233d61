"""What a controller step logs as its status: how its QP ended (the backends' statuses,
``backends.base``), or one of the outcomes only a controller knows about (no QP was needed, the
soft fallback applied, no QP at all). Constants only, so the read side can import them."""

from __future__ import annotations

from quadstudy.backends.base import (
    INACCURATE,
    INFEASIBLE,
    MAX_ITER,
    OPTIMAL,
    SOLVER_ERROR,
)

UNCONSTRAINED = "unconstrained"  # the unconstrained minimiser satisfied every constraint: no QP run
SOFT = "soft"  # the QP had no usable solution; the soft-constrained QP's input was applied (mpc/soft.py)
NO_QP = "none"  # the controller solves no QP (PID)
#: Every step status, in the order the summary counts them (``n_<status>`` columns).
STEP_STATUSES = (OPTIMAL, UNCONSTRAINED, INACCURATE, INFEASIBLE, MAX_ITER, SOLVER_ERROR, SOFT, NO_QP)
#: Steps whose input is the optimum of the MPC problem (the others applied a fallback, or are a PID's).
USABLE_STEPS = frozenset({OPTIMAL, UNCONSTRAINED, INACCURATE})
