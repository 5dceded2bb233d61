"""Effective parameters, resolved once per case: what the study file leaves to defaults or to rules
("hover") becomes the number that applies, so that a case (and its log) says which vehicle flew, which
vehicle the controller modelled and what bound held, and no reader has to re-derive them.

- ``parameters``: the plant's vehicle, Table 1 (``QuadParams``) with the study's overrides applied.
- MPC ``model_parameters``: the controller's model vehicle, the plant's with the MPC's overrides.
- MPC ``input_bound``: |u_i| in N; ``hover`` = m g / 4 of the controller's model (SPEC section 2).
- ``tracking_limit``: ``auto`` becomes the limit in m, or ``never`` in the paper's setting.
"""

from __future__ import annotations

from dataclasses import asdict
from functools import lru_cache

from quadstudy.vehicle.params import ParameterOverrides, QuadParams

#: ``tracking_limit: auto`` (the default), m, for every case but the paper's setting: the linear plant
#: with a controller designed on it (the hover MPC, whose model is that plant, or a PID). There the
#: default is no limit: two of the paper_match stability cases track the path with errors of 5.1 and
#: 10.8 m and end ``ok`` (the golden tables); a limit of a few metres would call them lost.
AUTO_TRACKING_LIMIT = 5.0


@lru_cache(maxsize=1024)
def full_overrides(params: QuadParams) -> ParameterOverrides:
    """Every parameter of ``params`` as an override (no field left to a default: the principal
    inertias written out even when all equal ``inertia``; ``vehicle`` is left out, its numbers are in).
    Cached (both are frozen): a study's cases share a few vehicles, and ``asdict`` per case was most
    of the time of validating 200,000 cases."""
    return ParameterOverrides(**{**asdict(params), "principal_inertias": params.principal_inertia})


@lru_cache(maxsize=1024)
def model_vehicle(overrides: ParameterOverrides, plant: QuadParams) -> QuadParams:
    """``overrides`` applied to ``plant``: the vehicle an MPC models. Cached (both are frozen): the cases
    of a sweep share a few, and ``apply`` (a dump and a ``dataclasses.replace``) was a quarter of the
    time of expanding a 2,000-case sweep."""
    return overrides.apply(plant)


def resolve_controller(controller, plant: QuadParams):
    """The controller spec with its model vehicle (MPC) and its input bound resolved: ``hover`` is
    m g / 4 of the vehicle the controller models (the MPC's model, a PID's plant)."""
    update, model = {}, plant
    if controller.kind == "mpc":
        model = model_vehicle(controller.model_parameters, plant)
        update["model_parameters"] = full_overrides(model)
    if getattr(controller, "input_bound", None) == "hover":
        update["input_bound"] = model.hover_thrust_per_rotor
    return controller.model_copy(update=update) if update else controller


def resolve_tracking_limit(limit, plant, controller):
    """The ``tracking_limit`` that applies (m, or ``never``): ``auto`` is ``never`` in the paper's
    setting (the linear plant flown by the hover MPC or a PID, whose model is that plant), else
    ``AUTO_TRACKING_LIMIT``; a number or ``never`` stays as given."""
    if limit != "auto":
        return limit
    paper_setting = plant == "linear" and getattr(controller, "linearization", "hover") == "hover"
    return "never" if paper_setting else AUTO_TRACKING_LIMIT


def resolved_fields(parameters: ParameterOverrides, controller, plant, tracking_limit) -> dict:
    """The case fields that resolution fills in, from the case's ``parameters``, ``controller``,
    ``plant`` and ``tracking_limit``."""
    vehicle = parameters.parameters()  # apply(QuadParams()), cached
    return {
        "parameters": full_overrides(vehicle),
        "controller": resolve_controller(controller, vehicle),
        "tracking_limit": resolve_tracking_limit(tracking_limit, plant, controller),
    }
