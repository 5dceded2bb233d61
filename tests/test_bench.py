"""The benchmark: its rows carry the issue's keys with sane values, and the CLI writes them as JSON.
Speed itself is shown by running ``quadstudy bench``, never asserted here."""

import json

import pytest
from typer.testing import CliRunner

from quadstudy.backends.base import QPStructure
from quadstudy.cli import app
from quadstudy.run.bench import ROW_KEYS, TIME_KEYS, format_table, run_one, run_repeated

ISSUE_KEYS = {
    "backend",
    "N",
    "median_us",
    "p90_us",
    "p99_us",
    "max_us",
    "qp_share",
    "max_dev",
    "floor_median_us",
}


@pytest.mark.parametrize(
    ("backend", "mass"), [("proxsuite", 20.0), ("proxsuite", 2.0), ("proxsuite-sparse", 2.0)]
)
def test_rows_have_the_issue_keys_and_an_exact_answer(backend, mass):
    row = run_one(backend, 5, steps=30, mass=mass)
    assert ISSUE_KEYS <= set(row) and set(row) == set(ROW_KEYS)
    assert row["status"] == "ok" and row["steps"] == 30
    assert 0.0 <= row["qp_share"] <= 1.0
    assert row["max_dev"] <= 1e-6  # against the sparse form solved by Clarabel
    assert 0 < row["median_us"] <= row["p90_us"] <= row["p99_us"] <= row["max_us"]
    assert row["floor_median_us"] > 0 and row["ratio"] == pytest.approx(
        row["median_us"] / row["floor_median_us"]
    )
    if mass == 2.0:  # the light quadcopter saturates its rotors: the QP runs, its cold solve apart
        assert row["qp_share"] > 0.2 and row["first_solve_us"] > 0
        assert 0 < row["qp_median_us"] <= row["qp_p99_us"] <= row["max_us"]
    if mass == 2.0 and backend == "proxsuite":  # the same QPs replayed into the bare solver
        assert row["raw_qp_median_us"] > 0
        assert row["qp_overhead"] == pytest.approx(row["qp_median_us"] / row["raw_qp_median_us"])
    if backend == "proxsuite-sparse":
        assert row["raw_qp_median_us"] is None and row["qp_overhead"] is None
    assert format_table([row]).count("\n") == 3


def test_cli_bench_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    result = CliRunner().invoke(
        app, ["bench", "--horizons", "3,4", "--backends", "proxsuite", "--steps", "10", "--json", str(out)]
    )
    assert result.exit_code == 0, result.output
    rows = json.loads(out.read_text())
    assert [(row["backend"], row["N"]) for row in rows] == [("proxsuite", 3), ("proxsuite", 4)]
    assert "| proxsuite | 3 |" in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--backends", "gurobi"], "unknown backend 'gurobi'"),
        (["--horizons", "five"], "--horizons"),
        (["--backends", "daqp-sparse"], "sparse formulation needs proxsuite"),
    ],
)
def test_cli_bench_rejects_bad_options(args, message):
    result = CliRunner().invoke(app, ["bench", *args])
    assert result.exit_code == 2 and message in result.output


def test_repeated_rows_are_medians_of_the_runs_and_of_their_ratios(monkeypatch):
    """Times: the median over the runs; ratios: the median of each run's own (2 / 1 here would be the
    ratio of the medians, which no run measured)."""
    from quadstudy.run import bench

    figures = [(3.0, 1.0, 1.2), (1.0, 1.0, 1.6), (2.0, 4.0, 1.4)]  # median, floor, qp_overhead
    runs = iter(
        [
            dict(
                run_one("proxsuite", 4, steps=10),
                median_us=value,
                p99_us=10 * value,
                floor_median_us=floor,
                ratio=value / floor,
                qp_overhead=overhead,
            )
            for value, floor, overhead in figures
        ]
    )
    monkeypatch.setattr(bench, "run_one", lambda *args: next(runs))
    row = run_repeated("proxsuite", 4, steps=10, repeats=3)
    assert row["repeats"] == 3 and row["median_us"] == 2.0 and row["p99_us"] == 20.0
    assert row["floor_median_us"] == 1.0 and row["ratio"] == 1.0 and row["qp_overhead"] == 1.4
    assert set(TIME_KEYS) < set(ROW_KEYS)


def test_trajectory_rows_time_the_trajectory_mpc_on_the_nonlinear_plant():
    from quadstudy.run.bench import bench_case

    case = bench_case("daqp-trajectory", 5, 10, 2.0)
    assert case.controller.linearization == "trajectory" and case.controller.backend == "daqp"
    assert case.plant == "nonlinear" and case.position_limit is None
    assert (
        bench_case("daqp", 5, 10, 2.0).controller.linearization == "hover"
    )  # no row asks for it unless named
    row = run_one("proxsuite-trajectory", 5, steps=10, mass=2.0)
    assert row["status"] == "ok" and row["steps"] == 10 and row["max_dev"] is None
    assert row["median_us"] > row["floor_median_us"] > 0
    assert "| proxsuite-trajectory | 5 |" in format_table([row]) and "| - |" in format_table([row])


@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_replay_rebuilds_the_qps_the_run_solved(backend, monkeypatch):
    """The raw replay's QPs, rebuilt from the logged states, are the run's to the bit; the raw solver
    solves them (no error on any)."""
    import numpy as np

    from quadstudy.backends import make_backend
    from quadstudy.run.bench import bench_case
    from quadstudy.run.replay import raw_solve_times
    from quadstudy.run.simulate import simulate

    case = bench_case(backend, 5, 30, 2.0)
    controller, seen = case.controller.build(), []
    backend_class = type(make_backend(backend, QPStructure(np.eye(1), np.ones((1, 1)), False)))
    bind = backend_class.bind

    def spying_bind(self, g, lower, upper, lb, ub):  # the step's vectors, as the backend reads them
        solve = bind(self, g, lower, upper, lb, ub)

        def spy(warm_start):
            seen.append((g.copy(), lower.copy(), upper.copy()))
            return solve(warm_start)

        return spy

    monkeypatch.setattr(backend_class, "bind", spying_bind)
    trajectory = simulate(case, controller)
    steps = np.flatnonzero(trajectory.qp_solved)
    assert len(steps) == len(seen) > 5
    for k, solved in zip(steps, seen, strict=False):
        for rebuilt, original in zip(controller.qp_vectors(k, trajectory.state[k]), solved, strict=False):
            np.testing.assert_array_equal(rebuilt, original)
    times = raw_solve_times(backend, controller.qp, case.controller.solver_settings, seen)
    assert times.shape == (len(seen),) and np.all(times > 0)


#: The state at step 184 of the m = 2 path with proxsuite at N = 10, where Clarabel at the reference's
#: tolerances stops at its iteration limit with inputs of 1e17 (the bench's max_dev was then 1.0).
STALLING_STATE = [
    -3.9465001926350913,
    23.026011252275282,
    36.79984803190205,
    2.6798155171689375,
    0.40229091141583034,
    -0.0039670875404078315,
    3.1237256517875056,
    28.819732119250304,
    1.000644176681088,
    3.334442841446568,
    -0.3194854125606088,
    -0.005336945357908581,
]


def test_the_reference_takes_only_a_solved_answer():
    """Where Clarabel's first attempt stalls, the reference is the QP's solution all the same: the one
    proxsuite's step finds there (polished on its active set: a verified KKT point)."""
    import numpy as np

    from quadstudy.run.bench import bench_case, reference_solver

    case = bench_case("proxsuite", 10, 200, 2.0)
    controller, k, x = case.controller.build(), 184, np.array(STALLING_STATE)
    _start_at(controller, case)
    exact = controller.step(k, x).u
    np.testing.assert_allclose(reference_solver(case)(k, x), exact, atol=1e-5)


def _start_at(controller, case) -> None:
    """``controller`` started on ``case`` as ``simulate`` starts it (no step taken)."""
    import numpy as np

    from quadstudy.controllers.base import StepLog
    from quadstudy.run.simulate import case_models

    _, model = case_models(case)
    times = case.sample_time * np.arange(case.samples)
    controller.start(model, case.reference, times, StepLog.empty(case.samples), np.zeros(12))
