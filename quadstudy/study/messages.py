"""What is wrong with a study file, in its own words: a pydantic ``ValidationError`` as
``file: key.path: message`` lines, the key path as written in the file; an unknown key gets the closest
key valid at that place ("did you mean"), else the keys valid there; an unknown kind or choice gets the
closest valid one."""

from __future__ import annotations

import difflib
import re
import types
import typing
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError

from quadstudy.naming import NAME_PATTERN

#: What a pydantic type error expected, in the study file's words.
EXPECTED = {
    "int_type": "a whole number",
    "int_parsing": "a whole number",
    "int_from_float": "a whole number",
    "float_type": "a number",
    "float_parsing": "a number",
    "finite_number": "a finite number",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "string_type": "a string",
    "list_type": "a list",
    "tuple_type": "a list",
    "dict_type": "a mapping",
    "model_type": "a mapping",
    "model_attributes_type": "a mapping",
    "none_required": "null",
}
#: Constraint errors: their wording from the error's context.
BOUNDS = {
    "greater_than": "greater than {gt}",
    "greater_than_equal": "at least {ge}",
    "less_than": "less than {lt}",
    "less_than_equal": "at most {le}",
}


def format_errors(
    path: Path, error: ValidationError | list[dict], data: Any, root: type[BaseModel], prefix: str = ""
) -> list[str]:
    """One line per key with a problem: ``file: [prefix: ]key.path: problem``; ``error``: pydantic's,
    or some of its ``errors()``.

    data: the raw file content (key paths are rendered as written there); root: the model that
    validated ``data`` (to find the keys valid at each place). The errors of a union's branches at one
    key become one line: what each branch expected, or the branch whose type matched."""
    by_key: dict[str, list[dict]] = {}
    for item in error.errors(include_url=False) if isinstance(error, ValidationError) else error:
        key = _key_path(item["loc"], data, item["type"] in ("missing", "extra_forbidden"))
        if item["type"].startswith("union_tag_"):  # the problem is the kind, or its absence
            key = f"{key}.kind".removeprefix("(top level).")
        by_key.setdefault(key, []).append(item)
    where = f"{prefix}: " if prefix else ""
    lines = [
        f"{path}: {where}{key}: {message}"
        for key, items in by_key.items()
        for message in dict.fromkeys(_describe_key(items, data, root))
    ]
    return list(dict.fromkeys(lines))


def _describe_key(items: list[dict], data: Any, root: type[BaseModel]) -> list[str]:
    """The messages for the errors at one key: one when they are type mismatches of union branches."""
    mismatches = [item for item in items if item["type"] in EXPECTED or item["type"] == "literal_error"]
    others = [item for item in items if item not in mismatches]
    if others:  # a branch took the value's type: what else it expected is noise
        return [_describe(item, root) for item in others]
    if len(mismatches) == 1:
        return [_describe(mismatches[0], root)]
    expected = list(dict.fromkeys(_expected(item) for item in mismatches))
    value = mismatches[0].get("input")
    text = " or ".join([", ".join(expected[:-1]), expected[-1]] if len(expected) > 1 else expected)
    return [f"expected {text}, got {_got(value)}" + _suggest_literal(mismatches, value)]


def _describe(item: dict, root: type[BaseModel]) -> str:
    kind, loc, ctx, value = item["type"], item["loc"], item.get("ctx") or {}, item.get("input")
    if kind == "extra_forbidden":
        return _unknown_key(str(loc[-1]), _models_at(root, loc[:-1]), root)
    if kind == "union_tag_invalid":
        kinds = _quoted(ctx.get("expected_tags", ""))
        tag = ctx.get("tag")
        return f"unknown kind {tag!r}{_suggest(str(tag), kinds)} (kinds: {', '.join(kinds)})"
    if kind == "union_tag_not_found":
        kinds = [tag for model in _models_at(root, loc) for tag in _kinds(model)]
        return f"missing (kinds: {', '.join(kinds)})" if kinds else "missing"
    if value is None and kind in (
        "list_type",
        "tuple_type",
        "dict_type",
        "model_type",
        "model_attributes_type",
    ):
        return "empty (null): give a value or leave the key out"
    if kind in EXPECTED or kind == "literal_error":
        return f"expected {_expected(item)}, got {_got(value)}" + _suggest_literal([item], value)
    if kind in BOUNDS:
        bounds = {name: f"{bound:g}" if isinstance(bound, float) else bound for name, bound in ctx.items()}
        return f"must be {BOUNDS[kind].format(**bounds)} (got {value!r})"
    if kind == "missing":
        return (
            f"entry [{loc[-1]}] is missing (too few entries)"
            if isinstance(loc[-1], int)
            else "missing (required)"
        )
    if kind in ("too_short", "too_long"):
        bound = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        entries = "entry" if bound == 1 else "entries"
        least = "at least" if kind == "too_short" else "at most"
        return f"expected {least} {bound} {entries}, got {ctx.get('actual_length')}"
    if kind == "string_pattern_mismatch" and ctx.get("pattern") == NAME_PATTERN:
        return (
            f"{value!r} is not a name: letters, digits, '_' and '.', starting with a letter or digit "
            "(names become parts of file names)"
        )
    if kind == "value_error":  # our own validators word their messages with the values
        return item["msg"].removeprefix("Value error, ")
    if "input" in item and not isinstance(value, (dict, list)):
        return f"{item['msg']} (got {value!r})"
    return item["msg"]


def _expected(item: dict) -> str:
    if item["type"] == "literal_error":
        choices = _quoted(item.get("ctx", {}).get("expected", ""))
        return f"one of {', '.join(map(repr, choices))}" if len(choices) > 1 else repr(choices[0])
    return EXPECTED[item["type"]]


def _got(value: Any) -> str:
    """A value as the study file wrote it: 'the string ...', 'true', 'the number 2.5', 'a list'."""
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    return "a list" if isinstance(value, list) else "a mapping"


def _suggest_literal(items: list[dict], value: Any) -> str:
    choices = [
        choice
        for item in items
        if item["type"] == "literal_error"
        for choice in _quoted(item.get("ctx", {}).get("expected", ""))
    ]
    return _suggest(value, choices) if isinstance(value, str) else ""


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
