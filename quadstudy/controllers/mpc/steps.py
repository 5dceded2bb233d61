"""What an MPC case keeps from ``start`` to ``finish``: the maps a step evaluates (``StepMaps``,
built once per case from the condensed QP and the reference preview) and what the steps record
(``CaseRecord``: the states seen, the inputs applied, each QP step's plan).

A step only evaluates affine maps of the state x_k (12,), with the reference's share precomputed per
step (the preview is known at ``start``):

    y_k = maps_x x_k + offsets[k]        rows [u_0 (4) | every constraint row / its bound (m')] at
                                         the unconstrained minimiser (m' includes the plain
                                         condensing's box rows)
    q_k = [qp_rows' x_k; -L x_k] + qp_offsets[k]
                                         the QP's vectors (QP steps only): [Mu_0 x (4) | g (n) |
                                         u (m) | l (m)], g = Gx x + Gr X_ref (eq. 4.8),
                                         u = hi0 - L x, l = lo0 - L x (the box, if any, is
                                         constant: +-box_bound); u_0 = Mu_0 x + Nu_0 z
    z*_k = unc_x x_k + minimiser_offsets[k]               (the unconstrained minimiser)
    V(z*_k) = ||value_x x_k + value_offsets[k]||^2        (V*, SPEC section 2)
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from quadstudy.backends.base import WarmStart
from quadstudy.controllers.base import ControlAction, StepLog
from quadstudy.controllers.mpc.condensing import CondensedQP
from quadstudy.controllers.mpc.plan import Plan
from quadstudy.vehicle.model import N_INPUTS, N_STATES

#: A row counts as active within this distance of its bound, relative to max(1, |bound|).
ACTIVE_TOLERANCE = 1e-7


@dataclass(frozen=True)
class StepMaps:
    """The per-case maps of the module docstring. maps_x (4 + m', 12) Fortran order (BLAS takes it
    without a copy); qp_rows (12, 4 + n + m) = [Mu_0; Gx; -L]', the transpose of a row-major stack
    (BLAS's transposed product of it sums every row as the products of the blocks alone did: the QPs
    of b7f2f9c to the bit); offsets (K, 4 + m'), qp_offsets (K, 4 + n + 2m);
    thresholds (m',): |row / bound| at or above which a row counts as active; first_threshold:
    their minimum; gradient_offsets (K, n), minimiser_offsets (K, n), value_offsets (K, p); windows
    (K, N r): X_ref of each step; references (K, 12): x_ref(t_k) (for the stage costs); n_rows = m'."""

    maps_x: np.ndarray
    offsets: np.ndarray
    qp_rows: np.ndarray
    qp_offsets: np.ndarray
    thresholds: np.ndarray
    first_threshold: float
    gradient_offsets: np.ndarray
    minimiser_offsets: np.ndarray
    value_offsets: np.ndarray
    windows: np.ndarray
    references: np.ndarray

    @property
    def n_rows(self) -> int:
        return len(self.thresholds)

    @classmethod
    def build(cls, qp: CondensedQP, windows: np.ndarray, references: np.ndarray) -> StepMaps:
        """The maps of ``qp`` for the reference windows (K, N r) and references (K, 12)
        (``controller.preview_windows``)."""
        n_u = N_INPUTS
        u0_x, u0_r = qp.mu[:n_u] + qp.nu[:n_u] @ qp.unc_x, qp.nu[:n_u] @ qp.unc_ref
        scale = 1.0 / qp.row_bound
        rows_x = [(qp.constraints @ qp.unc_x + qp.bound_x) * scale[:, None]]
        rows_r = [(qp.constraints @ qp.unc_ref) * scale[:, None]]
        thresholds = [1.0 - ACTIVE_TOLERANCE * np.maximum(1.0, qp.row_bound) * scale]
        if qp.box_bound is not None:
            rows_x.append(qp.unc_x / qp.box_bound[:, None])
            rows_r.append(qp.unc_ref / qp.box_bound[:, None])
            thresholds.append(1.0 - ACTIVE_TOLERANCE * np.maximum(1.0, qp.box_bound) / qp.box_bound)
        thresholds = np.concatenate(thresholds)
        gradient_offsets = windows @ qp.grad_ref.T
        qp_offsets = [np.zeros((len(windows), n_u)), gradient_offsets]
        qp_offsets += [np.broadcast_to(bound, (len(windows), len(bound))) for bound in (qp.upper0, qp.lower0)]
        return cls(
            maps_x=np.asfortranarray(np.vstack([u0_x, *rows_x])),
            offsets=windows @ np.vstack([u0_r, *rows_r]).T,
            qp_rows=np.vstack([qp.mu[:n_u], qp.grad_x, -qp.bound_x]).T,
            qp_offsets=np.hstack(qp_offsets),
            thresholds=thresholds,
            first_threshold=float(thresholds.min(initial=1.0)),
            gradient_offsets=gradient_offsets,
            minimiser_offsets=windows @ qp.unc_ref.T,
            value_offsets=windows @ qp.value_ref.T,
            windows=windows,
            references=references,
        )


#: The step maps of this process by (condensed QP, reference, sample times, velocity preview): a
#: sweep's cases share a few (one reference flown at a few horizons), and each costs the preview and
#: a dozen products over the case. Their arrays are read-only. Cleared when the next entry would take
#: it beyond MAPS_CACHE_BYTES (long cases at long horizons hold megabytes each).
STEP_MAPS: dict[tuple, tuple[CondensedQP, StepMaps, int]] = {}  # key -> (its QP, the maps, their bytes)
MAPS_CACHE_BYTES = 64 * 2**20


def case_maps(qp: CondensedQP, reference, time: np.ndarray, ts: float, velocity_reference: bool) -> StepMaps:
    """The ``StepMaps`` of ``qp`` for ``reference`` previewed from the sample times ``time`` (K,) s
    at the step ``ts`` s (``preview_windows``), built once per process (``STEP_MAPS``; a reference
    that cannot be hashed is built every time). The same arrays, to the bit, as a fresh build."""
    key = (id(qp), reference, time.tobytes(), ts, velocity_reference)
    try:
        entry = STEP_MAPS.get(key)
    except TypeError:  # an unhashable reference
        return _built_maps(qp, reference, time, ts, velocity_reference)
    if entry is not None and entry[0] is qp:  # (a new QP at a freed one's id is another key)
        return entry[1]
    maps = _built_maps(qp, reference, time, ts, velocity_reference)
    arrays = [
        value for value in (getattr(maps, f.name) for f in fields(maps)) if isinstance(value, np.ndarray)
    ]
    size = sum(array.nbytes for array in arrays)
    if sum(cached[2] for cached in list(STEP_MAPS.values())) + size > MAPS_CACHE_BYTES:  # (threads: a copy)
        STEP_MAPS.clear()
    for array in arrays:
        array.setflags(write=False)
    STEP_MAPS[key] = (qp, maps, size)
    return maps


def _built_maps(
    qp: CondensedQP, reference, time: np.ndarray, ts: float, velocity_reference: bool
) -> StepMaps:
    windows, references = preview_windows(reference, time, ts, qp.horizon, velocity_reference, qp.ref_index)
    return StepMaps.build(qp, windows, references)


def preview_windows(
    reference, time: np.ndarray, ts: float, horizon: int, velocity_reference: bool, ref_index: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(windows (K, N r), references (K, 12)): windows[k] = X_ref of step k = x_ref(t_{k+1..k+N})
    (SPEC section 2) flattened stage-major, its ``ref_index`` entries only; references[k] = x_ref(t_k)."""
    preview_time = time[0] + ts * np.arange(len(time) + horizon)
    full_reference = reference.states(preview_time, velocity_reference)
    preview = np.ascontiguousarray(full_reference[:, ref_index])
    windows = sliding_window_view(preview[1:], (horizon, len(ref_index)))[:, 0].reshape(len(time), -1)
    return windows, full_reference[: len(time)]


class CaseRecord:
    """What the steps of one case record, for the plan, the fallback and ``finish``: states (K, 12)
    as seen; applied[k] (4,) the input of step k (None: not taken); variables[k] (n,) and
    multipliers[k] (m,) or None: the QP's answer at a QP step with a usable solution (None
    otherwise); last_usable: the last step with a usable plan (None before the first); soft: the
    soft-constrained QP, once a fallback built it; log, action: the simulator's; qp, maps: the
    case's (for a shortcut step's plan: the unconstrained minimiser)."""

    __slots__ = (
        "action",
        "applied",
        "last_usable",
        "log",
        "maps",
        "multipliers",
        "qp",
        "soft",
        "states",
        "variables",
        "warm",
    )

    def __init__(self, samples: int, log: StepLog, qp: CondensedQP, maps: StepMaps) -> None:
        self.states = np.zeros((samples, N_STATES))
        self.applied: list[np.ndarray | None] = [None] * samples
        self.variables: list[np.ndarray | None] = [None] * samples
        self.multipliers: list[np.ndarray | None] = [None] * samples
        self.last_usable: int | None = None
        self.soft = None
        self.log = log
        self.action = ControlAction(np.zeros(N_INPUTS))
        self.qp, self.maps = qp, maps
        self.warm = _PlanWarmStart(self)

    def plan_variables(self, k: int) -> np.ndarray:
        """z (n,) of the plan of usable step k: the QP's, or a shortcut step's unconstrained minimiser."""
        variables = self.variables[k]
        if variables is None:
            return self.qp.unc_x @ self.states[k] + self.maps.minimiser_offsets[k]
        return variables

    def plan(self) -> Plan | None:
        """The last usable plan (a shortcut step's: the unconstrained minimiser), None before one."""
        k = self.last_usable
        if k is None:
            return None
        return Plan(k, self.states[k], self.plan_variables(k), self.multipliers[k])

    def warm_start(self, k: int) -> WarmStart | None:
        """The last usable plan shifted to step k, as the backend's warm start (``Plan.warm_start``'s
        vectors, computed when the backend reads them; one object reused), None before a plan."""
        last = self.last_usable
        if last is None:
            return None
        warm = self.warm
        warm.step = last
        return warm.reset(self.variables[last], self.multipliers[last], k - last)


class _PlanWarmStart(WarmStart):
    """A case's warm start: the plan of step ``step`` of ``record`` (a shortcut step's z is computed
    only when a backend reads it)."""

    __slots__ = ("record", "step")

    def __init__(self, record: CaseRecord) -> None:
        super().__init__(record.qp.shift_primal, record.qp.shift_dual)
        self.record, self.step = record, 0

    def unshifted_variables(self) -> np.ndarray:
        return self.record.plan_variables(self.step)
