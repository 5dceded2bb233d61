"""Work cases share is done once per process: the hover model per (vehicle, sample time), the
condensed QP per MPC problem, the step maps per (QP, reference, sample times), the weights per
(weighting, model) (and the DARE, as before). Sharing it changes no bit of any result."""

import sys
import threading
from dataclasses import dataclass

import numpy as np
import pytest

from quadstudy.controllers.mpc import problem, steps
from quadstudy.controllers.mpc.condensing import CONDENSED
from quadstudy.controllers.mpc.steps import STEP_MAPS
from quadstudy.run.simulate import simulate
from quadstudy.vehicle.model import HOVER_MODELS

LOGGED = ("state", "input", "cost", "stage_cost", "active_constraints", "solver_iterations", "qp_solved")


def clear_caches() -> None:
    HOVER_MODELS.clear()
    CONDENSED.clear()
    STEP_MAPS.clear()
    problem._RICCATI.clear()
    problem.WEIGHTS.clear()


@pytest.fixture
def cases(make_case):
    """Two vehicles, two horizons, both condensings, two backends, a gust: 16 cases, 4 models and 8
    QPs to share; on the m = 2 kg path the constraints bite (QP steps, warm starts)."""
    built = []
    for mass in (2.0, 3.0):
        for horizon in (4, 6):
            for condensing in ("prestabilized", "plain"):
                for backend in ("proxsuite", "daqp"):
                    built.append(
                        make_case(
                            parameters={"mass": mass},
                            reference={"kind": "path3d"},
                            duration=4.0,
                            disturbances=[
                                {
                                    "kind": "pulse",
                                    "direction": [1, 0, 0],
                                    "magnitude": 0.1,
                                    "units": "weight",
                                    "start": 1.0,
                                    "end": 2.0,
                                }
                            ],
                            controller={
                                "kind": "mpc",
                                "horizon": horizon,
                                "condensing": condensing,
                                "backend": backend,
                            },
                        )
                    )
    return built


def test_cases_share_models_and_qps_and_give_the_same_bits_without_them(cases):
    alone = []
    for case in cases:  # every case computes its own model, QP and DARE
        clear_caches()
        alone.append(simulate(case))
    clear_caches()
    shared = [simulate(case) for case in cases]
    assert len(HOVER_MODELS) == 2  # one per vehicle (the MPC models the plant's)
    assert len(CONDENSED) == 8  # one per (vehicle, horizon, condensing); both backends share it
    assert len(STEP_MAPS) == 8  # one reference and duration: one per QP
    assert len(problem.WEIGHTS) == 2  # one weighting, one per model
    assert any(np.any(trajectory.qp_solved) for trajectory in shared)
    for own, common in zip(alone, shared, strict=False):
        assert own.solver_status == common.solver_status
        for name in LOGGED:
            np.testing.assert_array_equal(getattr(own, name), getattr(common, name), err_msg=name)


def test_shared_arrays_are_read_only(cases):
    simulate(cases[0])
    model = next(iter(HOVER_MODELS.values()))
    qp = next(iter(CONDENSED.values()))
    _, maps, _ = next(iter(STEP_MAPS.values()))
    shared = (model.ad, model.bd, qp.hessian, qp.constraints, qp.unc_x, qp.shift_primal.source)
    shared += next(iter(problem.WEIGHTS.values()))[1]
    for array in (*shared, maps.offsets, maps.qp_offsets, maps.windows, maps.references):
        with pytest.raises(ValueError):
            array[...] = 0.0


def test_step_maps_are_shared_only_between_equal_references_and_times(make_case):
    """Another reference, another duration or another QP gets maps of its own."""
    clear_caches()
    hover = make_case(reference={"kind": "hover", "position": [0.0, 0.0, 1.0]}, duration=2.0)
    for case in (
        hover,
        make_case(reference={"kind": "hover", "position": [0.0, 0.0, 1.0]}, duration=2.0, seed=3),
        make_case(reference={"kind": "hover", "position": [0.0, 0.0, 2.0]}, duration=2.0),
        make_case(reference={"kind": "hover", "position": [0.0, 0.0, 1.0]}, duration=3.0),
        make_case(
            reference={"kind": "hover", "position": [0.0, 0.0, 1.0]},
            duration=2.0,
            controller={"kind": "mpc", "horizon": 7},
        ),
    ):
        simulate(case)
    assert len(STEP_MAPS) == 4


def test_weights_are_shared_only_between_equal_weightings_and_models(make_case):
    """Another q, r, terminal or cost, or another model (a mass), gets weights of its own; the same
    arrays come back for the same."""
    clear_caches()
    specs = [{}, {"q": 10.0}, {"r": 2.0}, {"terminal": "stage"}, {"cost": "state"}]
    cases = [make_case(controller={"kind": "mpc", "horizon": 4, **spec}, duration=0.4) for spec in specs]
    cases.append(make_case(controller={"kind": "mpc", "horizon": 4}, duration=0.4, parameters={"mass": 3.0}))
    for case in cases:
        simulate(case)
    assert len(problem.WEIGHTS) == len(cases)
    model = next(iter(HOVER_MODELS.values()))
    first = problem.weights(cases[0].controller, model)
    assert all(a is b for a, b in zip(first, problem.weights(cases[0].controller, model), strict=True))
    assert not np.array_equal(first[0], problem.weights(cases[1].controller, model)[0])


@dataclass(frozen=True)
class _Maps:
    array: np.ndarray


def test_step_maps_added_from_two_threads_at_once(monkeypatch):
    """Cases computed in threads of one process (Dask workers) add step maps at the same time: the
    cache's size is summed over a copy of its entries, not over the dict another thread changes."""
    monkeypatch.setattr(steps, "STEP_MAPS", {})
    monkeypatch.setattr(steps, "_built_maps", lambda *case: _Maps(np.zeros(1)))
    qps, errors, interval = [object() for _ in range(1000)], [], sys.getswitchinterval()

    def add(first: int) -> None:
        try:
            for qp in qps[first::2]:
                steps.case_maps(qp, "reference", np.zeros(1), 0.1, False)
        except RuntimeError as error:
            errors.append(error)

    threads = [threading.Thread(target=add, args=(first,)) for first in (0, 1)]
    sys.setswitchinterval(1e-6)  # a thread switch at nearly every bytecode
    try:
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        sys.setswitchinterval(interval)
    assert not errors and len(steps.STEP_MAPS) == len(qps)
