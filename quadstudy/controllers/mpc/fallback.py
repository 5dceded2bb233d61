"""The input of an MPC step whose QP gave no usable solution (infeasible, iteration limit, solver
error; the step's status says which), by the spec's ``fallback``:

- ``shift``: the last usable plan played on open loop (then its last input held); zero inputs
  (hover thrust) before the case had one;
- ``hold``: the input applied at the previous step again;
- ``zero``: zero inputs, hover thrust;
- ``soft``: the first input of the soft-constrained QP (``soft.py``, status ``soft``), and what
  ``shift`` gives when there are no angle bounds to relax or that QP fails too.
"""

from __future__ import annotations

import numpy as np

from quadstudy.controllers.mpc.condensing import CondensedQP
from quadstudy.controllers.mpc.plan import Plan
from quadstudy.vehicle.model import N_INPUTS


def fallback_input(policy: str, plan: Plan | None, qp: CondensedQP, k: int, held: np.ndarray) -> np.ndarray:
    """(4,) the input of step k by ``policy`` (``shift``, ``hold``, ``zero``; ``soft`` once its soft
    QP failed: as ``shift``) from the last usable plan (None: none yet) and the input ``held`` (4,)
    applied at the previous step. A new array."""
    if policy in ("shift", "soft"):
        return np.zeros(N_INPUTS) if plan is None else plan.input_at(qp, k).copy()
    if policy == "hold":
        return held.copy()
    return np.zeros(N_INPUTS)
