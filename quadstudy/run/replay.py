"""The bench's raw-solver replay: a closed-loop run's QPs handed to the bare solver, timed per solve,
so a QP step's cost can be set beside the solver's own on the same QPs (``qp_overhead``).

The QPs are those the run's QP steps solved, rebuilt after the run from the state each step saw
(``MPCController.qp_vectors``: the same computation, so the same vectors to the bit; recording them
during the run would add to the timed step). The raw solvers, with the backend's solver settings:

- daqp: one ``daqp.Model`` set up once with H and the rows; per QP ``update`` of f, the bounds and a
  zero ``sense`` (cold: no active set carried over), then ``solve``;
- proxsuite: one dense ``proxqp.dense.QP`` initialised once; per QP ``update`` of g, l, u (and the
  box), then ``solve`` from ProxQP's default cold guess.

Each solve is timed alone (update + solve, ``perf_counter_ns``), its vectors prepared beforehand.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from quadstudy.controllers.mpc.condensing import CondensedQP

#: (prepare, solve): prepare maps a QP's (g, l, u) (the box, if any, is the QP's constant
#: +-box_bound) to the solver's own arguments, which solve hands to the solver.
RawSolver = tuple[Callable[..., tuple], Callable[..., None]]


def _daqp(qp: CondensedQP, settings: dict) -> RawSolver:
    import daqp

    from quadstudy.backends.daqp_ import DEFAULT_SETTINGS, OWN_SETTINGS

    structure, n = qp.structure, qp.hessian.shape[0]
    box = [] if qp.box_bound is None else [qp.box_bound]
    size = len(qp.upper0) + (n if box else 0)
    model = daqp.Model()
    model.settings = {**model.settings, **DEFAULT_SETTINGS, **_without(settings, OWN_SETTINGS)}
    model.setup(
        np.array(structure.hessian),
        np.zeros(n),
        np.array(structure.constraints),
        np.zeros(size),
        np.zeros(size),
        np.zeros(size, dtype=np.int32),
    )
    cold = np.zeros(size, dtype=np.int32)

    def prepare(g, lower, upper):  # DAQP's simple bounds (the box) come first
        return g, np.concatenate([*box, upper]), np.concatenate([*(-b for b in box), lower])

    def solve(f, bupper, blower):
        model.update(f=f, bupper=bupper, blower=blower, sense=cold)
        model.solve()

    return prepare, solve


def _proxsuite(qp: CondensedQP, settings: dict) -> RawSolver:
    import proxsuite

    from quadstudy.backends.proxsuite_ import (
        DEFAULT_SETTINGS,
        OWN_SETTINGS,
        apply_settings,
    )

    structure, n, m = qp.structure, qp.hessian.shape[0], len(qp.upper0)
    solver = proxsuite.proxqp.dense.QP(n, 0, m, structure.box)
    apply_settings(solver.settings, {**DEFAULT_SETTINGS, **_without(settings, OWN_SETTINGS)})
    box = (np.full(n, -np.inf), np.full(n, np.inf)) if structure.box else ()
    solver.init(
        structure.hessian, np.zeros(n), None, None, structure.constraints, np.zeros(m), np.zeros(m), *box
    )
    bounds = {} if qp.box_bound is None else {"l_box": -qp.box_bound, "u_box": qp.box_bound}

    def prepare(g, lower, upper):
        return g, lower, upper

    def solve(g, lower, upper):
        solver.update(g=g, l=lower, u=upper, **bounds)
        solver.solve()

    return prepare, solve


#: backend name -> the builder of its ``RawSolver`` for one case's QP and the backend's settings.
RAW_SOLVERS = {"daqp": _daqp, "proxsuite": _proxsuite}


def _without(settings: dict, own: dict) -> dict:
    """The solver's own settings of a backend's ``settings`` (the backend's keys dropped)."""
    return {key: value for key, value in settings.items() if key not in own}


def raw_solve_times(
    backend: str, qp: CondensedQP, settings: dict, vectors: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> np.ndarray | None:
    """(len(vectors),) us of each raw solve of the QPs (g, l, u) in order, or None for a backend
    without a raw replay (cvxpy: a modelling layer, not a solver)."""
    if backend not in RAW_SOLVERS:
        return None
    prepare, solve = RAW_SOLVERS[backend](qp, settings)
    inputs = [prepare(*qp_vectors) for qp_vectors in vectors]
    times = np.zeros(len(inputs))
    for i, arguments in enumerate(inputs):
        started = time.perf_counter_ns()
        solve(*arguments)
        times[i] = (time.perf_counter_ns() - started) * 1e-3
    return times
