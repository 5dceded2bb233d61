"""The compiled MPC step (``controllers/mpc/kernel.py``, ``_kernel.c``) against the Python step it
replaces: the same arithmetic, so the same bits, on every kind of step."""

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from compilers import c_compiler

from quadstudy.controllers.base import StepLog
from quadstudy.controllers.mpc import controller as mpc_controller
from quadstudy.controllers.mpc.kernel import COMPILED, StepKernel, compiled_kernel, python_kernel
from quadstudy.run.bench import bench_case
from quadstudy.run.simulate import case_models, simulate
from quadstudy.vehicle.model import N_INPUTS as N_U

needs_compiled = pytest.mark.skipif(not COMPILED, reason="installed without the compiled step")

#: The logged fields a step writes.
STEP_FIELDS = ("state", "input", "solver_iterations", "cost", "qp_solved", "active_constraints", "stage_cost")

CASES = {
    # the bench's path case: shortcut and QP steps, daqp and proxsuite, both masses
    "path daqp N5 m20": lambda make_case: bench_case("daqp", 5, 120, 20.0),
    "path daqp N10 m2": lambda make_case: bench_case("daqp", 10, 120, 2.0),
    "path proxsuite N8 m2": lambda make_case: bench_case("proxsuite", 8, 80, 2.0),
    # the plain condensing's box rows (u_i = v_i), some near their bounds
    "box rows": lambda make_case: make_case(
        reference={"kind": "step", "axis": "x", "value": 2.0},
        controller={"kind": "mpc", "horizon": 6, "condensing": "plain", "input_bound": 0.5},
        duration=4.0,
    ),
    # every step through the QP
    "no shortcut": lambda make_case: make_case(
        reference={"kind": "step", "axis": "x", "value": 2.0},
        controller={"kind": "mpc", "horizon": 5, "shortcut": False, "backend": "daqp"},
        duration=4.0,
    ),
    # no constraint rows at all: every step is the unconstrained minimiser
    "unconstrained": lambda make_case: make_case(
        reference={"kind": "step", "axis": "x", "value": 2.0},
        controller={"kind": "mpc", "horizon": 7, "input_bound": None, "angle_bounds": None},
        duration=4.0,
    ),
}


def python_step(monkeypatch):
    monkeypatch.setattr(mpc_controller, "compiled_kernel", lambda *args: None)


@pytest.mark.skipif(c_compiler() is None, reason="no C compiler: the package has the Python step only")
def test_the_installation_has_the_compiled_step():
    """``pip install`` builds it where a C compiler is found (setup.py): on CI's machine it must. (Not
    under ``needs_compiled``: the build is optional, so a failed build would otherwise skip every test
    of the compiled step.)"""
    assert COMPILED, (
        "a C compiler is found but the step is not compiled: pip install -e ., or setup.py build_ext"
    )


@needs_compiled
@pytest.mark.parametrize("name", list(CASES))
def test_compiled_and_python_steps_agree_to_the_bit(make_case, monkeypatch, name):
    case = CASES[name](make_case)
    compiled = simulate(case)
    python_step(monkeypatch)
    python = simulate(case)
    assert compiled.status == python.status
    assert compiled.solver_status == python.solver_status
    for field in STEP_FIELDS:
        np.testing.assert_array_equal(getattr(compiled, field), getattr(python, field), err_msg=field)
    if name.startswith("path"):  # both kinds of step were taken
        assert 0 < compiled.qp_solved.sum() < compiled.samples
    if name == "box rows":
        assert compiled.active_constraints.any()


def started(case, monkeypatch=None):
    if monkeypatch is not None:
        python_step(monkeypatch)
    controller = case.controller.build()
    _, model = case_models(case)
    times = case.sample_time * np.arange(case.samples)
    controller.start(model, case.reference, times, StepLog.empty(case.samples), np.zeros(12))
    return controller


@needs_compiled
@pytest.mark.parametrize("horizon", [3, 5, 8])  # m = 7N rows: 1, 3 and 0 beyond a multiple of 4
def test_the_kernel_writes_the_python_qp_vectors(make_case, horizon):
    case = make_case(controller={"kind": "mpc", "horizon": horizon, "input_bound": 0.5}, duration=2.0)
    controller = started(case)
    record, maps = controller.record, controller.maps
    step, solved = compiled_kernel(maps, record, controller.qp_array, len(controller.qp.bound_x), False)
    log = record.log
    rng = np.random.default_rng(horizon)
    for k in range(3):
        x = rng.normal(size=12)
        assert step(k, x) is None  # shortcut off: every step writes the QP's vectors
        written = controller.qp_array.copy()
        controller.qp_array[:] = np.nan
        controller.write_vectors(k, x)
        np.testing.assert_array_equal(written, controller.qp_array)
        np.testing.assert_array_equal(record.states[k], x)
        z = rng.normal(size=len(controller.vectors[1]))
        np.testing.assert_array_equal(solved(k, z, "optimal", 7 + k), controller.vectors[0] + z[:4])
        assert (log.status[k], log.iterations[k], log.qp_solved[k]) == ("optimal", 7 + k, True)
    assert not log.qp_solved[3:].any() and (log.iterations[3:] == 0).all()


def kernel_of(make_case):
    """(case, started controller, compiled step) of an N = 5 MPC with the shortcut on."""
    case = make_case(controller={"kind": "mpc", "horizon": 5}, duration=2.0)
    controller = started(case)
    step, _ = compiled_kernel(
        controller.maps, controller.record, controller.qp_array, len(controller.qp.bound_x), True
    )
    return case, controller, step


@needs_compiled
def test_a_shortcut_input_is_the_unconstrained_minimisers(make_case):
    _, controller, step = kernel_of(make_case)
    maps = controller.maps
    x = np.zeros(12)
    x[2] = 1e-3
    y = maps.maps_x @ x + maps.offsets[4]
    assert np.abs(y[4:]).max() <= 1.0
    np.testing.assert_allclose(step(4, x), y[:4], rtol=1e-15, atol=1e-18)


@needs_compiled
def test_bad_arguments_raise_and_name_the_array(make_case):
    case, controller, step = kernel_of(make_case)
    maps, record = controller.maps, controller.record
    with pytest.raises(IndexError):
        step(case.samples, np.zeros(12))
    with pytest.raises(ValueError, match="contiguous float64"):
        step(0, np.zeros(12, dtype=np.float32))
    arguments = [case.samples, maps.maps_x.shape[0], maps.qp_rows.shape[1], len(controller.qp.bound_x)]
    arrays = [maps.maps_x, maps.offsets, maps.thresholds, maps.first_threshold, maps.qp_rows, maps.qp_offsets]
    log = record.log
    outputs = [controller.qp_array, record.states, log.active_constraints, np.zeros((case.samples, 4))]
    outputs += [log.status, log.iterations, log.qp_solved]
    with pytest.raises(ValueError, match="offsets must be"):
        StepKernel(*arguments, arrays[0], arrays[1][:-1], *arrays[2:], *outputs, True)
    with pytest.raises(ValueError, match="maps_x must be"):
        StepKernel(*arguments, np.ascontiguousarray(arrays[0]), *arrays[1:], *outputs, True)
    with pytest.raises(ValueError, match="qp_solved must be"):
        StepKernel(*arguments, *arrays, *outputs[:-1], log.qp_solved.astype(int), True)
    read_only = log.status.copy()
    read_only.setflags(write=False)
    with pytest.raises(ValueError, match="statuses must be"):
        StepKernel(*arguments, *arrays, *outputs[:4], read_only, *outputs[5:], True)


#: A kernel whose __init__ failed half-way (sizes set; buffers, rows or scratch missing): stepping it
#: must raise, not dereference what it lacks (run in a subprocess, so that a crash fails the test).
HALF_INITIALISED = """
import numpy as np
from quadstudy.controllers.mpc.kernel import StepKernel
samples, width, qp_width, n_lower = 3, 5, 6, 1
good = [np.zeros((width, 12), order="F"), np.zeros((samples, width)), np.zeros(1), 0.5,
        np.zeros((12, qp_width), order="F"), np.zeros((samples, qp_width + n_lower)), np.zeros(qp_width + n_lower),
        np.zeros((samples, 12)), np.zeros(samples, dtype=np.int64), np.zeros((samples, 4)),
        np.full(samples, "x", dtype=object), np.zeros(samples, dtype=np.int64), np.zeros(samples, dtype=bool)]
for broken, value in ((1, np.zeros(2)), (10, list(good[10]))):  # offsets (the 2nd buffer), statuses (after all)
    kernel = StepKernel.__new__(StepKernel)
    arrays = list(good)
    arrays[broken] = value
    try:
        kernel.__init__(samples, width, qp_width, n_lower, *arrays, True)
    except ValueError:
        pass
    for call in (lambda: kernel.step(0, np.zeros(12)), lambda: kernel.solved(0, np.zeros(4), "optimal", 1)):
        try:
            call()
        except RuntimeError as error:
            assert "not initialised" in str(error)
        else:
            raise AssertionError("a half-initialised kernel stepped")
    try:
        kernel.__init__(samples, width, qp_width, n_lower, *good, True)
    except TypeError:  # initialised once
        pass
    else:
        raise AssertionError("a second __init__ was accepted")
print("refused")
"""


@needs_compiled
def test_a_kernel_whose_init_failed_refuses_to_step():
    ran = subprocess.run(
        [sys.executable, "-c", HALF_INITIALISED],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).resolve().parents[1],  # (-c: the checkout under test first on sys.path)
    )
    assert ran.returncode == 0 and ran.stdout.strip() == "refused", (ran.returncode, ran.stderr[-2000:])


@needs_compiled
@pytest.mark.parametrize("shortcut", [True, False])
def test_shortcut_test_and_active_rows_at_their_bounds(shortcut):
    """Rows exactly at, and one bit beyond, their bound and their activity threshold, NaN and inf:
    the compiled step takes the shortcut and counts the active rows where the Python step does, and
    writes no count below the first threshold (maps_x = 0: the rows y are the offsets exactly)."""
    t, t2, one_up = 1.0 - 1e-7, 1.0 - 1e-6, np.nextafter(1.0, 2.0)
    rows = [
        [0.0, 0.0, 0.0, 0.0],  # below every threshold: no count written
        [t, 0.0, 0.0, 0.0],  # at its threshold: active
        [-1.0, 0.0, 0.0, 0.0],  # at its bound: feasible, active
        [0.0, one_up, 0.0, 0.0],  # a bit beyond: the QP
        [np.nan] * 4,  # NaN (a NaN state makes every row NaN): the QP
        [1.0, -1.0, t, np.nextafter(t2, 0.0)],  # three active, the last just below its threshold
        [0.0, 0.0, 0.0, -np.inf],  # the QP
        [0.0, 0.0, 0.0, np.nextafter(t2, 0.0)],  # just below the first threshold: no count written
        [0.0, 0.0, 0.0, -t2],  # at the first threshold: active
        [t2, 0.0, 0.0, 0.0],  # at the first threshold, below its own: a count of 0 written
    ]
    samples, width = len(rows), N_U + 4
    offsets = np.hstack([np.arange(samples * N_U, dtype=float).reshape(samples, N_U) / 7, rows])
    thresholds = np.array([t, t, t, t2])
    maps = SimpleNamespace(
        maps_x=np.zeros((width, 12), order="F"),
        offsets=offsets,
        thresholds=thresholds,
        first_threshold=float(thresholds.min()),
        n_rows=4,
        qp_rows=np.zeros((12, N_U + 2), order="F"),
        qp_offsets=np.zeros((samples, N_U + 2)),
    )

    def record():
        log = SimpleNamespace(
            status=np.full(samples, "unconstrained", dtype=object),
            iterations=np.zeros(samples, dtype=np.int64),
            qp_solved=np.zeros(samples, dtype=bool),
            active_constraints=np.full(samples, -1, dtype=np.int64),  # -1: not written
        )
        return SimpleNamespace(states=np.zeros((samples, 12)), log=log)

    compiled_record, python_record = record(), record()
    step, _ = compiled_kernel(maps, compiled_record, np.zeros(N_U + 2), 0, shortcut)
    python_step, _ = python_kernel(maps, python_record, lambda k, x: None, np.zeros(N_U), shortcut)
    x = np.random.default_rng(0).normal(size=12)
    inputs = [step(k, x) for k in range(samples)]
    python_inputs = [python_step(k, x) for k in range(samples)]
    for k in range(samples):
        assert (inputs[k] is None) == (python_inputs[k] is None), k
        if inputs[k] is not None:
            np.testing.assert_array_equal(inputs[k], python_inputs[k])
    active = compiled_record.log.active_constraints
    np.testing.assert_array_equal(active, python_record.log.active_constraints)
    if shortcut:
        assert [k for k in range(samples) if inputs[k] is None] == [3, 4, 6]
        np.testing.assert_array_equal(active, [-1, 1, 1, -1, -1, 3, -1, -1, 1, 0])
    else:
        assert all(u is None for u in inputs) and (active == -1).all()
