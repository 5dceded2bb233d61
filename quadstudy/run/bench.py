"""``quadstudy bench``: closed-loop cost of one MPC step per backend and horizon, beside the floor.

For every (backend, N) it simulates the 3-D path case (SPEC section 4; Table 1's m = 20 kg unless
told otherwise) through the same ``simulate`` as a study, so the timed call is exactly a study's
``controller.step`` (update the QP vectors from the state and the preview, solve or take the
unconstrained minimiser, u_0; V* is logged after the run). In the same process:

- the floor: u = -K x + feedforward, the unconstrained MPC's own gain and feedforward, the same
  data and the same BLAS calls the MPC step starts with, as a controller of its own
  (``FloorController``) run through the same ``simulate`` of the same case, so it is timed as the
  step is: the same call path, the same plant work between two calls (timed in a tight loop
  instead, with its data hot in the caches, it costs about 0.75x as much);
- the raw solver on the run's own QPs (``replay.py``: daqp and proxsuite), for ``qp_overhead``;
- a tight reference solve for ``max_dev``, at the MPC run's logged states: the same MPC problem
  in its sparse form (states as variables, no condensing, no change of variables), solved cold by
  Clarabel (interior point, 1e-12; 1e-11 left ~1e-6 relative errors on the m = 2 path),
  independent of the condensing, the shortcut and every backend's method.

A name ending ``-trajectory`` (``proxsuite-trajectory``, ``daqp-trajectory``) times the
trajectory-linearised MPC (``controllers/mpc/ltv.py``) where it is meant to fly: the same path on
the nonlinear plant (no tracking limit), with the weighting of ``studies/nonlinear.yaml`` that flies it
(``TRAJECTORY_CONTROLLER``: Table 1's state weight, the path's velocities as references). Its floor is
the hover MPC's of the same case; ``max_dev`` is None (the Clarabel reference solves the hover QP).

Row keys (``ROW_KEYS``; all times in microseconds, per step):
    backend, N: what ran (``cvxpy:OSQP`` picks cvxpy's solver);
    median_us, p90_us, p99_us, max_us: percentiles of the step time over every step but the first
        QP solve (the cold one, reported apart as ``first_solve_us``; without a QP: all steps);
    qp_share: share of steps that called the QP backend (the rest took the unconstrained
        minimiser, which satisfied every constraint);
    qp_median_us, qp_p99_us: the same over the QP steps alone (the first, cold, apart; None
        without one): what a step costs when the constraints bite, undiluted by the shortcut;
    raw_qp_median_us: the median raw solve (update + solve, cold) of the same QPs by the bare solver
        (``replay.py``; the first apart, as for qp_median_us); None for cvxpy, the sparse
        formulation, the trajectory MPC, or without QP steps; qp_overhead = qp_median_us / raw_qp_median_us;
    warm_share: share of steps where the backend answered with 0 solver iterations (the shifted
        plan's active set verified as optimal, see proxsuite's ``guess_active_set``);
    max_dev: max over steps and rotors of |u_0 - u_0(reference)|, over the max of |u_0(reference)|
        (NaN if the reference found no solution at some step, ``reference_solver``);
    floor_median_us: median of the floor's step; ratio = median_us / floor_median_us;
    numpy_floor_median_us: the same floor written the plain numpy way, ``F[k] + G @ x`` (numpy's
        dispatch makes it about twice the BLAS floor), for comparison with figures measured so;
    first_solve_us, setup_ms (controller.start: condensing and backend set-up), steps, mass, status;
    repeats: how many runs the row sums up (``--repeat``): each time figure is then the median of
        that figure over the runs (the percentiles of each run, then their median), so one run that
        the machine disturbed does not make the row, and each ratio (``ratio``, ``qp_overhead``) the
        median of the runs' own ratios, each taken of two figures timed side by side in one run (on
        a machine whose speed drifts between runs, a ratio of medians of different runs moves with
        the drift); the rest are the first run's (identical for every backend but proxsuite, whose
        vectorised build is not bit-reproducible).
The garbage collector is off while a run is timed (as ``timeit`` does), so a collection does not
land in one step's figure, and BLAS runs on one thread, as in a study (``executors.single_threaded_blas``).
"""

from __future__ import annotations

import gc
import time

import numpy as np
from scipy.linalg.blas import daxpy, dgemv

from quadstudy.controllers.base import ControlAction, Controller, StepLog
from quadstudy.controllers.mpc.controller import MPCController
from quadstudy.run.executors import single_threaded_blas
from quadstudy.run.replay import raw_solve_times
from quadstudy.run.simulate import case_models, simulate
from quadstudy.study.case import CaseSpec

ROW_KEYS = (
    "backend",
    "N",
    "median_us",
    "p90_us",
    "p99_us",
    "max_us",
    "qp_share",
    "max_dev",
    "floor_median_us",
    "ratio",
    "qp_median_us",
    "qp_p99_us",
    "raw_qp_median_us",
    "qp_overhead",
    "warm_share",
    "numpy_floor_median_us",
    "first_solve_us",
    "setup_ms",
    "steps",
    "mass",
    "status",
    "repeats",
)
#: The ratios of a run's own figures (``_derived``), of which ``--repeat`` takes the median too.
RATIO_KEYS = ("ratio", "qp_overhead")
#: The times ``--repeat`` takes the median of.
TIME_KEYS = (
    "median_us",
    "p90_us",
    "p99_us",
    "max_us",
    "floor_median_us",
    "qp_median_us",
    "qp_p99_us",
    "raw_qp_median_us",
    "numpy_floor_median_us",
    "first_solve_us",
    "setup_ms",
)
REFERENCE_SETTINGS = {
    "tol_gap_abs": 1e-12,
    "tol_gap_rel": 1e-12,
    "tol_feas": 1e-12,
    "tol_ktratio": 1e-9,
    "verbose": False,
}
#: What the reference solve changes when Clarabel does not solve a QP with ``REFERENCE_SETTINGS``.
REFERENCE_RETRY = {"equilibrate_enable": False}


#: Bench names that select an MPC formulation besides the backend: ``proxsuite-sparse``; or the
#: trajectory-linearised MPC: ``proxsuite-trajectory`` (module docstring).
SPARSE_SUFFIX, TRAJECTORY_SUFFIX = "-sparse", "-trajectory"
#: The trajectory rows' controller settings besides horizon and backend, and their plant.
TRAJECTORY_CONTROLLER = {"linearization": "trajectory", "cost": "state", "velocity_reference": True}
TRAJECTORY_PLANT = {"plant": "nonlinear", "tracking_limit": "never"}


def split_bench_name(backend: str) -> tuple[str, str, str]:
    """(backend, solver or '', formulation or 'trajectory') of a bench name: ``cvxpy:OSQP``,
    ``proxsuite-sparse``, ``daqp-trajectory``."""
    name, _, solver = backend.partition(":")
    for suffix, kind in ((SPARSE_SUFFIX, "sparse"), (TRAJECTORY_SUFFIX, "trajectory")):
        if name.endswith(suffix):
            return name[: -len(suffix)], solver, kind
    return name, solver, "condensed"


def bench_case(backend: str, horizon: int, steps: int, mass: float) -> CaseSpec:
    """The 3-D path case with ``steps`` controller steps. backend: a name, ``cvxpy:SOLVER``, or
    ``proxsuite-sparse`` (the MPC's sparse formulation)."""
    name, solver, formulation = split_bench_name(backend)
    controller, plant = {"kind": "mpc", "horizon": horizon, "backend": name}, {}
    if formulation == "trajectory":
        controller, plant = {**controller, **TRAJECTORY_CONTROLLER}, TRAJECTORY_PLANT
    else:
        controller["formulation"] = formulation
    if solver:
        controller["solver_settings"] = {"solver": solver}
    return CaseSpec.model_validate(
        {
            "id": f"bench-{backend}-N{horizon}",
            "study": "bench",
            "parameters": {"mass": mass},
            "reference": {"kind": "path3d"},
            "controller": controller,
            "duration": 0.2 * (steps - 1),
            **plant,
        }
    )


class FloorController(Controller):
    """The floor as a controller: u_k = G x_k + f_k with the unconstrained MPC's gain G (4, 12) and
    feedforward f_k = F X_ref(k) precomputed over the case (``MPCController.unconstrained_gain``),
    in one closure like the MPC's step. ``numpy``: written ``F[k] + G @ x`` instead of BLAS calls."""

    def __init__(self, mpc: MPCController, numpy: bool = False) -> None:
        self.mpc, self.numpy = mpc, numpy

    def start(self, model, reference, time, log, x0) -> None:
        self.mpc.start(model, reference, time, log, x0)  # for its gain and feedforward
        gain, feedforward = self.mpc.unconstrained_gain()
        gain, action = np.asfortranarray(gain), ControlAction(np.zeros(4))

        def blas_step(k: int, x: np.ndarray) -> ControlAction:
            u = dgemv(1.0, gain, x)
            daxpy(feedforward[k], u)
            action.u = u
            return action

        def numpy_step(k: int, x: np.ndarray) -> ControlAction:
            action.u = feedforward[k] + gain @ x
            return action

        self.step = numpy_step if self.numpy else blas_step

    def step(self, k: int, x: np.ndarray) -> ControlAction:  # replaced by ``start``
        raise RuntimeError("FloorController.step before start")


def run_one(backend: str, horizon: int, steps: int = 100, mass: float = 20.0) -> dict:
    """One (backend, N) row of the benchmark (see the module docstring for the keys)."""
    case = bench_case(backend, horizon, steps, mass)
    hover = case.controller.linearization == "hover"
    floor_spec = case.controller if hover else case.controller.model_copy(update={"linearization": "hover"})
    setup_ms = _setup_ms(case)
    controller = case.controller.build()
    enabled = gc.isenabled()
    gc.disable()
    try:
        with single_threaded_blas():  # as a study runs its cases
            trajectory = simulate(case, controller)
            raw_us = _raw_qp_times(case, controller, trajectory)
            floor_us = simulate(case, FloorController(floor_spec.build())).solve_time_us
            numpy_floor_us = simulate(case, FloorController(floor_spec.build(), numpy=True)).solve_time_us
    finally:
        if enabled:
            gc.enable()
    times, solved = trajectory.solve_time_us, trajectory.qp_solved
    first = int(np.argmax(solved)) if solved.any() else None
    rest = np.delete(times, first) if first is not None else times
    qp_rest = np.delete(times[solved], 0) if first is not None else np.zeros(0)
    max_dev = None
    if hover:
        reference = reference_inputs(case, trajectory.state)
        max_dev = float(
            np.abs(trajectory.input - reference).max() / max(float(np.abs(reference).max()), 1e-300)
        )
    row = {
        "backend": backend,
        "N": horizon,
        "median_us": float(np.median(rest)),
        "p90_us": float(np.percentile(rest, 90)),
        "p99_us": float(np.percentile(rest, 99)),
        "max_us": float(rest.max()),
        "qp_share": float(solved.mean()),
        "qp_median_us": float(np.median(qp_rest)) if len(qp_rest) else None,
        "qp_p99_us": float(np.percentile(qp_rest, 99)) if len(qp_rest) else None,
        "raw_qp_median_us": float(np.median(raw_us[1:])) if raw_us is not None and len(raw_us) > 1 else None,
        "warm_share": float(np.mean(solved & (trajectory.solver_iterations == 0))),
        "max_dev": max_dev,
        "floor_median_us": float(np.median(floor_us)),
        "numpy_floor_median_us": float(np.median(numpy_floor_us)),
        "first_solve_us": float(times[first]) if first is not None else None,
        "setup_ms": setup_ms,
        "steps": trajectory.samples,
        "mass": mass,
        "status": trajectory.status,
        "repeats": 1,
    }
    _derived(row)
    return {key: row[key] for key in ROW_KEYS}


def _derived(row: dict) -> None:
    """The ratios of a row, from its (median) times."""
    row["ratio"] = row["median_us"] / row["floor_median_us"]
    raw, qp = row["raw_qp_median_us"], row["qp_median_us"]
    row["qp_overhead"] = qp / raw if raw and qp is not None else None


def _raw_qp_times(case: CaseSpec, controller: MPCController, trajectory) -> np.ndarray | None:
    """(QP steps,) us of the raw solver on each QP the run solved (``replay.py``), None without a raw
    replay for the backend, the formulation or the linearisation (the trajectory MPC's QP changes
    every step)."""
    spec = case.controller
    if spec.linearization != "hover" or spec.formulation != "condensed" or controller.backend is None:
        return None
    seen = trajectory.state if trajectory.measurement is None else trajectory.measurement
    vectors = [controller.qp_vectors(k, seen[k]) for k in np.flatnonzero(trajectory.qp_solved)]
    return raw_solve_times(spec.backend, controller.qp, spec.solver_settings, vectors)


def _setup_ms(case: CaseSpec) -> float:
    """How long the case's controller takes to ``start`` (ms): condensing, backend set-up."""
    _, model = case_models(case)
    controller = case.controller.build()
    times = case.sample_time * np.arange(case.samples)
    started = time.perf_counter()
    controller.start(model, case.reference, times, StepLog.empty(case.samples), np.zeros(12))
    return (time.perf_counter() - started) * 1e3


def reference_inputs(case: CaseSpec, states: np.ndarray) -> np.ndarray:
    """(K, 4) u_0 at each state (``reference_solver``); a row of NaN where Clarabel found no solution."""
    solve = reference_solver(case)
    return np.array([solve(k, x) for k, x in enumerate(states)]).reshape(len(states), -1)


def reference_solver(case: CaseSpec):
    """(k, x) -> u_0 (4,) at state x of step k from the sparse form of SPEC section 2's QP (states and
    inputs as variables, the dynamics as equalities; no condensing), solved tightly by Clarabel, cold.
    Only a ``Solved`` answer counts: on a QP where Clarabel's equilibration stalls at these
    tolerances (``MaxIterations`` with inputs of 1e17, seen once on the m = 2 path at N = 10), it is
    solved again without it (``REFERENCE_RETRY``); NaN when that fails too."""
    import clarabel
    from scipy import sparse

    from quadstudy.controllers.mpc.problem import MPCProblem

    _, model = case_models(case)
    horizon = case.controller.horizon
    data = MPCProblem.of(case.controller, model).sparse()
    n_u, n_eq, n_in = data.n_u, data.dynamics.shape[0], data.rows.shape[0]
    cones = [clarabel.ZeroConeT(n_eq)] + ([clarabel.NonnegativeConeT(2 * n_in)] if n_in else [])
    matrix = sparse.vstack([data.dynamics, data.rows, -data.rows], format="csc")
    hessian, limits = sparse.triu(data.hessian, format="csc"), np.concatenate([data.bound, data.bound])
    attempts = []
    for variant in ({}, REFERENCE_RETRY):
        settings = clarabel.DefaultSettings()
        for key, value in {**REFERENCE_SETTINGS, **variant}.items():
            setattr(settings, key, value)
        attempts.append(settings)

    def solve(k: int, x: np.ndarray) -> np.ndarray:
        x_ref = case.reference.states(
            case.sample_time * np.arange(k + 1, k + 1 + horizon), case.controller.velocity_reference
        )
        gradient, rhs = data.gradient(x_ref), np.concatenate([data.equality_rhs(x), limits])
        for settings in attempts:
            solution = clarabel.DefaultSolver(hessian, gradient, matrix, rhs, cones, settings).solve()
            if solution.status == clarabel.SolverStatus.Solved:
                return np.asarray(solution.x)[:n_u]
        return np.full(n_u, np.nan)

    return solve


def run_repeated(backend: str, horizon: int, steps: int = 100, mass: float = 20.0, repeats: int = 1) -> dict:
    """``run_one`` ``repeats`` times, summed up as one row (see ``repeats`` in the module docstring)."""
    runs = [run_one(backend, horizon, steps, mass) for _ in range(repeats)]
    row = dict(runs[0], repeats=repeats)
    for key in (*TIME_KEYS, *RATIO_KEYS):
        values = [run[key] for run in runs if run[key] is not None]
        row[key] = float(np.median(values)) if values else None
    return row


def run_bench(
    backends: list[str],
    horizons: list[int],
    steps: int = 100,
    mass: float = 20.0,
    on_row=None,
    repeats: int = 1,
) -> list[dict]:
    """Every (backend, N) row, backends outermost."""
    rows = []
    for backend in backends:
        for horizon in horizons:
            row = run_repeated(backend, horizon, steps, mass, repeats)
            rows.append(row)
            if on_row is not None:
                on_row(row)
    return rows


def format_table(rows: list[dict]) -> str:
    """A markdown table of the rows (times in us, ratio = median / floor median, qp overhead = qp median /
    raw qp median)."""
    header = (
        "| backend | N | median us | p90 us | p99 us | max us | x floor | qp share | qp median us | qp p99 "
        "us "
        "| raw qp median us | qp overhead | first solve us | max_dev | floor us | numpy floor us |"
    )
    lines = [header, "|" + "---|" * (header.count("|") - 1)]

    def optional(value, spec: str = ".0f") -> str:
        return "-" if value is None else format(value, spec)

    def deviation(value) -> str:
        return "-" if value is None else f"{value:.1e}"

    for row in rows:
        lines.append(
            f"| {row['backend']} | {row['N']} | {row['median_us']:.1f} | {row['p90_us']:.1f} | "
            f"{row['p99_us']:.1f} "
            f"| {row['max_us']:.1f} | {row['ratio']:.1f} | {row['qp_share']:.2f} | "
            f"{optional(row['qp_median_us'])} "
            f"| {optional(row['qp_p99_us'])} | {optional(row['raw_qp_median_us'], '.1f')} "
            f"| {optional(row['qp_overhead'], '.2f')} | {optional(row['first_solve_us'])} | "
            f"{deviation(row['max_dev'])} "
            f"| {row['floor_median_us']:.2f} | {row['numpy_floor_median_us']:.2f} |"
        )
    return "\n".join(lines) + "\n"
