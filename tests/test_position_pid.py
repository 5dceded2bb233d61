"""The position PID ({kind: pid, loops: position}): the paper's z loop inside a cascade that flies x, y
and heading, with rotor inputs saturated like an ESC's and the saturation logged."""

import numpy as np
import pytest

from quadstudy.analysis.summary import summarize
from quadstudy.run.simulate import simulate
from quadstudy.study.definition import StudyError, load_study

WAYPOINTS = {
    "kind": "waypoints",
    "points": [[0, 0, 0, 1, 0], [5, 3, 0, 1, 0], [10, 3, 3, 2, 0], [15, 0, 3, 1, 0]],
}


def position_pid(**settings):
    return {"kind": "pid", "loops": "position", **settings}


@pytest.mark.parametrize("mode", ["continuous", "discrete"])
def test_it_flies_the_papers_path_on_the_nonlinear_plant(make_case, mode):
    """Finite inputs within +-m g / 4, at the bound on some steps (logged), the position within 5 m of
    the path (the default tracking_limit) until t = 15 s at least (from about 16 s the path asks for a
    tilt beyond max_tilt, and from 18.5 s for more thrust than the rotors have: status lost)."""
    case = make_case(reference={"kind": "path3d"}, plant="nonlinear", controller=position_pid(mode=mode))
    trajectory = simulate(case)
    bound = 20.0 * 9.81 / 4  # m g / 4 of Table 1
    assert trajectory.status in ("ok", "lost") and trajectory.time[-1] >= 15.0
    assert np.all(np.isfinite(trajectory.input)) and np.max(np.abs(trajectory.input)) <= bound * (1 + 1e-12)
    at_bound = np.sum(np.abs(trajectory.input) >= bound * (1 - 1e-9), axis=1)
    np.testing.assert_array_equal(trajectory.active_constraints, at_bound)
    assert summarize(case, trajectory)["constraint_active_steps"] > 0
    early = trajectory.time < 15.0
    error = np.linalg.norm(trajectory.outputs[early, :3] - trajectory.reference[early, :3], axis=1)
    assert np.sqrt(np.mean(error**2)) < 2.5


@pytest.mark.parametrize("mode", ["continuous", "discrete"])
@pytest.mark.parametrize("plant", ["linear", "nonlinear"])
def test_it_follows_waypoints(make_case, mode, plant):
    trajectory = simulate(make_case(reference=WAYPOINTS, plant=plant, controller=position_pid(mode=mode)))
    error = np.abs(trajectory.outputs - trajectory.reference)
    assert np.max(error[trajectory.time >= 2.0, :3]) < 0.5 and np.max(error[-5:, :3]) < 0.05


@pytest.mark.parametrize("mode", ["continuous", "discrete"])
def test_it_flies_a_figure_eight(make_case, mode):
    """The figure-eight starts 1 m above the vehicle; after 4 s the position stays within 0.4 m of it
    (measured: 0.32 m, lagging on y, the loop at twice the rate)."""
    case = make_case(reference={"kind": "figure8"}, plant="nonlinear", controller=position_pid(mode=mode))
    trajectory = simulate(case)
    assert trajectory.status == "ok" and np.all(np.isfinite(trajectory.input))
    assert np.max(np.abs(trajectory.input)) <= 20.0 * 9.81 / 4 * (1 + 1e-12)
    later = trajectory.time >= 4.0
    assert (
        np.max(np.linalg.norm(trajectory.outputs[later, :3] - trajectory.reference[later, :3], axis=1)) < 0.4
    )


def test_its_z_loop_is_the_papers_altitude_pid(make_case):
    """On a z step nothing tilts and nothing saturates (m = 20 kg): the cascade adds nothing to the
    altitude PID (derivative on the measurement: the position PID takes no kick)."""
    runs = [
        simulate(
            make_case(
                reference={"kind": "step"}, controller={"kind": "pid", "derivative": "measurement", **loops}
            )
        )
        for loops in ({}, {"loops": "position"})
    ]
    np.testing.assert_allclose(runs[1].state, runs[0].state, atol=1e-8)
    assert not np.any(runs[1].active_constraints)


def test_the_input_bound_is_resolved_and_only_for_position_loops(make_case):
    assert (
        make_case(controller=position_pid()).controller.input_bound == 20.0 * 9.81 / 4
    )  # hover, resolved in N
    assert make_case(controller={"kind": "pid"}).controller.input_bound is None
    with pytest.raises(ValueError, match="input_bound clips the position PID"):
        make_case(controller={"kind": "pid", "input_bound": 3.0})


def test_a_wider_bound_saturates_less(make_case):
    settings = dict(reference={"kind": "path3d"}, parameters={"mass": 2.0}, plant="nonlinear")
    counts = [
        int(
            np.sum(
                simulate(
                    make_case(**settings, controller=position_pid(mode="discrete", input_bound=bound))
                ).active_constraints
                > 0
            )
        )
        for bound in (4.905, 12.0)
    ]
    assert counts[0] > counts[1]


def write(tmp_path, text):
    path = tmp_path / "study.yaml"
    path.write_text(text)
    return path


def test_altitude_pid_on_a_moving_reference_is_an_advisory(tmp_path):
    study = load_study(
        write(
            tmp_path,
            "study: s\nbase: {reference: {kind: path3d}}\nmatrix:\n"
            "  controller: [{kind: pid}, {kind: pid, loops: position}]\n",
        )
    )
    notes = [note for note in study.advisories() if "loops 'altitude'" in note]
    assert len(notes) == 1 and "1 case(s) (first: s-pid)" in notes[0] and "loops 'position'" in notes[0]
    assert load_study(write(tmp_path, "study: s\nbase: {controller: {kind: pid}}\n")).advisories() == []


def test_rotorpy_refuses_a_continuous_pid_and_forces(tmp_path):
    pytest.importorskip("rotorpy", reason="rotorpy is the optional extra `rotorpy`")
    text = (
        "study: s\nbase:\n  plant: rotorpy\n  controller: {kind: pid, loops: position}\n"
        "  disturbances: [{kind: pulse, start: 1.0, end: 2.0, direction: x, magnitude: 0.1, units: weight}]\n"
    )
    with pytest.raises(StudyError) as caught:
        load_study(write(tmp_path, text))
    assert [line.split(": ", 3)[-1][:40] for line in caught.value.lines] == [
        "holds each input over the sample interva",
        "has no external-force input: leave out d",
    ]
