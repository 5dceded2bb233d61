"""The study file's ``plant``: ``linear`` (default), ``nonlinear``, or rotorpy with its settings.

``rotorpy`` (the string) is ``{kind: rotorpy}``: aerodynamics and motor lag on. The paper gives no
aerodynamic or motor coefficients; the defaults are rotorpy's AscTec Hummingbird values
(rotorpy/vehicles/hummingbird_params.py), used for any airframe unless the study gives its own.
"""

from __future__ import annotations

import difflib
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, NonNegativeFloat, PositiveFloat


class Aerodynamics(BaseModel):
    """rotorpy's aerodynamic and motor coefficients (its key names in brackets), SI units."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    frame_drag: tuple[NonNegativeFloat, NonNegativeFloat, NonNegativeFloat] = Field(
        (0.5e-2, 0.5e-2, 1e-2), description="parasitic drag along body x, y, z (c_Dx, c_Dy, c_Dz), N/(m/s)^2"
    )
    rotor_drag: NonNegativeFloat = Field(1.19e-4, description="rotor drag, H force (k_d), N/(rad/s * m/s)")
    induced_inflow: NonNegativeFloat = Field(2.32e-4, description="induced inflow (k_z), N/(rad/s * m/s)")
    translational_lift: NonNegativeFloat = Field(3.39e-3, description="translational lift (k_h), N/(m/s)^2")
    flapping: NonNegativeFloat = Field(0.0, description="flapping moment (k_flap), N m/(rad/s * m/s)")
    motor_time_constant: PositiveFloat = Field(0.005, description="rotor speed lag (tau_m), s")


class RotorpyPlantSpec(BaseModel):
    """rotorpy's ``Multirotor`` as the plant (vehicle/rotorpy_.py)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["rotorpy"] = Field(description="selects this plant: rotorpy's Multirotor")
    aero: bool = Field(
        True, description="rotorpy's frame drag, rotor drag, induced inflow, translational lift"
    )
    motor_lag: bool = Field(True, description="rotor speeds follow their command with a first-order lag")
    aerodynamics: Aerodynamics = Field(
        default_factory=Aerodynamics, description="rotorpy's aerodynamic and motor coefficients (SI units)"
    )


PlantSpec = Literal["linear", "nonlinear"] | RotorpyPlantSpec
PLANT_NAMES = ("linear", "nonlinear", "rotorpy")


def plant_spec(value):
    """The ``plant`` key before validation: the string ``rotorpy`` as ``{kind: rotorpy}``; an unknown
    name is one error line (a union would give one per member)."""
    if not isinstance(value, str):
        return value
    if value not in PLANT_NAMES:
        guess = difflib.get_close_matches(value, PLANT_NAMES, n=1)
        hint = f"; did you mean {guess[0]!r}?" if guess else ""
        raise ValueError(
            f"unknown plant {value!r}: linear, nonlinear, rotorpy or {{kind: rotorpy, ...}}{hint}"
        )
    return {"kind": "rotorpy"} if value == "rotorpy" else value


def plant_label(plant: PlantSpec) -> str:
    """The plant's name in summaries: linear, nonlinear, rotorpy, rotorpy-noaero, rotorpy-nolag,
    rotorpy-ideal."""
    if isinstance(plant, str):
        return plant
    missing = [name for name, on in (("aero", plant.aero), ("lag", plant.motor_lag)) if not on]
    return "rotorpy" if not missing else "rotorpy-ideal" if len(missing) == 2 else f"rotorpy-no{missing[0]}"
