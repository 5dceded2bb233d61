"""The Python API: the pinned names, cheap to import; in memory it writes nothing and gives what the
files of ``out=`` (the CLI's) hold; ``simulate`` and ``read_log`` give the same DataFrame."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import quadstudy
from quadstudy.analysis.summary import TIMING_COLUMNS
from quadstudy.backends import BackendError
from quadstudy.controllers.statuses import STEP_STATUSES
from quadstudy.results.frame import SOLVER_COLUMNS

STUDY = {
    "study": "api_check",
    "base": {"duration": 4.0, "parameters": {"mass": 2.0}, "reference": {"kind": "figure8", "rate": 1.0}},
    "matrix": {
        "controller": [{"kind": "mpc", "label": "mpc"}, {"kind": "pid"}],
        "horizon": [3, 8],
        "seed": [0, 1],
    },
}


def test_import_is_cheap_and_the_pinned_names_resolve_lazily():
    code = (
        "import sys, quadstudy; heavy = {'numpy', 'pandas', 'pydantic', 'scipy', 'quadstudy.api'} & "
        "set(sys.modules); print(sorted(heavy)); quadstudy.run_study; print('quadstudy.api' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split("\n")[:2] == ["[]", "True"]
    for name in ("load_study", "run_study", "simulate", "read_log", "StudyError", "Results"):
        assert name in dir(quadstudy) and callable(getattr(quadstudy, name))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        quadstudy.nope  # noqa: B018


def test_a_dict_loads_as_its_yaml_file_does(tmp_path):
    import yaml

    (tmp_path / "study.yaml").write_text(yaml.safe_dump(STUDY))
    from_dict, from_file = quadstudy.load_study(STUDY), quadstudy.load_study(tmp_path / "study.yaml")
    assert [case.definition() for case in from_dict.cases] == [case.definition() for case in from_file.cases]
    assert len(from_dict.cases) == 6  # the PID ignores the horizon: once per seed


def test_a_bad_dict_raises_study_error_with_the_clis_lines(tmp_path):
    bad = {"study": "x", "base": {"reference": {"kind": "figure8", "x_amplitud": 1.0}, "duration": 3.3}}
    with pytest.raises(quadstudy.StudyError) as error:
        quadstudy.load_study(bad)
    assert error.value.lines == [  # every problem at once, each at its key
        "<dict>: base.duration: duration 3.3 s is not a whole number of sample times of 0.2 s "
        "(duration / sample_time = 16.5)",
        "<dict>: base.reference.x_amplitud: unknown key; did you mean 'x_amplitude'?",
    ]
    with pytest.raises(quadstudy.StudyError, match=r"<dict>: controller.horizon: .*greater than 0"):
        quadstudy.simulate({"controller": {"kind": "mpc", "horizon": 0}})


def test_in_memory_results_equal_what_out_writes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    memory = quadstudy.run_study(STUDY)
    assert list(tmp_path.iterdir()) == []  # out=None writes nothing
    written = quadstudy.run_study(quadstudy.load_study(STUDY), out="results")
    on_disk = pd.read_csv(tmp_path / "results" / "api_check" / "summary.csv")
    for summary in (memory.summary, written.summary):
        pd.testing.assert_frame_equal(
            summary.drop(columns=list(TIMING_COLUMNS)), on_disk.drop(columns=list(TIMING_COLUMNS))
        )
    assert (
        list(memory.cases) == list(on_disk.case_id)
        and memory.cases["api_check-mpc-N3-s0"].controller.horizon == 3
    )
    for case_id in memory.cases:
        in_memory, from_file = memory.trajectory(case_id), written.trajectory(case_id)
        pd.testing.assert_frame_equal(
            in_memory.drop(columns="solve_time_us"), from_file.drop(columns="solve_time_us")
        )
        assert from_file.attrs == {"case_id": case_id, "status": "ok", "message": ""}


def test_the_trajectory_frame_has_every_logged_column(tmp_path):
    results = quadstudy.run_study({**STUDY, "base": {**STUDY["base"], "noise": {"std": 0.01}}}, out=tmp_path)
    frame = results.trajectory("api_check-mpc-N8-s1")
    assert frame.index.name == "time_s" and np.allclose(frame.index, 0.2 * np.arange(21))
    expected = [
        "x",
        "y",
        "z",
        "phi",
        "theta",
        "psi",
        "xdot",
        "ydot",
        "zdot",
        "p",
        "q",
        "r",
        "x_ref",
        "y_ref",
        "z_ref",
        "psi_ref",
        "F1",
        "F2",
        "F3",
        "F4",
        *SOLVER_COLUMNS,
        "fx",
        "fy",
        "fz",
    ]
    assert list(frame.columns) == expected + [f"{name}_meas" for name in expected[:12]]
    assert frame.equals(quadstudy.read_log(tmp_path / "api_check" / "api_check-mpc-N8-s1.mcap"))
    assert np.allclose(frame["x_ref"], 2.0 * np.sin(frame.index))  # figure8: x = a sin(w t), a = 2, w = 1
    assert set(frame["solver_status"]) <= set(STEP_STATUSES)
    with pytest.raises(KeyError, match="did you mean 'api_check-mpc-N8-s1'"):
        results.trajectory("api_check-mpc-N8-s2x")


def test_simulate_gives_the_case_that_run_study_gives():
    case = {
        "duration": 4.0,
        "parameters": {"mass": 2.0},
        "reference": {"kind": "circle", "centre": [-1, 0, 1]},
        "controller": {"kind": "mpc", "horizon": 5},
    }
    frame = quadstudy.simulate(case)
    logged = quadstudy.run_study({"study": "one", "base": case}).trajectory("one")
    pd.testing.assert_frame_equal(
        frame.drop(columns="solve_time_us"),
        logged.drop(columns="solve_time_us"),
        check_index_type=False,
        rtol=0,
        atol=1e-12,
    )
    assert frame.attrs["status"] == "ok" and frame.attrs["case_id"] == "case"


def test_table_is_the_reports_table_and_aggregates_seeds():
    results = quadstudy.run_study(STUDY)
    table = results.table(pivot="controller,horizon", metric="rmse_norm")
    by_hand = results.summary[results.summary.controller == "mpc"].groupby("horizon")["rmse_norm"].mean()
    assert table.loc["mpc"].dropna().tolist() == pytest.approx(by_hand.tolist())
    assert len(results.table()) == 6


def test_run_study_refuses_before_running():
    with pytest.raises(ValueError, match="resume=True needs out"):
        quadstudy.run_study(STUDY, resume=True)
    for jobs in ("two", 0, 1.5, True):
        with pytest.raises(ValueError, match=f"jobs must be a whole number .* got {jobs!r}"):
            quadstudy.run_study(STUDY, jobs=jobs)
    with pytest.raises(BackendError, match="unknown backend 'gurobi'"):
        quadstudy.run_study(STUDY, backend="gurobi")
    with pytest.raises(quadstudy.StudyError, match="did you mean 'gusts'"):
        quadstudy.run_study("gust")
