"""Every registered backend passes the same contract: same answers on the same QPs, statuses from
the shared vocabulary, an infeasible QP reported as not usable, a clear error for unknown names."""

import numpy as np
import proxsuite
import pytest

from quadstudy.backends import REGISTRY, BackendError, available_backends, make_backend
from quadstudy.backends.base import STATUSES, USABLE, QPStructure
from quadstudy.backends.proxsuite_ import DEFAULT_SETTINGS, apply_settings
from quadstudy.controllers.base import StepLog
from quadstudy.run.simulate import simulate

BACKENDS = available_backends()


def random_qp(seed: int, n: int = 8, m: int = 5, box: bool = True):
    rng = np.random.default_rng(seed)
    factor = rng.normal(size=(n, n))
    hessian = factor @ factor.T + n * np.eye(n)
    constraints = rng.normal(size=(m, n))
    g = rng.normal(size=n) * 10
    lower, upper = -rng.uniform(0.1, 1.0, m), rng.uniform(0.1, 1.0, m)
    bounds = (-np.full(n, 0.3), np.full(n, 0.3)) if box else (None, None)
    return QPStructure(hessian, constraints, box), (g, lower, upper, *bounds)


def assert_feasible(structure, vectors, z):
    """Every row and box bound holds at z (to 1e-7); optimality is checked by the comparison after."""
    g, lower, upper, lb, ub = vectors
    rows = structure.constraints @ z
    assert np.all(rows >= lower - 1e-7) and np.all(rows <= upper + 1e-7)
    if lb is not None:
        assert np.all(z >= lb - 1e-7) and np.all(z <= ub + 1e-7)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("box", [True, False])
def test_backends_agree_on_random_qps(backend, seed, box):
    structure, vectors = random_qp(seed, box=box)
    reference = make_backend("proxsuite", structure).solve(*vectors)
    result = make_backend(backend, structure).solve(*vectors)
    assert result.status in USABLE and result.status in STATUSES
    assert_feasible(structure, vectors, result.z)
    np.testing.assert_allclose(result.z, reference.z, atol=1e-7)


@pytest.mark.parametrize("backend", BACKENDS)
def test_warm_workspace_follows_new_vectors(backend):
    """The workspace is built once; later solves with other vectors give those vectors' answers."""
    structure, vectors = random_qp(0)
    solver = make_backend(backend, structure)
    solver.solve(*vectors)
    _, other = random_qp(1)
    fresh = make_backend("proxsuite", structure).solve(*other)
    np.testing.assert_allclose(solver.solve(*other).z, fresh.z, atol=1e-7)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("box", [True, False])
def test_a_bound_solve_reads_its_arrays_in_place_as_solve_does(backend, box):
    """``bind``: vectors written into the bound arrays between calls give ``solve``'s answers on them
    (DAQP's lean closure passes only g and the upper bounds after its first call: the lower bounds
    it reads in place must be the new ones), also after a ``solve`` on other arrays in between."""
    structure, first = random_qp(0, box=box)
    arrays = [None if vector is None else vector.copy() for vector in first]
    bound, at_lower = make_backend(backend, structure), 0
    solve = bound.bind(*arrays)
    for seed in (1, 2, 3):
        _, vectors = random_qp(seed, box=box)
        for array, vector in zip(arrays[:3], vectors[:3], strict=True):
            array[:] = vector
        if seed == 3:  # ``solve`` on other arrays since the last bound call
            bound.solve(*random_qp(4, box=box)[1])
        z, status, iterations, duals = solve(None)
        expected = make_backend("proxsuite", structure).solve(*arrays)
        assert status in USABLE and iterations >= 0 and duals is not None
        np.testing.assert_allclose(z, expected.z, atol=1e-7, rtol=0)
        at_lower += int(np.count_nonzero(expected.duals < 0))
    assert at_lower > 0  # some lower bound binds: a stale one would move the answer


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_qp_is_not_usable(backend):
    hessian = np.eye(2)
    constraints = np.array([[1.0, 0.0], [1.0, 0.0]])
    structure = QPStructure(hessian, constraints, False)
    result = make_backend(backend, structure).solve(
        np.zeros(2), np.array([1.0, -3.0]), np.array([2.0, -2.0]), None, None
    )
    assert result.status in STATUSES and result.status not in USABLE


def test_unknown_backend_lists_the_registered_ones():
    with pytest.raises(BackendError, match="registered: " + ", ".join(REGISTRY)):
        make_backend("gurobi", random_qp(0)[0])


@pytest.mark.parametrize("study_case", ["path", "chirp", "disturbance"])
def test_backends_agree_on_the_reference_cases(make_case, study_case):
    """SPEC section 2: tables do not depend on the backend beyond 1e-6 (m = 2 kg exercises the QP)."""
    settings = {
        "path": dict(reference={"kind": "path3d"}),
        "chirp": dict(reference={"kind": "chirp"}),
        "disturbance": dict(
            reference={"kind": "hover", "position": [0, 0, 1]},
            initial_state={"z": 1.0},
            disturbances=[
                {
                    "kind": "pulse",
                    "start": 5.0,
                    "end": 6.0,
                    "direction": [0, 1, -1],
                    "magnitude": 0.3,
                    "units": "weight",
                }
            ],
        ),
    }[study_case]
    # No shortcut: every step goes through the backend.
    controller = {"kind": "mpc", "horizon": 8, "shortcut": False}
    runs = {
        b: simulate(make_case(parameters={"mass": 2.0}, controller={**controller, "backend": b}, **settings))
        for b in BACKENDS
    }
    reference = runs["proxsuite"]
    assert np.all(reference.qp_solved)
    for backend, run in runs.items():
        np.testing.assert_allclose(
            run.input, reference.input, atol=1e-6 * np.abs(reference.input).max(), err_msg=backend
        )
        np.testing.assert_allclose(
            run.state, reference.state, atol=1e-6 * np.abs(reference.state).max() + 1e-12
        )
        np.testing.assert_allclose(run.cost, reference.cost, rtol=1e-6, atol=1e-9 * np.nanmax(reference.cost))


def test_cvxpy_compiles_once_and_never_in_the_loop(monkeypatch):
    """DPP: after the first solve, new vector values reuse the cached parametrised program; neither
    the reduction chain nor its construction runs again (spied on the problem's own objects)."""
    pytest.importorskip("cvxpy")
    structure, vectors = random_qp(0)
    backend = make_backend("cvxpy", structure)
    backend.solve(*vectors)
    problem = backend.problem
    program, calls = problem._cache.param_prog, []
    chain = problem._cache.solving_chain
    original_apply, original_construct = chain.apply, problem._construct_chain
    monkeypatch.setattr(chain, "apply", lambda *a, **k: calls.append("apply") or original_apply(*a, **k))
    monkeypatch.setattr(
        problem, "_construct_chain", lambda *a, **k: calls.append("chain") or original_construct(*a, **k)
    )
    for seed in range(1, 6):
        _, other = random_qp(seed)
        fresh = make_backend("proxsuite", structure).solve(*other)
        np.testing.assert_allclose(backend.solve(*other).z, fresh.z, atol=1e-7)
    assert calls == [] and problem._cache.param_prog is program


@pytest.mark.parametrize("solver", ["CLARABEL", "OSQP", "PROXQP"])
def test_cvxpy_solver_is_selectable_and_recorded(solver):
    cp = pytest.importorskip("cvxpy")
    if solver not in cp.installed_solvers():
        pytest.skip(f"cvxpy has no {solver} here")
    structure, vectors = random_qp(2)
    backend = make_backend("cvxpy", structure, {"solver": solver.lower()})
    result = backend.solve(*vectors)
    assert result.status in USABLE
    np.testing.assert_allclose(result.z, make_backend("proxsuite", structure).solve(*vectors).z, atol=1e-7)
    settings = backend.effective_settings()
    assert settings["solver"] == solver and settings["polish_active_set"] is True


@pytest.mark.parametrize("backend", BACKENDS)
def test_polished_answers_are_exact_kkt_points(backend):
    """Exact, not 1e-9-accurate: the answer satisfies the KKT conditions to round-off."""
    structure, vectors = random_qp(3)
    g, lower, upper, lb, ub = vectors
    result = make_backend(backend, structure).solve(*vectors)
    z, duals = result.z, result.duals
    assert duals is not None
    box = np.zeros_like(z)  # box multipliers from stationarity, then checked against the box
    stationarity = structure.hessian @ z + g + structure.constraints.T @ duals
    at_box = (np.abs(z - ub) < 1e-9) | (np.abs(z - lb) < 1e-9)
    box[at_box] = -stationarity[at_box]
    assert np.abs(stationarity + box).max() < 1e-9 * max(1.0, np.abs(g).max())
    assert np.all(box[np.abs(z - ub) < 1e-9] >= -1e-9) and np.all(box[np.abs(z - lb) < 1e-9] <= 1e-9)


def test_backend_settings_reach_the_case_log(make_case, tmp_path):
    from quadstudy.results.mcaplog import read_case_log, write_case_log

    case = make_case(
        parameters={"mass": 2.0},
        reference={"kind": "path3d"},
        duration=2.0,
        controller={"kind": "mpc", "solver_settings": {"eps_abs": 1e-10}},
    )
    trajectory = simulate(case)
    assert trajectory.solver_settings["backend"] == "proxsuite"
    write_case_log(tmp_path / "case.mcap", trajectory, case.model_dump(mode="json"), {"numpy": "x"})
    logged = read_case_log(tmp_path / "case.mcap").solver_settings
    assert (
        logged["eps_abs"] == 1e-10 and logged["eps_primal_inf"] == 1e-12 and logged["warm_start"] == "shifted"
    )


def test_proxsuite_takes_a_verified_active_set_guess_without_iterating():
    structure, vectors = random_qp(1, box=False)
    first = make_backend("proxsuite", structure).solve(*vectors)
    assert first.iterations > 0 and np.any(first.duals != 0), "the QP must have active rows"
    again = make_backend("proxsuite", structure).solve(*vectors, warm_start=(first.z, first.duals))
    assert again.iterations == 0 and again.status in USABLE
    np.testing.assert_allclose(again.z, first.z, atol=1e-12)
    unguessed = make_backend("proxsuite", structure, {"guess_active_set": False})
    rerun = unguessed.solve(*vectors)
    assert rerun.iterations > 0
    np.testing.assert_allclose(rerun.z, first.z, atol=1e-12)


def test_proxsuite_cold_solves_use_the_initial_guess_setting():
    """A study's ``initial_guess`` (ProxQP's enum by number: 0 = none) is the cold solves' guess, as
    when ProxQP was set up at construction: it changes the iterations, which the case log keeps."""
    structure, vectors = random_qp(1, box=False)
    own = {"guess_active_set": False, "polish_active_set": False}
    default = make_backend("proxsuite", structure, own).solve(*vectors)
    unguessed = make_backend("proxsuite", structure, {**own, "initial_guess": 0}).solve(*vectors)
    raw = proxsuite.proxqp.dense.QP(structure.n, 0, structure.m, False)
    apply_settings(raw.settings, {**DEFAULT_SETTINGS, "initial_guess": 0})
    raw.init(structure.hessian, vectors[0], None, None, structure.constraints, vectors[1], vectors[2])
    raw.solve()
    assert unguessed.iterations == raw.results.info.iter != default.iterations


def test_proxsuite_falls_back_on_its_previous_answer_as_a_guess():
    """The previous answer's active set (unshifted) is the second guess: a wrong shifted guess then
    costs no iterations when the active set did not move."""
    structure, vectors = random_qp(1, box=False)
    backend = make_backend("proxsuite", structure)
    first = backend.solve(*vectors)
    everything = np.ones(structure.m)  # every row at its upper bound: dependent rows, no KKT point
    again = backend.solve(*vectors, warm_start=(first.z, everything))
    assert again.iterations == 0
    np.testing.assert_allclose(again.z, first.z, atol=1e-12)


def many_active_rows(seed: int, n: int = 10, m: int = 30):
    """A random QP whose optimum has several active rows (tight bounds), and that optimum (ProxQP,
    polished, without guesses)."""
    structure, (g, lower, upper, _, _) = random_qp(seed, n=n, m=m, box=False)
    vectors = (g, lower * 0.2, upper * 0.2, None, None)
    exact = make_backend("proxsuite", structure, {"guess_active_set": False}).solve(*vectors)
    assert exact.status == "optimal" and np.count_nonzero(exact.duals) >= 3
    return structure, vectors, exact


def perturbed_guesses(exact_duals: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """Active-set guesses near the optimum's: exact, one active row missing, one inactive row too
    many, one active row at the wrong bound, random, none."""
    rng = np.random.default_rng(seed)
    exact = np.sign(exact_duals)
    active, inactive = np.flatnonzero(exact), np.flatnonzero(exact == 0)
    missing, extra, flipped = exact.copy(), exact.copy(), exact.copy()
    missing[rng.choice(active)] = 0.0
    extra[rng.choice(inactive)] = 1.0
    flipped[rng.choice(active)] *= -1.0
    return {
        "exact": exact,
        "missing": missing,
        "extra": extra,
        "flipped": flipped,
        "random": rng.choice([-1.0, 0.0, 1.0], size=len(exact)),
        "none": np.zeros(len(exact)),
    }


def test_warm_start_guesses_answer_only_with_the_optimum():
    """Whatever the guess, ``ActiveSetPolish.warm_start`` returns the exact optimum or None (and the
    exact active set always verifies); the repairs turn many near guesses into the optimum."""
    from quadstudy.backends.polish import ActiveSetPolish

    repaired = {}
    for seed in range(12):
        structure, vectors, exact = many_active_rows(seed)
        for name, guess in perturbed_guesses(exact.duals, seed).items():
            answer = ActiveSetPolish(structure).warm_start(
                *vectors, guess
            )  # no previous answer to fall back on
            if answer is not None:
                np.testing.assert_allclose(answer[0], exact.z, atol=1e-10, err_msg=f"{seed} {name}")
                np.testing.assert_allclose(answer[1], exact.duals, atol=1e-8, err_msg=f"{seed} {name}")
            repaired[name] = repaired.get(name, 0) + (answer is not None)
    assert repaired["exact"] == 12
    assert repaired["missing"] + repaired["flipped"] + repaired["none"] >= 12, repaired
    unrepaired = {
        name: ActiveSetPolish(structure).warm_start(*vectors, guess, repairs=0) is not None
        for name, guess in perturbed_guesses(exact.duals, 11).items()
    }
    assert unrepaired == {
        "exact": True,
        "missing": False,
        "extra": False,
        "flipped": False,
        "random": False,
        "none": False,
    }, "without repairs only the exact guess verifies"


def test_proxsuite_with_a_box_ignores_a_warm_start_safely():
    """ProxQP 0.8 mishandles a warm start with box constraints (see proxsuite_.py): solved cold."""
    structure, vectors = random_qp(1)
    backend = make_backend("proxsuite", structure)
    first = backend.solve(*vectors)
    again = backend.solve(*vectors, warm_start=(first.z, first.duals))
    assert again.status in USABLE
    np.testing.assert_allclose(again.z, first.z, atol=1e-12)


def test_active_set_checks_each_bound_on_its_own_scale():
    """An infinite (or huge) lower bound must not loosen the check of the finite upper one: the
    point z0 = 2 violates z0 <= 1 whatever the other side says (a review found it accepted)."""
    from quadstudy.backends.polish import ActiveSetPolish

    structure = QPStructure(np.eye(2), np.array([[1.0, 0.0]]), False)
    g = np.array([-2.0, 0.0])
    for low in (-np.inf, -1e20, -2000.0):
        lower, upper = np.array([low]), np.array([1.0])
        z, duals = ActiveSetPolish(structure).warm_start(g, lower, upper, None, None, np.zeros(1))
        np.testing.assert_allclose(z, [1.0, 0.0], atol=1e-12)
        assert duals[0] == pytest.approx(1.0)
        backend = make_backend("proxsuite", structure)
        backend.solve(np.array([-0.5, 0.0]), lower, upper, None, None)  # remembered: row 0 free
        np.testing.assert_allclose(backend.solve(g, lower, upper, None, None).z, [1.0, 0.0], atol=1e-9)


def test_equality_rows_take_a_multiplier_of_either_sign():
    """A row with l = u is an equality: the polish holds it at 'upper' and must accept a negative
    multiplier there (the optimum of min 0.5|z|^2 + z1 + z2 s.t. z1 + z2 = 0.5 has lambda = -1.25)."""
    from quadstudy.backends.polish import ActiveSetPolish

    structure = QPStructure(np.eye(2), np.array([[1.0, 1.0]]), False)
    g, bound = np.array([1.0, 1.0]), np.array([0.5])
    polisher = ActiveSetPolish(structure)
    for answer in (
        polisher(g, bound, bound, None, None, np.array([0.25, 0.25])),
        polisher.warm_start(g, bound, bound, None, None, np.array([1.0])),
    ):
        np.testing.assert_allclose(answer[0], [0.25, 0.25], atol=1e-12)
        np.testing.assert_allclose(answer[1], [-1.25], atol=1e-12)


@pytest.mark.parametrize("backend", ["cvxpy", "daqp"])
@pytest.mark.parametrize("case_id", ["stability-stage-path-N4", "stability-stage-regulate-N4"])
def test_backends_agree_step_by_step_where_the_closed_loop_is_unstable(backend, case_id):
    """In an unstable closed loop two backends' trajectories drift apart from round-off (README,
    Determinism: 1e-5 on the shipped paper_match stage/N4 cases), so there the answers are compared
    at the same states: proxsuite's logged states replayed through a controller on another backend.
    Where both solve, u_0 agrees (1e-6 of max |u|). A few steps are disputed: their QP is feasible
    only to round-off (a thin feasible set), and one backend solves it while the other calls it
    infeasible and falls back; there ProxQP alone (no guess) finds a point within 1e-9 of every
    bound, so the solving side is right to the QPs' accuracy (SPEC section 2), not wrong."""
    from pathlib import Path

    from quadstudy.run.simulate import case_models
    from quadstudy.study.definition import load_study

    study = load_study(Path(__file__).resolve().parents[1] / "studies" / "paper_match.yaml")
    case = next(case for case in study.cases if case.id == case_id)
    logged = simulate(case)
    _, model = case_models(case)
    replay = case.controller.model_copy(update={"backend": backend}).build()
    log = StepLog.empty(case.samples)
    replay.start(
        model,
        case.reference,
        case.sample_time * np.arange(case.samples),
        log,
        np.asarray(case.initial_vector()),
    )
    inputs = np.array([replay.step(k, x).u for k, x in enumerate(logged.state)])
    solved_here = np.isin(log.status[: len(inputs)], list(USABLE))
    solved_there = np.isin(logged.solver_status, list(USABLE))
    both = solved_here & solved_there
    assert logged.qp_solved[both].sum() >= 35
    np.testing.assert_allclose(inputs[both], logged.input[both], atol=1e-6 * np.abs(logged.input).max())
    disputed = np.flatnonzero(solved_here != solved_there)
    assert len(disputed) <= 8, disputed
    for k in disputed:
        g, lower, upper = replay.qp_vectors(k, logged.state[k])
        alone = make_backend("proxsuite", replay.qp.structure, {"guess_active_set": False}).solve(
            g, lower, upper, None, None
        )
        rows, scale = replay.qp.constraints @ alone.z, np.maximum(1.0, np.abs(upper))
        assert (
            alone.status == "optimal"
            and np.all((rows - upper) / scale <= 1e-9)
            and np.all((lower - rows) / scale <= 1e-9)
        )


def _shift(horizon: int, width: int):
    from quadstudy.controllers.mpc.condensing import _shift

    return _shift(horizon, [width])


def test_a_warm_start_reads_as_the_plan_shifted_and_shifts_only_what_is_read():
    from quadstudy.backends.base import _UNSET, WarmStart

    primal, dual = _shift(3, 2), _shift(3, 1)
    z, duals = np.arange(1.0, 7.0), np.array([0.5, -1.0, 2.0])
    warm = WarmStart(primal, dual).reset(z, duals, 2)
    assert warm[1].tolist() == [2.0, 0.0, 0.0] and warm._variables is _UNSET  # z not yet shifted
    shifted_z, shifted_duals = warm
    assert shifted_z.tolist() == [5.0, 6.0, 0.0, 0.0, 0.0, 0.0] and shifted_duals is warm[1]
    assert tuple(warm.reset(z, None, 0))[1] is None and warm[0] is z


@pytest.mark.parametrize("box", [False, True])
def test_daqp_starts_from_the_shifted_plan_s_active_rows(box):
    """DAQP's senses from a ``WarmStart`` shifted k stages: those of the multipliers shifted k times
    (> 0: active at the upper bound, < 0: at the lower one; the box rows free), for k = 0..3."""
    from quadstudy.backends.base import WarmStart

    n, m = 6, 6
    structure = QPStructure(np.eye(n), np.random.default_rng(0).normal(size=(m, n)), box)
    backend = make_backend("daqp", structure, {"warm_start": "shifted"})
    shift = _shift(3, 2)
    duals = np.array([0.0, -2.0, 1.0, 0.0, -0.5, 3.0])
    for shifts in range(4):
        shifted = duals
        for _ in range(shifts):
            shifted = shift(shifted)
        expected = np.where(shifted > 0, 1, np.where(shifted < 0, 3, 0))
        senses = backend._warm_sense(WarmStart(None, shift).reset(None, duals, shifts))
        assert senses.tolist() == [0] * (n if box else 0) + expected.tolist()
    assert backend._warm_sense((None, duals))[-m:].tolist() == [0, 3, 1, 0, 3, 1]
    assert not backend._warm_sense(None).any()


def test_daqp_previous_starts_its_first_solve_from_the_warm_start_it_is_given():
    """``previous`` uses DAQP's own working set, which a new backend does not have yet: its first solve
    starts from the given warm start as ``shifted`` does (the trajectory MPC makes a backend per step),
    then from its own last working set."""
    rng = np.random.default_rng(3)
    n, m = 8, 12
    structure = QPStructure(np.eye(n), rng.normal(size=(m, n)), False)
    g, upper = rng.normal(size=n) * 5, np.ones(m)
    lower = -upper
    cold = make_backend("daqp", structure, {"warm_start": "previous"}).solve(g, lower, upper, None, None)
    assert cold.status == "optimal" and cold.iterations > 1
    for mode in ("shifted", "previous"):
        warm = make_backend("daqp", structure, {"warm_start": mode}).solve(
            g, lower, upper, None, None, warm_start=(cold.z, cold.duals)
        )
        assert warm.status == "optimal" and warm.iterations < cold.iterations
        np.testing.assert_allclose(warm.z, cold.z, atol=1e-12)
    backend = make_backend("daqp", structure, {"warm_start": "previous"})
    backend.solve(g, lower, upper, None, None)
    again = backend.solve(g, lower, upper, None, None, warm_start=(np.zeros(n), np.zeros(m)))
    assert again.iterations < cold.iterations  # its own working set, not the (empty) one given
