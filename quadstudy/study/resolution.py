"""Effective parameters, resolved once per case: what the study file leaves to defaults or to rules
("hover") becomes the number that applies, so that a case (and its log) says which vehicle flew, which
vehicle the controller modelled and what bound held, and no reader has to re-derive them.

- ``parameters``: the plant's vehicle, Table 1 (``QuadParams``) with the study's overrides applied.
- MPC ``model_parameters``: the controller's model vehicle, the plant's with the MPC's overrides.
- MPC ``input_bound``: |u_i| in N; ``hover`` = m g / 4 of the controller's model (SPEC section 2).
"""

from __future__ import annotations

from dataclasses import asdict
from functools import lru_cache

from quadstudy.vehicle.params import ParameterOverrides, QuadParams


@lru_cache(maxsize=1024)
def full_overrides(params: QuadParams) -> ParameterOverrides:
    """Every parameter of ``params`` as an override (no field left to a default: the principal
    inertias written out even when all equal ``inertia``; ``vehicle`` is left out, its numbers are in).
    Cached (both are frozen): a study's cases share a few vehicles, and ``asdict`` per case was most
    of the time of validating 200,000 cases."""
    return ParameterOverrides(**{**asdict(params), "principal_inertias": params.principal_inertia})


def resolve_controller(controller, plant: QuadParams):
    """The controller spec with its model vehicle (MPC) and its input bound resolved: ``hover`` is
    m g / 4 of the vehicle the controller models (the MPC's model, a PID's plant)."""
    update, model = {}, plant
    if controller.kind == "mpc":
        model = controller.model_parameters.apply(plant)
        update["model_parameters"] = full_overrides(model)
    if getattr(controller, "input_bound", None) == "hover":
        update["input_bound"] = model.hover_thrust_per_rotor
    return controller.model_copy(update=update) if update else controller


def resolved_fields(parameters: ParameterOverrides, controller) -> dict:
    """The case fields that resolution fills in, from the case's ``parameters`` and ``controller``."""
    plant = parameters.apply(QuadParams())
    return {"parameters": full_overrides(plant), "controller": resolve_controller(controller, plant)}
