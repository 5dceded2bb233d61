"""A case's trajectory as a pandas DataFrame (the Python API's view of a case): one row per sample k,
indexed by time ``time_s`` (s), with the columns

- state ``x y z phi theta psi xdot ydot zdot p q r`` (m, rad, m/s, rad/s): the true plant state;
- reference ``x_ref y_ref z_ref psi_ref`` (m, rad);
- input ``F1 F2 F3 F4`` (N, rotor thrust deviations from hover, held over [t_k, t_k+1));
- solver ``solver_status solver_iterations solve_time_us cost qp_solved active_constraints stage_cost``
  (``cost`` is V*(k), NaN without one);
- disturbance ``fx fy fz`` (N, world frame);
- with measurement noise, ``x_meas ... r_meas`` (the state the controller saw).

``frame.attrs`` holds ``case_id``, ``status`` and ``message`` of the case.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from quadstudy.results.trajectory import FORCE_NAMES, INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES, Trajectory

if TYPE_CHECKING:
    import pandas as pd

SOLVER_COLUMNS = (
    "solver_status",
    "solver_iterations",
    "solve_time_us",
    "cost",
    "qp_solved",
    "active_constraints",
    "stage_cost",
)
TIME_INDEX = "time_s"


def trajectory_frame(trajectory: Trajectory, case_id: str = "") -> pd.DataFrame:
    """The DataFrame of ``trajectory`` (see the module docstring for its columns)."""
    import pandas as pd

    blocks = [
        pd.DataFrame(trajectory.state, columns=list(STATE_NAMES)),
        pd.DataFrame(trajectory.reference, columns=[f"{name}_ref" for name in OUTPUT_NAMES]),
        pd.DataFrame(trajectory.input, columns=list(INPUT_NAMES)),
        pd.DataFrame({name: getattr(trajectory, name) for name in SOLVER_COLUMNS}),
        pd.DataFrame(trajectory.disturbance, columns=list(FORCE_NAMES)),
    ]
    if trajectory.measurement is not None:
        blocks.append(pd.DataFrame(trajectory.measurement, columns=[f"{name}_meas" for name in STATE_NAMES]))
    frame = pd.concat(blocks, axis=1)
    frame.index = pd.Index(trajectory.time, name=TIME_INDEX)
    frame.attrs.update(case_id=case_id, status=trajectory.status, message=trajectory.message)
    return frame
