"""The result of one simulated case: sampled arrays, one row per sample k = 0..K-1.

A trajectory is pure data. The simulator fills it, the MCAP logger writes it, the metrics read it.
A case that diverged or failed holds only the samples it reached (``status`` says why).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "xdot", "ydot", "zdot", "p", "q", "r")
OUTPUT_NAMES = ("x", "y", "z", "psi")
INPUT_NAMES = ("F1", "F2", "F3", "F4")
FORCE_NAMES = ("fx", "fy", "fz")

#: Case statuses. ``ok``: every sample simulated; ``diverged``: the state became non-finite or left
#: the divergence limit (the trajectory stops at the last good sample); ``lost``: the position error
#: left the case's tracking limit (stops alike); ``failed``: the case raised.
CASE_STATUSES = ("ok", "diverged", "lost", "failed")
#: The statuses of a run that stopped early, its trajectory ending at the last good sample.
STOPPED_STATUSES = ("diverged", "lost")


@dataclass
class Trajectory:
    """Sampled closed-loop data of one case.

    Shapes use K = number of samples actually simulated (101 for the paper's 20 s at 0.2 s).

    time: (K,) s, the sample times t_k = k Ts.
    state: (K, 12) true plant state x_k, order ``STATE_NAMES`` (m, rad, m/s, rad/s).
    reference: (K, 4) output reference (x, y, z, psi) at t_k (m, rad).
    input: (K, 4) rotor thrust deviations from hover u_k, F1..F4 (N), held over [t_k, t_k+1).
    disturbance: (K, 3) world-frame external force (N) acting over [t_k, t_k+1).
    measurement: (K, 12) the state the controller saw (with noise), or None when noise-free.
    solver_status: (K,) status string per step (``controllers.statuses.STEP_STATUSES``).
    solver_iterations: (K,) int, QP iterations (0 when no QP was solved).
    solve_time_us: (K,) wall time of the controller's step (update + solve), microseconds.
    cost: (K,) V*(k), the optimal MPC cost (SPEC section 2); NaN when the controller has none.
    qp_solved: (K,) bool, True when the QP solver ran (False: unconstrained minimiser taken).
    active_constraints: (K,) int, number of inequality rows active at the solution (0 for PID).
    stage_cost: (K,) the stage cost step k pays, e_{k+1}' Q_s e_{k+1} + u_k' R u_k, for the Lyapunov
        check V*(k+1) - V*(k) + stage_cost(k) <= tol (V* has no i = 0 state term, SPEC section 2,
        so the decrease it must show is the next state's error); NaN at the last sample or if none.
    status: case status, one of ``CASE_STATUSES``.
    message: human-readable reason when status is not "ok".
    solver_settings: the effective settings of the QP backend (``Backend.effective_settings`` plus
        its name; {} when no QP solver was used), logged in the case metadata.
    """

    time: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    input: np.ndarray
    disturbance: np.ndarray
    solver_status: list[str]
    solver_iterations: np.ndarray
    solve_time_us: np.ndarray
    cost: np.ndarray
    qp_solved: np.ndarray
    active_constraints: np.ndarray
    stage_cost: np.ndarray
    measurement: np.ndarray | None = None
    status: str = "ok"
    message: str = ""
    solver_settings: dict = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return len(self.time)

    @property
    def outputs(self) -> np.ndarray:
        """(K, 4) measured outputs y = C x (x, y, z, psi), eq. 2.18."""
        return self.state[:, [0, 1, 2, 5]]
