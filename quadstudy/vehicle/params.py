"""Physical parameters of the quadrotor (the paper's Table 1), as overridable data."""

from __future__ import annotations

from dataclasses import dataclass, replace

from pydantic import BaseModel, ConfigDict, PositiveFloat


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

    @property
    def hover_thrust_per_rotor(self) -> float:
        """m g / 4 (N): what each rotor carries at hover, and the input bound of SPEC section 2."""
        return self.mass * self.gravity / 4.0

    @property
    def yaw_torque_per_thrust(self) -> float:
        """K_m / K_f (m): yaw torque per newton of rotor thrust (SPEC section 1)."""
        return self.moment_coefficient / self.thrust_coefficient



class ParameterOverrides(BaseModel):
    """Study-file overrides of ``QuadParams`` (any subset; every value strictly positive)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    mass: PositiveFloat | None = None
    arm_length: PositiveFloat | None = None
    gravity: PositiveFloat | None = None
    inertia: PositiveFloat | None = None
    moment_coefficient: PositiveFloat | None = None
    thrust_coefficient: PositiveFloat | None = None

    def apply(self, params: QuadParams) -> QuadParams:
        return replace(params, **self.model_dump(exclude_none=True))
