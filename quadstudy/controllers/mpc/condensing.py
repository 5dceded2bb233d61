"""The condensed MPC QP (eqs. 4.6-4.9, 4.19-4.20), built once per case, affine in (x_k, X_ref).

Decision variable z = (v_0, ..., v_{N-1}) (4N). With a pre-stabilising gain K (zero for the plain
condensing of the paper), the predicted inputs are u_i = -K x_{k+i|k} + v_i; K = 0 gives u_i = v_i.
Pre-stabilising with the LQR gain keeps the QP well conditioned for long horizons (a stable A - BK
makes the prediction matrices decay instead of grow); it is an exact change of variables.

    X = (x_{k+1}, ..., x_{k+N}) = Phi x_k + Gam z              (eq. 4.9, states)
    U = (u_0, ..., u_{N-1})     = Mu x_k + Nu z
    V(z) = (X - X_ref)' Qbar (X - X_ref) + U' Rbar U           (eq. 4.5, SPEC section 2)
         = 0.5 z' H z + g' z + c,   g = Gx x_k + Gr X_ref,   c = c(x_k, X_ref)
    constraints  lo0 - L x_k <= Cg z <= hi0 - L x_k,  and box -b <= z <= b when K = 0.

The unconstrained minimiser z* = Zx x_k + Zr X_ref has the cost V(z*) = ||Sx x_k + Sr X_ref||^2 (the
weighted residuals of its own plan, reduced to a square factor by a QR), and any z costs
V(z) = V(z*) + 0.5 (z - z*)' H (z - z*): no cancellation of large terms, V >= 0 by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadstudy.backends.base import QPStructure
from quadstudy.controllers.mpc.problem import MPCProblem
from quadstudy.vehicle.model import ANGLE_INDEX


@dataclass(frozen=True)
class CondensedQP:
    """Matrices of one case's QP. n = 4N, N = horizon; m general rows; r = reference entries/stage.

    hessian (n, n); grad_x (n, 12); grad_ref (n, N r); phi (12N, 12); gam (12N, n); mu (4N, 12);
    nu (4N, n); constraints (m, n); bound_x (m, 12); lower0/upper0 (m,); box_bound (n,) or None;
    stage_weight Q_s (12, 12), terminal_weight P (12, 12), input_weight R (4, 4);
    unc_x (n, 12), unc_ref (n, N r): the unconstrained minimiser z = unc_x x + unc_ref X_ref;
    ref_index: the x_ref entries that may be non-zero (X_ref holds only these, per stage);
    value_x (p, 12), value_ref (p, N r): V(z*) = ||value_x x + value_ref X_ref||^2;
    shift_primal, shift_dual: the receding-horizon shift of a plan (n,) and of its row multipliers (m,).
    """

    horizon: int
    hessian: np.ndarray
    grad_x: np.ndarray
    grad_ref: np.ndarray
    phi: np.ndarray
    gam: np.ndarray
    mu: np.ndarray
    nu: np.ndarray
    constraints: np.ndarray
    bound_x: np.ndarray
    lower0: np.ndarray
    upper0: np.ndarray
    box_bound: np.ndarray | None
    stage_weight: np.ndarray
    terminal_weight: np.ndarray
    input_weight: np.ndarray
    unc_x: np.ndarray
    unc_ref: np.ndarray
    ref_index: np.ndarray
    value_x: np.ndarray
    value_ref: np.ndarray
    shift_primal: StageShift
    shift_dual: StageShift

    @property
    def structure(self) -> QPStructure:
        return QPStructure(self.hessian, self.constraints, self.box_bound is not None)

    @property
    def row_bound(self) -> np.ndarray:
        """(m,) the symmetric bound b of each general row: -b <= Cg z + L x <= b."""
        return self.upper0


def prediction_matrices(a, b, gain, horizon):
    """(Phi, Gam, Mu, Nu) of the module docstring for x_{i+1} = (A - BK) x_i + B v_i, u_i = -K x_i + v_i."""
    n_x, n_u = b.shape
    a_cl = a - b @ gain
    powers = [np.eye(n_x)]
    for _ in range(horizon):
        powers.append(a_cl @ powers[-1])
    phi = np.vstack(powers[1:])
    gam = np.zeros((n_x * horizon, n_u * horizon))
    # Invariant: block (i, j) of Gam maps v_j to x_{k+i+1}: (A - BK)^(i-j) B for j <= i.
    for i in range(horizon):
        for j in range(i + 1):
            gam[i * n_x : (i + 1) * n_x, j * n_u : (j + 1) * n_u] = powers[i - j] @ b
    # States at the start of each input interval: x_{k+i} for i = 0..N-1.
    x_start_phi = np.vstack(powers[:horizon])
    x_start_gam = np.vstack([np.zeros((n_x, n_u * horizon)), gam[: n_x * (horizon - 1)]])
    k_bar = np.kron(np.eye(horizon), gain)
    mu = -k_bar @ x_start_phi
    nu = np.eye(n_u * horizon) - k_bar @ x_start_gam
    return phi, gam, mu, nu


#: The condensed QPs of this process by problem (``MPCProblem.key``: model, weights, horizon,
#: bounds): a study's cases share a few, and each costs the prediction matrices, an inverse and a QR.
#: Their arrays are read-only. Cleared when it holds CACHE_SIZE (a sweep then rebuilds, never grows).
CONDENSED: dict[tuple, CondensedQP] = {}
CACHE_SIZE = 64


def condense_problem(problem: MPCProblem) -> CondensedQP:
    """The condensed QP of ``problem``, built once per process (``CONDENSED``)."""
    key = problem.key()
    qp = CONDENSED.get(key)  # read once: another thread (a threaded Dask worker) may clear the cache
    if qp is None:
        if len(CONDENSED) >= CACHE_SIZE:
            CONDENSED.clear()
        qp = condense(
            problem.a,
            problem.b,
            problem.stage,
            problem.terminal,
            problem.input_weight,
            problem.horizon,
            problem.condensing_gain,
            problem.input_bound,
            problem.angle_bounds,
            ANGLE_INDEX,
            problem.ref_index,
        )
        for value in (*vars(qp).values(), *vars(qp.shift_primal).values(), *vars(qp.shift_dual).values()):
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        CONDENSED[key] = qp
    return qp


def condense(
    a,
    b,
    stage_weight,
    terminal_weight,
    input_weight,
    horizon,
    gain,
    input_bound,
    angle_bound,
    angle_index,
    ref_index,
) -> CondensedQP:
    """Build the QP. input_bound: |u_i| bound (N) or None. angle_bound: (3,) |angle| bounds or None.

    a, b: discrete model (12, 12), (12, 4). gain: (4, 12) pre-stabilising K (zeros: plain condensing).
    """
    n_x, n_u = b.shape
    phi, gam, mu, nu = prediction_matrices(a, b, gain, horizon)
    q_bar = np.kron(np.diag([1.0] * (horizon - 1) + [0.0]), stage_weight)
    q_bar[-n_x:, -n_x:] = terminal_weight
    r_bar = np.kron(np.eye(horizon), input_weight)
    hessian = 2.0 * (gam.T @ q_bar @ gam + nu.T @ r_bar @ nu)  # eq. 4.7 (0.5 z'Hz convention)
    hessian = 0.5 * (hessian + hessian.T)
    grad_x = 2.0 * (gam.T @ q_bar @ phi + nu.T @ r_bar @ mu)  # eq. 4.8, state part
    ref_columns = (np.arange(horizon)[:, None] * n_x + ref_index[None, :]).ravel()
    grad_ref = -2.0 * (gam.T @ q_bar)[:, ref_columns]  # eq. 4.8, reference part
    rows, bound_x, bounds = [], [], []
    plain = not np.any(gain)
    if input_bound is not None and not plain:
        rows.append(nu), bound_x.append(mu), bounds.append(np.full(n_u * horizon, input_bound))
    if angle_bound is not None:
        select = (np.arange(horizon)[:, None] * n_x + angle_index[None, :]).ravel()
        rows.append(gam[select]), bound_x.append(phi[select]), bounds.append(np.tile(angle_bound, horizon))
    constraints = np.vstack(rows) if rows else np.zeros((0, n_u * horizon))
    bound_x = np.vstack(bound_x) if bound_x else np.zeros((0, n_x))
    upper0 = np.concatenate(bounds) if bounds else np.zeros(0)
    box = np.full(n_u * horizon, input_bound) if (input_bound is not None and plain) else None
    inverse = np.linalg.inv(hessian)
    unc_x, unc_ref = -inverse @ grad_x, -inverse @ grad_ref
    value_x, value_ref = _value_factor(phi, gam, mu, nu, q_bar, r_bar, unc_x, unc_ref, ref_columns)
    return CondensedQP(
        horizon=horizon,
        hessian=hessian,
        grad_x=grad_x,
        grad_ref=grad_ref,
        phi=phi,
        gam=gam,
        mu=mu,
        nu=nu,
        constraints=constraints,
        bound_x=bound_x,
        lower0=-upper0,
        upper0=upper0,
        box_bound=box,
        stage_weight=stage_weight,
        terminal_weight=terminal_weight,
        input_weight=input_weight,
        unc_x=unc_x,
        unc_ref=unc_ref,
        ref_index=ref_index,
        value_x=value_x,
        value_ref=value_ref,
        shift_primal=_shift(horizon, [n_u]),
        shift_dual=_shift(horizon, [len(block) // horizon for block in bounds]),
    )


@dataclass(frozen=True)
class StageShift:
    """A one-stage shift of stage-major blocks: entry j takes entry ``source[j]`` of the previous
    step's vector; the entries at ``new`` (the last stage of each block) are new, 0."""

    source: np.ndarray
    new: np.ndarray

    def __call__(self, values: np.ndarray) -> np.ndarray:
        """``values`` shifted (a new array)."""
        out = values.take(self.source)
        out[self.new] = 0.0
        return out


def _shift(horizon: int, per_stage: list[int]) -> StageShift:
    """The shift of consecutive stage-major blocks (``per_stage`` entries per stage in each): entry j
    takes j + per_stage of its block; the last stage of a block is new."""
    sources, new, start = [], [], 0
    for width in per_stage:
        size = horizon * width
        sources.append(np.minimum(start + np.arange(size) + width, start + size - 1))
        new.append(start + np.arange(size - width, size))
        start += size
    if not sources:
        return StageShift(np.zeros(0, dtype=int), np.zeros(0, dtype=int))
    return StageShift(np.concatenate(sources), np.concatenate(new))


def _square_root(weight: np.ndarray) -> np.ndarray:
    """F with F'F = weight (symmetric PSD), rows only for the positive eigenvalues."""
    values, vectors = np.linalg.eigh(0.5 * (weight + weight.T))
    keep = values > 1e-14 * max(values.max(initial=0.0), 1.0)
    return np.sqrt(values[keep])[:, None] * vectors[:, keep].T


def _block_square_root(weight: np.ndarray, block: int) -> np.ndarray:
    """``_square_root`` of a block-diagonal weight, block by block (equal blocks factorised once)."""
    roots, factors = [], {}
    for i in range(0, weight.shape[0], block):
        piece = weight[i : i + block, i : i + block]
        key = piece.tobytes()
        if key not in factors:
            factors[key] = _square_root(piece)
        roots.append(factors[key])
    out = np.zeros((sum(len(root) for root in roots), weight.shape[1]))
    row = 0
    for i, root in enumerate(roots):
        out[row : row + len(root), i * block : (i + 1) * block] = root
        row += len(root)
    return out


def _value_factor(phi, gam, mu, nu, q_bar, r_bar, unc_x, unc_ref, ref_columns):
    """(Sx, Sr): V(z*) = ||Sx x + Sr X_ref||^2, from the weighted residuals of the unconstrained plan
    (state errors X - X_ref and inputs U, both affine in w = (x, X_ref)), reduced by a QR."""
    n_x = phi.shape[1]
    horizon = gam.shape[0] // n_x
    select = np.zeros((gam.shape[0], len(ref_columns)))
    select[ref_columns, np.arange(len(ref_columns))] = 1.0  # X_ref (full states) = select @ X_ref
    errors = np.hstack([phi + gam @ unc_x, gam @ unc_ref - select])
    inputs = np.hstack([mu + nu @ unc_x, nu @ unc_ref])
    n_u = mu.shape[0] // horizon
    residuals = np.vstack([_block_square_root(q_bar, n_x) @ errors, _block_square_root(r_bar, n_u) @ inputs])
    factor = np.linalg.qr(residuals, mode="r")
    return np.ascontiguousarray(factor[:, :n_x]), np.ascontiguousarray(factor[:, n_x:])
