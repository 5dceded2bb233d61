"""What a reference asks of the vehicle, by differential flatness, against what the vehicle has.

A quadrotor's position and yaw are flat outputs: along a reference (x, y, z, psi)(t) with acceleration
a(t), the thrust it needs is T = m |a + g e_z| (eqs. 2.1-2.3 with the thrust along the body z axis),
and the thrust axis b = (a + g e_z) / |a + g e_z| fixes the roll and pitch (eq. 2.10 with psi = psi_r):
rotating b by -psi gives (cos phi sin theta, -sin phi, cos phi cos theta). The vehicle has a total
thrust in [m g - 4 b_u, m g + 4 b_u] for a per-rotor bound |u_i| <= b_u on the deviations from hover
(Table 1's b_u = m g / 4: 0 to 2 m g) and the angle bounds |phi|, |theta| of the MPC (SPEC section 2).

The check is on the reference alone (a smooth one: a step or a waypoint corner asks for an impulse,
which ``accelerations`` of those references leaves out), on a grid ``GRID_PER_SAMPLE`` times finer
than the sample time. Torque limits and the time it takes to turn are not part of it: a reference
that passes may still be out of reach, one that fails is out of reach for sure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRID_PER_SAMPLE = 20


@dataclass(frozen=True)
class Demand:
    """The reference's needs on a time grid (n,): thrust (N), roll phi and pitch theta (rad), and the
    vertical part of a + g e_z (m/s^2; negative: the reference falls faster than g)."""

    time: np.ndarray
    thrust: np.ndarray
    phi: np.ndarray
    theta: np.ndarray
    vertical: np.ndarray


@dataclass(frozen=True)
class Shortfall:
    """Where a reference asks for more than the vehicle has. first_s: the first time (s) it does;
    what: the limit exceeded first; peak_s, peak_g: when the thrust needed is largest and how much
    (in m g); available_g: the most the rotors give (in m g; None: unbounded)."""

    first_s: float
    what: str
    peak_s: float
    peak_g: float
    available_g: float | None

    def describe(self) -> str:
        available = "" if self.available_g is None else f", against {self.available_g:.2f} g from the rotors"
        return (
            f"asks for more than the vehicle has from t = {self.first_s:.2f} s ({self.what}); the thrust it "
            f"needs peaks at {self.peak_g:.2f} g at t = {self.peak_s:.2f} s{available}"
        )


def demand(
    time: np.ndarray, accelerations: np.ndarray, psi: np.ndarray, mass: float, gravity: float
) -> Demand:
    """Demand along accelerations (n, 3) (m/s^2) and yaw psi (n,) (rad) at ``time`` (n,) s."""
    specific = accelerations + np.array([0.0, 0.0, gravity])
    norm = np.linalg.norm(specific, axis=1)
    axis = specific / np.maximum(norm, 1e-300)[:, None]
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)
    heading_x = cos_psi * axis[:, 0] + sin_psi * axis[:, 1]  # Rz(-psi) b: cos(phi) sin(theta)
    heading_y = -sin_psi * axis[:, 0] + cos_psi * axis[:, 1]  # -sin(phi)
    phi = -np.arcsin(np.clip(heading_y, -1.0, 1.0))
    theta = np.arctan2(heading_x, axis[:, 2])
    return Demand(time, mass * norm, phi, theta, specific[:, 2])


def shortfall(
    need: Demand,
    mass: float,
    gravity: float,
    rotor_bound: float | None,
    angle_bounds: tuple[float, float, float] | None,
) -> Shortfall | None:
    """Where ``need`` exceeds the thrust range (``rotor_bound``: |u_i| bound in N, None: unbounded)
    or the roll/pitch bounds (None: unbounded); None when it never does."""
    hover = mass * gravity
    checks = [("falls faster than g: thrust would have to point down", need.vertical < 0)]
    if rotor_bound is not None:
        checks += [
            ("thrust above the rotors' sum", need.thrust > hover + 4 * rotor_bound),
            ("thrust below the rotors' least", need.thrust < hover - 4 * rotor_bound),
        ]
    if angle_bounds is not None:
        checks += [
            ("roll beyond its bound", np.abs(need.phi) > angle_bounds[0]),
            ("pitch beyond its bound", np.abs(need.theta) > angle_bounds[1]),
        ]
    firsts = [(need.time[np.argmax(over)], what) for what, over in checks if over.any()]
    if not firsts:
        return None
    first_s, what = min(firsts)
    peak = int(np.argmax(need.thrust))
    available = None if rotor_bound is None else 1.0 + 4 * rotor_bound / hover
    return Shortfall(
        float(first_s), what, float(need.time[peak]), float(need.thrust[peak] / hover), available
    )


def fine_grid(duration: float, sample_time: float) -> np.ndarray:
    """[0, duration] at sample_time / GRID_PER_SAMPLE (s)."""
    steps = round(duration / sample_time) * GRID_PER_SAMPLE
    return np.linspace(0.0, duration, steps + 1)
