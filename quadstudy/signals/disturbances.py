"""External forces on the airframe (world frame) and measurement noise (SPEC section 4, eq. 2.21).

A force is sampled at t_k and held over [t_k, t_k+1) (it enters the linear plant through the exact
ZOH of [0; I_3/m]); an impulse changes the velocity instantly at its sample. The controller never
sees either. Magnitudes are in newtons, or in multiples of the weight m g with ``units: weight``.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

AXIS_VECTORS = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
#: Sample times are k Ts in floating point (0.2 * 30 = 6.000000000000001): switching instants are
#: compared with this slack (s) so that a pulse on [5, 6) covers exactly the samples 5.0 ... 5.8.
TIME_SLACK = 1e-9


def at_or_after(t: np.ndarray, instant: float) -> np.ndarray:
    """t >= instant, up to ``TIME_SLACK``."""
    return np.asarray(t) >= instant - TIME_SLACK


class _Force(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    direction: Literal["x", "y", "z"] | tuple[float, float, float] = Field(
        "x", description="world axis x, y or z, or a vector [dx, dy, dz] (normalised)"
    )
    magnitude: float = Field(description="N, or multiples of m g with units: weight")
    units: Literal["newton", "weight"] = Field(
        "newton", description="newton: magnitude in N; weight: in multiples of the plant's m g"
    )

    @field_validator("direction")
    @classmethod
    def _nonzero(cls, value):
        if not isinstance(value, str) and np.linalg.norm(value) == 0:
            raise ValueError("direction must be a non-zero vector")
        return value

    def vector(self, weight: float) -> np.ndarray:
        """Unit direction times magnitude (N), (3,). ``weight`` = m g (N)."""
        direction = np.asarray(
            AXIS_VECTORS[self.direction] if isinstance(self.direction, str) else self.direction
        )
        scale = self.magnitude * (weight if self.units == "weight" else 1.0)
        return scale * direction / math.sqrt(direction.dot(direction))  # np.linalg.norm's, without its checks

    def profile(self, t: np.ndarray) -> np.ndarray:
        """Scalar shape over time (n,); the force is profile * vector."""
        raise NotImplementedError

    def force(self, t: np.ndarray, weight: float) -> np.ndarray:
        """Force held over each sample interval (n, 3), N."""
        return self.profile(t)[:, None] * self.vector(weight)  # (np.outer's products, without its calls)

    def impulse(self, t: np.ndarray, weight: float) -> np.ndarray:
        """Impulse applied at each sample (n, 3), N s (zero for forces)."""
        return np.zeros((len(t), 3))


class PulseForce(_Force):
    """On for start <= t < end (s); SPEC's disturbance rejection uses [5, 6)."""

    kind: Literal["pulse"] = Field(description="selects this force: on between start and end")
    start: float = Field(ge=0, description="when the force comes on (s)")
    end: float = Field(description="when the force goes off (s), after start")

    @model_validator(mode="after")
    def _ordered(self):
        if self.end <= self.start:
            raise ValueError("end must be greater than start")
        return self

    def profile(self, t):
        return (at_or_after(t, self.start) & ~at_or_after(t, self.end)).astype(float)


class StepForce(_Force):
    """On from ``start`` (s) onward."""

    kind: Literal["step"] = Field(description="selects this force: on from start onward")
    start: float = Field(0.0, ge=0, description="when the force comes on (s)")

    def profile(self, t):
        return at_or_after(t, self.start).astype(float)


class SineForce(_Force):
    """magnitude * sin(2 pi frequency t + phase) from ``start`` on; frequency in Hz, phase in rad."""

    kind: Literal["sine"] = Field(description="selects this force: a sinusoid from start on")
    frequency: float = Field(gt=0, description="f in magnitude sin(2 pi f t + phase) (Hz)")
    phase: float = Field(0.0, description="phase of the sinusoid (rad)")
    start: float = Field(0.0, ge=0, description="when the force comes on (s)")

    def profile(self, t):
        return np.where(at_or_after(t, self.start), np.sin(2 * np.pi * self.frequency * t + self.phase), 0.0)


class ImpulseForce(_Force):
    """An impulse of ``magnitude`` N s (or m g s) at the first sample at or after ``time``."""

    kind: Literal["impulse"] = Field(description="selects this disturbance: an impulse (N s) at one sample")
    time: float = Field(ge=0, description="applied at the first sample at or after this time (s)")

    def profile(self, t):
        return np.zeros(len(t))

    def impulse(self, t, weight):
        impulse = np.zeros((len(t), 3))
        at = np.searchsorted(t, self.time - TIME_SLACK)
        if at < len(t):
            impulse[at] = self.vector(weight)
        return impulse


Disturbance = Annotated[PulseForce | StepForce | SineForce | ImpulseForce, Field(discriminator="kind")]


class MeasurementNoise(BaseModel):
    """Zero-mean Gaussian noise w(k) (eq. 2.21) with standard deviation ``std`` on ``states``,
    added to what the controller measures; drawn from the case's seed."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    std: float = Field(gt=0, description="standard deviation, in each state's own unit (m, rad, m/s, rad/s)")
    states: list[Literal["x", "y", "z", "phi", "theta", "psi", "xdot", "ydot", "zdot", "p", "q", "r"]] = (
        Field(
            default=["x", "y", "z", "psi"],
            min_length=1,
            description="the measured states the noise is added to (default: the outputs x, y, z, psi)",
        )
    )


def sampled_forces(disturbances, t: np.ndarray, weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Sum of all disturbances at the sample times: (forces (n, 3) N, impulses (n, 3) N s). An
    impulse's force is zero, as is a force's impulse: they are not added (adding a zero, of either
    sign, changes no bit of sums from +0.0)."""
    forces, impulses = np.zeros((len(t), 3)), np.zeros((len(t), 3))
    for disturbance in disturbances:
        if isinstance(disturbance, ImpulseForce):
            impulses += disturbance.impulse(t, weight)
        else:
            forces += disturbance.force(t, weight)
    return forces, impulses
