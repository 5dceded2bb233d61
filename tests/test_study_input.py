"""Study files as a hostile user writes them (issue 14): inputs too large, too deep, of the wrong kind or
with numbers YAML 1.1 would coerce, each refused while reading with one line naming file and place.
The large inputs are made here, not kept in tests/bad_studies."""

import os
import textwrap

import pytest
from typer.testing import CliRunner

from quadstudy.cli import app
from quadstudy.study.definition import StudyError, load_study
from quadstudy.study.limits import BYTES_PER_HORIZON_SQUARED, INPUT_LIMITS, InputLimits, machine_max_horizon
from quadstudy.study.reading import MAX_DEPTH, read_yaml


def refused(path, inputs=INPUT_LIMITS) -> list[str]:
    with pytest.raises(StudyError) as caught:
        load_study(path, inputs=inputs)
    return caught.value.lines


def test_a_fifo_is_refused_without_blocking(tmp_path):
    path = tmp_path / "study.yaml"
    os.mkfifo(path)
    assert refused(path) == [f"{path}: not a regular file (a FIFO): a study file is a YAML file"]


def test_a_link_to_a_device_is_refused_before_reading(tmp_path):
    path = tmp_path / "study.yaml"
    path.symlink_to("/dev/zero")
    assert refused(path) == [f"{path}: not a regular file (a character device): a study file is a YAML file"]


def test_a_file_beyond_the_size_cap_is_refused_before_parsing(tmp_path):
    path = tmp_path / "study.yaml"
    with path.open("w") as file:  # a 48 MB flow list
        file.write("study: s\ndescription: [" + "1, " * (16 << 20) + "1]\n")
    assert refused(path) == [f"{path}: more than 1048576 bytes, the limit for a study file (--max-file-size)"]


@pytest.mark.usefixtures("each_parser")
def test_the_value_count_stops_the_reading_where_it_is_exceeded(tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text("study: s\ndescription:\n" + "  - [1,1,1,1]\n" * 600)  # 8.4 kB, 3,005 values
    # a 100 kB cap allows 10,000 values: read; a 10 kB cap 1,000: refused at the 1,001st, entry 200 (line 202)
    assert len(read_yaml(path, InputLimits(max_file_bytes=100_000))[0]["description"]) == 600
    assert refused(path, InputLimits(max_file_bytes=10_000)) == [
        f"{path}:202: more than 1000 values (aliases expanded; the limit follows --max-file-size)"
    ]


@pytest.mark.usefixtures("each_parser")
def test_aliases_count_as_what_they_expand_to(tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text(
        "study: s\na: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
        "c: [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]\n"
    )
    assert refused(path, InputLimits(max_file_bytes=5_000)) == [
        f"{path}:4: more than 500 values (aliases expanded; the limit follows --max-file-size)"
    ]


@pytest.mark.usefixtures("each_parser")
def test_deep_nesting_is_refused_while_reading_not_by_a_recursion_error(tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text("study: s\ndescription: " + "[" * 20_000 + "]" * 20_000 + "\n")
    assert refused(path) == [f"{path}:2: nested deeper than {MAX_DEPTH} levels"]


def test_an_include_that_is_a_link_loop(tmp_path):
    (tmp_path / "loop.yaml").symlink_to("loop.yaml")
    path = tmp_path / "study.yaml"
    path.write_text("study: s\ninclude: [loop.yaml]\n")
    assert refused(path) == [f"{path}: include[0]: cannot read loop.yaml: a link loop"]


@pytest.mark.usefixtures("each_parser")
def test_yaml_12_core_schema(tmp_path):
    """YAML 1.1's coercions are gone: yes/on are strings, 1:30 is no base-60 number, 017 is 17;
    1e3 and 0x10 are numbers; timestamps stay strings."""
    path = tmp_path / "study.yaml"
    path.write_text(
        "a: yes\nb: on\nc: 1:30\nd: 017\ne: 1e3\nf: 0x10\ng: 2001-12-14\nh: ~\ni: True\nj: -.inf\n"
    )
    data, problems = read_yaml(path)
    assert data == {
        "a": "yes",
        "b": "on",
        "c": "1:30",
        "d": 17,
        "e": 1000.0,
        "f": 16,
        "g": "2001-12-14",
        "h": None,
        "i": True,
        "j": float("-inf"),
    }
    assert problems == [f"{path}: j: must be a finite number (got -inf)"]


@pytest.mark.usefixtures("each_parser")
def test_keys_must_be_strings(tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text(
        textwrap.dedent("""\
        study: s
        base:
          initial_state: {1: 0.5}
    """)
    )
    assert refused(path)[0] == f"{path}:3: key 1 is not a string (keys are names; quote it)"


def test_the_horizon_bound_follows_the_machine_and_can_be_raised(tmp_path):
    assert machine_max_horizon(memory=2 * BYTES_PER_HORIZON_SQUARED * 100**2) == 100
    path = tmp_path / "study.yaml"
    path.write_text("study: s\nmatrix:\n  horizon: [5, 200]\n")
    assert refused(path, InputLimits(max_horizon=100))[0].startswith(
        f"{path}: matrix.horizon[1]: horizon 200 is more than the limit of 100 (--max-horizon): one case "
        "would need"
    )
    assert len(load_study(path, inputs=InputLimits(max_horizon=200)).cases) == 2


@pytest.mark.parametrize(
    ("arguments", "line"),
    [
        (["--mass", "-1"], "--mass: expected a positive number of kg, got -1.0"),  # nan: test_error_lines
        (["--mass", "1e308"], "--mass: at most 1e+09 kg, got 1e+308"),  # m g / 4 would overflow
        (
            ["--horizons", "100000000", "--max-horizon", "50"],
            "--horizons: horizon 100000000 is more than the limit of 50",
        ),
    ],
)
def test_bench_refuses_before_timing(arguments, line):
    result = CliRunner().invoke(app, ["bench", "--backends", "daqp", "--steps", "2", *arguments])
    assert result.exit_code == 2 and isinstance(result.exception, (SystemExit, type(None)))
    assert result.stderr.splitlines()[0].startswith(line) and len(result.stderr.splitlines()) == 1


def test_validate_takes_the_input_limits():
    result = CliRunner().invoke(app, ["validate", "studies/horizon_sweep.yaml", "--max-horizon", "5"])
    assert result.exit_code == 2
    assert all("--max-horizon" in line for line in result.stderr.splitlines())
    result = CliRunner().invoke(app, ["validate", "studies/paper.yaml", "--max-file-size", "10"])
    assert result.exit_code == 2 and "more than 10 bytes" in result.stderr
