"""Output references r(t) = (x, y, z, psi) (m, rad) and their analytic velocities (SPEC section 4).

Each reference is a pydantic model (pure data, validated from the study file) with two methods:
``outputs(t) -> (n, 4)`` and ``velocities(t) -> (n, 3)`` for sample times ``t`` (n,) in seconds.
The paper's ``k`` in eqs. 6.1-6.4 is time in seconds.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from quadstudy.naming import Label
from quadstudy.signals.disturbances import at_or_after
from quadstudy.vehicle.model import N_STATES, OUTPUT_INDEX, VELOCITY_INDEX

AXES = {"x": 0, "y": 1, "z": 2, "psi": 3}
Point = tuple[float, float, float, float]


class _Reference(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    label: Label = None

    def outputs(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def velocities(self, t: np.ndarray) -> np.ndarray:
        return np.zeros((len(t), 3))

    def states(self, t: np.ndarray, with_velocity: bool = False) -> np.ndarray:
        """Reference state x_ref(t) (n, 12) of SPEC section 2: outputs placed, the rest 0
        (velocities analytic when ``with_velocity``)."""
        x_ref = np.zeros((len(t), N_STATES))
        x_ref[:, OUTPUT_INDEX] = self.outputs(t)
        if with_velocity:
            x_ref[:, VELOCITY_INDEX] = self.velocities(t)
        return x_ref


class HoverReference(_Reference):
    """A fixed point: hold ``position`` (m) with heading ``psi`` (rad)."""

    kind: Literal["hover"]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    psi: float = 0.0

    def outputs(self, t):
        return np.tile([*self.position, self.psi], (len(t), 1))


class StepReference(_Reference):
    """``initial`` (x, y, z, psi) before ``time`` (s), then ``axis`` set to ``value`` (SPEC: z_r = 1)."""

    kind: Literal["step"]
    axis: Literal["x", "y", "z", "psi"] = "z"
    value: float = 1.0
    time: float = 0.0
    initial: Point = (0.0, 0.0, 0.0, 0.0)

    def outputs(self, t):
        out = np.tile(self.initial, (len(t), 1))
        out[at_or_after(t, self.time), AXES[self.axis]] = self.value
        return out


class ChirpReference(_Reference):
    """``axis`` = offset + amplitude sin(rate t^2) (eq. 6.1: z_r = 1 + sin(0.1 t^2)); others at ``initial``."""

    kind: Literal["chirp"]
    axis: Literal["x", "y", "z", "psi"] = "z"
    offset: float = 1.0
    amplitude: float = 1.0
    rate: float = Field(0.1, description="rad/s^2")
    initial: Point = (0.0, 0.0, 0.0, 0.0)

    def outputs(self, t):
        out = np.tile(self.initial, (len(t), 1))
        out[:, AXES[self.axis]] = self.offset + self.amplitude * np.sin(self.rate * np.square(t))
        return out

    def velocities(self, t):
        vel = np.zeros((len(t), 3))
        if self.axis != "psi":
            vel[:, AXES[self.axis]] = self.amplitude * 2 * self.rate * t * np.cos(self.rate * np.square(t))
        return vel


class PathReference(_Reference):
    """The 3-D path of eqs. 6.2-6.4: x = a sin t, y = t cos t, z = c t (a = 5, c = 1), psi = 0."""

    kind: Literal["path3d"]
    x_amplitude: float = 5.0
    climb_rate: float = 1.0

    def outputs(self, t):
        t = np.asarray(t, dtype=float)
        return np.column_stack([self.x_amplitude * np.sin(t), t * np.cos(t), self.climb_rate * t, np.zeros_like(t)])

    def velocities(self, t):
        t = np.asarray(t, dtype=float)
        return np.column_stack([self.x_amplitude * np.cos(t), np.cos(t) - t * np.sin(t), np.full_like(t, self.climb_rate)])


class WaypointReference(_Reference):
    """Piecewise-linear through ``points`` = [[t, x, y, z, psi], ...] (t increasing), held after the last."""

    kind: Literal["waypoints"]
    points: list[tuple[float, float, float, float, float]] = Field(min_length=1)

    @model_validator(mode="after")
    def _times_increase(self):
        times = [p[0] for p in self.points]
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError("waypoint times must increase strictly")
        return self

    def _table(self):
        table = np.asarray(self.points, dtype=float)
        return table[:, 0], table[:, 1:]

    def outputs(self, t):
        times, values = self._table()
        return np.column_stack([np.interp(t, times, values[:, i]) for i in range(4)])

    def velocities(self, t):
        times, values = self._table()
        if len(times) < 2:
            return np.zeros((len(t), 3))
        slopes = np.diff(values[:, :3], axis=0) / np.diff(times)[:, None]
        segment = np.searchsorted(times, t, side="right") - 1
        inside = (segment >= 0) & (segment < len(slopes))
        vel = np.zeros((len(t), 3))
        vel[inside] = slopes[segment[inside]]
        return vel


Reference = Annotated[
    Union[HoverReference, StepReference, ChirpReference, PathReference, WaypointReference],
    Field(discriminator="kind"),
]
