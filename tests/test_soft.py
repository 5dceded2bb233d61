"""fallback: soft -- the QP with slack-penalised angle bounds: exact where the QP is feasible,
feasible where it is not, and the step's status says it was used."""

import numpy as np
import pytest

from quadstudy.controllers.base import StepLog
from quadstudy.controllers.mpc.soft import SoftQP
from quadstudy.controllers.statuses import SOFT, STEP_STATUSES, USABLE_STEPS
from quadstudy.run.simulate import case_models, simulate

BACKENDS = ("proxsuite", "cvxpy", "daqp")


def started_controller(case):
    """The case's controller after its first step from x0 = 0 and ``finish`` (which logs the step's
    active rows; its QP vectors are those of k = 0)."""
    _, model = case_models(case)
    times = case.sample_time * np.arange(case.samples)
    controller = case.controller.build()
    log = StepLog.empty(case.samples)
    controller.start(model, case.reference, times, log, np.zeros(12))
    controller.step(0, np.zeros(12))
    controller.finish()
    return controller, log


@pytest.mark.parametrize("backend", BACKENDS)
def test_soft_qp_has_the_qps_solution_where_the_qp_is_feasible(make_case, backend):
    """A 3 m step in y with |roll| <= 0.05 rad: the angle rows are active at k = 0, the QP is
    feasible, and the exact penalty gives the same plan with zero slack."""
    case = make_case(
        parameters={"mass": 2.0},
        reference={"kind": "step", "axis": "y", "value": 3.0},
        duration=2.0,
        controller={"kind": "mpc", "horizon": 6, "angle_bounds": [0.05, 0.05, 3.0], "backend": backend},
    )
    controller, log = started_controller(case)
    assert log.status[0] == "optimal" and log.active_constraints[0] > 0
    angle_rows = 3 * case.controller.horizon
    gradient, lower, upper = controller.qp_vectors(0, np.zeros(12))
    plan = controller.last_plan.variables
    rows = controller.qp.constraints[-angle_rows:] @ plan
    assert np.any(np.isclose(rows, upper[-angle_rows:]) | np.isclose(rows, lower[-angle_rows:]))
    soft = SoftQP(controller.qp, angle_rows, backend, {})
    z, _ = soft.solve(gradient, lower, upper)
    np.testing.assert_allclose(z, plan, atol=1e-6 * np.abs(plan).max())


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("condensing", ["prestabilized", "plain"])
def test_infeasible_steps_take_the_soft_input_and_say_so(make_case, backend, condensing):
    """Pitched 0.5 rad with a 0.01 rad bound: no plan keeps the bound, the soft QP's does its best
    within the (hard) input bound, and every such step has status 'soft' and no V*."""
    case = make_case(
        initial_state={"theta": 0.5},
        reference={"kind": "hover"},
        duration=2.0,
        controller={
            "kind": "mpc",
            "angle_bounds": [0.01, 0.01, 0.01],
            "input_bound": 0.01,
            "fallback": "soft",
            "backend": backend,
            "condensing": condensing,
        },
    )
    trajectory = simulate(case)
    assert trajectory.status == "ok" and set(trajectory.solver_status) == {SOFT}
    assert SOFT in STEP_STATUSES and SOFT not in USABLE_STEPS
    assert np.all(np.abs(trajectory.input) <= 0.01 * (1 + 1e-6))
    assert np.any(np.abs(trajectory.input) > 0.009), "the soft plan acts; a zero input would not"
    assert np.all(np.isnan(trajectory.cost))


def test_soft_without_angle_bounds_falls_back_to_the_shifted_plan(make_case):
    case = make_case(
        initial_state={"theta": 0.5},
        reference={"kind": "hover"},
        duration=1.0,
        controller={
            "kind": "mpc",
            "angle_bounds": None,
            "input_bound": 1e-9,
            "fallback": "soft",
            "solver_settings": {"max_iter": 1},
        },
    )
    trajectory = simulate(case)
    failed = [status for status in trajectory.solver_status if status not in USABLE_STEPS]
    assert failed and SOFT not in failed and trajectory.status == "ok"
