"""The linear plant's interval: its buffered products give the bits of the plain expression."""

import numpy as np
import pytest

from quadstudy.run.simulate import case_models
from quadstudy.vehicle.plants import LinearPlant, interval_maps


@pytest.mark.parametrize("controller", [{"kind": "mpc"}, {"kind": "pid"}])
def test_advance_is_the_plain_products_of_the_interval_maps_to_the_bit(make_case, controller):
    """``advance`` of the MPC's plant (no law) and of the continuous PID's (a law with one controller
    state) equals a [x; c] + b [u; rate; force] by ``@`` and a new concatenation, bit for bit
    (signed zeros included), for states and inputs over sixteen decades, step after step."""
    case = make_case(parameters={"mass": 2.0}, controller=controller)
    model, _ = case_models(case)
    law = case.controller.build().law
    plant, (a, b) = LinearPlant(model, law), interval_maps(model, law)
    nc = a.shape[0] - 12
    rng = np.random.default_rng(11)
    for _ in range(2000):
        state = rng.normal(size=12 + nc) * 10.0 ** rng.integers(-8, 8, 12 + nc)
        state[rng.random(12 + nc) < 0.2] = -0.0
        u, rate, force = rng.normal(size=4), rng.normal(size=nc), rng.normal(size=3)
        expected = a @ state + b @ np.concatenate([u, rate, force])
        assert plant.advance(state, u, rate, force).tobytes() == expected.tobytes()
