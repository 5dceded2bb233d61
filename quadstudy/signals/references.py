"""Output references r(t) = (x, y, z, psi) (m, rad) and their analytic velocities (SPEC section 4).

Each reference is a pydantic model (pure data, validated from the study file) with three methods:
``outputs(t) -> (n, 4)``, ``velocities(t) -> (n, 3)`` and ``accelerations(t) -> (n, 3)`` (the flatness
check's input, ``vehicle/flatness.py``) for sample times ``t`` (n,) in seconds.
The paper's ``k`` in eqs. 6.1-6.4 is time in seconds. The paper's references (step, chirp, path3d)
and hover, a circle and a figure-eight are analytic; waypoints (piecewise linear), a spline (cubic)
and a file (a CSV of samples, read when the study is loaded) pass through given points.
"""

from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, ValidationInfo, model_validator
from pydantic.json_schema import SkipJsonSchema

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

    def accelerations(self, t: np.ndarray) -> np.ndarray:
        """(n, 3) analytic accelerations (m/s^2); 0 where the reference is piecewise constant or
        linear (the impulses of its jumps and corners are left out: see ``flatness.py``)."""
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

    kind: Literal["hover"] = Field(description="selects this reference: hold one point")
    position: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="(x, y, z) held (m)")
    psi: float = Field(0.0, description="heading held (rad)")

    def outputs(self, t):
        return np.full((len(t), 4), [*self.position, self.psi])  # (np.tile costs 4x as much)


class StepReference(_Reference):
    """``initial`` (x, y, z, psi) before ``time`` (s), then ``axis`` set to ``value`` (SPEC: z_r = 1)."""

    kind: Literal["step"] = Field(description="selects this reference: a step of one output axis")
    axis: Literal["x", "y", "z", "psi"] = Field("z", description="the output that steps")
    value: float = Field(1.0, description="the axis's value from `time` on (m, or rad for psi)")
    time: float = Field(0.0, description="when the step happens (s)")
    initial: Point = Field((0.0, 0.0, 0.0, 0.0), description="(x, y, z, psi) before the step (m, rad)")

    def outputs(self, t):
        out = np.full((len(t), 4), self.initial)
        out[at_or_after(t, self.time), AXES[self.axis]] = self.value
        return out


class ChirpReference(_Reference):
    """``axis`` = offset + amplitude sin(rate t^2) (eq. 6.1: z_r = 1 + sin(0.1 t^2)); others at
    ``initial``."""

    kind: Literal["chirp"] = Field(description="selects this reference: a chirp (eq. 6.1) on one axis")
    axis: Literal["x", "y", "z", "psi"] = Field("z", description="the output that follows the chirp")
    offset: float = Field(1.0, description="the chirp's centre value (m, or rad for psi)")
    amplitude: float = Field(1.0, description="the chirp's amplitude (m, or rad for psi)")
    rate: float = Field(0.1, description="rad/s^2")
    initial: Point = Field((0.0, 0.0, 0.0, 0.0), description="(x, y, z, psi) of the other outputs (m, rad)")

    def outputs(self, t):
        out = np.full((len(t), 4), self.initial)
        out[:, AXES[self.axis]] = self.offset + self.amplitude * np.sin(self.rate * np.square(t))
        return out

    def velocities(self, t):
        vel = np.zeros((len(t), 3))
        if self.axis != "psi":
            vel[:, AXES[self.axis]] = self.amplitude * 2 * self.rate * t * np.cos(self.rate * np.square(t))
        return vel

    def accelerations(self, t):
        acc, phase = np.zeros((len(t), 3)), self.rate * np.square(t)
        if self.axis != "psi":
            acc[:, AXES[self.axis]] = (
                self.amplitude * 2 * self.rate * (np.cos(phase) - 2 * phase * np.sin(phase))
            )
        return acc


class PathReference(_Reference):
    """The 3-D path of eqs. 6.2-6.4: x = a sin t, y = t cos t, z = c t (a = 5, c = 1), psi = 0."""

    kind: Literal["path3d"] = Field(description="selects this reference: the 3-D path of eqs. 6.2-6.4")
    x_amplitude: float = Field(5.0, description="a in x = a sin t (m)")
    climb_rate: float = Field(1.0, description="c in z = c t (m/s)")

    def outputs(self, t):
        t = np.asarray(t, dtype=float)
        return np.column_stack(
            [self.x_amplitude * np.sin(t), t * np.cos(t), self.climb_rate * t, np.zeros_like(t)]
        )

    def velocities(self, t):
        t = np.asarray(t, dtype=float)
        return np.column_stack(
            [self.x_amplitude * np.cos(t), np.cos(t) - t * np.sin(t), np.full_like(t, self.climb_rate)]
        )

    def accelerations(self, t):
        t = np.asarray(t, dtype=float)
        return np.column_stack(
            [-self.x_amplitude * np.sin(t), -2 * np.sin(t) - t * np.cos(t), np.zeros_like(t)]
        )


class CircleReference(_Reference):
    """A horizontal circle, climbing: x = c_x + radius cos(rate t), y = c_y + radius sin(rate t),
    z = c_z + climb_rate t, psi = 0 (m, rad/s; it starts at (c_x + radius, c_y, c_z))."""

    kind: Literal["circle"] = Field(description="selects this reference: a horizontal circle, climbing")
    radius: PositiveFloat = Field(1.0, description="m")
    rate: float = Field(0.5, description="angular rate (rad/s); negative: clockwise seen from above")
    centre: tuple[float, float, float] = Field((0.0, 0.0, 1.0), description="(x, y, z) of the centre (m)")
    climb_rate: float = Field(0.0, description="dz/dt (m/s)")

    def outputs(self, t):
        t = np.asarray(t, dtype=float)
        angle = self.rate * t
        cx, cy, cz = self.centre
        return np.column_stack(
            [
                cx + self.radius * np.cos(angle),
                cy + self.radius * np.sin(angle),
                cz + self.climb_rate * t,
                np.zeros_like(t),
            ]
        )

    def velocities(self, t):
        t = np.asarray(t, dtype=float)
        angle, speed = self.rate * t, self.radius * self.rate
        climb = np.full_like(t, self.climb_rate)
        return np.column_stack([-speed * np.sin(angle), speed * np.cos(angle), climb])

    def accelerations(self, t):
        """Centripetal, towards the centre: -radius rate^2 (cos(rate t), sin(rate t), 0) (the climb is
        steady)."""
        t = np.asarray(t, dtype=float)
        angle, centripetal = self.rate * t, self.radius * self.rate**2
        return np.column_stack([-centripetal * np.cos(angle), -centripetal * np.sin(angle), np.zeros_like(t)])


class Figure8Reference(_Reference):
    """A figure-eight: x = a sin(w t), y = b sin(2 w t), z = z0 + c t, psi = 0 (a = ``x_amplitude``,
    b = ``y_amplitude`` in m, w = ``rate`` in rad/s, z0 = ``height`` in m, c = ``climb_rate`` in m/s).
    One loop of the eight takes 2 pi / w seconds."""

    kind: Literal["figure8"] = Field(description="selects this reference: a figure-eight")
    x_amplitude: float = Field(2.0, description="a (m)")
    y_amplitude: float = Field(1.0, description="b (m)")
    rate: float = Field(0.5, description="w (rad/s)")
    height: float = Field(1.0, description="z0 (m)")
    climb_rate: float = Field(0.0, description="c (m/s)")

    def outputs(self, t):
        t = np.asarray(t, dtype=float)
        w = self.rate
        return np.column_stack(
            [
                self.x_amplitude * np.sin(w * t),
                self.y_amplitude * np.sin(2 * w * t),
                self.height + self.climb_rate * t,
                np.zeros_like(t),
            ]
        )

    def velocities(self, t):
        t = np.asarray(t, dtype=float)
        w = self.rate
        climb = np.full_like(t, self.climb_rate)
        x_speed, y_speed = self.x_amplitude * w * np.cos(w * t), 2 * self.y_amplitude * w * np.cos(2 * w * t)
        return np.column_stack([x_speed, y_speed, climb])

    def accelerations(self, t):
        """(-a w^2 sin(w t), -4 b w^2 sin(2 w t), 0) (the climb is steady)."""
        t = np.asarray(t, dtype=float)
        w = self.rate
        x_acc, y_acc = (
            -self.x_amplitude * w**2 * np.sin(w * t),
            -4 * self.y_amplitude * w**2 * np.sin(2 * w * t),
        )
        return np.column_stack([x_acc, y_acc, np.zeros_like(t)])


Sample = tuple[float, float, float, float, float]  # [t, x, y, z, psi] (s, m, m, m, rad)
CSV_HEADER = ("t", "x", "y", "z", "psi")
POINTS_HELP = "[t (s), x, y, z (m), psi (rad)] per point, t strictly increasing"


def _increasing_times(points: list[Sample], what: str, key: str = "points") -> None:
    """ValueError naming the first entry (``key[index]``) whose time does not increase."""
    for index in range(1, len(points)):
        if points[index][0] <= points[index - 1][0]:
            raise ValueError(
                f"{what} times must increase strictly: {key}[{index}] t = {points[index][0]:g} "
                f"follows t = {points[index - 1][0]:g}"
            )


def _table(points: list[Sample]) -> tuple[np.ndarray, np.ndarray]:
    """(times (n,), values (n, 4)) of [t, x, y, z, psi] points."""
    table = np.asarray(points, dtype=float)
    return table[:, 0], table[:, 1:]


def linear_outputs(times: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Straight lines between the points, held before the first and after the last: (n, 4)."""
    return np.column_stack([np.interp(t, times, values[:, i]) for i in range(values.shape[1])])


def linear_velocities(times: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Each segment's slope of x, y, z (0 outside the points): (n, 3)."""
    vel = np.zeros((len(t), 3))
    if len(times) < 2:
        return vel
    slopes = np.diff(values[:, :3], axis=0) / np.diff(times)[:, None]
    segment = np.searchsorted(times, t, side="right") - 1
    inside = (segment >= 0) & (segment < len(slopes))
    vel[inside] = slopes[segment[inside]]
    return vel


def cubic_spline(points: list[Sample], boundary: str):
    """scipy's ``CubicSpline`` through [t, x, y, z, psi] points (``boundary`` its ``bc_type``)."""
    from scipy.interpolate import CubicSpline

    return CubicSpline(*_table(points), axis=0, bc_type=boundary)


def spline_samples(spline, t: np.ndarray, order: int = 0) -> np.ndarray:
    """The ``order``-th derivative of a ``cubic_spline`` at ``t`` (n,) s. Order 0: the outputs (n, 4),
    held before the first point and after the last; order 1 (velocities, m/s) or 2 (accelerations,
    m/s^2): of x, y, z (n, 3), 0 outside the points."""
    t = np.asarray(t, dtype=float)
    first, last = spline.x[0], spline.x[-1]
    clipped = np.clip(t, first, last)
    if order == 0:
        return spline(clipped)
    inside = (t >= first) & (t <= last)
    return np.where(inside[:, None], spline(clipped, order)[:, :3], 0.0)


class WaypointReference(_Reference):
    """Piecewise-linear through ``points`` = [[t, x, y, z, psi], ...] (t increasing), held after the last.
    Its acceleration is 0 between the points (the base's ``accelerations``): the corners' impulses are
    left out of the flatness check."""

    kind: Literal["waypoints"] = Field(description="selects this reference: lines between timed points")
    points: list[Sample] = Field(min_length=1, description=POINTS_HELP)

    @model_validator(mode="after")
    def _times_increase(self):
        _increasing_times(self.points, "waypoint")
        return self

    def outputs(self, t):
        return linear_outputs(*_table(self.points), t)

    def velocities(self, t):
        return linear_velocities(*_table(self.points), t)


class SplineReference(_Reference):
    """A cubic spline through ``points`` = [[t, x, y, z, psi], ...] (t increasing), velocities its
    derivative; held before the first point and after the last."""

    kind: Literal["spline"] = Field(description="selects this reference: a cubic spline through timed points")
    points: list[Sample] = Field(min_length=2, description=POINTS_HELP)
    boundary: Literal["clamped", "natural", "not-a-knot"] = Field(
        "clamped",
        description="end conditions: clamped (zero velocity at the first and last point), natural "
        "(zero acceleration there) or not-a-knot (scipy's CubicSpline bc_type)",
    )

    @model_validator(mode="after")
    def _times_increase(self):
        _increasing_times(self.points, "spline point")
        return self

    @cached_property
    def spline(self):
        """The ``cubic_spline`` through ``points``, built once."""
        return cubic_spline(self.points, self.boundary)

    def outputs(self, t):
        return spline_samples(self.spline, t)

    def velocities(self, t):
        return spline_samples(self.spline, t, 1)

    def accelerations(self, t):
        return spline_samples(self.spline, t, 2)


class FileReference(_Reference):
    """A trajectory read from a CSV file (header ``t,x,y,z,psi``; s, m, rad), interpolated linearly
    or by a cubic spline (not-a-knot) and held before the first and after the last sample. Linear: the
    acceleration is 0 between samples (the corners' impulses are left out of the flatness check); cubic:
    the spline's second derivative between the first and last sample, 0 outside.

    The samples are read when the study is loaded (``path`` relative to the study file: validation
    context ``{"directory": ...}``, else the working directory) and kept in ``samples``, so the
    case definition says exactly what the case tracked and needs no file to run again."""

    kind: Literal["file"] = Field(description="selects this reference: timed samples read from a CSV file")
    path: str = Field(description="CSV file with the header t,x,y,z,psi, relative to the study file")
    interpolation: Literal["linear", "cubic"] = Field(
        "linear", description="between samples: straight lines, or a cubic spline (not-a-knot)"
    )
    samples: SkipJsonSchema[list[Sample]] = Field(
        default_factory=list, description="the file's rows, read on loading (not written in study files)"
    )

    @model_validator(mode="before")
    @classmethod
    def _read_samples(cls, data: Any, info: ValidationInfo) -> Any:
        if not isinstance(data, dict) or data.get("samples") or not isinstance(data.get("path"), str):
            return data
        directory = Path((info.context or {}).get("directory", "."))
        return {**data, "samples": read_reference_csv(directory / data["path"])}

    @model_validator(mode="after")
    def _enough_samples(self):
        _increasing_times(self.samples, f"{self.path} sample", "samples")
        if self.interpolation == "cubic" and len(self.samples) < 2:
            raise ValueError(f"{self.path}: cubic interpolation needs at least 2 samples")
        return self

    @cached_property
    def spline(self):
        """The not-a-knot ``cubic_spline`` through ``samples``, built once (used when cubic)."""
        return cubic_spline(self.samples, "not-a-knot")

    def outputs(self, t):
        if self.interpolation == "cubic":
            return spline_samples(self.spline, t)
        return linear_outputs(*_table(self.samples), t)

    def velocities(self, t):
        if self.interpolation == "cubic":
            return spline_samples(self.spline, t, 1)
        return linear_velocities(*_table(self.samples), t)

    def accelerations(self, t):
        if self.interpolation == "cubic":
            return spline_samples(self.spline, t, 2)
        return super().accelerations(t)


def read_reference_csv(path: Path) -> list[list[float]]:
    """The rows of a reference CSV: header ``t,x,y,z,psi``, then five finite numbers per line with
    times strictly increasing; blank lines and lines starting with '#' are skipped. ValueError names
    the file and line of the first problem."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f"cannot read {path}: {getattr(error, 'strerror', None) or error}") from None
    lines = [
        (number, line.strip())
        for number, line in enumerate(text.splitlines(), 1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise ValueError(f"{path}: empty; expected the header {','.join(CSV_HEADER)} and one line per sample")
    number, header = lines[0]
    if tuple(name.strip() for name in header.split(",")) != CSV_HEADER:
        raise ValueError(f"{path}:{number}: header {header!r}; expected {','.join(CSV_HEADER)}")
    rows = []
    for number, line in lines[1:]:
        try:
            row = [float(cell) for cell in line.split(",")]
        except ValueError:
            raise ValueError(f"{path}:{number}: {line!r} is not five numbers") from None
        if len(row) != len(CSV_HEADER) or not all(math.isfinite(value) for value in row):
            raise ValueError(f"{path}:{number}: {line!r}: expected five finite numbers")
        if rows and row[0] <= rows[-1][0]:
            raise ValueError(f"{path}:{number}: t = {row[0]:g} does not increase (previous {rows[-1][0]:g})")
        rows.append(row)
    if not rows:
        raise ValueError(f"{path}: no samples after the header")
    return rows


Reference = Annotated[
    HoverReference
    | StepReference
    | ChirpReference
    | PathReference
    | CircleReference
    | Figure8Reference
    | WaypointReference
    | SplineReference
    | FileReference,
    Field(discriminator="kind"),
]
