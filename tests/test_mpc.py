"""The MPC: equals the infinite-horizon LQR when no constraint is active, for every N; its V* is the
cost of its own plan; constraints hold on every logged step; the two condensings agree."""

import control
import numpy as np
import pytest
from scipy.linalg.blas import dgemv

from quadstudy.backends import available_backends
from quadstudy.controllers.base import StepLog
from quadstudy.controllers.mpc.fallback import fallback_input
from quadstudy.controllers.mpc.problem import weights
from quadstudy.controllers.statuses import UNCONSTRAINED, USABLE_STEPS
from quadstudy.run.bench import reference_inputs
from quadstudy.run.simulate import case_models, simulate
from quadstudy.vehicle.model import LinearModel
from quadstudy.vehicle.params import QuadParams

UNCONSTRAINED_MPC = {"kind": "mpc", "input_bound": None, "angle_bounds": None}
TARGET = [1.0, -2.0, 3.0]


def lqr_gain(mass: float, cost: str = "output"):
    model = LinearModel.at_hover(QuadParams(mass=mass), 0.2)
    if cost == "output":
        q = model.c.T @ (1e3 * np.eye(4)) @ model.c
    else:
        q = 1e3 * np.eye(12)
    gain, *_ = control.dlqr(model.ad, model.bd, q, np.eye(4))  # python-control, independent of our DARE
    return np.asarray(gain)


@pytest.mark.parametrize(
    ("horizon", "condensing"),
    # The plain condensing's Hessian has a condition number that grows geometrically with N (the
    # open-loop model is a chain of integrators); the pre-stabilised one (the default) does not, so
    # long horizons are tested with it.
    [(n, "plain") for n in (1, 2, 3, 5, 10)] + [(n, "prestabilized") for n in (1, 3, 10, 25, 40, 80)],
)
def test_unconstrained_mpc_is_lqr(make_case, horizon, condensing):
    case = make_case(
        parameters={"mass": 2.0},
        reference={"kind": "hover", "position": TARGET},
        controller={**UNCONSTRAINED_MPC, "horizon": horizon, "condensing": condensing},
        duration=4.0,
    )
    trajectory = simulate(case)
    x_ref = np.zeros(12)
    x_ref[:3] = TARGET
    expected = -(trajectory.state - x_ref) @ lqr_gain(2.0).T
    np.testing.assert_allclose(trajectory.input, expected, rtol=1e-7, atol=1e-8 * np.abs(expected).max())


@pytest.mark.parametrize("horizon", [2, 6])
def test_constrained_mpc_is_lqr_while_no_constraint_is_active(make_case, horizon):
    """A small step keeps every bound inactive: the constrained MPC is then the LQR too (state cost)."""
    case = make_case(
        reference={"kind": "hover", "position": [0.1, 0.0, 0.2]},
        controller={"kind": "mpc", "horizon": horizon, "cost": "state", "shortcut": False},
    )
    trajectory = simulate(case)
    assert np.all(trajectory.active_constraints == 0)
    x_ref = np.zeros(12)
    x_ref[:3] = [0.1, 0.0, 0.2]
    expected = -(trajectory.state - x_ref) @ lqr_gain(20.0, "state").T
    np.testing.assert_allclose(trajectory.input, expected, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize(
    ("bounds", "through_qp"), [({}, True), ({"input_bound": None, "angle_bounds": None}, False)]
)
def test_value_function_is_the_cost_of_the_plan(make_case, bounds, through_qp):
    """V*(k) = sum_{i=1}^{N-1} e_i'Q e_i + e_N'P e_N + sum u_i'R u_i, evaluated by brute force, on a
    step through the QP and on a shortcut step (whose V* ``finish`` fills in)."""
    case = make_case(
        parameters={"mass": 2.0},
        reference={"kind": "path3d"},
        controller={"kind": "mpc", "horizon": 6, "velocity_reference": True, **bounds},
    )
    _, model = case_models(case)
    controller = case.controller.build()
    times = 0.2 * np.arange(case.samples)
    log = StepLog.empty(case.samples)
    controller.start(model, case.reference, times, log, np.zeros(12))
    stage, terminal, r, _ = weights(case.controller, model)
    x = np.array([0.3, -0.2, 0.5, 0.01, -0.02, 0.0, 0.4, 0.1, -0.3, 0.0, 0.05, 0.0])
    k, horizon = 7, 6
    u0 = controller.step(k, x).u.copy()
    assert log.qp_solved[k] == through_qp
    controller.finish()
    plan = controller.last_plan.inputs(controller.qp)
    x_ref = case.reference.states(0.2 * np.arange(k + 1, k + 1 + horizon), with_velocity=True)
    cost, state = 0.0, x.copy()
    for i in range(horizon):
        cost += plan[i] @ r @ plan[i]
        state = model.ad @ state + model.bd @ plan[i]
        error = state - x_ref[i]
        cost += error @ (terminal if i == horizon - 1 else stage) @ error
    assert log.cost[k] == pytest.approx(cost, rel=1e-9)
    np.testing.assert_allclose(u0, plan[0])


@pytest.mark.parametrize("reference", [{"kind": "hover", "position": [0.1, 0.0, 0.2]}, {"kind": "path3d"}])
def test_finish_values_the_shortcut_steps_as_their_plain_evaluation(make_case, reference):
    """V*(k) of the shortcut steps, all of them (the hover) or those between QP steps (the path), as
    ``finish`` evaluates them (over a slice or an index array) equals, bit for bit, the plain
    evaluation over the list of those steps."""
    case = make_case(
        parameters={"mass": 2.0}, reference=reference, controller={"kind": "mpc", "horizon": 6}, duration=6.0
    )
    controller = case.controller.build()
    trajectory = simulate(case, controller)
    shortcut = [k for k in range(case.samples) if not trajectory.qp_solved[k]]
    assert len(shortcut) == case.samples if reference["kind"] == "hover" else 0 < len(shortcut) < case.samples
    qp, maps, states = controller.qp, controller.maps, controller.record.states
    values = states[shortcut] @ qp.value_x.T + maps.value_offsets[shortcut]
    assert trajectory.cost[shortcut].tobytes() == np.einsum("ij,ij->i", values, values).tobytes()


@pytest.mark.parametrize("backend", available_backends())
def test_constraints_hold_on_every_logged_step(make_case, backend):
    bound = [0.08, 0.08, np.pi]
    case = make_case(
        parameters={"mass": 2.0},
        reference={"kind": "path3d"},
        duration=10.0,
        controller={"kind": "mpc", "horizon": 8, "angle_bounds": bound, "backend": backend},
    )
    trajectory = simulate(case)
    assert trajectory.status == "ok"
    assert np.sum(trajectory.qp_solved) > 10, "the case must exercise the QP"
    assert np.all(np.abs(trajectory.input) <= 2.0 * 9.81 / 4 * (1 + 1e-9))
    angles = np.abs(trajectory.state[:, 3:6])
    assert np.all(angles <= np.asarray(bound) + 1e-7)
    assert np.max(angles[:, 1]) > 0.079, "the pitch bound must be reached"


def test_prestabilized_condensing_gives_the_plain_answer(make_case):
    """Pre-stabilising with the LQR gain is an exact change of variables (SPEC accuracy 1e-6). The
    plain QP is solved by cvxpy/Clarabel: ProxQP misjudges its feasibility (see proxsuite_.py)."""
    runs = [
        simulate(
            make_case(
                parameters={"mass": 2.0},
                reference={"kind": "path3d"},
                controller={"kind": "mpc", "horizon": 10, "condensing": c, "backend": b},
            )
        )
        for c, b in (("plain", "cvxpy"), ("prestabilized", "proxsuite"))
    ]
    assert np.sum(runs[0].qp_solved) > 20
    np.testing.assert_allclose(runs[1].input, runs[0].input, atol=1e-6 * np.abs(runs[0].input).max())
    np.testing.assert_allclose(runs[1].cost, runs[0].cost, rtol=1e-6)


def test_shortcut_only_when_the_unconstrained_minimiser_is_feasible(make_case):
    case = make_case(parameters={"mass": 2.0}, reference={"kind": "path3d"}, controller={"kind": "mpc"})
    with_shortcut = simulate(case)
    without = simulate(
        case.model_copy(update={"controller": case.controller.model_copy(update={"shortcut": False})})
    )
    assert UNCONSTRAINED in with_shortcut.solver_status and UNCONSTRAINED not in without.solver_status
    np.testing.assert_allclose(with_shortcut.input, without.input, atol=1e-6)


def test_infeasible_qp_falls_back_and_the_case_completes(make_case):
    """Already pitched 0.5 rad with a 0.01 rad bound and 0.01 N of authority: no feasible plan."""
    case = make_case(
        initial_state={"theta": 0.5},
        reference={"kind": "hover"},
        duration=2.0,
        controller={"kind": "mpc", "angle_bounds": [0.01, 0.01, 0.01], "input_bound": 0.01},
    )
    trajectory = simulate(case)
    assert trajectory.status == "ok" and trajectory.samples == case.samples
    assert not set(trajectory.solver_status) & USABLE_STEPS  # ProxQP says infeasible or max_iter
    assert np.all(np.isfinite(trajectory.input))
    failed = np.array([s not in USABLE_STEPS for s in trajectory.solver_status])
    assert np.all(np.isnan(trajectory.cost[failed])), "no V* exists where the QP has no solution"


@pytest.mark.parametrize("policy", ["shift", "hold", "zero", "soft"])
def test_fallback_input_by_policy(make_case, policy):
    """shift (and soft, once its soft QP failed) plays the last plan on open loop, then holds its last
    input, and gives hover thrust before any plan; hold repeats the held input; zero is hover."""
    case = make_case(
        parameters={"mass": 2.0}, reference={"kind": "path3d"}, controller={"kind": "mpc", "horizon": 4}
    )
    _, model = case_models(case)
    controller = case.controller.build()
    controller.start(
        model, case.reference, 0.2 * np.arange(case.samples), StepLog.empty(case.samples), np.zeros(12)
    )
    controller.step(0, np.zeros(12))
    plan, qp, held = controller.last_plan, controller.qp, np.array([1.0, 2.0, 3.0, 4.0])
    assert plan.step == 0
    planned = plan.inputs(qp)
    for k, expected_shift in ((2, planned[2]), (9, planned[3])):
        u = fallback_input(policy, plan, qp, k, held)
        expected = {"shift": expected_shift, "soft": expected_shift, "hold": held, "zero": np.zeros(4)}[
            policy
        ]
        np.testing.assert_array_equal(u, expected)
        assert u is not held
    before_any_plan = fallback_input(policy, None, qp, 0, held)
    np.testing.assert_array_equal(before_any_plan, held if policy == "hold" else np.zeros(4))


@pytest.mark.parametrize("horizon", [40, 80])
def test_long_horizons_are_exact(make_case, horizon):
    """The pre-stabilised QP stays well conditioned: at N = 40 and 80 every u_0 equals the sparse
    form's (no condensing) solved by Clarabel, on a case where the QP runs on most steps."""
    case = make_case(
        parameters={"mass": 2.0},
        reference={"kind": "path3d"},
        duration=8.0,
        controller={"kind": "mpc", "horizon": horizon},
    )
    trajectory = simulate(case)
    assert trajectory.status == "ok" and np.mean(trajectory.qp_solved) > 0.5
    assert set(trajectory.solver_status) <= {"optimal", "unconstrained"}
    reference = reference_inputs(case, trajectory.state)
    np.testing.assert_allclose(trajectory.input, reference, atol=1e-6 * np.abs(reference).max())


def test_warm_start_is_the_plan_shifted(make_case):
    """The backend is started from the previous plan moved one stage (new last stage: v = 0)."""
    case = make_case(
        parameters={"mass": 2.0}, reference={"kind": "path3d"}, controller={"kind": "mpc", "horizon": 4}
    )
    _, model = case_models(case)
    controller = case.controller.build()
    log = StepLog.empty(case.samples)
    controller.start(model, case.reference, 0.2 * np.arange(case.samples), log, np.zeros(12))
    seen = []
    solve = controller.backend.solve

    def spy(*args, warm_start=None):
        seen.append(None if warm_start is None else tuple(warm_start))  # the object is reused
        return solve(*args, warm_start=warm_start)

    controller.backend.solve = spy
    x, plans = np.zeros(12), []
    for k in range(3):
        x = model.ad @ x + model.bd @ controller.step(k, x).u
        plans.append(controller.last_plan)
    assert all(log.qp_solved[:3]) and len(seen) == 3, "the first steps run the QP"
    assert seen[0] is None  # nothing to start from at step 0
    for k in (1, 2):
        plan = plans[k - 1]
        assert plan.step == k - 1
        warm_z, warm_duals = seen[k]
        np.testing.assert_array_equal(warm_z, np.concatenate([plan.variables[4:], np.zeros(4)]))
        assert warm_duals is not None and warm_duals.shape == plan.multipliers.shape


@pytest.mark.parametrize(
    ("horizon", "condensing"), [(10, "prestabilized"), (40, "prestabilized"), (10, "plain")]
)
def test_sparse_formulation_gives_the_condensed_answer(make_case, horizon, condensing):
    """The uncondensed QP (states as variables, ProxQP sparse) has the condensed QP's optimum: same
    u_0 (SPEC accuracy 1e-6), V*, statuses and QP steps, on the m = 2 kg path where bounds are active.
    Its plain-condensing variant (the input bounds are then the condensed QP's box) agrees too."""

    def run(formulation, condensing):
        return simulate(
            make_case(
                parameters={"mass": 2.0},
                reference={"kind": "path3d"},
                duration=8.0,
                controller={
                    "kind": "mpc",
                    "horizon": horizon,
                    "condensing": condensing,
                    "formulation": formulation,
                },
            )
        )

    condensed, sparse = run("condensed", "prestabilized"), run("sparse", condensing)
    assert sparse.status == "ok" and np.sum(sparse.qp_solved) > 10
    assert sparse.solver_settings["solver"] == "ProxQP sparse"
    np.testing.assert_allclose(sparse.input, condensed.input, atol=1e-6 * np.abs(condensed.input).max())
    np.testing.assert_allclose(sparse.cost, condensed.cost, rtol=1e-6)
    np.testing.assert_array_equal(sparse.qp_solved, condensed.qp_solved)
    assert set(sparse.solver_status) <= {"optimal", "unconstrained"}


def test_sparse_formulation_needs_proxsuite(make_case):
    with pytest.raises(ValueError, match="sparse"):
        make_case(
            reference={"kind": "hover"},
            controller={"kind": "mpc", "backend": "daqp", "formulation": "sparse"},
        )


@pytest.mark.parametrize("condensing", ["prestabilized", "plain"])
def test_the_first_input_is_the_first_variables_plus_mu_0_x(make_case, condensing):
    """Nu_0 = [I 0] exactly (u_0 = -K x_k + v_0), which the QP step's u_0 = Mu_0 x + z[:4] rests on."""
    case = make_case(controller={"kind": "mpc", "horizon": 6, "condensing": condensing})
    controller = case.controller.build()
    _, model = case_models(case)
    controller.start(model, case.reference, 0.2 * np.arange(case.samples), StepLog.empty(case.samples), None)
    nu = controller.qp.nu
    np.testing.assert_array_equal(nu[:4], np.eye(4, nu.shape[1]))


@pytest.mark.parametrize("horizon", [3, 5, 8])  # m = 7N rows: 1, 3 and 0 beyond a multiple of 4
def test_qp_vectors_are_the_sums_of_each_block_alone(make_case, horizon):
    """The QP step's g, u and l carry the bits of their expressions, g = Gx x + Gr X_ref and
    u = hi0 - L x, l = lo0 - L x, each product of its own block (BLAS's transposed product, as
    b7f2f9c computed them): a sweep's summaries then equal that commit's to the bit."""
    case = make_case(controller={"kind": "mpc", "horizon": horizon, "input_bound": 0.5})
    controller = case.controller.build()
    _, model = case_models(case)
    controller.start(model, case.reference, 0.2 * np.arange(case.samples), StepLog.empty(case.samples), None)
    qp, maps = controller.qp, controller.maps
    rng = np.random.default_rng(horizon)
    for k in range(3):
        x = rng.normal(size=12)
        g, lower, upper = controller.qp_vectors(k, x)
        bound_rows = dgemv(1.0, qp.bound_x.T, x, trans=1)  # L x, the rows of L alone
        np.testing.assert_array_equal(g, dgemv(1.0, qp.grad_x.T, x, trans=1) + maps.gradient_offsets[k])
        np.testing.assert_array_equal(upper, qp.upper0 - bound_rows)
        np.testing.assert_array_equal(lower, qp.lower0 - bound_rows)
