"""Reading a study file as plain data, in bounded time and memory whatever the file holds.

``read_yaml(path, limits)`` returns the data and the problems found in it (one line each, reported with
the validation errors, so that every problem of a file is reported at once); a file that cannot be
read as YAML at all raises ``StudyError`` with one line.

- Only a regular file is read (a FIFO, device or folder is refused before reading, so a link to
  ``/dev/zero`` cannot fill memory), and at most ``InputLimits.max_file_bytes``.
- YAML 1.2 core schema: ``yes``/``no``/``on``/``off`` are strings, not booleans; ``1:30`` is a string,
  not 90 (YAML 1.1's base 60); ``017`` is 17; ``1e-9`` and ``1.0e400`` are numbers (the latter not
  finite, so refused); no timestamps. Only the core tags are accepted (no ``!!set``, whose order varies
  between runs, no ``!!python/...``). Integers have at most ``MAX_INT_DIGITS`` digits.
- While the document is composed, before any value is built: nesting deeper than ``MAX_DEPTH``, more
  than ``InputLimits.max_values`` values (aliases counted as what they expand to), and an alias inside
  the node it names (``&a [*a]``) stop the reading with one line, so no input can take long or recurse.
- Parsed by libyaml's C parser when it is installed and the text holds none of the characters it reads
  otherwise than PyYAML (``_NOT_FOR_LIBYAML``), else (or when libyaml cannot parse it, for the message)
  by PyYAML's pure-Python one; the document is built from either's events by the same Python code.
- Problems of the data: a key given twice in one mapping (PyYAML would keep the last one silently),
  a key that is not a string, a number that is not finite (``data_problems``).
"""

from __future__ import annotations

import errno
import math
import os
import re
import stat
from pathlib import Path
from typing import Any, ClassVar

import yaml
from yaml.composer import Composer
from yaml.constructor import ConstructorError, SafeConstructor
from yaml.events import AliasEvent, CollectionStartEvent
from yaml.resolver import BaseResolver

from quadstudy.errors import QuadstudyError
from quadstudy.study.limits import INPUT_LIMITS, InputLimits

#: Deeper nesting than this is refused while reading (a study file needs about 6 levels).
MAX_DEPTH = 50
#: An integer with more digits is refused (Python itself stops at 4,300; no setting needs 20).
MAX_INT_DIGITS = 100
_CORE = "tag:yaml.org,2002:"
_NON_REGULAR = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


class StudyError(QuadstudyError):
    """Invalid study input. ``lines``: one message per problem, each naming file and key path."""


class _Refused(yaml.MarkedYAMLError):
    """Valid YAML that a study file may not hold (too deep, too many values, a tag, a huge integer)."""

    def __init__(self, problem: str, mark) -> None:
        super().__init__(None, None, problem, mark)


# --- YAML 1.2 core schema -----------------------------------------------------------------------


class _CoreResolver(BaseResolver):
    """Plain scalars resolved as YAML 1.2's core schema does (plus ``<<`` merge keys)."""


for _tag, _pattern, _first in (
    ("null", r"~|null|Null|NULL|", ["~", "n", "N", ""]),
    ("bool", r"true|True|TRUE|false|False|FALSE", list("tTfF")),
    ("int", r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+", list("-+0123456789")),
    (
        "float",
        r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)",
        list("-+0123456789."),
    ),
    ("merge", r"<<", ["<"]),
):
    _CoreResolver.add_implicit_resolver(_CORE + _tag, re.compile(f"^(?:{_pattern})$"), _first)


class _BoundedComposer(Composer):
    """The composer, counting values (aliases as what they expand to) and depth as it goes."""

    def bound(self, max_values: int) -> None:
        self.max_values, self.values, self.depth = max_values, 0, 0
        self.open_anchors: set[str] = set()
        self.anchor_sizes: dict[str, int] = {}

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, AliasEvent):
            if event.anchor in self.open_anchors:
                raise _Refused(
                    f"alias *{event.anchor} is inside the node it names (a recursive alias)", event.start_mark
                )
            self._count(self.anchor_sizes.get(event.anchor, 1), event)
            return super().compose_node(parent, index)
        before = self.values
        self._count(1, event)
        nested = isinstance(event, CollectionStartEvent)
        if nested:
            self.depth += 1
            if self.depth > MAX_DEPTH:
                raise _Refused(f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
        if event.anchor is not None:
            self.open_anchors.add(event.anchor)
        node = super().compose_node(parent, index)
        if event.anchor is not None:
            self.open_anchors.discard(event.anchor)
            self.anchor_sizes[event.anchor] = self.values - before
        self.depth -= nested
        return node

    def _count(self, values: int, event) -> None:
        self.values += values
        if self.values > self.max_values:
            raise _Refused(
                f"more than {self.max_values} values (aliases expanded; the limit follows --max-file-size)",
                event.start_mark,
            )


class _CoreConstructor(SafeConstructor):
    """The safe constructor for the core tags only; records repeated and non-string keys."""

    yaml_constructors: ClassVar[dict] = {
        _CORE + tag: SafeConstructor.yaml_constructors[_CORE + tag]
        for tag in ("null", "bool", "float", "str", "seq", "map")
    }
    yaml_multi_constructors: ClassVar[dict] = {}

    def construct_yaml_int(self, node) -> int:
        text = self.construct_scalar(node)
        sign, digits = (-1, text[1:]) if text[:1] == "-" else (1, text.lstrip("+"))
        if len(digits) > MAX_INT_DIGITS:
            raise _Refused(f"an integer of {len(digits)} digits (at most {MAX_INT_DIGITS})", node.start_mark)
        base = {"0x": 16, "0o": 8}.get(digits[:2], 10)
        return sign * int(digits[2:] if base != 10 else digits, base)

    def construct_undefined(self, node):
        tag = node.tag.replace(_CORE, "!!")
        raise _Refused(
            f"tag {tag} is not allowed: a study file holds mappings, lists, strings, numbers, "
            "true/false and null",
            node.start_mark,
        )

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep)
        except (ValueError, KeyError, TypeError) as error:  # e.g. '!!float abc', '!!bool maybe'
            raise ConstructorError(
                None,
                None,
                f"cannot read {node.value!r} as {node.tag.replace(_CORE, '!!')} ({error})",
                node.start_mark,
            ) from None

    def construct_mapping(self, node, deep=False):
        first_line: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == _CORE + "merge":  # '<<: *base' entries may be overridden
                continue
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            if not isinstance(key, str):
                self.problems.append((line, f"key {key!r} is not a string (keys are names; quote it)"))
            elif key in first_line:
                self.problems.append((line, f"duplicate key {key!r} (first given on line {first_line[key]})"))
            else:
                first_line[key] = line
        return super().construct_mapping(node, deep)


_CoreConstructor.add_constructor(_CORE + "int", _CoreConstructor.construct_yaml_int)
_CoreConstructor.add_constructor(None, _CoreConstructor.construct_undefined)


class _Building(_BoundedComposer, _CoreConstructor, _CoreResolver):
    """The document built from a parser's events (either parser's): the bounded composer, the core
    constructor and resolver."""

    def start_building(self, max_values: int) -> None:
        Composer.__init__(self)
        SafeConstructor.__init__(self)
        BaseResolver.__init__(self)
        self.bound(max_values)
        self.problems: list[tuple[int, str]] = []


class _PythonLoader(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser, _Building):
    """PyYAML's pure-Python reader, scanner and parser: every file's messages are theirs."""

    def __init__(self, text: str, max_values: int) -> None:
        yaml.reader.Reader.__init__(self, text)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)
        self.start_building(max_values)


if yaml.__with_libyaml__:

    class _LibyamlLoader(_Building, yaml.cyaml.CParser):
        """libyaml's parser (C) for the events (the sweep's file reads 4x faster); the document is built
        by ``_Building`` (first in the MRO, so CParser's own C composer is not used): the same checks
        and bounds, at the same lines."""

        def __init__(self, text: str, max_values: int) -> None:
            yaml.cyaml.CParser.__init__(self, text)
            self.start_building(max_values)

else:  # PyYAML built without libyaml: every file goes through _PythonLoader
    _LibyamlLoader = None

#: A character that libyaml reads otherwise than PyYAML: where their readers differ (a control character,
#: NUL, a BOM, ``\r`` and the other line breaks, U+FFFE/U+FFFF) and their scanners (``?``, ``!`` and tab:
#: libyaml takes ``{kind?: mpc}``, a tag ``!,`` or a tab inside a plain scalar, which PyYAML refuses;
#: found by ``tests/test_yaml_parsers.py``'s mutations). A text holding one is parsed by PyYAML alone.
_NOT_FOR_LIBYAML = re.compile('[^\n "-> @-~\xa0-\ud7ff\ue000-\ufefe\uff00-\ufffd\U00010000-\U0010ffff]')


# --- reading ------------------------------------------------------------------------------------


def read_yaml(path: Path, limits: InputLimits = INPUT_LIMITS) -> tuple[Any, list[str]]:
    """(data, problem lines) of one YAML file; see the module docstring. Raises ``StudyError`` when
    the file cannot be read or parsed."""
    data, problems = _parse(_read_text(path, limits.max_file_bytes), path, limits.max_values)
    problems = [f"{path}:{line}: {problem}" for line, problem in sorted(set(problems))]
    return data, problems + [f"{path}: {key}: {problem}" for key, problem in data_problems(data)]


def _parse(text: str, path: Path, max_values: int) -> tuple[Any, list[tuple[int, str]]]:
    """(data, (line, problem) pairs) of a file's text: libyaml's parser when it is installed and the
    text holds only characters it reads as PyYAML does, else PyYAML's own. A text libyaml cannot
    parse is parsed again by PyYAML, whose messages (``file:line: invalid YAML: ...``) are the ones
    given; a bound or check of ``_Building`` stops either at the same line."""
    if _LibyamlLoader is not None and not _NOT_FOR_LIBYAML.search(text):
        try:
            return _build(_LibyamlLoader(text, max_values), path)
        except yaml.YAMLError:
            pass  # libyaml words its errors otherwise: read again below for PyYAML's message
    try:
        loader = _PythonLoader(text, max_values)
    except yaml.reader.ReaderError as error:  # the reader checks every character first
        line = text.count("\n", 0, error.position) + 1
        raise StudyError(
            [
                (
                    f"{path}:{line}: invalid YAML: character U+{error.character:04X} is not allowed "
                    "(control characters other than tab and line breaks)"
                )
            ]
        ) from None
    try:
        return _build(loader, path)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise StudyError([f"{where}: invalid YAML: {error.problem or error}"]) from None
    except yaml.YAMLError as error:
        raise StudyError([f"{path}: invalid YAML: {' '.join(str(error).split())}"]) from None


def _build(loader: _Building, path: Path) -> tuple[Any, list[tuple[int, str]]]:
    """The loader's single document and the problems found while building it; a bound exceeded
    (``_Refused``) raises ``StudyError`` with its line, a parse error goes to the caller."""
    try:
        return loader.get_single_data(), loader.problems
    except _Refused as error:
        raise StudyError([f"{path}:{error.problem_mark.line + 1}: {error.problem}"]) from None
    finally:
        loader.dispose()


def _read_text(path: Path, max_bytes: int) -> str:
    """The file's text: a regular file of at most ``max_bytes`` bytes, opened without blocking (a
    FIFO with no writer would block ``open``), checked on the open descriptor (no race with a rename)."""
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except OSError as error:
        reason = "a link loop" if error.errno == errno.ELOOP else error.strerror or str(error)
        raise StudyError([f"{path}: cannot read: {reason}"]) from None
    except ValueError:  # an embedded NUL
        raise StudyError([f"{path!s:.200}: cannot read: the path contains a NUL character"]) from None
    with os.fdopen(descriptor, "rb") as file:
        mode = os.fstat(descriptor)
        kind = next((name for test, name in _NON_REGULAR if test(mode.st_mode)), None)
        if kind is not None:
            raise StudyError([f"{path}: not a regular file ({kind}): a study file is a YAML file"])
        content = file.read(max_bytes + 1)
    if len(content) > max_bytes:
        raise StudyError(
            [f"{path}: more than {max_bytes} bytes, the limit for a study file (--max-file-size)"]
        )
    try:
        return content.decode("utf-8")
    except UnicodeDecodeError as error:
        raise StudyError([f"{path}: not UTF-8 text: {error.reason} at byte {error.start}"]) from None


def data_problems(data: Any) -> list[tuple[str, str]]:
    """(key path, problem) for every number that is not finite in plain data (dicts, lists, scalars),
    the rule every numeric field and list entry of a study obeys. Also the check of a study given as
    a dict in Python, which no YAML reading bounded: it refuses more than ``MAX_DEPTH`` levels."""
    problems, stack = [], [((), data)]
    while stack:
        location, node = stack.pop()
        if len(location) > MAX_DEPTH:
            return [(_render(location[:MAX_DEPTH]), f"nested deeper than {MAX_DEPTH} levels")]
        if isinstance(node, dict):
            stack.extend(((*location, key), value) for key, value in reversed(list(node.items())))
        elif isinstance(node, (list, tuple)):
            stack.extend(((*location, i), value) for i, value in reversed(list(enumerate(node))))
        elif isinstance(node, float) and not math.isfinite(node):
            problems.append((_render(location), f"must be a finite number (got {node})"))
    return problems


def _render(location: tuple) -> str:
    text = "".join(f"[{item}]" if isinstance(item, int) else f".{item}" for item in location)
    return text.lstrip(".") or "(top level)"
