"""The MPC problem of one spec on one linear model, as data: the discrete model, the weights (eqs.
4.1, 4.3-4.4), the horizon and the bounds (SPEC section 2). ``condensing.py`` turns it into a QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from quadstudy.controllers.specs import MPCSpec
from quadstudy.vehicle.model import (
    ANGLE_INDEX,
    N_INPUTS,
    N_STATES,
    OUTPUT_INDEX,
    VELOCITY_INDEX,
    LinearModel,
)


def resolved_input_bound(spec: MPCSpec) -> float | None:
    """The MPC's |u_i| bound (N) or None, as the case resolved it (``study.resolution``): a spec
    still saying ``hover`` was not built from a CaseSpec."""
    if spec.input_bound == "hover":
        raise ValueError(
            "input_bound 'hover' is resolved by the case (study.resolution): build the MPC from a CaseSpec"
        )
    return spec.input_bound


@dataclass(frozen=True)
class MPCProblem:
    """a (12, 12), b (12, 4): the discrete model; stage Q_s, terminal P (12, 12), input_weight R
    (4, 4); lqr_gain K (4, 12) (the DARE's, eq. 4.4); prestabilizing: condense in u_i = -K x_i + v_i
    (else u_i = v_i); input_bound: |u_i| bound (N, resolved by the case) or None; angle_bounds (3,)
    |phi, theta, psi|
    bounds (rad) or None; ref_index: the state entries the reference preview holds per stage."""

    a: np.ndarray
    b: np.ndarray
    stage: np.ndarray
    terminal: np.ndarray
    input_weight: np.ndarray
    lqr_gain: np.ndarray
    horizon: int
    prestabilizing: bool
    input_bound: float | None
    angle_bounds: np.ndarray | None
    ref_index: np.ndarray

    @classmethod
    def of(cls, spec: MPCSpec, model: LinearModel) -> MPCProblem:
        stage, terminal, r, gain = weights(spec, model)
        return cls(
            a=model.ad,
            b=model.bd,
            stage=stage,
            terminal=terminal,
            input_weight=r,
            lqr_gain=gain,
            horizon=spec.horizon,
            prestabilizing=spec.condensing != "plain",
            input_bound=resolved_input_bound(spec),
            angle_bounds=None if spec.angle_bounds is None else np.asarray(spec.angle_bounds),
            ref_index=np.concatenate([OUTPUT_INDEX, VELOCITY_INDEX])
            if spec.velocity_reference
            else OUTPUT_INDEX,
        )

    def key(self) -> tuple:
        """What the condensed QP depends on, as hashable data (the arrays' bytes; their shapes are
        fixed by the model's sizes and the horizon)."""
        arrays = (
            self.a,
            self.b,
            self.stage,
            self.terminal,
            self.input_weight,
            self.condensing_gain,
            self.ref_index,
        )
        angles = None if self.angle_bounds is None else self.angle_bounds.tobytes()
        return (self.horizon, self.input_bound, angles, *(array.tobytes() for array in arrays))

    @property
    def condensing_gain(self) -> np.ndarray:
        """(4, 12) the K of the condensing's u_i = -K x_i + v_i: the LQR gain, or zeros (plain)."""
        return self.lqr_gain if self.prestabilizing else np.zeros_like(self.lqr_gain)

    def sparse(self):
        """This problem's QP in the sparse form (states and inputs as variables, the dynamics as
        equalities): ``backends.proxsuite_sparse.sparse_mpc`` of its data."""
        from quadstudy.backends.proxsuite_sparse import sparse_mpc

        return sparse_mpc(
            self.a,
            self.b,
            self.stage,
            self.terminal,
            self.input_weight,
            self.horizon,
            self.input_bound,
            self.angle_bounds,
            ANGLE_INDEX,
        )


#: ``weights`` of this process by (the spec's cost fields, the model's id) -> (the model, the weights):
#: a sweep's cases share a few models (``LinearModel.at_hover`` is cached) and weightings, and the
#: weights cost ~0.1 ms a case. Read-only arrays; cleared beyond WEIGHTS_CACHE_SIZE entries (the
#: trajectory MPC asks with a new model each step).
WEIGHTS: dict[tuple, tuple[LinearModel, tuple[np.ndarray, ...]]] = {}
WEIGHTS_CACHE_SIZE = 64


def weights(spec: MPCSpec, model: LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Q_s, P, R, K): stage and terminal weights (eqs. 4.1, 4.3-4.4), input weight, LQR gain, the
    same arrays for the same spec fields and model (``WEIGHTS``)."""
    key = (spec.cost, spec.q, spec.r, spec.terminal, id(model))
    entry = WEIGHTS.get(key)  # read once: another thread (a threaded Dask worker) may clear the cache
    if entry is not None and entry[0] is model:  # (a new model at a freed one's id is another key)
        return entry[1]
    computed = _weights(spec, model)
    for array in computed:
        array.setflags(write=False)
    if len(WEIGHTS) >= WEIGHTS_CACHE_SIZE:
        WEIGHTS.clear()
    WEIGHTS[key] = model, computed
    return computed


def _weights(spec: MPCSpec, model: LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if spec.cost == "output":
        stage = model.c.T @ (spec.q * np.eye(len(OUTPUT_INDEX))) @ model.c
    else:
        stage = spec.q * np.eye(N_STATES)
    r = spec.r * np.eye(N_INPUTS)
    riccati, gain = _riccati(model.ad, model.bd, stage, r)
    terminal = {"dare": riccati, "stage": stage, "none": np.zeros_like(stage)}[spec.terminal]
    return stage, terminal, r, gain


_RICCATI: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}


def _riccati(a: np.ndarray, b: np.ndarray, stage: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, K): the DARE's solution (eq. 4.4) and its LQR gain, cached per data (a study's cases share
    a few models, and one DARE costs milliseconds)."""
    key = b"".join(m.tobytes() + repr(m.shape).encode() for m in (a, b, stage, r))
    if key not in _RICCATI:
        if len(_RICCATI) >= 64:
            _RICCATI.clear()
        riccati = solve_discrete_are(a, b, stage, r)
        gain = np.linalg.solve(r + b.T @ riccati @ b, b.T @ riccati @ a)
        riccati.setflags(write=False)
        gain.setflags(write=False)
        _RICCATI[key] = riccati, gain
    return _RICCATI[key]
