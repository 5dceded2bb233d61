"""Golden tables: run both SPEC profiles (about 6 s) and compare every report cell with tests/golden/.

When a change of the numbers is intended, regenerate on purpose and review the diff:
``python scripts/regenerate_golden.py``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from quadstudy.cli import app
from quadstudy.report import golden
from quadstudy.report.collect import PROFILE_STUDIES
from quadstudy.run.runner import run_study
from quadstudy.study.definition import load_study

REPO = Path(__file__).resolve().parents[1]
GOLDEN = REPO / "tests" / "golden"


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("results")
    for study_file in PROFILE_STUDIES.values():
        run_study(load_study(REPO / study_file), out)
    return out


@pytest.fixture(scope="module")
def records(results) -> dict[str, list[dict]]:
    return golden.records_by_profile(results)


@pytest.mark.parametrize("profile", PROFILE_STUDIES)
def test_report_matches_golden(records, profile):
    drift = golden.compare(records[profile], golden.read_golden(GOLDEN, profile), profile)
    if drift:
        versions = golden.version_differences(GOLDEN) or ["(same package versions as the golden files)"]
        pytest.fail(
            f"{len(drift)} cells drifted from tests/golden/{profile}.csv; if intended, run "
            f"`{golden.COMMAND}` and review the diff.\n" + "\n".join(drift + versions),
            pytrace=False,
        )


def test_golden_files_record_versions_and_no_timing():
    versions = golden.read_versions(GOLDEN)
    assert {"python", "numpy", "scipy", "proxsuite", "backend"} <= set(versions)
    for profile in PROFILE_STUDIES:
        assert "solve_time" not in (GOLDEN / f"{profile}.csv").read_text()


def cell(records, table, row, column):
    return next(r for r in records if (r["table"], r["row"], r["column"]) == (table, row, column))


# The figures SPEC section 6 and the issue quote, to their 4 significant digits: regenerating the golden
# files cannot
# move these without this test failing too.
HEADLINE = {
    "paper": {
        ("2", "PID", "rise_time_s"): 0.3601,
        ("2", "PID", "settling_time_s"): 2.7029,
        ("2", "PID", "overshoot_pct"): 13.53,
        ("3", "PID", "rmse"): 0.5302,
        ("3", "MPC", "rmse"): 0.4430,
    },
    "paper_match": {
        ("2", "MPC", "rise_time_s"): 0.4819,
        ("2", "MPC", "settling_time_s"): 1.1677,
        ("2", "MPC", "overshoot_pct"): 3.817,
        ("3", "MPC", "rmse"): 0.1515,
        ("2", "PID", "rise_time_s"): 0.3601,
    },
}


@pytest.mark.parametrize("profile", HEADLINE)
def test_headline_numbers(records, profile):
    for (table, row, column), expected in HEADLINE[profile].items():
        assert cell(records[profile], table, row, column)["value"] == pytest.approx(expected, rel=5e-4), (
            table,
            row,
            column,
        )


def test_table1_reads_the_logged_case_definitions(records):
    match = records["paper_match"]
    assert cell(match, "1", "m", "PID")["value"] == 20.0
    assert cell(match, "1", "m", "MPC")["value"] == 2.0
    assert cell(match, "1", "u_max", "MPC")["value"] == pytest.approx(2.0 * 9.81 / 4)
    assert cell(records["paper"], "1", "m", "MPC")["value"] == 20.0
    assert cell(match, "1", "N", "MPC")["value"] == "3, 4, 5, 6, 7, 8, 9, 10"
    assert cell(match, "1", "Q", "MPC")["value"] == "1000 x C'C"


def test_cli_report_markdown_end_to_end(results):
    result = CliRunner().invoke(app, ["report", "--results", str(results), "--format", "markdown"])
    assert result.exit_code == 0, result.output
    text = result.output
    assert text.index("## Profile `paper`") < text.index("## Profile `paper_match`")
    for title in (
        "Table 1: parameters used",
        "Table 2: altitude step",
        "Table 3: altitude RMSE",
        "Table 4: RMSE",
        "Disturbance rejection",
        "Stability: V*(k)",
        "Diverged stability cases",
    ):
        assert text.count(f"### {title}") == 2
    assert "| PID | 0.3601 / 0.3428 (+5.0 %) |" in text
    assert "| MPC | 0.4819 / 0.5042 (-4.4 %) |" in text
    assert "_Missing" not in text
    for block in re.findall(r"(?:^\|.*\n)+", text, flags=re.M):  # every row of a table: as many columns
        assert len({len(re.split(r"(?<!\\)\|", row)) for row in block.splitlines()}) == 1, block
