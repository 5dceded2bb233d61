"""Reading study files as plain data and saying what is wrong with them, one line per problem.

- ``read_yaml``: YAML through the safe loader only (no tags that build objects), with ``1e-9`` read as
  a number (as YAML 1.2 does; PyYAML alone gives a string), refusing a key given twice in one mapping (PyYAML would keep the last one silently), numbers that are not finite
  (``.nan``, ``.inf``) and documents that alias-expand beyond ``MAX_VALUES`` values. A syntax error
  names its line.
- ``format_errors``: a pydantic ``ValidationError`` as ``file: key.path: message`` lines, the key path
  as written in the file; an unknown key gets the closest key valid at that place ("did you mean"),
  else the keys valid there; an unknown kind or choice gets the closest valid one.
"""

from __future__ import annotations

import difflib
import math
import re
import types
import typing
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

import yaml
from pydantic import BaseModel, ValidationError

from quadstudy.errors import QuadstudyError
from quadstudy.naming import NAME_PATTERN

#: A study file may hold at most this many values (scalars and containers, aliases expanded).
MAX_VALUES = 1_000_000


class StudyError(QuadstudyError):
    """Invalid study input. ``lines``: one message per problem, each naming file and key path."""


# --- YAML ---------------------------------------------------------------------------------------

class _Loader(yaml.SafeLoader):
    """The safe loader, recording every key that a mapping repeats (with both lines)."""

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self.duplicates: list[tuple[int, str, int]] = []

    def construct_mapping(self, node, deep=False):
        first_line: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # '<<: *base' entries may be overridden
                continue
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            if not isinstance(key, typing.Hashable):
                continue  # the safe loader itself says what is wrong with such a key
            if key in first_line:
                self.duplicates.append((line, str(key), first_line[key]))
            else:
                first_line[key] = line
        return super().construct_mapping(node, deep)


# YAML 1.1 (PyYAML) reads 1e-9 and 1e3 as strings: a float needs a dot there. Study files are full of
# such numbers (tolerances in solver_settings, weights), so they are read as YAML 1.2 does: floats.
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"), list("-+0123456789"))


def read_yaml(path: Path) -> Any:
    """Safe-load one YAML file; a syntax error becomes ``file:line: ...``; see the module docstring."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise StudyError([f"{path}: cannot read: {error.strerror or error}"]) from None
    except UnicodeDecodeError as error:
        raise StudyError([f"{path}: not UTF-8 text: {error.reason} at byte {error.start}"]) from None
    loader = _Loader(text)
    try:
        data = loader.get_single_data()
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise StudyError([f"{where}: invalid YAML: {error.problem or error}"]) from None
    except yaml.YAMLError as error:
        raise StudyError([f"{path}: invalid YAML: {error}"]) from None
    finally:
        loader.dispose()
    if loader.duplicates:
        raise StudyError([f"{path}:{line}: duplicate key {key!r} (first given on line {first})"
                          for line, key, first in sorted(set(loader.duplicates))])
    return check_plain_data(path, data)


def check_plain_data(path: Path, data: Any) -> Any:
    """``data`` if it holds finite numbers only and is not too large; else ``StudyError`` naming the
    keys (for a study given as data, as for one read from a file)."""
    problems = _plain_data_problems(data)
    if problems:
        raise StudyError([f"{path}: {problem}" for problem in problems])
    return data


def _plain_data_problems(data: Any) -> list[str]:
    """Non-finite numbers (with their key paths), or a document too large once aliases expand."""
    problems, stack, count = [], [((), data)], 0
    while stack:
        location, node = stack.pop()
        count += 1
        if count > MAX_VALUES:
            return [f"the document expands to more than {MAX_VALUES} values (repeated YAML aliases?)"]
        if isinstance(node, dict):
            stack.extend(((*location, key), value) for key, value in reversed(list(node.items())))
        elif isinstance(node, list):
            stack.extend(((*location, i), value) for i, value in reversed(list(enumerate(node))))
        elif isinstance(node, float) and not math.isfinite(node):
            problems.append(f"{_render(location)}: must be a finite number (got {node})")
    return problems


def _render(location: tuple) -> str:
    text = "".join(f"[{item}]" if isinstance(item, int) else f".{item}" for item in location)
    return text.lstrip(".") or "(top level)"


# --- validation errors --------------------------------------------------------------------------

def format_errors(path: Path, error: ValidationError, data: Any, root: type[BaseModel],
                  prefix: str = "") -> list[str]:
    """One line per pydantic error: ``file: [prefix: ]key.path: problem`` (duplicates dropped).

    data: the raw file content (key paths are rendered as written there); root: the model that
    validated ``data`` (to find the keys valid at each place)."""
    lines = []
    for item in error.errors(include_url=False):
        key, message = _describe(item, data, root)
        where = f"{prefix}: " if prefix else ""
        lines.append(f"{path}: {where}{key}: {message}")
    return list(dict.fromkeys(lines))


def _describe(item: dict, data: Any, root: type[BaseModel]) -> tuple[str, str]:
    kind, loc, ctx = item["type"], item["loc"], item.get("ctx") or {}
    keep_last = kind in ("missing", "extra_forbidden")
    key = _key_path(loc, data, keep_last)
    value = item.get("input")
    if kind == "extra_forbidden":
        return key, _unknown_key(str(loc[-1]), _models_at(root, loc[:-1]), root)
    if kind == "union_tag_invalid":
        return key, item["msg"] + _suggest(str(ctx.get("tag")), _quoted(ctx.get("expected_tags", "")))
    if kind == "union_tag_not_found":
        kinds = [tag for model in _models_at(root, loc) for tag in _kinds(model)]
        return key, f"no kind given; kind: {' | '.join(kinds)}" if kinds else item["msg"]
    if kind == "literal_error":
        expected = _quoted(ctx.get("expected", ""))
        return key, f"{item['msg']} (got {value!r})" + _suggest(str(value), expected)
    if value is None and kind in ("list_type", "dict_type", "model_type", "model_attributes_type"):
        return key, "empty (null): give a value or leave the key out"
    if kind == "string_pattern_mismatch" and ctx.get("pattern") == NAME_PATTERN:
        return key, (f"{value!r} is not a name: letters, digits, '_' and '.', starting with a letter or digit "
                     "(names become parts of file names)")
    if kind == "value_error":  # our own validators word their messages with the values
        return key, item["msg"].removeprefix("Value error, ")
    message = item["msg"]
    if kind != "missing" and "input" in item and not isinstance(value, (dict, list)):
        message += f" (got {value!r})"
    return key, message


def _quoted(text: str) -> list[str]:
    return re.findall(r"'([^']*)'", text)


def _suggest(word: str, candidates: list[str]) -> str:
    guess = difflib.get_close_matches(word, candidates, n=1)
    return f"; did you mean {guess[0]!r}?" if guess else ""


def _unknown_key(name: str, models: list[type[BaseModel]], root: type[BaseModel]) -> str:
    """'unknown key' plus the closest key valid here, or the valid keys and where ``name`` belongs."""
    valid = sorted({field for model in models for field in model.model_fields})
    guess = difflib.get_close_matches(name, valid, n=1)
    if guess:
        return f"unknown key; did you mean {guess[0]!r}?"
    owners = [place for model, place in _places(root).items() if name in model.model_fields]
    hint = f" ({name!r} is a key of {', '.join(owners)})" if owners else ""
    return f"unknown key{hint}; valid here: {', '.join(valid)}" if valid else f"unknown key{hint}"


def _key_path(loc: tuple, data: Any, keep_last: bool) -> str:
    """Render a pydantic error location against the raw data: keys and [indexes] that exist in the
    file; a union tag, validator name or '[key]' marker is dropped; with ``keep_last`` a last
    element that is not in the file (a missing key) is kept."""
    parts, node = [], data
    for position, item in enumerate(loc):
        if isinstance(node, list) and isinstance(item, int) and item < len(node):
            parts.append(f"[{item}]")
            node = node[item]
        elif isinstance(node, dict) and item in node:
            parts.append(f".{item}")
            node = node[item]
        elif keep_last and position == len(loc) - 1:
            parts.append(f".{item}")
    return "".join(parts).lstrip(".") or "(top level)"


# --- walking the schema -------------------------------------------------------------------------

def _models_at(root: type[BaseModel], loc: tuple) -> list[type[BaseModel]]:
    """The models that may stand at ``loc`` (a pydantic error location) below ``root``."""
    current: list[Any] = [root]
    for item in loc:
        following = []
        for annotation in current:
            following.extend(_step(annotation, item))
        current = following
    return [model for annotation in current for model in _models_in(annotation)]


def _step(annotation: Any, item: Any) -> list[Any]:
    """What stands below ``annotation`` at location element ``item``."""
    origin, args = get_origin(annotation), get_args(annotation)
    if origin is typing.Annotated:
        return _step(args[0], item)
    if origin in (Union, types.UnionType):
        models = [arg for arg in args if isinstance(arg, type) and issubclass(arg, BaseModel)]
        tagged = [model for model in models if item in _kinds(model)]
        if tagged:  # a discriminated union puts the tag in the location
            return tagged
        return [found for arg in args for found in _step(arg, item)]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        field = annotation.model_fields.get(item) if isinstance(item, str) else None
        return [field.annotation] if field is not None else []
    if origin in (list, tuple) and isinstance(item, int):
        return [args[0]] if args else []
    if origin is dict and isinstance(item, str) and len(args) == 2:
        return [args[1]]
    return []


def _kinds(model: type[BaseModel]) -> tuple:
    field = model.model_fields.get("kind")
    return get_args(field.annotation) if field is not None and get_origin(field.annotation) is Literal else ()


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models nested anywhere in a type annotation."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [model for arg in get_args(annotation) for model in _models_in(arg)]


def _places(root: type[BaseModel]) -> dict[type[BaseModel], str]:
    """Every model reachable from ``root`` -> the first key path where it may stand, breadth first
    ("base.controller (kind 'mpc')", "matrix.disturbance[]")."""
    places, queue = {root: "the top level"}, [(root, "")]
    while queue:
        model, path = queue.pop(0)
        for name, field in model.model_fields.items():
            annotation, suffix = field.annotation, ""
            while get_origin(annotation) in (Union, types.UnionType) and type(None) in get_args(annotation):
                annotation = next(arg for arg in get_args(annotation) if arg is not type(None))
            if get_origin(annotation) is list:
                suffix = "[]"
            for sub in _models_in(annotation):
                if sub not in places:
                    kind = f" (kind {_kinds(sub)[0]!r})" if _kinds(sub) else ""
                    places[sub] = f"{path}{name}{suffix}{kind}"
                    queue.append((sub, f"{path}{name}{suffix}."))
    return places
