"""The trajectory references against analytic positions and velocities, the CSV reader's checks, and a
``file`` reference sampled from a figure-eight flying the same case as the figure-eight."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from quadstudy.analysis.summary import TIMING_COLUMNS
from quadstudy.cli import app
from quadstudy.run.runner import compute_case
from quadstudy.study.definition import load_study
from quadstudy.study.reading import StudyError

T = np.linspace(0.0, 13.0, 53)


def reference(make_case, **spec):
    return make_case(reference=spec).reference


def numeric_velocity(ref, t, step=1e-6):
    return (ref.outputs(t + step) - ref.outputs(t - step))[:, :3] / (2 * step)


@pytest.mark.parametrize(
    "spec",
    [
        {"kind": "hover", "position": [-0.0, 1.5, -2.25], "psi": -0.0},
        {"kind": "step", "initial": [-0.0, 0.5, 1e300, -3.0], "axis": "psi", "value": -0.0, "time": 5.0},
        {"kind": "chirp", "initial": [-0.0, 0.5, -7.0, 1.0], "axis": "z"},
    ],
)
def test_a_held_output_repeats_its_point_to_the_bit(make_case, spec):
    """The outputs a reference holds (hover's point, a step's and a chirp's ``initial``) are the rows
    np.tile gives, -0.0 kept, at every sample before a step."""
    ref = reference(make_case, **spec)
    point = [*ref.position, ref.psi] if spec["kind"] == "hover" else list(ref.initial)
    held = [0, 1, 3] if spec["kind"] == "chirp" else [0, 1, 2, 3]
    outputs = ref.outputs(T)
    assert outputs.dtype == np.float64 and outputs.shape == (len(T), 4)
    before = T < 5.0 if spec["kind"] == "step" else slice(None)
    expected = np.tile(point, (len(T), 1))
    assert outputs[before][:, held].tobytes() == expected[before][:, held].tobytes()


def test_circle_is_the_circle_about_its_centre(make_case):
    ref = reference(make_case, kind="circle", radius=2.0, rate=0.5, centre=[1.0, -1.0, 3.0], climb_rate=0.1)
    out, vel = ref.outputs(T), ref.velocities(T)
    assert np.allclose(np.hypot(out[:, 0] - 1.0, out[:, 1] + 1.0), 2.0)
    assert np.allclose(out[:, 2], 3.0 + 0.1 * T) and np.all(out[:, 3] == 0.0)
    assert np.allclose(out[0], [3.0, -1.0, 3.0, 0.0])  # starts at centre + (radius, 0)
    assert np.allclose(ref.outputs(np.array([math.pi]))[0, :2], [1.0, 1.0])  # a quarter turn: rate t = pi/2
    assert np.allclose(np.hypot(vel[:, 0], vel[:, 1]), 2.0 * 0.5)  # speed = radius * rate
    assert np.allclose(vel, numeric_velocity(ref, T), atol=1e-6)


def test_figure8_is_pinned_as_a_sin_wt_b_sin_2wt(make_case):
    a, b, w, z0, c = 2.0, 1.0, 0.4, 1.5, 0.05
    ref = reference(make_case, kind="figure8", x_amplitude=a, y_amplitude=b, rate=w, height=z0, climb_rate=c)
    expected = np.column_stack([a * np.sin(w * T), b * np.sin(2 * w * T), z0 + c * T, 0 * T])
    assert np.allclose(ref.outputs(T), expected, rtol=0, atol=1e-15)
    expected_velocity = np.column_stack([a * w * np.cos(w * T), 2 * b * w * np.cos(2 * w * T), c + 0 * T])
    assert np.allclose(ref.velocities(T), expected_velocity, rtol=0, atol=1e-15)
    assert np.allclose(ref.velocities(T), numeric_velocity(ref, T), atol=1e-6)


def cubic(t):
    """A cubic in each output: a not-a-knot spline through its samples is the cubic itself."""
    t = np.asarray(t, dtype=float)
    return np.column_stack([1 + t - 0.2 * t**3, 0.5 * t**2, 2 - t + 0.1 * t**3, 0.3 * t])


def cubic_velocity(t):
    return np.column_stack([1 - 0.6 * t**2, t, -1 + 0.3 * t**2])


def points(function, times):
    return np.column_stack([times, function(times)]).tolist()


def test_a_not_a_knot_spline_through_a_cubic_is_the_cubic(make_case):
    knots = np.array([0.0, 1.0, 2.5, 3.0, 4.0])
    ref = reference(make_case, kind="spline", boundary="not-a-knot", points=points(cubic, knots))
    inside = np.linspace(0.0, 4.0, 41)
    assert np.allclose(ref.outputs(inside), cubic(inside), atol=1e-12)
    assert np.allclose(ref.velocities(inside), cubic_velocity(inside), atol=1e-12)
    after = np.array([5.0, 9.0])  # held at the last point, at rest
    assert np.allclose(ref.outputs(after), cubic([4.0])) and np.all(ref.velocities(after) == 0.0)


def test_a_clamped_spline_starts_and_stops_at_rest(make_case):
    def smoothstep(t):  # 3 t^2 - 2 t^3 on [0, 1]: zero velocity at both ends, so clamped reproduces it
        t = np.asarray(t, dtype=float)
        s = 3 * t**2 - 2 * t**3
        return np.column_stack([s, 2 * s, -s, 0 * s])

    ref = reference(make_case, kind="spline", points=points(smoothstep, np.array([0.0, 0.3, 1.0])))
    inside = np.linspace(0.0, 1.0, 21)
    assert np.allclose(ref.outputs(inside), smoothstep(inside), atol=1e-12)
    velocity = 6 * inside - 6 * inside**2
    assert np.allclose(
        ref.velocities(inside), np.column_stack([velocity, 2 * velocity, -velocity]), atol=1e-12
    )


def test_spline_points_must_increase_in_time(make_case, tmp_path):
    with pytest.raises(ValueError, match=r"times must increase strictly: points\[2\] t = 1 follows t = 2"):
        reference(make_case, kind="spline", points=[[0, 0, 0, 0, 0], [2, 1, 0, 0, 0], [1, 2, 0, 0, 0]])


def write_csv(path, rows, header="t,x,y,z,psi"):
    path.write_text(header + "\n" + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in rows))
    return path


def file_study(tmp_path, path, **extra):
    """A one-case study beside the CSV, loaded as the CLI loads it (the path relative to the study)."""
    study = tmp_path / "study.yaml"
    spec = ", ".join(f"{key}: {value}" for key, value in {"kind": "file", "path": path, **extra}.items())
    study.write_text(f"study: tracked\nbase:\n  reference: {{{spec}}}\n")
    return load_study(study)


@pytest.mark.parametrize("interpolation", ["linear", "cubic"])
def test_file_reference_interpolates_its_samples(tmp_path, interpolation):
    times = np.linspace(0.0, 4.0, 9)
    function, velocity = (
        (cubic, cubic_velocity)
        if interpolation == "cubic"
        else (
            lambda t: np.column_stack([2 * t, 1 - t, 0.5 * t, 0 * t]),
            lambda t: np.tile([2.0, -1.0, 0.5], (len(t), 1)),
        )
    )
    (tmp_path / "data").mkdir()
    write_csv(tmp_path / "data" / "flight.csv", points(function, times))
    ref = file_study(tmp_path, "data/flight.csv", interpolation=interpolation).cases[0].reference
    between = np.linspace(0.1, 3.9, 17)
    assert np.allclose(ref.outputs(between), function(between), atol=1e-12)
    assert np.allclose(ref.velocities(between), velocity(between), atol=1e-12)
    assert np.allclose(ref.outputs(np.array([-1.0, 6.0])), function(np.array([0.0, 4.0])))  # held outside


WIGGLE = [
    [0.0, 0.0, 0.0, 1.0, 0.0],
    [2.0, 1.0, -1.0, 2.0, 0.5],
    [5.0, -2.0, 0.5, 1.0, 0.0],
    [9.0, 1.0, 2.0, 1.5, 0.0],
]
KNOTS = np.array([row[0] for row in WIGGLE])
EVERY_KIND = {
    "hover": {"kind": "hover", "position": [1.0, 2.0, 3.0]},
    "step": {"kind": "step", "time": 2.0},
    "chirp": {"kind": "chirp", "axis": "x"},
    "path3d": {"kind": "path3d"},
    "circle": {"kind": "circle", "radius": 2.0, "rate": -1.3, "centre": [1.0, -1.0, 3.0], "climb_rate": 0.2},
    "figure8": {"kind": "figure8", "x_amplitude": 2.0, "y_amplitude": 0.7, "rate": 0.8, "climb_rate": 0.1},
    "waypoints": {"kind": "waypoints", "points": WIGGLE},
    **{
        f"spline {end}": {"kind": "spline", "boundary": end, "points": WIGGLE}
        for end in ["clamped", "natural", "not-a-knot"]
    },
    **{
        f"file {how}": {"kind": "file", "path": "w.csv", "interpolation": how, "samples": WIGGLE}
        for how in ["linear", "cubic"]
    },
}


@pytest.mark.parametrize("spec", EVERY_KIND.values(), ids=EVERY_KIND.keys())
def test_accelerations_are_the_derivative_of_the_velocities(make_case, spec):
    """Analytic accelerations against np.gradient of the analytic velocities on a 1 ms grid, away from
    the points where a piecewise reference's velocity or acceleration jumps (0 is right between them)."""
    ref = reference(make_case, **spec)
    t = np.linspace(0.0, 12.0, 12001)
    numeric = np.gradient(ref.velocities(t), t, axis=0, edge_order=2)
    smooth = np.min(np.abs(t[:, None] - np.append(KNOTS, 2.0)[None, :]), axis=1) > 3e-3
    assert np.allclose(ref.accelerations(t)[smooth], numeric[smooth], rtol=0, atol=1e-4)


def test_validate_notes_a_circle_faster_than_the_rotors(make_case, tmp_path):
    """radius 2 m at 3 rad/s: |a + g e_z| = sqrt(18^2 + 9.81^2) = 20.5 m/s^2 = 2.09 g > Table 1's 2 g."""
    fast = {"kind": "circle", "radius": 2.0, "rate": 3.0}
    short = make_case(reference=fast, controller={"kind": "mpc"}).reference_shortfall()
    assert short.peak_g == pytest.approx(math.hypot(18.0, 9.81) / 9.81, abs=1e-3) and short.first_s == 0.0
    assert make_case(reference={**fast, "rate": 2.0}).reference_shortfall() is None  # 8 m/s^2: 1.29 g
    study = tmp_path / "fast.yaml"
    study.write_text("study: fast\nbase: {reference: {kind: circle, radius: 2.0, rate: 3.0}}\n")
    result = CliRunner().invoke(app, ["validate", str(study)])
    notes = [line for line in result.output.splitlines() if line.startswith("note:")]
    assert result.exit_code == 0 and len(notes) == 1 and "2.09 g" in notes[0], result.output


def test_a_spline_is_built_once_per_reference(make_case):
    ref = reference(make_case, kind="spline", points=WIGGLE)
    assert ref.spline is ref.spline
    assert np.allclose(ref.outputs(KNOTS), np.asarray(WIGGLE)[:, 1:])


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        ("t,x,y,z\n0,0,0,0\n", r"flight.csv:1: header 't,x,y,z'; expected t,x,y,z,psi"),
        ("t,x,y,z,psi\n0,0,0,0,0\n1,0,0,0\n", r"flight.csv:3: '1,0,0,0': expected five finite numbers"),
        (
            "t,x,y,z,psi\n0,0,0,0,0\n1,0,nan,0,0\n",
            r"flight.csv:3: '1,0,nan,0,0': expected five finite numbers",
        ),
        (
            "t,x,y,z,psi\n# a comment\n0,0,0,0,0\n0,1,0,0,0\n",
            r"flight.csv:4: t = 0 does not increase \(previous 0\)",
        ),
        ("t,x,y,z,psi\n0,zero,0,0,0\n", r"flight.csv:2: '0,zero,0,0,0' is not five numbers"),
        ("t,x,y,z,psi\n", r"flight.csv: no samples after the header"),
    ],
)
def test_file_reference_problems_name_the_file_line_and_study_key(tmp_path, content, problem):
    (tmp_path / "flight.csv").write_text(content)
    with pytest.raises(StudyError) as error:
        file_study(tmp_path, "flight.csv")
    assert len(error.value.lines) == 1
    line = error.value.lines[0]
    assert line.startswith(f"{tmp_path / 'study.yaml'}: base.reference: ")  # the study file and its key
    assert re.search(problem, line), line


def test_a_missing_reference_file_is_one_line(tmp_path):
    with pytest.raises(StudyError, match=r"base.reference: cannot read .*absent.csv: No such file"):
        file_study(tmp_path, "absent.csv")


def test_a_file_of_figure8_samples_flies_the_case_the_figure8_flies(tmp_path):
    """Samples at the sample times (the run's and the MPC preview's) give the same case results."""
    figure8 = "{kind: figure8, x_amplitude: 2.0, y_amplitude: 1.0, rate: 0.5, height: 1.0, climb_rate: 0.05}"
    base = "  duration: 10.0\n  sample_time: 0.2\n  parameters: {mass: 2.0}\n  controller: {kind: mpc, horizon: 10}\n"
    (tmp_path / "eight.yaml").write_text(f"study: eight\nbase:\n{base}  reference: {figure8}\n")
    analytic = load_study(tmp_path / "eight.yaml").cases[0]
    times = 0.2 * np.arange(analytic.samples + analytic.controller.horizon)
    write_csv(tmp_path / "eight.csv", np.column_stack([times, analytic.reference.outputs(times)]))
    (tmp_path / "file.yaml").write_text(
        f"study: eight\nbase:\n{base}  reference: {{kind: file, path: eight.csv}}\n"
    )
    sampled = load_study(tmp_path / "file.yaml").cases[0]
    rows = [compute_case(case).outcome.row for case in (analytic, sampled)]
    assert rows[0]["qp_steps"] > 0  # the constraints take part
    for column in rows[0].keys() - {"reference", "labels", *TIMING_COLUMNS}:
        first, second = rows[0][column], rows[1][column]
        if isinstance(first, float):
            assert second == pytest.approx(first, rel=1e-9, abs=1e-12, nan_ok=True), column
        else:
            assert second == first, column
