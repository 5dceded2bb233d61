"""libyaml's parser and PyYAML's read every study file alike (``quadstudy/study/reading.py``): the same
data, the same problem lines, the same refusals; a text libyaml reads otherwise goes to PyYAML."""

import random
from pathlib import Path

import pytest

from quadstudy.study import reading
from quadstudy.study.reading import StudyError, read_yaml

ROOT = Path(__file__).parent.parent
YAML_FILES = sorted(
    path for folder in ("studies", "quadstudy", "tests") for path in (ROOT / folder).rglob("*.yaml")
)
needs_libyaml = pytest.mark.skipif(reading._LibyamlLoader is None, reason="PyYAML is built without libyaml")


def outcome(path: Path) -> tuple:
    """What reading ``path`` gives: ('data', data with its types, problem lines) or ('refused', lines)."""
    try:
        data, problems = read_yaml(path)
    except StudyError as error:
        return "refused", error.lines
    return "data", repr(data), problems


def test_the_corpus_holds_files_for_both_parsers():
    """Most files go to libyaml; some (a '?' in a description, a tag, a control character) to PyYAML."""
    plain = [path for path in YAML_FILES if not reading._NOT_FOR_LIBYAML.search(path.read_text("utf-8"))]
    assert len(YAML_FILES) > 60 and 10 <= len(plain) < len(YAML_FILES) - 5


@needs_libyaml
@pytest.mark.parametrize("path", YAML_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_yaml_file_reads_alike_with_either_parser(path, monkeypatch):
    with_libyaml = outcome(path)
    monkeypatch.setattr(reading, "_LibyamlLoader", None)
    assert with_libyaml == outcome(path)


@needs_libyaml
def test_a_plain_study_is_parsed_by_libyaml_alone(tmp_path, monkeypatch):
    path = tmp_path / "study.yaml"
    path.write_text("study: s\nbase: {controller: {kind: mpc, horizon: 5}}\nmatrix:\n  seed: [1, 2]\n")
    monkeypatch.setattr(reading, "_PythonLoader", None)  # would raise TypeError if called
    assert read_yaml(path) == (
        {"study": "s", "base": {"controller": {"kind": "mpc", "horizon": 5}}, "matrix": {"seed": [1, 2]}},
        [],
    )


@needs_libyaml
@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("a: {kind?: mpc}\n", "F:1: invalid YAML: expected ',' or '}', but got '?'"),
        ("a: [3, !, 0]\n", "F:1: tag !, is not allowed"),
        ("a: {kind: mp\tc}\n", "F:1: invalid YAML: found character '\\t' that cannot start any token"),
    ],
)
def test_a_text_libyaml_reads_otherwise_is_read_by_pyyaml(tmp_path, text, line):
    """libyaml accepts these (a '?' in a flow scalar, a tag '!,', a tab in a plain scalar) where PyYAML
    refuses them: such characters send the whole text to PyYAML, which refuses them as it always did."""
    path = tmp_path / "F"
    path.write_text(text)
    reading._build(reading._LibyamlLoader(text, 1000), path)  # libyaml alone: no error
    with pytest.raises(StudyError) as caught:
        read_yaml(path)
    assert caught.value.lines[0].startswith(line.replace("F", str(path), 1))


@needs_libyaml
def test_a_text_libyaml_cannot_parse_gets_pyyamls_message(tmp_path, monkeypatch):
    """libyaml words its errors otherwise ('did not find expected ...'): the text is parsed again by
    PyYAML for the message of today."""
    path = tmp_path / "study.yaml"
    path.write_text("study: s\nbase:\n  duration: [1\n")
    with pytest.raises(StudyError) as caught:
        read_yaml(path)
    assert caught.value.lines == [f"{path}:4: invalid YAML: expected ',' or ']', but got '<stream end>'"]


#: What the mutations insert: YAML's indicators, the characters libyaml reads otherwise, scalars.
PIECES = [":", " ", "\t", "[", "]", "{", "}", ",", "-", "#", "'", '"', "&a", "*a", "!!", "!", "?", "? ", "\n",
          "  ", "|", ">", "%", "@", "`", "0x1F", ".5", "1e3", "é", "---", "...", "<<: ", "\\"]  # fmt: skip


def mutations(count: int, seed: int = 0):
    """``count`` texts: a study file of the repository with 1-3 pieces inserted, deleted or replaced."""
    rng = random.Random(seed)
    sources = [path.read_text("utf-8") for path in YAML_FILES]
    for _ in range(count):
        text = rng.choice(sources)
        for _ in range(rng.randint(1, 3)):
            at, kind = rng.randrange(len(text) + 1), rng.random()
            cut = 0 if kind < 0.4 else rng.randint(1, 3)
            text = text[:at] + ("" if 0.4 <= kind < 0.7 else rng.choice(PIECES)) + text[at + cut :]
        yield text


def parsed(text: str, path: Path) -> tuple:
    try:
        data, problems = reading._parse(text, path, 100_000)
    except StudyError as error:
        return "refused", error.lines
    return "data", repr(data), sorted(problems)


@needs_libyaml
def test_mutated_study_files_read_alike_with_either_parser(monkeypatch):
    """500 broken and unbroken variants of the repository's study files: the same data or the same
    lines from both parsers (without ``_NOT_FOR_LIBYAML``, 10 of them would differ)."""
    path = Path("F")
    with_libyaml = [parsed(text, path) for text in mutations(500)]
    monkeypatch.setattr(reading, "_LibyamlLoader", None)
    assert with_libyaml == [parsed(text, path) for text in mutations(500)]
