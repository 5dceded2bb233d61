"""Effective parameters are resolved once, into the case: a log alone says which vehicle flew, which
vehicle the MPC modelled and which input bound applied (no nulls left to defaults)."""

from __future__ import annotations

import json
import textwrap

from mcap.reader import make_reader
from typer.testing import CliRunner

from quadstudy.cli import app
from quadstudy.study.case import CaseSpec
from quadstudy.vehicle.params import QuadParams

STUDY = """
study: resolved
base:
  duration: 1.0
  parameters: {mass: 2.0}
  reference: {kind: step}
matrix:
  controller:
    - {kind: mpc, label: mpc, horizon: 3, model_parameters: {mass: 2.5, inertia: 0.2}}
    - {kind: pid, label: pid}
"""
PARAMETERS = {
    "mass",
    "arm_length",
    "gravity",
    "inertia",
    "moment_coefficient",
    "thrust_coefficient",
    "principal_inertias",
    "configuration",
    "vehicle",
}  # vehicle: null, its numbers are written out


def logged_definition(path) -> dict:
    """The ``case`` metadata record of a log, read with the plain mcap reader (no quadstudy code)."""
    with open(path, "rb") as stream:
        records = {record.name: record.metadata for record in make_reader(stream).iter_metadata()}
    return json.loads(records["case"]["definition"])


def test_a_log_alone_names_the_vehicle_that_flew_and_the_bound_that_applied(tmp_path):
    study = tmp_path / "resolved.yaml"
    study.write_text(textwrap.dedent(STUDY))
    result = CliRunner().invoke(app, ["run", str(study), "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    mpc = logged_definition(tmp_path / "resolved" / "resolved-mpc.mcap")
    assert set(mpc["parameters"]) == PARAMETERS and [
        k for k, v in mpc["parameters"].items() if v is None
    ] == ["vehicle"]
    assert mpc["parameters"]["mass"] == 2.0 and mpc["parameters"]["inertia"] == QuadParams().inertia
    model = mpc["controller"]["model_parameters"]
    assert set(model) == PARAMETERS and [k for k, v in model.items() if v is None] == ["vehicle"]
    assert (model["mass"], model["inertia"], model["arm_length"]) == (2.5, 0.2, QuadParams().arm_length)
    assert mpc["controller"]["input_bound"] == 2.5 * 9.81 / 4  # 'hover' of the MPC's model, in N
    pid = logged_definition(tmp_path / "resolved" / "resolved-pid.mcap")
    assert pid["parameters"]["mass"] == 2.0 and pid["parameters"]["principal_inertias"] == [0.18] * 3
    assert mpc["tracking_limit"] == pid["tracking_limit"] == "never"  # 'auto' in the paper's setting


def test_resolution_is_idempotent_and_keeps_given_bounds():
    case = CaseSpec(
        id="a",
        study="s",
        parameters={"gravity": 9.0},
        controller={"kind": "mpc", "input_bound": 3.0, "model_parameters": {"mass": 4.0}},
    )
    assert case.vehicle == QuadParams(gravity=9.0) and case.model_vehicle == QuadParams(mass=4.0, gravity=9.0)
    assert case.input_bound == 3.0
    again = CaseSpec(**case.definition())
    assert again == case and again.content_hash() == case.content_hash()
    unbounded = CaseSpec(id="b", study="s", controller={"kind": "mpc", "input_bound": None})
    assert unbounded.input_bound is None


def test_the_position_pid_bound_is_resolved_on_the_plant_and_the_altitude_pid_reports_the_unenforced_one():
    position = CaseSpec(
        id="p", study="s", parameters={"mass": 2.0}, controller={"kind": "pid", "loops": "position"}
    )
    assert position.controller.input_bound == position.input_bound == 2.0 * 9.81 / 4
    assert CaseSpec(**position.definition()) == position
    altitude = CaseSpec(id="a", study="s", parameters={"mass": 2.0}, controller={"kind": "pid"})
    assert altitude.controller.input_bound is None and altitude.input_bound == 2.0 * 9.81 / 4


def test_tracking_limit_auto_is_resolved_to_the_limit_that_applies_so_a_changed_rule_changes_the_hash():
    def case(**settings):
        return CaseSpec(id="a", study="s", **settings)

    assert case().tracking_limit == "never" and case().position_limit is None  # linear plant, hover MPC
    nonlinear = case(plant="nonlinear")
    assert nonlinear.tracking_limit == 5.0 == nonlinear.position_limit
    assert case(controller={"kind": "mpc", "linearization": "trajectory"}).tracking_limit == 5.0
    assert case(plant="nonlinear", tracking_limit=7.5).tracking_limit == 7.5
    assert case(plant="nonlinear", tracking_limit="never").tracking_limit == "never"
    assert nonlinear.content_hash() == case(plant="nonlinear", tracking_limit=5.0).content_hash()
    assert nonlinear.content_hash() != case(plant="nonlinear", tracking_limit=6.0).content_hash()
    assert CaseSpec(**nonlinear.definition()) == nonlinear
