"""One fully resolved case: everything the simulator needs, as validated data (SPEC section 4 defaults)."""

from __future__ import annotations

import functools
import hashlib
import json
from typing import Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeInt,
    PositiveFloat,
    ValidationInfo,
    field_validator,
    model_validator,
)

from quadstudy.controllers import ControllerSpec, MPCSpec
from quadstudy.results.trajectory import STATE_NAMES
from quadstudy.signals.disturbances import Disturbance, MeasurementNoise
from quadstudy.signals.references import Reference, StepReference
from quadstudy.study.resolution import AUTO_TRACKING_LIMIT, resolve_tracking_limit, resolved_fields
from quadstudy.vehicle.flatness import Shortfall, demand, fine_grid, shortfall
from quadstudy.vehicle.params import ParameterOverrides, QuadParams
from quadstudy.vehicle.plant_specs import PlantSpec, plant_spec

StateName = Literal["x", "y", "z", "phi", "theta", "psi", "xdot", "ydot", "zdot", "p", "q", "r"]
#: At most this many samples per case (a guard against a typo such as sample_time: 0.00002).
MAX_SAMPLES = 1_000_000
#: duration / sample_time may differ from a whole number by this much (decimal steps such as 0.2).
GRID_TOLERANCE = 1e-9


class CaseSettings(BaseModel):
    """The settings a study file's ``base`` may give (every field has the paper's default)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # sample_time first: duration's check (a whole number of samples) reads it, and is reported at duration
    sample_time: PositiveFloat = Field(0.2, description="Ts (s)")
    duration: PositiveFloat = Field(20.0, validate_default=True, description="simulated time T (s)")
    plant: PlantSpec = Field(
        "linear", description="linear | nonlinear | rotorpy | {kind: rotorpy, aero, motor_lag}"
    )
    parameters: ParameterOverrides = Field(
        default_factory=ParameterOverrides, description="the plant: changes to Table 1 or to `vehicle`"
    )
    initial_state: dict[StateName, float] = Field(
        default_factory=dict,
        description="x(0) by state name: x y z (m), phi theta psi (rad), "
        "xdot ydot zdot (m/s), p q r (rad/s); others 0",
    )
    reference: Reference = Field(
        default_factory=lambda: StepReference(kind="step"),
        description="what the outputs track (default: the 1 m altitude step)",
    )
    controller: ControllerSpec = Field(
        default_factory=lambda: MPCSpec(kind="mpc"), description="the controller (default: the paper's MPC)"
    )
    disturbances: list[Disturbance] = Field(
        default_factory=list, description="external forces on the airframe (world frame); they add up"
    )
    noise: MeasurementNoise | None = Field(None, description="measurement noise; null: exact measurements")
    seed: NonNegativeInt = Field(0, description="seed of the case's random draws (measurement noise)")
    divergence_limit: PositiveFloat = Field(1e4, description="a state entry beyond this magnitude = diverged")
    tracking_limit: PositiveFloat | Literal["auto", "never"] = Field(
        "auto",
        description="a position error |p - p_ref| beyond this (m), after it was once within it, "
        f"= lost; 'auto': {AUTO_TRACKING_LIMIT:g} m, except in the paper's setting (linear plant, the "
        "hover MPC or a PID): never",
    )
    may_diverge: bool = Field(
        False, description="a diverged or lost case is a finding of the study, not a failure"
    )

    @field_validator("plant", mode="before")
    @classmethod
    def _plant_string(cls, value):
        return plant_spec(value)

    @field_validator("duration")
    @classmethod
    def _grid(cls, duration: float, info: ValidationInfo) -> float:
        """duration must be a whole number (>= 1) of sample times, and not more than MAX_SAMPLES."""
        sample_time = info.data.get("sample_time")
        if sample_time is None:  # sample_time itself is invalid (reported on its own)
            return duration
        steps = duration / sample_time
        if steps > MAX_SAMPLES:
            raise ValueError(f"duration / sample_time = {steps:.6g} exceeds {MAX_SAMPLES} samples")
        if round(steps) < 1 or abs(steps - round(steps)) > GRID_TOLERANCE * max(1.0, steps):
            raise ValueError(
                f"duration {duration:g} s is not a whole number of sample times of {sample_time:g} s "
                f"(duration / sample_time = {steps:.6g})"
            )
        return duration

    @property
    def samples(self) -> int:
        """K = T / Ts + 1 (101 for the paper: k = 0..100)."""
        return int(round(self.duration / self.sample_time)) + 1

    def initial_vector(self) -> list[float]:
        return [self.initial_state.get(name, 0.0) for name in STATE_NAMES]

    @property
    def position_limit(self) -> float | None:
        """The resolved ``tracking_limit`` (m), None for no limit."""
        limit = resolve_tracking_limit(self.tracking_limit, self.plant, self.controller)
        return None if limit == "never" else limit


def reference_shortfall(
    reference: Reference,
    vehicle: QuadParams,
    input_bound: float | None,
    angles: tuple[float, float, float] | None,
    duration: float,
    sample_time: float,
) -> Shortfall | None:
    """``CaseSettings.reference_shortfall`` from its inputs."""
    time = fine_grid(duration, sample_time)
    need = demand(
        time, reference.accelerations(time), reference.outputs(time)[:, 3], vehicle.mass, vehicle.gravity
    )
    return shortfall(need, vehicle.mass, vehicle.gravity, input_bound, angles)


def definition_hash(definition: dict) -> str:
    """``CaseSpec.content_hash`` of the case whose ``definition()`` this is."""
    text = json.dumps(definition, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


#: ``reference_shortfall`` once per process for each combination of its (frozen, hashable) inputs: the
#: cases of a sweep share a few references and vehicles.
_shared_shortfall = functools.lru_cache(maxsize=256)(reference_shortfall)


class CaseSpec(CaseSettings):
    """A case of a study: its settings plus where it came from (id, study, profile, axis labels)."""

    id: str
    study: str
    profile: str = "custom"
    axes: dict[str, str] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _resolve(self) -> CaseSpec:
        """Effective parameters resolved once, here (``resolution``): idempotent, so a definition read
        back from a log gives the same case."""
        for name, value in resolved_fields(
            self.parameters, self.controller, self.plant, self.tracking_limit
        ).items():
            object.__setattr__(self, name, value)
        return self

    @property
    def vehicle(self) -> QuadParams:
        """The plant's vehicle (resolved ``parameters``)."""
        return self.parameters.parameters()

    @property
    def model_vehicle(self) -> QuadParams:
        """The vehicle the controller models: the MPC's resolved ``model_parameters``, else the plant's."""
        if self.controller.kind != "mpc":
            return self.vehicle
        return self.controller.model_parameters.parameters()

    @property
    def input_bound(self) -> float | None:
        """|u_i| bound (N): the controller's resolved bound (None = unconstrained); for the altitude
        PID, m g / 4 of the plant, the bound of eq. 4.17 that it does not enforce."""
        if self.controller.kind == "pid" and self.controller.loops == "altitude":
            return self.vehicle.hover_thrust_per_rotor
        return self.controller.input_bound

    def reference_shortfall(self) -> Shortfall | None:
        """Where the reference asks for more than the vehicle has (``vehicle/flatness.py``): the
        plant's vehicle, ``input_bound`` and the MPC's angle bounds (none for another controller);
        None when it never does."""
        angles = self.controller.angle_bounds if self.controller.kind == "mpc" else None
        inputs = (self.reference, self.vehicle, self.input_bound, angles, self.duration, self.sample_time)
        try:
            return _shared_shortfall(*inputs)
        except TypeError:  # a reference with a list of points is not hashable: computed for this case
            return reference_shortfall(*inputs)

    def definition(self) -> dict:
        """The resolved case as JSON data (what its MCAP log records)."""
        return self.model_dump(mode="json")

    def content_hash(self) -> str:
        """SHA-256 of the resolved definition (canonical JSON): equal hashes, equal cases. ``run
        --resume`` reuses a log only when its recorded hash equals this."""
        return definition_hash(self.definition())
