"""The soft-constrained QP of the MPC's ``fallback: soft``: when the QP has no usable solution
(infeasible, iteration limit, solver error), the same QP with the angle constraints relaxed by
penalised slacks, which is always feasible, gives the input of the step (status ``soft``).

With the condensed QP of ``condensing.py`` (variables z, angle rows ``l_a <= C_a z <= u_a``, input
rows or box), the soft QP has variables (z, s), s >= 0 one slack per angle row:

    minimise   0.5 z' H z + g' z  +  rho_1 sum(s)  +  0.5 rho_2 s' s
    subject to input rows (or the input box) as in the QP            (hard: always satisfiable)
               l_a <= C_a z + s,   C_a z - s <= u_a                  (the angles, relaxed by s)
               0 <= s <= S

The linear weight rho_1 makes the penalty exact: where the QP is feasible (and its angle
multipliers are below rho_1) the soft QP has the same solution with s = 0; the quadratic weight
keeps the Hessian positive definite. Both scale with the largest diagonal entry of H (the cost's own
units). Every bound is finite (backends and the active-set polish need finite numbers): S is far
beyond any angle the linear model means, and the rows' other sides (``u_a + 2S``, ``l_a - 2S``)
follow from the rest, so they never bind. Built once per case, on the first fallback, with the
case's backend and solver settings; each use only changes vectors, as the QP does. What to do
with its answer is the controller's (``fallback.py``).
"""

from __future__ import annotations

import numpy as np

from quadstudy.backends import make_backend
from quadstudy.backends.base import USABLE, QPStructure
from quadstudy.vehicle.model import N_INPUTS

#: rho_1 and rho_2 relative to max(diag H), and the slack bound S (rad).
LINEAR_WEIGHT, QUADRATIC_WEIGHT, SLACK_LIMIT = 1e4, 1.0, 1e3


class SoftQP:
    """The soft QP of one case's condensed QP ``qp`` (angle rows: the last ``angle_rows`` rows)."""

    @classmethod
    def of(cls, qp, angle_bounds, backend: str, settings: dict) -> SoftQP | None:
        """The soft QP of ``qp`` solved by ``backend``, or None when the QP has no angle rows to relax
        (``angle_bounds`` None)."""
        return None if angle_bounds is None else cls(qp, 3 * qp.horizon, backend, settings)

    def __init__(self, qp, angle_rows: int, backend: str, settings: dict) -> None:
        n, m = qp.hessian.shape[0], qp.constraints.shape[0]
        self.qp, self.n, self.angle_rows, self.input_rows = qp, n, angle_rows, m - angle_rows
        scale = max(1.0, float(np.max(np.diag(qp.hessian))))
        hessian = np.zeros((n + angle_rows, n + angle_rows))
        hessian[:n, :n] = qp.hessian
        hessian[n:, n:] = QUADRATIC_WEIGHT * scale * np.eye(angle_rows)
        self._linear = np.full(angle_rows, LINEAR_WEIGHT * scale)
        c_in, c_angle, eye = (
            qp.constraints[: self.input_rows],
            qp.constraints[self.input_rows :],
            np.eye(angle_rows),
        )
        box = [np.hstack([np.eye(n), np.zeros((n, angle_rows))])] if qp.box_bound is not None else []
        rows = np.vstack(
            [
                *box,
                np.hstack([c_in, np.zeros((self.input_rows, angle_rows))]),
                np.hstack([c_angle, eye]),
                np.hstack([c_angle, -eye]),
                np.hstack([np.zeros((angle_rows, n)), eye]),
            ]
        )
        self.backend = make_backend(backend, QPStructure(hessian, rows, False), settings)
        self._box = [] if qp.box_bound is None else [qp.box_bound]

    def solve(self, g: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray | None, int]:
        """(z, iterations) for the QP's vectors of this step (``g``, and the row bounds ``lower``,
        ``upper`` of the QP's rows); z is None when the soft QP has no usable solution either."""
        k_in, limit = self.input_rows, np.full(self.angle_rows, SLACK_LIMIT)
        l_angle, u_angle = lower[k_in:], upper[k_in:]
        low = np.concatenate(
            [*(-b for b in self._box), lower[:k_in], l_angle, l_angle - 2 * limit, np.zeros(self.angle_rows)]
        )
        high = np.concatenate([*self._box, upper[:k_in], u_angle + 2 * limit, u_angle, limit])
        result = self.backend.solve(np.concatenate([g, self._linear]), low, high, None, None)
        return (result.z[: self.n].copy() if result.status in USABLE else None), result.iterations

    def first_input(self, z: np.ndarray, x: np.ndarray) -> np.ndarray:
        """u_0 of the plan z from state x (U = Mu x + Nu z)."""
        return self.qp.nu[:N_INPUTS] @ z + self.qp.mu[:N_INPUTS] @ x

    def input_for(self, vectors: tuple[np.ndarray, np.ndarray, np.ndarray], x: np.ndarray):
        """(u_0 (4,) or None, iterations): the soft QP's first input at state x for the QP's vectors
        (g, l, u) of the step; None when it has no usable solution either."""
        z, iterations = self.solve(*vectors)
        return (None if z is None else self.first_input(z, x)), iterations
