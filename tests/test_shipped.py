"""The studies that ship in the package: every example validates and the small ones run as expected;
``run``/``validate`` find a shipped study by name and ``init`` copies them, from outside the checkout;
the package's version, licence and type marker."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import tomllib
import typer
from typer.testing import CliRunner

import quadstudy
from quadstudy.cli import app
from quadstudy.run.runner import run_study
from quadstudy.study.definition import load_study
from quadstudy.study.shipped import shipped_files, shipped_folder, shipped_studies

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "studies" / "examples").glob("*.yaml"))
#: Examples run by the test suite: at most this many simulated steps (the others are validated only).
SMALL = 1000


def test_there_are_at_least_five_examples_beside_the_paper():
    assert len(EXAMPLES) >= 5
    assert {"paper", "paper_match"} <= shipped_studies().keys()
    assert {path.stem for path in EXAMPLES} <= shipped_studies().keys()


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda path: path.stem)
def test_every_example_validates_and_the_small_ones_run(path, tmp_path):
    study = load_study(path)
    assert study.name == path.stem and study.description  # the file name is the study's name
    if study.steps > SMALL:
        return
    outcomes = run_study(study, tmp_path)
    assert [outcome.status for outcome in outcomes] == ["ok"] * len(study.cases)
    assert (tmp_path / study.name / "summary.csv").is_file()


def test_model_mismatch_rows_differ_in_the_model_only():
    """The rows vary the MPC's model mass; the rotor bound stays the plant's hover share m g / 4 (2 kg)."""
    cases = load_study(shipped_studies()["model_mismatch"]).cases
    assert sorted({case.controller.model_parameters.mass for case in cases}) == [1.5, 2.0, 2.5]
    assert {case.input_bound for case in cases} == {cases[0].vehicle.hover_thrust_per_rotor} == {4.905}


def test_the_shipped_folder_is_the_checkouts_studies_folder():
    assert shipped_folder().resolve() == (ROOT / "studies").resolve()
    assert Path("examples/lemniscate.csv") in shipped_files()  # data a study reads ships with it


def test_a_shipped_study_runs_by_name_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    result = runner.invoke(app, ["validate", "paper"])
    assert result.exit_code == 0 and "paper: ok, study 'paper', 32 cases" in result.output
    result = runner.invoke(app, ["run", "references_tour", "--out", "out"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "out" / "references_tour" / "references_tour-recorded.mcap").is_file()
    result = runner.invoke(app, ["validate", "papr"])
    assert result.exit_code == 2
    assert (
        "papr: no such study file, nor a shipped study of that name; did you mean 'paper'?" in result.output
    )


def test_init_copies_the_shipped_studies_and_refuses_to_overwrite(tmp_path):
    runner = CliRunner()
    result = runner.invoke(app, ["init", str(tmp_path / "mine")])
    assert result.exit_code == 0, result.output
    copied = sorted(
        path.relative_to(tmp_path / "mine") for path in (tmp_path / "mine").rglob("*") if path.is_file()
    )
    assert copied == shipped_files()
    assert load_study(tmp_path / "mine" / "paper.yaml").name == "paper"  # includes resolve beside the copy
    assert (
        load_study(tmp_path / "mine" / "examples" / "references_tour.yaml").cases[-1].reference.kind == "file"
    )
    (tmp_path / "mine" / "paper.yaml").write_text("study: edited\n")
    result = runner.invoke(app, ["init", str(tmp_path / "mine")])
    assert result.exit_code == 2 and "exist there already; nothing was copied" in result.output
    assert (tmp_path / "mine" / "paper.yaml").read_text() == "study: edited\n"


def test_version_licence_and_type_marker_match_the_project():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0 and result.output == f"quadstudy {project['version']}\n"
    assert quadstudy.__version__ == project["version"]
    assert project["license"] == "MIT" and (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert (ROOT / "quadstudy" / "py.typed").is_file()


def test_option_help_shows_the_choices_not_the_type():
    result = CliRunner().invoke(app, ["run", "--help"], terminal_width=200)
    assert "[proxsuite|cvxpy|daqp]" in result.output and "[local|dask]" in result.output
    assert "[png|svg|pdf]" in CliRunner().invoke(app, ["plot", "--help"], terminal_width=200).output
    for command in [[], *([name] for name in typer.main.get_command(app).commands)]:
        result = CliRunner().invoke(app, [*command, "--help"], terminal_width=200)
        assert result.exit_code == 0 and "--help" in result.output
        assert not re.search(r"<(bool|str)>", result.output), (command, result.output)
