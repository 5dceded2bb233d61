"""The MPC's plan: what one usable step decided for the whole horizon, and how the next steps use it
(the open-loop inputs of the ``shift`` fallback; the warm start of their QP is the same plan shifted
by ``CondensedQP.shift_primal``/``shift_dual``, ``steps.CaseRecord.warm_start``).

A plan is made at step k from the state x_k with the QP's input variables z (n,) (the QP's solution,
or the unconstrained minimiser on a shortcut step) and the row multipliers of its general rows (m,)
(None on a shortcut step: no row is active). Its inputs are U = Mu x_k + Nu z (``condensing.py``).
A case that has not had a usable step yet has no plan (``None``): its warm start is none, its
``shift`` fallback applies zero inputs (hover thrust).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadstudy.controllers.mpc.condensing import CondensedQP
from quadstudy.vehicle.model import N_INPUTS


@dataclass(frozen=True)
class Plan:
    """The last usable plan. step: the step k that made it; state: x_k (12,); variables: z (n,);
    multipliers: (m,) of the general rows (> 0 at an upper bound, < 0 at a lower one) or None."""

    step: int
    state: np.ndarray
    variables: np.ndarray
    multipliers: np.ndarray | None

    def inputs(self, qp: CondensedQP) -> np.ndarray:
        """(N, 4) the planned inputs u_0..u_{N-1} (N), U = Mu x_k + Nu z."""
        return (qp.mu @ self.state + qp.nu @ self.variables).reshape(qp.horizon, N_INPUTS)

    def input_at(self, qp: CondensedQP, k: int) -> np.ndarray:
        """(4,) the plan's input for step k >= step on open loop (its last input after the horizon)."""
        return self.inputs(qp)[min(k - self.step, qp.horizon - 1)]
