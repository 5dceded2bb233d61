"""A case's step kernel: the arithmetic of one MPC step around the QP solve, as two functions,
compiled (``_kernel.c``, built by ``pip install`` where a C compiler is found) or in Python, to the bit
the same (the same BLAS calls on the same arrays: scipy's OpenBLAS, which the compiled one calls
through ``scipy.linalg.cython_blas``):

    step(k, x) -> u (4,) or None     states[k] = x; y = maps_x x + offsets[k] (``StepMaps``); when
                                     every constraint row of y is within its bound (|row| <= 1) and
                                     the shortcut is on, the unconstrained minimiser's u_0 = y[:4]
                                     (and the rows at or above their activity threshold, if any may
                                     be, into the log); else None, after writing the QP's vectors
                                     q_k (``qp_vectors_function``) for the backend
    solved(k, z, status, iterations) -> u (4,)
                                     a QP step's usable answer into the log (status, iterations,
                                     qp_solved); its u_0 = Mu_0 x + z[:4] (Nu_0 = [I 0])

The inputs returned are kept by the caller (new arrays, or rows of an array of the case's own). The
sparse formulation, whose vectors include its own, uses the Python kernel with its ``write_vectors``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg.blas import daxpy as _daxpy
from scipy.linalg.blas import dgemv as _dgemv
from scipy.linalg.blas import idamax as _idamax

from quadstudy.controllers.mpc.steps import CaseRecord, StepMaps
from quadstudy.vehicle.model import N_INPUTS

try:
    from quadstudy.controllers.mpc._kernel import StepKernel
except ImportError:  # built without a C compiler
    StepKernel = None

#: Whether this installation has the compiled kernel (the tests check that CI's has).
COMPILED = StepKernel is not None

#: (step, solved) of the module docstring.
Kernel = tuple[
    Callable[[int, np.ndarray], "np.ndarray | None"], Callable[[int, np.ndarray, str, int], np.ndarray]
]


def compiled_kernel(
    maps: StepMaps, record: CaseRecord, q: np.ndarray, n_lower: int, shortcut: bool
) -> Kernel | None:
    """The compiled kernel of a case (None without the compiled module), writing into ``record``
    (its states, its log, and a new (K, 4) array whose rows are the inputs) and ``q`` (L + n_lower,),
    the QP's vectors, whose last n_lower entries repeat the n_lower before L (the -L x rows)."""
    if StepKernel is None:
        return None
    samples, log = len(record.states), record.log
    kernel = StepKernel(
        samples,
        maps.maps_x.shape[0],
        maps.qp_rows.shape[1],
        n_lower,
        np.asfortranarray(maps.maps_x),  # (no copy: ``StepMaps`` has them in these orders)
        np.ascontiguousarray(maps.offsets),
        np.ascontiguousarray(maps.thresholds),
        maps.first_threshold,
        np.asfortranarray(maps.qp_rows),
        np.ascontiguousarray(maps.qp_offsets),
        q,
        record.states,
        log.active_constraints,
        np.zeros((samples, N_INPUTS)),
        log.status,
        log.iterations,
        log.qp_solved,
        shortcut,
    )
    return kernel.step, kernel.solved


def python_kernel(
    maps: StepMaps, record: CaseRecord, write_vectors: Callable, first_x: np.ndarray, shortcut: bool
) -> Kernel:
    """The kernel in Python: ``write_vectors(k, x)`` writes the QP's vectors, ``first_x`` (4,) is
    where it writes Mu_0 x. BLAS is called directly, by position: numpy's dispatch, or a keyword to
    f2py (about 0.3 us), costs as much as the small products themselves."""
    maps_x, offsets, n_rows, n_u = maps.maps_x, maps.offsets, maps.n_rows, N_INPUTS
    first_threshold, thresholds = maps.first_threshold, maps.thresholds
    states, log = record.states, record.log
    status, iterations, qp_solved, active = log.status, log.iterations, log.qp_solved, log.active_constraints

    def step(k: int, x: np.ndarray) -> np.ndarray | None:
        y = _dgemv(1.0, maps_x, x)  # a new array each step: its u_0 view can be kept
        _daxpy(offsets[k], y)
        states[k] = x
        worst = abs(y[n_u + _idamax(y, n_rows, n_u)]) if n_rows else 0.0  # max |row| (n, offx)
        if worst <= 1.0 and shortcut:  # the unconstrained minimiser is feasible: the optimum
            if worst >= first_threshold:
                active[k] = int(np.count_nonzero(np.abs(y[n_u:]) >= thresholds))
            return y[:n_u]
        write_vectors(k, x)
        return None

    def solved(k: int, z: np.ndarray, outcome: str, steps: int) -> np.ndarray:
        status[k], iterations[k], qp_solved[k] = outcome, steps, True
        return first_x + z[:n_u]  # (the sum the BLAS product Nu_0 z + Mu_0 x gave, to the bit)

    return step, solved
