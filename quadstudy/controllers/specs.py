"""What a study file says about a controller: pydantic specs, pure data (SPEC sections 2-3 defaults).

``build()`` makes the controller a case runs; the implementations are imported only then, so reading
a study or a log loads no solver.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeFloat,
    PositiveFloat,
    PositiveInt,
    model_validator,
)

from quadstudy.backends import DEFAULT_BACKEND, REGISTRY
from quadstudy.naming import Label
from quadstudy.vehicle.params import ParameterOverrides

if TYPE_CHECKING:
    from quadstudy.controllers.base import Controller


class MPCSpec(BaseModel):
    """Study-file definition of the MPC (SPEC section 2 defaults)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["mpc"] = Field(description="selects this controller: the MPC of section 4")
    label: Label = None
    horizon: PositiveInt = Field(5, description="prediction horizon N (samples)")
    q: PositiveFloat = Field(1e3, description="output (or state) tracking weight")
    r: PositiveFloat = Field(1.0, description="input weight, R = r I_4")
    cost: Literal["output", "state"] = Field(
        "output", description="output: weight the tracking error of x, y, z, psi; state: of all 12 states"
    )
    terminal: Literal["dare", "stage", "none"] = Field(
        "dare", description="terminal weight P: dare (Riccati solution, eqs. 4.3-4.4), stage (P = Q_s), none"
    )
    velocity_reference: bool = Field(False, description="also track the reference's velocities")
    input_bound: PositiveFloat | Literal["hover"] | None = Field(
        "hover", description="|u_i| bound in N; 'hover' = m g / 4; null = unconstrained"
    )
    angle_bounds: tuple[PositiveFloat, PositiveFloat, PositiveFloat] | None = Field(
        (math.pi, math.pi / 2, math.pi),
        description="|phi|, |theta|, |psi| bounds (rad) on the predicted states; null: none",
    )
    backend: Literal[tuple(REGISTRY)] = Field(  # type: ignore[valid-type]
        DEFAULT_BACKEND, description="the QP solver that solves each step's problem"
    )
    solver_settings: dict[str, Any] = Field(
        default_factory=dict, description="passed to the backend (e.g. {eps_abs: 1.0e-10} for proxsuite)"
    )
    shortcut: bool = Field(True, description="take the unconstrained minimiser when it is feasible")
    condensing: Literal["prestabilized", "plain"] = Field(
        "prestabilized",
        description="plain: u_i = v_i (eqs. 4.6-4.9 as printed); prestabilized: "
        "u_i = -K x_i + v_i with the LQR gain K, the same QP in better-conditioned variables",
    )
    formulation: Literal["condensed", "sparse"] = Field(
        "condensed",
        description="sparse: solve the QP steps in the uncondensed form (states as variables, "
        "ProxQP sparse; proxsuite backend only), same answer; the shortcut stays the condensed minimiser",
    )
    fallback: Literal["shift", "hold", "zero", "soft"] = Field(
        "shift",
        description="input when the QP fails; soft: the QP with slack-penalised angle bounds (soft.py)",
    )
    model_parameters: ParameterOverrides = Field(
        default_factory=ParameterOverrides,
        description="the MPC's own model: changes to the plant's "
        "parameters (a model mismatch); empty: the plant's",
    )
    linearization: Literal["hover", "trajectory"] = Field(
        "hover",
        description="hover: the model linearised at hover (the paper's); trajectory: the nonlinear model "
        "linearised along the previous plan at every step (controllers/mpc/ltv.py)",
    )

    @model_validator(mode="after")
    def _sparse_needs_proxsuite(self) -> MPCSpec:
        if self.formulation == "sparse" and self.backend != "proxsuite":
            raise ValueError(f"formulation 'sparse' needs the proxsuite backend, not {self.backend!r}")
        if self.formulation == "sparse" and self.linearization == "trajectory":
            raise ValueError(
                "formulation 'sparse' is for linearization 'hover' only (the trajectory-linearised QP "
                "changes every step and is condensed)"
            )
        return self

    def build(self) -> Controller:
        if self.linearization == "trajectory":
            from quadstudy.controllers.mpc.ltv import TrajectoryMPC

            return TrajectoryMPC(self)
        from quadstudy.controllers.mpc.controller import MPCController

        return MPCController(self)


class PIDSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["pid"] = Field(description="selects this controller: the PID of section 3.1")
    label: Label = None
    kp: NonNegativeFloat = Field(20.0, description="proportional gain K_p of the z loop (N/m, per rotor)")
    ki: NonNegativeFloat = Field(0.0, description="integral gain K_i of the z loop (N/(m s), per rotor)")
    kd: NonNegativeFloat = Field(20.0, description="derivative gain K_d of the z loop (N s/m, per rotor)")
    mode: Literal["continuous", "discrete"] = Field(
        "continuous", description="continuous: acts between samples (as a Simulink block); discrete: held"
    )
    derivative: Literal["error", "measurement"] = Field("error", description="differentiate e or -z")
    loops: Literal["altitude", "position"] = Field(
        "altitude",
        description="altitude: the paper's z loop alone; position: x/y, attitude and yaw loops too "
        "(controllers/position_pid.py)",
    )
    xy_gains: tuple[NonNegativeFloat, NonNegativeFloat] = Field(
        (1.0, 1.6), description="loops: position: x/y (kp (m/s^2)/m, kd (m/s^2)/(m/s))"
    )
    attitude_gains: tuple[NonNegativeFloat, NonNegativeFloat] = Field(
        (16.0, 6.0), description="loops: position: roll and pitch (kp (rad/s^2)/rad, kd (rad/s^2)/(rad/s))"
    )
    yaw_gains: tuple[NonNegativeFloat, NonNegativeFloat] = Field(
        (4.0, 3.0), description="loops: position: heading hold (kp, kd as attitude_gains)"
    )
    max_tilt: PositiveFloat = Field(
        1.0, description="loops: position: largest roll and pitch the x/y loops ask (rad)"
    )
    input_bound: PositiveFloat | Literal["hover"] | None = Field(
        None,
        description="|u_i| clip (N) like an ESC; 'hover' = m g / 4, the default with loops: position; "
        "null = none, the default with loops: altitude (the paper's)",
    )

    @model_validator(mode="before")
    @classmethod
    def _position_loops_saturate(cls, data):
        """loops: position clips at m g / 4 unless told otherwise (resolved here: the case log says it)."""
        if isinstance(data, dict) and data.get("loops") == "position" and "input_bound" not in data:
            return {**data, "input_bound": "hover"}
        return data

    @model_validator(mode="after")
    def _altitude_loop_is_unclipped(self) -> PIDSpec:
        if self.loops == "altitude" and self.input_bound is not None:
            raise ValueError(
                "input_bound clips the position PID's rotors (loops: position); the altitude PID "
                "is the paper's, unclipped"
            )
        return self

    def build(self) -> Controller:
        if self.loops == "position":
            from quadstudy.controllers.position_pid import ContinuousPositionPID, DiscretePositionPID

            return ContinuousPositionPID(self) if self.mode == "continuous" else DiscretePositionPID(self)
        from quadstudy.controllers.pid import ContinuousPID, DiscretePID

        return ContinuousPID(self) if self.mode == "continuous" else DiscretePID(self)


ControllerSpec = Annotated[MPCSpec | PIDSpec, Field(discriminator="kind")]
