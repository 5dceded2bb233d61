"""quadstudy plot: figures drawn from the logs, input bounds from the case definition, a diverged case,
the CLI end to end on a tiny study, the Foxglove layout."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from dataclasses import replace
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

import matplotlib  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from quadstudy.analysis import metrics  # noqa: E402
from quadstudy.analysis.stability import read_case  # noqa: E402
from quadstudy.cli import app  # noqa: E402
from quadstudy.plots import figures, paper, plot_folder, style  # noqa: E402
from quadstudy.results.mcaplog import (  # noqa: E402
    TIME_FIELD,
    TOPIC_SCHEMAS,
    read_case_log,
    write_case_log,
)
from quadstudy.results.scene import BODY, SCENE_TOPICS  # noqa: E402
from quadstudy.run.runner import failed_trajectory  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

# A tiny version of the paper study: the same part names (the paper figures find their cases by
# them), 2 s each. Stability: m = 2 kg, and a second part with a paper_match case that runs away
# (terminal none, N = 3), declared diverged once a state passes 20 (instead of the default 1e4).
PARTS = {
    "step_response": """
study: step_response
base: {duration: 2.0, reference: {kind: step, axis: z, value: 1.0}}
matrix:
  controller: [{kind: pid}, {kind: mpc, horizon: 5}]
""",
    "stability": """
study: stability
base:
  duration: 2.0
  may_diverge: true
  parameters: {mass: 2.0}
  reference: {kind: hover, position: [1.0, 1.0, 1.0], label: regulate}
matrix:
  controller:
    - {kind: mpc, terminal: dare, label: dare}
    - {kind: mpc, terminal: none, label: none}
  horizon: [3, 10]
""",
    "stability_diverging": """
study: stability
base:
  duration: 12.0
  may_diverge: true
  divergence_limit: 20.0
  parameters: {mass: 2.0}
  reference: {kind: hover, position: [1.0, 1.0, 1.0], label: regulate}
matrix:
  controller: [{kind: mpc, terminal: none, label: diverging}]
  horizon: [3]
""",
    "disturbance": """
study: disturbance
base:
  duration: 2.0
  initial_state: {z: 1.0}
  reference: {kind: hover, position: [0.0, 0.0, 1.0]}
  controller: {kind: mpc, horizon: 5, input_bound: 3.0}
matrix:
  disturbance:
    - label: d1
      forces: [{kind: pulse, start: 0.6, end: 1.0, direction: x, magnitude: 0.1, units: weight}]
""",
}
DIVERGED = "stability-diverging-N3"


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    """The tiny study run with the CLI: its results folder."""
    root = tmp_path_factory.mktemp("plots")
    for name, text in PARTS.items():
        (root / f"{name}.yaml").write_text(text)
    (root / "tiny.yaml").write_text("study: tiny\ninclude: [" + ", ".join(f"{n}.yaml" for n in PARTS) + "]\n")
    result = CliRunner().invoke(app, ["run", str(root / "tiny.yaml"), "--out", str(root / "results")])
    assert result.exit_code == 0, result.output
    return root / "results" / "tiny"


def line_by_label(ax, start: str) -> Line2D:
    (line,) = [line for line in ax.get_lines() if line.get_label().startswith(start)]
    return line


def test_tracking_lines_are_the_logged_series(results):
    path = results / "step_response-pid.mcap"
    log = read_case_log(path)
    figure = figures.tracking_figure(read_case(path))
    time = log.topics["/state"][TIME_FIELD] / 1e9
    for ax, name in zip(figure.axes, ("x", "y", "z", "psi"), strict=False):
        actual, reference = line_by_label(ax, "PID"), line_by_label(ax, "reference")
        np.testing.assert_array_equal(actual.get_xdata(), time)
        np.testing.assert_array_equal(actual.get_ydata(), log.topics["/state"][name])
        np.testing.assert_array_equal(reference.get_ydata(), log.topics["/reference"][name])
        assert reference.get_linestyle() == "--"
        assert ax.get_ylabel().endswith("(m)") or ax.get_ylabel().endswith("(rad)")
    assert figure.axes[-1].get_xlabel() == "time t (s)"


@pytest.mark.parametrize(
    ("case", "bound"),
    [("step_response-pid", 20.0 * 9.81 / 4), ("stability-dare-N10", 2.0 * 9.81 / 4), ("disturbance-d1", 3.0)],
    ids=["pid-m20", "mpc-m2", "input_bound-3"],
)
def test_inputs_and_bound_come_from_the_log_and_the_case_definition(results, case, bound):
    path = results / f"{case}.mcap"
    log = read_case_log(path)
    (ax,) = figures.inputs_figure([read_case(path)]).axes
    bounds = [line for line in ax.get_lines() if line.get_linestyle() == ":"]
    assert sorted(line.get_ydata()[0] for line in bounds) == pytest.approx([-bound, bound])
    drawn = [line for line in ax.get_lines() if line.get_label().startswith("F")]
    named = []
    for line in (
        drawn
    ):  # a line per group of rotors: the first one's series, the others equal or within the label's d
        names, _, within = line.get_label().partition("\n(within ")
        rotors = names.split(" ≈ " if within else " = ")
        np.testing.assert_array_equal(line.get_ydata(), log.topics["/input"][rotors[0]])
        for rotor in rotors[1:]:
            spread = np.abs(line.get_ydata() - log.topics["/input"][rotor]).max()
            assert spread <= 1.5 * float(within.removesuffix(" N)")) if within else spread == 0.0
        named += rotors
    assert sorted(named) == ["F1", "F2", "F3", "F4"]
    styles = {line.get_drawstyle() for line in drawn}
    assert styles == (
        {"default"} if case == "step_response-pid" else {"steps-post"}
    )  # continuous PID vs held


def test_vstar_figure_plots_the_logged_cost_and_marks_each_increase(results):
    path = results / "stability-none-N10.mcap"
    log, record = read_case_log(path), read_case(path)
    (ax,) = figures.case_vstar_figure(record).axes
    cost = log.topics["/solver"]["cost"]
    np.testing.assert_array_equal(line_by_label(ax, "MPC").get_ydata(), cost)
    increases = [
        k + 1 for k in range(len(cost) - 1) if cost[k + 1] > cost[k] + 1e-9 * np.nanmax(np.abs(cost)) + 1e-12
    ]
    triangles = [line for line in ax.get_lines() if line.get_marker() == "^"][0]
    np.testing.assert_array_equal(triangles.get_ydata(), cost[increases])
    assert ax.get_yscale() == "log"


def test_a_diverged_case_is_drawn_to_its_last_sample_and_marked(results):
    path = results / f"{DIVERGED}.mcap"
    log, record = read_case_log(path), read_case(path)
    assert log.status == "diverged" and 1 < record.trajectory.samples < 61
    figure = figures.tracking_figure(record)
    x_axis = figure.axes[0]
    line = line_by_label(x_axis, "MPC N = 3")
    np.testing.assert_array_equal(line.get_ydata(), log.topics["/state"]["x"])
    assert "diverged after t =" in line.get_label()
    (marker,) = [m for m in x_axis.get_lines() if m.get_marker() == "X"]
    assert marker.get_xdata()[0] == pytest.approx(log.topics["/state"][TIME_FIELD][-1] / 1e9)
    assert "diverged at t =" in figure.get_suptitle()
    figures.inputs_figure([record])
    figures.case_vstar_figure(record)


def solid_series(figure) -> list[np.ndarray]:
    """The y data of every plotted series (solid, unmarked, more than one point) of a figure."""
    return [
        np.asarray(line.get_ydata(), dtype=float)
        for ax in figure.axes
        if ax.get_visible()
        for line in ax.get_lines()
        if line.get_linestyle() == "-"
        and line.get_marker() in ("None", "", None)
        and len(line.get_ydata()) > 1
    ]


def matches(series: np.ndarray, candidates: list[np.ndarray]) -> int:
    return sum(len(c) == len(series) and np.array_equal(series, c, equal_nan=True) for c in candidates)


@pytest.mark.parametrize(("index", "horizons"), [(0, {10}), (1, {3})], ids=["fig02", "fig03"])
def test_paper_vstar_figures_draw_each_cases_logged_cost(results, index, horizons):
    records = [read_case(p) for p in sorted(results.glob("*.mcap"))]
    shown = [r for r in records if r.spec.study == "stability" and r.horizon in horizons]
    logged = [read_case_log(results / f"{r.id}.mcap").topics["/solver"]["cost"] for r in shown]
    (figure,) = paper.PAPER_FIGURES[index].build(records)
    drawn = solid_series(figure)
    assert len(drawn) == len(shown) >= 2
    assert all(matches(series, logged) >= 1 for series in drawn), "every line is one case's logged V*"
    assert all(matches(cost, drawn) >= 1 for cost in logged), "every case is drawn"


def test_paper_disturbance_figure_draws_the_logged_position_and_force(results):
    records = [read_case(p) for p in sorted(results.glob("*.mcap"))]
    (record,) = [r for r in records if r.spec.study == "disturbance"]
    topics = read_case_log(results / f"{record.id}.mcap").topics
    position, _ = paper.PAPER_FIGURES[7].build(records)
    drawn = solid_series(position)
    for name in ("x", "y", "z"):
        assert matches(topics["/state"][name], drawn) >= 1
    assert np.ptp(topics["/state"]["x"]) > 0.01  # the pushed axis: a series no other line equals by chance
    forces = [
        np.asarray(line.get_ydata(), dtype=float)
        for line in position.axes[3].get_lines()
        if line.get_drawstyle() == "steps-post"
    ]
    for name in ("fx", "fy", "fz"):
        assert matches(topics["/disturbance"][name], forces) >= 1
    assert np.abs(topics["/disturbance"]["fx"]).max() > 0


def test_path_and_sweep_figures_draw_the_logged_positions(results):
    """fig07's 3-D path and figs. 9-10's sweep, built on the tiny study's regulation cases."""
    records = {r.id: r for r in (read_case(p) for p in sorted(results.glob("*.mcap")))}
    record = records["stability-dare-N10"]
    topics = read_case_log(results / "stability-dare-N10.mcap").topics
    (ax,) = figures.path3d_figure(record, "path").axes
    flown = line_by_label(ax, "MPC")
    for actual, name in zip(flown.get_data_3d(), "xyz", strict=False):
        np.testing.assert_array_equal(actual, topics["/state"][name])
    for actual, name in zip(line_by_label(ax, "reference").get_data_3d(), "xyz", strict=False):
        np.testing.assert_array_equal(actual, topics["/reference"][name])
    sweep = [records["stability-dare-N3"], record]
    figure = figures.horizon_sweep_figure(sweep, "sweep", t_max=1.0)
    for ax, name in zip(figure.axes, "xyz", strict=False):
        for case in sweep:
            logged = read_case_log(results / f"{case.id}.mcap").topics
            time = logged["/state"][TIME_FIELD] / 1e9
            line = line_by_label(ax, f"N = {case.horizon}")
            np.testing.assert_array_equal(line.get_xdata(), time[time <= 1.0 + 1e-9])
            np.testing.assert_array_equal(line.get_ydata(), logged["/state"][name][time <= 1.0 + 1e-9])


def test_paper_figures_skip_what_is_missing(results):
    records = [read_case(p) for p in sorted(results.glob("*.mcap"))]
    with pytest.raises(paper.Missing, match="no MPC case in study 'path_tracking'"):
        paper.PAPER_FIGURES[6].build(records)
    fig03 = paper.PAPER_FIGURES[1].build(records)[0]
    titles = [ax.get_title(loc="left") for ax in fig03.axes if ax.get_visible()]
    assert titles == ["hover, terminal P = DARE", "hover, terminal P = 0"]


def test_cli_plot_end_to_end_writes_the_figures_the_cases_allow(results, tmp_path):
    out = tmp_path / "figures"
    result = CliRunner().invoke(app, ["plot", "--results", str(results), "--out", str(out)])
    assert result.exit_code == 0, result.output
    written = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    expected = {
        "fig02_vstar_N10.png",
        "fig03_vstar_N3_N4.png",
        "fig04_step_pid_altitude.png",
        "fig04_step_pid_inputs.png",
        "fig06_step_mpc_altitude.png",
        "fig06_step_mpc_inputs.png",
        "fig08_disturbance_position.png",
        "fig08_disturbance_inputs.png",
        "stability_overview.png",
        "stability.csv",
        "stability.md",
    }
    ids = [p.stem for p in results.glob("*.mcap")]
    expected |= {f"cases/{i}_{kind}.png" for i in ids for kind in ("tracking", "inputs")}
    expected |= {f"cases/{i}_vstar.png" for i in ids if i != "step_response-pid"}
    assert written == expected
    assert all((out / name).stat().st_size > 1000 for name in expected)
    for missing in ("fig05_chirp_pid_altitude", "fig07_path_xyz", "fig09_horizon_sweep_path"):
        assert f"skipped {missing}" in result.output
    assert "1 diverged" in result.output


def test_plot_folder_writes_svg_and_skips_a_failed_case(results, tmp_path):
    single = tmp_path / "one"
    single.mkdir()
    (single / "step_response-pid.mcap").write_bytes((results / "step_response-pid.mcap").read_bytes())
    definition = read_case_log(results / "step_response-mpc.mcap").definition
    write_case_log(single / "step_response-mpc.mcap", failed_trajectory("RuntimeError: boom"), definition, {})
    report = plot_folder(single, tmp_path / "svg", fmt="svg")
    assert "step_response-mpc: no samples (failed: RuntimeError: boom)" in report.skipped
    assert sorted(str(p.relative_to(report.out_dir)) for p in report.written) == [
        "cases/step_response-pid_inputs.svg",
        "cases/step_response-pid_tracking.svg",
        "fig04_step_pid_altitude.svg",
        "fig04_step_pid_inputs.svg",
    ]
    assert all(p.read_text().lstrip().startswith("<?xml") for p in report.written)
    assert any("no MPC case with a logged V*" in line for line in report.skipped)


def test_cli_plot_rejects_bad_input(tmp_path):
    empty = CliRunner().invoke(app, ["plot", "--results", str(tmp_path)])
    assert empty.exit_code == 2 and "no *.mcap case logs" in empty.output
    fmt = CliRunner().invoke(app, ["plot", "--results", str(tmp_path), "--format", "jpg"])
    assert fmt.exit_code == 2 and "png, svg, pdf" in fmt.output


def test_help_does_not_import_matplotlib():
    code = (
        "import sys; from quadstudy.cli import main; sys.argv = ['quadstudy', '--help']\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\nprint('matplotlib' in sys.modules)"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert done.stdout.strip().endswith("False")


def test_foxglove_layout_is_shipped_and_every_path_is_a_logged_field():
    layout = json.loads((files("quadstudy") / "foxglove" / "layout.json").read_text())
    panels = set(layout["configById"])

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)
    scene_panels = {
        panel: config for panel, config in layout["configById"].items() if panel.startswith("3D!")
    }
    assert list(scene_panels) == ["3D!scene"]
    for config in scene_panels.values():  # follows the body frame, shows both paths and the airframe
        assert (config["followTf"], config["followMode"]) == (BODY, "follow-position")
        assert set(config["topics"]) <= set(SCENE_TOPICS)
        assert config["topics"]["/scene/paths"]["visible"] and config["topics"]["/scene/airframe"]["visible"]
    for panel, config in layout["configById"].items():
        if panel in scene_panels:
            continue
        topics = [path["value"] for path in config.get("paths", [])] or [config["topicPath"]]
        for value in topics:
            topic, _, field = value.partition(".")
            assert topic in TOPIC_SCHEMAS, (panel, value)
            assert not field or field in TOPIC_SCHEMAS[topic]["properties"], (panel, value)


def test_cli_plot_draws_only_the_groups_and_cases_asked_for_with_workers(results, tmp_path):
    out = tmp_path / "some"
    result = CliRunner().invoke(
        app,
        [
            "plot",
            "--results",
            str(results),
            "--out",
            str(out),
            "--only",
            "cases",
            "--cases",
            "stability-dare-*",
            "--jobs",
            "2",
        ],
    )
    assert result.exit_code == 0, result.output
    written = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert written == [
        f"cases/stability-dare-N{n}_{kind}.png" for n in (10, 3) for kind in ("inputs", "tracking", "vstar")
    ]
    paper_only = CliRunner().invoke(
        app,
        [
            "plot",
            "--results",
            str(results),
            "--out",
            str(tmp_path / "paper"),
            "--only",
            "paper,stability",
            "--cases",
            "step_response-*",
        ],
    )
    assert paper_only.exit_code == 0, paper_only.output
    assert sorted(p.name for p in (tmp_path / "paper").iterdir()) == [
        "fig04_step_pid_altitude.png",
        "fig04_step_pid_inputs.png",
        "fig06_step_mpc_altitude.png",
        "fig06_step_mpc_inputs.png",
        "stability.csv",
        "stability.md",
        "stability_overview.png",
    ]
    for bad, message in (
        (["--only", "tables"], "--only: tables is not one of paper, cases, stability"),
        (["--cases", "nothing-*"], "--cases: no case log with samples matches 'nothing-*'"),
    ):
        refused = CliRunner().invoke(
            app, ["plot", "--results", str(results), "--out", str(tmp_path / "x"), *bad]
        )
        assert refused.exit_code == 2 and message in refused.output, refused.output


def test_step_metrics_are_marked_on_the_step_curve(results):
    record = read_case(results / "step_response-mpc.mcap")
    (ax,) = figures.tracking_figure(record, outputs=("z",)).axes
    traj = record.trajectory
    z = traj.outputs[:, 2]
    info = metrics.step_info(traj.time, z, y_initial=0.0)
    low, high = metrics.rise_interval(traj.time, z, y_initial=0.0)
    spans = {patch.get_label(): patch for patch in ax.patches}
    (rise,) = [p for label, p in spans.items() if label.startswith("rise 10-90 %")]
    np.testing.assert_allclose([rise.get_x(), rise.get_x() + rise.get_width()], [low, high])
    (band,) = [p for label, p in spans.items() if label.startswith("±2 % band")]
    np.testing.assert_allclose(
        [band.get_y(), band.get_y() + band.get_height()],
        [z[-1] - 0.02 * abs(z[-1]), z[-1] + 0.02 * abs(z[-1])],
    )
    peak = line_by_label(ax, "peak")
    assert (peak.get_xdata()[0], peak.get_ydata()[0]) == (info.peak_time_s, z.max())
    np.testing.assert_array_equal(line_by_label(ax, "MPC").get_ydata(), z)


def test_disturbance_windows_are_shaded_on_every_per_case_figure(results):
    record = read_case(results / "disturbance-d1.mcap")
    acting = np.any(record.trajectory.disturbance != 0.0, axis=1)
    for figure in (
        figures.tracking_figure(record),
        figures.inputs_figure([record]),
        figures.case_vstar_figure(record),
    ):
        for ax in figure.axes:
            shaded = [p for p in ax.patches if p.get_facecolor()[:3] == pytest.approx((0.6, 0.6, 0.6))]
            spans = [(p.get_x(), p.get_x() + p.get_width()) for p in shaded]
            covered = [any(start <= t < end for start, end in spans) for t in record.trajectory.time]
            np.testing.assert_array_equal(covered, acting)
            assert len(shaded) == 1  # one pulse: one span, not one per held interval


def test_figures_reused_within_a_plot_run_draw_the_same_pixels_as_new_ones(results):
    records = [
        read_case(results / f"{name}.mcap") for name in ("disturbance-d1", "step_response-mpc", DIVERGED)
    ]
    builders = {
        "tracking": figures.tracking_figure,
        "inputs": lambda record: figures.inputs_figure([record]),
        "vstar": figures.case_vstar_figure,
        "xy": figures.xy_figure,
    }

    def pixels(figure) -> bytes:
        stream = io.BytesIO()
        figure.savefig(stream, format="rgba", dpi=40)
        return stream.getvalue()

    with matplotlib.rc_context(style.RC):  # as saving in a run does
        new = {(kind, r.id): pixels(build(r)) for kind, build in builders.items() for r in records}
    assert figures.tracking_figure(records[0]) is not figures.tracking_figure(records[0])  # outside a run
    style.apply()
    try:
        for kind, build in builders.items():
            first = build(records[0])
            assert build(records[0]) is first, f"{kind}: reused in a run"
            for record in [*records, *reversed(records)]:
                assert pixels(build(record)) == new[kind, record.id], (
                    f"{kind} of {record.id} after another case"
                )
    finally:
        style.restore()


def test_acting_spans_join_consecutive_held_intervals():
    time = np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    acting = np.array([False, True, True, False, True, True])
    assert figures.acting_spans(time, acting) == [(0.2, 0.6), (0.8, pytest.approx(1.2))]
    assert figures.acting_spans(time, np.zeros(6, bool)) == []
    assert figures.acting_spans(np.array([]), np.array([], bool)) == []


def test_xy_view_draws_the_logged_plane_path_and_only_for_moving_references(results):
    hover = read_case(results / "stability-dare-N10.mcap")
    assert not figures.moves_in_plane(hover)
    moving = replace(
        hover,
        trajectory=replace(
            hover.trajectory,
            reference=hover.trajectory.reference
            + np.column_stack(
                [
                    hover.trajectory.time,
                    np.sin(hover.trajectory.time),
                    0 * hover.trajectory.time,
                    0 * hover.trajectory.time,
                ]
            ),
        ),
    )
    assert figures.moves_in_plane(moving)
    (ax,) = figures.xy_figure(moving).axes
    np.testing.assert_array_equal(line_by_label(ax, "MPC").get_xydata(), moving.trajectory.outputs[:, :2])
    np.testing.assert_array_equal(
        line_by_label(ax, "reference").get_xydata(), moving.trajectory.reference[:, :2]
    )


def test_horizon_sweep_rmse_panel_is_the_rmse_of_each_case(results):
    records = {r.id: r for r in (read_case(p) for p in sorted(results.glob("*.mcap")))}
    sweep = [records["stability-dare-N3"], records["stability-dare-N10"]]
    figure = figures.horizon_sweep_figure(sweep, "sweep", t_max=1.0)
    summary = figure.axes[3]
    for i, name in enumerate("xyz"):
        line = line_by_label(summary, f"RMSE {name}")
        expected = [
            metrics.rmse(
                r.trajectory.outputs[r.trajectory.time <= 1.0 + 1e-9, i],
                r.trajectory.reference[r.trajectory.time <= 1.0 + 1e-9, i],
            )
            for r in sweep
        ]
        np.testing.assert_array_equal(line.get_xdata(), [3, 10])
        np.testing.assert_allclose(line.get_ydata(), expected)
    styles = [
        (
            line_by_label(figure.axes[0], f"N = {n}").get_color(),
            line_by_label(figure.axes[0], f"N = {n}").get_linestyle(),
        )
        for n in (3, 10)
    ]
    assert styles[0][0] != styles[1][0] and styles[0][1] != styles[1][1]
