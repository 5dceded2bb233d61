"""The read side and the status of odd cases: report, plot and bench on broken inputs end in one line
and exit 2; no file name comes from a log; a status says what happened (issue 14, items 4, 9, 12)."""

import csv
import shutil

import pytest
from test_batch import run, write
from test_output_side import SMALL, one_line
from typer.testing import CliRunner

from quadstudy import cli
from quadstudy.cli import app
from quadstudy.results.mcaplog import read_case_log, read_metadata, to_trajectory, write_case_log


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("results")
    assert run(write(root, SMALL), "--out", root / "res").exit_code == 0
    return root / "res"


@pytest.fixture
def copy(results, tmp_path):
    shutil.copytree(results, tmp_path / "res")
    return tmp_path / "res"


def report(*args):
    return CliRunner().invoke(app, ["report", *map(str, args)])


def rewrite_summary(path, change):
    rows = list(csv.reader(path.open(newline="")))
    with path.open("w", newline="") as handle:
        csv.writer(handle).writerows(change(rows))


def drop_column(name):
    def change(rows):
        index = rows[0].index(name)
        return [row[:index] + row[index + 1 :] for row in rows]

    return change


def text_in_rmse_z(rows):
    rows[1][rows[0].index("rmse_z")] = "oops"
    return rows


@pytest.mark.parametrize(
    "damage, expected",
    [
        (lambda s: s.write_text(""), "summary.csv: not a summary table (No columns to parse from file)"),
        (lambda s: s.write_bytes(bytes(range(256)) * 4), "summary.csv: not a summary table ("),
        (lambda s: (s.unlink(), s.mkdir()), "summary.csv: is not a file"),
        (lambda s: rewrite_summary(s, drop_column("case_id")), "summary.csv: no case_id column"),
        (lambda s: rewrite_summary(s, drop_column("profile")), "summary.csv: no profile column"),
        (
            lambda s: rewrite_summary(s, text_in_rmse_z),
            "summary.csv: column rmse_z, row 2: 'oops' is not a number",
        ),
    ],
)
def test_report_on_a_broken_summary_is_one_line(copy, damage, expected):
    damage(copy / "small" / "summary.csv")
    result = report("--results", copy)
    assert result.exit_code == 2 and expected in one_line(result), result.output


@pytest.mark.parametrize(
    "out, expected",
    [
        ("folder", "--out {path}: is a folder; give a file name"),
        ("missing/r.md", "--out {path}: its folder {parent} does not exist"),
    ],
)
def test_report_out_that_cannot_be_written_is_refused_before_the_report(results, tmp_path, out, expected):
    (tmp_path / "folder").mkdir()
    path = tmp_path / out
    result = report("--results", results, "--out", path)
    assert result.exit_code == 2 and one_line(result) == expected.format(path=path, parent=path.parent)


def test_bench_json_to_a_missing_folder_is_refused_before_the_benchmark(tmp_path, monkeypatch):
    from quadstudy.run import bench

    monkeypatch.setattr(bench, "run_bench", lambda *a, **k: pytest.fail("the benchmark ran"))
    path = tmp_path / "missing" / "b.json"
    result = CliRunner().invoke(app, ["bench", "--horizons", "5", "--backends", "daqp", "--json", str(path)])
    assert (
        result.exit_code == 2
        and one_line(result) == f"--json {path}: its folder {path.parent} does not exist"
    )


def test_bench_mass_nan_is_refused(tmp_path):
    result = CliRunner().invoke(app, ["bench", "--mass", "nan", "--backends", "daqp"])
    assert result.exit_code == 2 and one_line(result) == "--mass: expected a positive number of kg, got nan"


@pytest.mark.parametrize(
    "damage", [lambda p: p.write_bytes(p.read_bytes()[:500]), lambda p: p.write_text("not an mcap file\n")]
)
def test_reading_a_truncated_or_foreign_log_is_a_value_error_naming_it(copy, damage):
    path = copy / "small" / "small-lqr.mcap"
    damage(path)
    for read in (read_case_log, read_metadata):
        with pytest.raises(ValueError, match=f"{path}: not a readable MCAP case log"):
            read(path)


def test_plot_names_figures_after_the_log_file_never_its_recorded_id(copy, tmp_path):
    pytest.importorskip("matplotlib")
    path = copy / "small" / "small-pid.mcap"
    log, records = read_case_log(path), read_metadata(path)
    definition = {**log.definition, "id": "../../../../outside/PWNED"}
    extra = {name: record for name, record in records.items() if name not in ("case", "versions")}
    write_case_log(path, to_trajectory(log), definition, log.versions, extra_metadata=extra)
    result = CliRunner().invoke(app, ["plot", "--results", str(copy / "small")])
    assert result.exit_code == 0, result.output
    assert (
        "small-pid.mcap: records case id '../../../../outside/PWNED', not its file name; left out"
        in result.output
    )
    assert not list(tmp_path.rglob("PWNED*")) and not list((tmp_path.parent).glob("outside"))


@pytest.mark.parametrize(
    "base, status, message",
    [
        (
            "reference: {kind: step, axis: z, value: 1.0e308}\n  controller: {kind: mpc, horizon: 5}",
            "failed",
            "the tracking error overflows",
        ),
        (
            "initial_state: {z: 50.0}\n  divergence_limit: 10.0\n  controller: {kind: pid}",
            "diverged",
            "diverged at t = 0 s: the initial state has |z| = 50 > divergence_limit 10",
        ),
        (
            "sample_time: 1.0e299\n  duration: 1.0e300\n  initial_state: {z: 5.0}\n  divergence_limit: 10.0\n"
            "  controller: {kind: pid}",
            "diverged",
            "diverged at t = 1e+299 s: non-finite state",
        ),
    ],
)
def test_a_status_says_what_happened(tmp_path, base, status, message):
    study = write(
        tmp_path, f"study: odd\nbase:\n  may_diverge: true\n  parameters: {{mass: 2.0}}\n  {base}\n"
    )
    result = run(study, "--out", tmp_path / "out")
    assert f"odd: {status}" in result.output and message in result.output, result.output
    assert "RuntimeWarning" not in result.output.replace("warning(s), first: RuntimeWarning", "")


def test_an_unexpected_error_is_one_line_and_debug_shows_its_traceback(results, monkeypatch):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr("quadstudy.report.build_report", broken)
    monkeypatch.setitem(cli._DEBUG, "on", False)
    result = report("--results", results)
    assert result.exit_code == 3 and one_line(result).startswith(
        "internal error: ZeroDivisionError: boom (a bug"
    )
    debug = CliRunner().invoke(app, ["--debug", "report", "--results", str(results)])
    assert isinstance(debug.exception, ZeroDivisionError)
