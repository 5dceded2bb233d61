"""Physical parameters of the quadrotor (the paper's Table 1), as overridable data."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

#: Rotor i's (x, y) position in the body frame per unit arm length, and its yaw direction (+1: its
#: drag torque is +K_m/K_f per newton about body z). plus: the paper's numbering, rotor 1 at -x, 2 at
#: +y, 3 at +x, 4 at -y, which gives its pdot = l (F2 - F4) / I, qdot = l (F1 - F3) / I (eqs. 2.4-2.5);
#: x: rotorpy's (its Hummingbird), rotor 1 at (+x, +y) (front left), then clockwise seen from above.
CONFIGURATIONS = {
    "plus": ((-1.0, 0.0), (0.0, 1.0), (1.0, 0.0), (0.0, -1.0)),
    "x": tuple((sx * math.sqrt(0.5), sy * math.sqrt(0.5)) for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))),
}
ROTOR_DIRECTIONS = (1.0, -1.0, 1.0, -1.0)


@dataclass(frozen=True)
class QuadParams:
    """Quadrotor parameters, SI units. Defaults are Table 1 as printed (SPEC section 6, ``paper``).

    mass: m (kg). arm_length: l (m). gravity: g (m/s^2). inertia: I = I_xx = I_yy = I_zz (kg m^2;
    Table 1 prints the unit as m/s^2, a typo). moment_coefficient: K_m (N m s^2).
    thrust_coefficient: K_f (N s^2), the paper's "K_s" in eq. 2.17.
    """

    mass: float = 20.0
    arm_length: float = 0.2
    gravity: float = 9.81
    inertia: float = 0.18
    moment_coefficient: float = 7.5e-7
    thrust_coefficient: float = 3.13e-5
    principal_inertias: tuple[float, float, float] | None = None
    configuration: Literal["plus", "x"] = "plus"

    @property
    def hover_thrust_per_rotor(self) -> float:
        """m g / 4 (N): what each rotor carries at hover, and the input bound of SPEC section 2."""
        return self.mass * self.gravity / 4.0

    def __post_init__(self) -> None:
        """One spelling of an isotropic airframe (None), so that equal vehicles compare equal."""
        if self.principal_inertias is not None and tuple(self.principal_inertias) == (self.inertia,) * 3:
            object.__setattr__(self, "principal_inertias", None)

    @property
    def principal_inertia(self) -> tuple[float, float, float]:
        """(I_xx, I_yy, I_zz) (kg m^2)."""
        return self.principal_inertias or (self.inertia,) * 3

    @property
    def rotor_positions(self) -> tuple[tuple[float, float], ...]:
        """Rotor i's (x, y) in the body frame (m), i = 1..4 (``CONFIGURATIONS`` times the arm length)."""
        return tuple(
            (self.arm_length * x, self.arm_length * y) for x, y in CONFIGURATIONS[self.configuration]
        )

    @property
    def rotor_directions(self) -> tuple[float, ...]:
        return ROTOR_DIRECTIONS

    @cached_property
    def rotor_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_i, y_i, s_i) as (4,) arrays: rotor positions (m) and yaw directions, for the dynamics."""
        positions = np.array(self.rotor_positions)
        return positions[:, 0], positions[:, 1], np.array(ROTOR_DIRECTIONS)

    @property
    def yaw_torque_per_thrust(self) -> float:
        """K_m / K_f (m): yaw torque per newton of rotor thrust (SPEC section 1)."""
        return self.moment_coefficient / self.thrust_coefficient


#: Parameter sets a study selects with ``parameters: {vehicle: NAME}``. hummingbird: rotorpy's AscTec
#: Hummingbird (rotorpy/vehicles/hummingbird_params.py): X configuration, arm 0.17 m, rotorpy's k_eta
#: and k_m as K_f and K_m, its principal inertias (``inertia`` holds I_xx).
VEHICLES = {
    "paper": QuadParams(),
    "hummingbird": QuadParams(
        mass=0.5,
        arm_length=0.17,
        inertia=3.65e-3,
        principal_inertias=(3.65e-3, 3.68e-3, 7.03e-3),
        moment_coefficient=1.36e-7,
        thrust_coefficient=5.57e-6,
        configuration="x",
    ),
}


#: A physical parameter of a study file, in SI units: strictly positive and at most 1e9, beyond which
#: the model's products overflow (a mass of 1e308 kg made the hover thrust m g / 4 infinite, and the
#: run an internal error, where the file can be refused with its key).
MAX_PARAMETER = 1e9
Parameter = Annotated[float, Field(gt=0.0, le=MAX_PARAMETER)]


class ParameterOverrides(BaseModel):
    """Study-file overrides of ``QuadParams`` (any subset; every value strictly positive), on the
    parameter set ``vehicle`` when given. ``inertia`` alone makes the airframe isotropic."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    vehicle: Literal[tuple(VEHICLES)] | None = Field(  # type: ignore[valid-type]
        None, description="the parameter set overridden: paper (Table 1, the default) or hummingbird"
    )

    mass: Parameter | None = Field(None, description="m (kg); null: the vehicle's")
    arm_length: Parameter | None = Field(None, description="l, centre to rotor (m); null: the vehicle's")
    gravity: Parameter | None = Field(None, description="g (m/s^2); null: the vehicle's")
    inertia: Parameter | None = Field(
        None, description="I = I_xx = I_yy = I_zz (kg m^2); alone: isotropic airframe; null: the vehicle's"
    )
    moment_coefficient: Parameter | None = Field(
        None, description="K_m, rotor yaw torque per speed squared (N m s^2); null: the vehicle's"
    )
    thrust_coefficient: Parameter | None = Field(
        None, description="K_f, rotor thrust per speed squared (N s^2); null: the vehicle's"
    )
    principal_inertias: tuple[Parameter, Parameter, Parameter] | None = Field(
        None, description="(I_xx, I_yy, I_zz) (kg m^2); null: the vehicle's"
    )
    configuration: Literal["plus", "x"] | None = Field(
        None, description="plus: rotors on the body axes (the paper's); x: between them; null: the vehicle's"
    )

    def apply(self, params: QuadParams) -> QuadParams:
        changes = self.model_dump(exclude_none=True)
        base = VEHICLES[changes.pop("vehicle")] if self.vehicle else params
        if self.inertia is not None and self.principal_inertias is None:
            changes["principal_inertias"] = None
        return replace(base, **changes)

    @functools.lru_cache(maxsize=64)  # noqa: B019 - frozen and hashable: a few per study, kept on purpose
    def parameters(self) -> QuadParams:
        """The vehicle these overrides give on Table 1 (on ``vehicle`` when named); frozen, so one
        value is shared by the cases with equal overrides."""
        return self.apply(QuadParams())
