"""Write a large sweep study: random disturbances crossed with MPC horizons (a study file is data,
so a sweep generator only writes YAML; `quadstudy run` does the rest).

    python scripts/make_sweep.py --disturbances 250 --horizons 3-10 > /tmp/sweep.yaml   # 2,000 cases
    quadstudy run /tmp/sweep.yaml --jobs 2 --out /tmp/batch-results

The same --seed gives the same file. Each disturbance is one random force of a random kind (pulse,
step, sine or impulse) with a random direction, magnitude (in multiples of the weight m g), and
timing inside the case's duration; the vehicle hovers at (0, 0, 1) from the start.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import yaml


def random_force(rng: np.random.Generator, duration: float) -> dict:
    kind = str(rng.choice(["pulse", "step", "sine", "impulse"]))
    direction = rng.normal(size=3)
    force = {
        "kind": kind,
        "direction": [round(float(v), 4) for v in direction / np.linalg.norm(direction)],
        "magnitude": round(float(rng.uniform(0.02, 0.3)), 4),
        "units": "weight",
    }
    start = round(float(rng.uniform(0.0, 0.6 * duration)), 2)
    if kind == "pulse":
        force.update(start=start, end=round(start + float(rng.uniform(0.2, 0.3 * duration)), 2))
    elif kind == "step":
        force.update(start=start)
    elif kind == "sine":
        force.update(
            start=start,
            frequency=round(float(rng.uniform(0.1, 2.0)), 3),
            phase=round(float(rng.uniform(0, 2 * np.pi)), 3),
        )
    else:
        force.update(time=start, magnitude=round(float(rng.uniform(0.01, 0.1)), 4))  # m g s
    return force


def sweep(disturbances: int, horizons: list[int], duration: float, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "study": f"sweep_{disturbances * len(horizons)}",
        "description": f"{disturbances} random disturbances x MPC horizons {horizons[0]}..{horizons[-1]} "
        f"(scripts/make_sweep.py --seed {seed})",
        "base": {
            "duration": duration,
            "parameters": {"mass": 2.0},
            "initial_state": {"z": 1.0},
            "reference": {"kind": "hover", "position": [0.0, 0.0, 1.0]},
            "controller": {"kind": "mpc"},
            "may_diverge": True,
            "divergence_limit": 100.0,
        },
        "matrix": {
            "disturbance": [
                {"label": f"d{i:04d}", "forces": [random_force(rng, duration)]} for i in range(disturbances)
            ],
            "horizon": horizons,
        },
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--disturbances", type=int, default=250)
    parser.add_argument("--horizons", default="3-10", help="first-last (inclusive)")
    parser.add_argument("--duration", type=float, default=5.0, help="s, a whole number of 0.2 s samples")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    first, last = (int(v) for v in args.horizons.split("-"))
    yaml.safe_dump(
        sweep(args.disturbances, list(range(first, last + 1)), args.duration, args.seed),
        sys.stdout,
        sort_keys=False,
        default_flow_style=None,
        width=120,
    )


if __name__ == "__main__":
    main()
