"""The condensed MPC's per-step arithmetic compiled (``_kernel.c``, built by ``pip install`` where a C
compiler is found): the shortcut test, a shortcut step's input and a QP step's vectors in one call, with
the same BLAS calls on the same arrays as the Python step of ``controller.py`` (scipy's OpenBLAS, through
``scipy.linalg.cython_blas``), so the same bits. Without the compiled module (or for the sparse
formulation, whose vectors include its own) the step runs in Python (``controller.py``).
"""

from __future__ import annotations

import numpy as np

from quadstudy.controllers.mpc.steps import CaseRecord, StepMaps
from quadstudy.vehicle.model import N_INPUTS

try:
    from quadstudy.controllers.mpc._kernel import StepKernel
except ImportError:  # built without a C compiler
    StepKernel = None

#: Whether this installation has the compiled step (``quadstudy bench`` and the tests report it).
COMPILED = StepKernel is not None


def step_kernel(maps: StepMaps, record: CaseRecord, q: np.ndarray, n_lower: int, shortcut: bool):
    """The compiled step of one case (None without the compiled module): states, active rows and
    inputs go into ``record`` (its states, its log's active rows, and a new (K, 4) array whose rows
    are the inputs), the QP's vectors into ``q`` (L + n_lower,), whose last n_lower entries repeat
    the n_lower before L (the -L x rows: ``qp_vectors_function``). ``step(k, x)``: the input row of a
    shortcut step, or None after writing the QP's vectors; ``plan_input(k, z)``: a QP step's u_0 row."""
    if StepKernel is None:
        return None
    samples = len(record.states)
    return StepKernel(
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
        record.log.active_constraints,
        np.zeros((samples, N_INPUTS)),
        shortcut,
    )
