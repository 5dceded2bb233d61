"""Study files: YAML that names a base case and a matrix of axes, expanded into cases with stable ids.

A study file is data, read with a safe loader and validated strictly (unknown keys, wrong types,
out-of-range values, repeated keys or labels) before any case runs. Errors come back as one line
each, naming the file, the key path and what was expected (``StudyError.lines``; ``validation.py``).

    study: horizon_sweep           # output folder name under results/
    description: ...
    profile: paper                 # a label carried into every case and the report
    base: {...}                    # ``CaseSettings`` fields
    matrix:                        # the cartesian product of these axes (each a non-empty list)
      horizon: [4, 5, 6]
    overrides:                     # per-controller-kind parameter changes (SPEC section 6 profiles)
      - {controller: mpc, parameters: {mass: 2.0}}
    include: [step_response.yaml]  # instead of base/matrix: run other study files as one study

Case ids are ``<study>-<label>-<label>...`` with one label per matrix axis, so they do not change
when unrelated parts of the file change. Names and labels are letters, digits, '_' and '.', so a
case id is a plain file name: nothing from a study file can point outside the results folder.

``Limits`` bounds how many cases and simulated steps a study may expand to (``quadstudy run`` refuses
more unless told ``--yes``); the upper bound is checked before expanding, so a huge matrix is refused
at once.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeInt,
    PositiveInt,
    ValidationError,
    field_validator,
)

from quadstudy.backends import REGISTRY
from quadstudy.controllers import ControllerSpec
from quadstudy.naming import Name
from quadstudy.signals.disturbances import Disturbance
from quadstudy.signals.references import Reference
from quadstudy.study.case import CaseSettings, CaseSpec
from quadstudy.study.limits import HARD_LIMITS, INPUT_LIMITS, InputLimits, Limits
from quadstudy.study.messages import format_errors
from quadstudy.study.reading import StudyError, data_problems, read_yaml
from quadstudy.vehicle.params import ParameterOverrides
from quadstudy.vehicle.plant_specs import (
    PlantSpec,
    RotorpyPlantSpec,
    plant_label,
    plant_spec,
)

AXES = ("controller", "reference", "horizon", "disturbance", "backend", "parameters", "plant", "seed")
#: A case id longer than this would make file names too long for common file systems (255 bytes).
MAX_ID_LENGTH = 200

__all__ = ["AXES", "Limits", "Study", "StudyError", "StudyFile", "load_study", "expand", "read_yaml"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class DisturbanceSet(_Strict):
    label: Name = Field(description="the set's label in case ids and axis columns")
    forces: list[Disturbance] = Field(default_factory=list, description="the forces of this set; they add up")


class ParameterSet(ParameterOverrides):
    label: Name = Field(description="the set's label in case ids and axis columns")


class Matrix(_Strict):
    """Axes of the cartesian product; an axis given must list at least one value (null or [] is an
    error: leave the key out instead)."""

    controller: list[ControllerSpec] = Field(
        default_factory=list,
        min_length=1,
        description="whole controller entries (each replaces base.controller)",
    )
    reference: list[Reference] = Field(
        default_factory=list,
        min_length=1,
        description="whole reference entries (each replaces base.reference)",
    )
    horizon: list[PositiveInt] = Field(
        default_factory=list,
        min_length=1,
        description="the MPC's horizon N (samples; label N5, ...; a PID case ignores it)",
    )
    disturbance: list[DisturbanceSet] = Field(
        default_factory=list,
        min_length=1,
        description="labelled force lists (each replaces base.disturbances)",
    )
    backend: list[Literal[tuple(REGISTRY)]] = Field(  # type: ignore[valid-type]
        default_factory=list,
        min_length=1,
        description="the MPC's QP backend (label: its name; a PID case ignores it)",
    )
    parameters: list[ParameterSet] = Field(
        default_factory=list,
        min_length=1,
        description="labelled Table 1 changes (merged into base.parameters)",
    )
    plant: list[PlantSpec] = Field(
        default_factory=list, min_length=1, description="linear | nonlinear | rotorpy | {kind: rotorpy, ...}"
    )

    @field_validator("plant", mode="before")
    @classmethod
    def _plant_strings(cls, plants):
        return [plant_spec(plant) for plant in plants] if isinstance(plants, list) else plants

    seed: list[NonNegativeInt] = Field(
        default_factory=list, min_length=1, description="seeds of the noise (label s0, s1, ...)"
    )


class Override(_Strict):
    """Parameter changes for every case whose controller is of ``controller`` kind."""

    controller: Literal["mpc", "pid"] = Field(description="the controller kind these changes apply to")
    parameters: ParameterOverrides = Field(description="the changes to those cases' plant parameters")


class StudyFile(_Strict):
    """A study file (the JSON Schema of ``quadstudy schema``)."""

    model_config = ConfigDict(extra="forbid", frozen=True, title="quadstudy study file")

    study: Name = Field(description="output folder under the results root, and the case-id prefix")
    description: str = Field("", description="free text about the study, for its readers")
    profile: Name = Field("custom", description="label carried into every case and the report")
    base: CaseSettings = Field(
        default_factory=CaseSettings, description="the settings every case starts from"
    )
    matrix: Matrix = Field(default_factory=Matrix, description="axes whose cartesian product gives the cases")
    overrides: list[Override] = Field(
        default_factory=list, description="parameter changes per controller kind"
    )
    include: list[str] = Field(
        default_factory=list,
        description="other study files (relative to this one) to "
        "run as one study, instead of base and matrix",
    )


def json_schema() -> dict:
    """The JSON Schema (draft 2020-12) of study files, for editors and other tools."""
    schema = StudyFile.model_json_schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}


class StudyLimitError(StudyError):
    """The study is valid but larger than the limits it was loaded with (``hard``: than the hard ones)."""

    def __init__(self, lines: list[str], hard: bool = False) -> None:
        super().__init__(lines)
        self.hard = hard


#: Beyond this horizon the plain condensing loses accuracy (measured on the m = 2 kg 3-D path, u_0
#: against the prestabilised condensing: 1.6e-11 at N = 10, 2.3e-8 at 20, 3.3e-7 at 30; at 40
#: ProxQP ends max_iter and the fallback takes over).
PLAIN_CONDENSING_HORIZON = 20


@dataclass(frozen=True)
class Study:
    """A loaded study: its name (the output folder), profile, and expanded cases."""

    name: str
    profile: str
    description: str
    cases: list[CaseSpec]
    source: Path

    @property
    def steps(self) -> int:
        """Simulated samples summed over the cases (the work of the study)."""
        return sum(case.samples for case in self.cases)

    def advisories(self) -> list[str]:
        """What a valid study may not want (printed as notes by ``validate`` and ``run``): the plain
        condensing beyond ``PLAIN_CONDENSING_HORIZON``, references that ask for more than the vehicle
        has (``CaseSettings.reference_shortfall``), an altitude PID on a reference that moves in x, y, a
        reference that starts beyond ``tracking_limit``."""
        return (
            self._plain_condensing_notes()
            + self._shortfall_notes()
            + self._altitude_pid_notes()
            + self._far_start_notes()
        )

    def _far_start_notes(self) -> list[str]:
        """Cases whose reference starts farther than tracking_limit from the initial position: the limit
        holds only once the error is within it (``run.simulate``)."""
        import numpy as np

        far = [
            case
            for case in self.cases
            if case.position_limit is not None
            and np.linalg.norm(case.reference.outputs(np.zeros(1))[0, :3] - case.initial_vector()[:3])
            > case.position_limit
        ]
        if not far:
            return []
        return [
            f"{self.source}: {len(far)} case(s) (first: {far[0].id}) have a reference that starts more than "
            f"tracking_limit from the initial position: the limit applies from the first sample within it"
        ]

    def _shortfall_notes(self) -> list[str]:
        """One note per distinct shortfall: how many cases, the first, what the reference asks."""
        groups: dict[str, list[CaseSpec]] = {}
        for case in self.cases:
            if (short := case.reference_shortfall()) is not None:
                groups.setdefault(f"the reference {case.reference.kind} {short.describe()}", []).append(case)
        return [
            f"{self.source}: {len(cases)} case(s) (first: {cases[0].id}): {text}"
            for text, cases in groups.items()
        ]

    def _altitude_pid_notes(self) -> list[str]:
        import numpy as np

        moving = []
        for case in self.cases:
            if case.controller.kind != "pid" or case.controller.loops != "altitude":
                continue
            xy = case.reference.outputs(case.sample_time * np.arange(case.samples))[:, :2]
            if np.ptp(xy, axis=0).max() > 0.0:
                moving.append(case)
        if not moving:
            return []
        return [
            f"{self.source}: {len(moving)} case(s) (first: {moving[0].id}) fly a PID with loops 'altitude' "
            "(the "
            f"default, the paper's: z only) on a reference that moves in x or y, which it does not follow; "
            f"loops 'position' flies x, y, z and heading"
        ]

    def _plain_condensing_notes(self) -> list[str]:
        plain = [
            case
            for case in self.cases
            if case.controller.kind == "mpc"
            and case.controller.condensing == "plain"
            and case.controller.horizon > PLAIN_CONDENSING_HORIZON
        ]
        if not plain:
            return []
        horizons = sorted({case.controller.horizon for case in plain})
        return [
            f"{self.source}: {len(plain)} case(s) (first: {plain[0].id}) use condensing 'plain' at N = "
            f"{', '.join(map(str, horizons))}: its Hessian's condition grows geometrically with N and its "
            f"answers drift (u_0 off by 2e-8 at N = 20, 3e-7 at N = 30; at N = 40 the QP fails); "
            f"condensing 'prestabilized' (the default) is the same QP, exact at any N"
        ]


#: How messages name a study given as data (``load_study(dict)``); its relative paths (``include``, a
#: ``file`` reference's ``path``) are relative to the working directory.
DATA_SOURCE = Path("<dict>")


def load_study(
    source: str | Path | Mapping[str, Any], limits: Limits = HARD_LIMITS, inputs: InputLimits = INPUT_LIMITS
) -> Study:
    """Read, validate and expand a study file (and the files it includes), or a mapping with a study
    file's keys. Raises ``StudyError`` with every problem of the files at once (``StudyLimitError``
    when it expands beyond ``limits``); ``inputs``: how large a file and a horizon may be."""
    if isinstance(source, Mapping):
        path = DATA_SOURCE
        spec = _validate_spec(dict(source), [], path)
    else:
        path = Path(source)
        spec = _read_spec(path, inputs)
    if spec.include:
        if spec.matrix.model_fields_set or "base" in spec.model_fields_set:
            raise StudyError([f"{path}: include: a study with include cannot also have base or matrix"])
        parts = _read_included(path, spec.include, inputs)
    else:
        parts = [(spec, path)]
    _check_horizons(parts, inputs)
    _check_size(parts, path, limits)
    cases = [case for part, source in parts for case in expand(part, source, spec.profile, spec.overrides)]
    _check_unique(cases, path)
    _check_solver_settings(cases, path)
    _check_rotorpy_cases(cases, path)
    study = Study(spec.study, spec.profile, spec.description, cases, path)
    too_large = limits.problems(path, len(cases), study.steps)
    if too_large:
        raise StudyLimitError(too_large, hard=limits.hard)
    return study


def _read_included(path: Path, names: list[str], inputs: InputLimits) -> list[tuple[StudyFile, Path]]:
    """The included files, validated; the problems of all of them at once."""
    parts, lines = [], []
    for index, name in enumerate(names):
        try:
            source = _included(path, f"include[{index}]", name)
            part = _read_spec(source, inputs)
        except StudyError as error:
            lines.extend(error.lines)
            continue
        if part.include:
            lines.append(f"{source}: include: included studies cannot include further")
        parts.append((part, source))
    if lines:
        raise StudyError(list(dict.fromkeys(lines)))
    return parts


def _included(path: Path, key: str, name: str) -> Path:
    """The file an include entry names (relative to the including file), which must exist."""
    if "\0" in name:
        raise StudyError([f"{path}: {key}: the path contains a NUL character"])
    try:
        source = (path.parent / name).resolve()
        exists = source.exists()
    except (RuntimeError, OSError):  # a link loop (RuntimeError before Python 3.13)
        raise StudyError([f"{path}: {key}: cannot read {name}: a link loop"]) from None
    if not exists:
        raise StudyError([f"{path}: {key}: no such study file: {source}"])
    return source


def _read_spec(path: Path, inputs: InputLimits) -> StudyFile:
    """The validated content of one file; every problem of it at once (``StudyError``)."""
    return _validate_spec(*read_yaml(path, inputs), path)


def _validate_spec(data: Any, problems: list[str], path: Path) -> StudyFile:
    """The study file's content validated, with the ``problems`` found while reading it (all are
    reported at once); relative paths in it are relative to ``path``'s folder."""
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise StudyError([*problems, f"{path}: expected a mapping with at least the key 'study', got {got}"])
    return validate_data(StudyFile, data, path, problems, path.parent)


def validate_data(
    model: type[BaseModel], data: dict, source: Path, problems: list[str] = (), directory: Path | None = None
) -> Any:
    """``model`` from plain data, without coercion: a boolean or a string is not a number, a string or
    a number is not a boolean (``_coercions``); every number finite. ``StudyError`` with ``problems``
    (found while reading ``source``) and every problem of the data at once, each at its key.
    ``directory``: where relative paths in the data start."""
    lines = [*problems, *(f"{source}: {key}: {problem}" for key, problem in data_problems(data))]
    context = {"directory": directory or Path.cwd()}
    try:
        validated = model.model_validate(data, context=context)
    except ValidationError as error:
        lines += format_errors(source, error, data, model)
    lines += format_errors(source, _coercions(model, data, context), data, model)
    if lines:
        raise StudyError(list(dict.fromkeys(lines)))
    return validated


def _coercions(model: type[BaseModel], data: dict, context: dict) -> list[dict]:
    """The errors of pydantic's strict mode that its lax mode passes as coercions (``true`` as 1,
    ``'nan'`` as nan, ``'yes'`` as true). Strict JSON mode, where a list may stand for a tuple; the
    lax errors are the ones reported otherwise (a validator may hand Python lists to a tuple field,
    which only lax mode takes)."""
    try:
        model.model_validate_json(json.dumps(data, default=_plain_scalar), strict=True, context=context)
    except ValidationError as error:
        return [item for item in error.errors(include_url=False) if _coerced(item)]
    except (TypeError, ValueError):  # not plain data: the lax errors say what is wrong
        return []
    return []


def _coerced(item: dict) -> bool:
    value = item.get("input")
    if item["type"] in ("int_type", "float_type"):
        return isinstance(value, (bool, str))
    return (
        item["type"] == "bool_type" and isinstance(value, (int, float, str)) and not isinstance(value, bool)
    )


def _plain_scalar(value: Any) -> Any:
    if hasattr(value, "item") and getattr(value, "shape", None) == ():  # numpy scalars
        return value.item()
    raise TypeError(f"a value of type {type(value).__name__} ({value!r:.40}) is not plain data")


def _check_horizons(parts: list[tuple[StudyFile, Path]], inputs: InputLimits) -> None:
    """Every MPC horizon the files give within ``inputs.max_horizon``, before anything is built."""
    lines = []
    for spec, source in parts:
        given = [("base.controller.horizon", spec.base.controller)]
        given += [(f"matrix.controller[{i}].horizon", c) for i, c in enumerate(spec.matrix.controller)]
        horizons = [(key, c.horizon) for key, c in given if c.kind == "mpc"]
        horizons += [(f"matrix.horizon[{i}]", n) for i, n in enumerate(spec.matrix.horizon)]
        lines += [
            f"{source}: {key}: {problem}" for key, n in horizons if (problem := inputs.horizon_problem(n))
        ]
    if lines:
        raise StudyError(lines)


def _present_axes(spec: StudyFile) -> list[tuple[str, list]]:
    return [(name, values) for name in AXES if (values := getattr(spec.matrix, name))]


def _check_size(parts: list[tuple[StudyFile, Path]], path: Path, limits: Limits) -> None:
    """Refuse before expanding when the upper bound of the expansion (every combination a case) is
    beyond the limits (``Limits.problems``): a typo in a matrix must not keep the machine busy."""
    combinations = [
        (math.prod(len(values) for _, values in _present_axes(part)), part.base.samples) for part, _ in parts
    ]
    cases, steps = sum(n for n, _ in combinations), sum(n * samples for n, samples in combinations)
    for bound in (limits, HARD_LIMITS):
        too_large = bound.problems(path, cases, steps, upper_bound=True)
        if too_large:
            raise StudyLimitError(too_large, hard=bound.hard)


def expand(spec: StudyFile, source: Path, profile: str, overrides: list[Override]) -> list[CaseSpec]:
    """The cartesian product of the matrix axes over ``spec.base``, in the file's axis order. Each
    axis entry's label and settings, and the base's settings, are computed once, not per case."""
    axes = _present_axes(spec)
    _check_axis_labels(axes, source)
    entries = [
        [(axis, axis_label(axis, value), _axis_setting(axis, value)) for value in values]
        for axis, values in axes
    ]
    base = spec.base.model_dump(exclude_unset=False)
    cases, seen = [], set()
    for combination in itertools.product(*entries):
        settings = {**base, "controller": dict(base["controller"])}  # the horizon axis sets a key of it
        labels = {}
        for axis, label, setting in combination:
            if _apply_axis(settings, axis, setting):
                labels[axis] = label
        settings = _apply_overrides(settings, overrides)
        case_id = "-".join([spec.study, *labels.values()])
        if case_id in seen:  # e.g. a horizon axis crossed with a PID: horizons do not apply to it
            continue
        seen.add(case_id)
        if len(case_id) > MAX_ID_LENGTH:
            raise StudyError(
                [
                    f"{source}: case id {case_id[:40]}... has {len(case_id)} characters, more than "
                    f"{MAX_ID_LENGTH}: shorten the study name or labels (ids are file names)"
                ]
            )
        try:
            cases.append(
                CaseSpec.model_validate(
                    {**settings, "id": case_id, "study": spec.study, "profile": profile, "axes": labels}
                )
            )
        except ValidationError as error:
            raise StudyError(
                format_errors(source, error, settings, CaseSpec, prefix=f"case {case_id}")
            ) from None
    return cases


def axis_label(axis: str, value: Any) -> str:
    """The label of one axis entry in case ids."""
    if axis in ("controller", "reference"):
        return _label(value)
    if axis in ("disturbance", "parameters"):
        return value.label
    if axis == "plant":
        return plant_label(value)
    return {"horizon": f"N{value}", "seed": f"s{value}"}.get(axis, str(value))


def _check_axis_labels(axes: list[tuple[str, list]], source: Path) -> None:
    """Two entries of one axis with the same label would give the same case ids, and one of them
    would silently not run."""
    lines = []
    for axis, values in axes:
        first: dict[str, int] = {}
        for index, value in enumerate(values):
            label = axis_label(axis, value)
            if label in first:
                lines.append(
                    f"{source}: matrix.{axis}[{index}]: label {label!r} repeats matrix.{axis}[{first[label]}]"
                    + ("; give the entries distinct labels" if axis in ("controller", "reference") else "")
                )
            first.setdefault(label, index)
    if lines:
        raise StudyError(lines)


def _axis_setting(axis: str, value: Any) -> Any:
    """What one axis entry sets in a case's settings (plain data, shared by the cases that take it:
    validation does not change its input)."""
    if axis in ("controller", "reference"):
        return value.model_dump()
    if axis == "plant":
        return value if isinstance(value, str) else value.model_dump()
    if axis == "disturbance":
        return [force.model_dump() for force in value.forces]
    if axis == "parameters":
        changes = value.model_dump(exclude_none=True)
        changes.pop("label")
        return changes
    return value


def _apply_axis(settings: dict, axis: str, setting: Any) -> bool:
    """Set one axis entry's ``_axis_setting`` into the case settings; False when the axis does not
    apply to the case."""
    if axis in ("controller", "reference"):
        settings[axis] = dict(setting)  # a copy: the horizon and backend axes set keys of the controller
    elif axis in ("horizon", "backend"):
        if settings["controller"]["kind"] != "mpc":
            return False
        settings["controller"][axis] = setting
    elif axis == "plant":
        settings["plant"] = setting
    elif axis == "disturbance":
        settings["disturbances"] = setting
    elif axis == "parameters":
        settings["parameters"] = {**settings["parameters"], **setting}
    else:
        settings[axis] = setting
    return True


def _label(spec: BaseModel) -> str:
    """A stable label for a controller or reference entry: its ``label`` if given, else its kind plus
    a short content hash, unless the entry is the kind's defaults (then just the kind)."""
    if spec.label:
        return spec.label
    data = spec.model_dump(exclude_defaults=True)
    data.pop("kind", None)
    if not data:
        return spec.kind
    digest = hashlib.sha1(json.dumps(data, sort_keys=True).encode()).hexdigest()[:6]
    return f"{spec.kind}.{digest}"


def _apply_overrides(settings: dict, overrides: list[Override]) -> dict:
    for override in overrides:
        if settings["controller"]["kind"] == override.controller:
            settings["parameters"] = {
                **settings["parameters"],
                **override.parameters.model_dump(exclude_none=True),
            }
    return settings


def _check_unique(cases: list[CaseSpec], path: Path) -> None:
    duplicates = sorted(case_id for case_id, n in Counter(case.id for case in cases).items() if n > 1)
    if duplicates:
        raise StudyError(
            [
                f"{path}: two cases share the id {i!r}: give the included studies distinct names"
                for i in duplicates
            ]
        )


def _check_rotorpy_cases(cases: list[CaseSpec], path: Path) -> None:
    """rotorpy holds each command over the interval and has no external-force input: a case on it
    must use a sampled controller and no force disturbances; and rotorpy must be installed."""
    import importlib.util

    lines = []
    for case in cases:
        if not isinstance(case.plant, RotorpyPlantSpec):
            continue
        where = f"{path}: case {case.id}: plant rotorpy"
        if importlib.util.find_spec("rotorpy") is None:
            raise StudyError([f"{where}: rotorpy is not installed (pip install 'quadstudy[rotorpy]')"])
        if case.controller.kind == "pid" and case.controller.mode == "continuous":
            lines.append(
                f"{where}: holds each input over the sample interval, so a continuous-time controller "
                f"cannot act inside it: use the PID's mode: discrete"
            )
        if case.disturbances:
            lines.append(f"{where}: has no external-force input: leave out disturbances")
    if lines:
        raise StudyError(lines)


def _check_solver_settings(cases: list[CaseSpec], path: Path) -> None:
    """Every distinct (backend, solver_settings) of the MPC cases solves a one-variable QP, so that a
    misspelt setting is reported now rather than as a failure of every case."""
    import numpy as np

    from quadstudy.backends import BackendError, make_backend
    from quadstudy.backends.base import USABLE, QPStructure

    tried, lines = set(), []
    for case in cases:
        controller = case.controller
        if controller.kind != "mpc" or not controller.solver_settings:
            continue
        key = (controller.backend, json.dumps(controller.solver_settings, sort_keys=True, default=str))
        if key in tried:
            continue
        tried.add(key)
        try:
            backend = make_backend(
                controller.backend, QPStructure(np.eye(1), np.ones((1, 1)), False), controller.solver_settings
            )
            status = backend.solve(np.zeros(1), -np.ones(1), np.ones(1), None, None).status
            problem = "" if status in USABLE else f"a one-variable test QP ends {status!r} with them"
        except (BackendError, TypeError, ValueError, RuntimeError, AttributeError) as error:
            problem = " ".join(str(error).split())[:200] or type(error).__name__
        if problem:
            lines.append(
                f"{path}: case {case.id}: controller.solver_settings: {controller.backend} refuses "
                f"{controller.solver_settings}: {problem}"
            )
    if lines:
        raise StudyError(lines)
