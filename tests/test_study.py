"""Study files: strict validation with one line per problem, matrix expansion with stable ids."""

import textwrap
from pathlib import Path

import pytest
from typer.testing import CliRunner

from quadstudy.cli import app
from quadstudy.study.definition import StudyError, json_schema, load_study


def write(tmp_path, text, name="study.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def errors(tmp_path, text):
    with pytest.raises(StudyError) as caught:
        load_study(write(tmp_path, text))
    return caught.value.lines


def test_matrix_expands_to_the_product_with_stable_ids(tmp_path):
    study = load_study(
        write(
            tmp_path,
            """
        study: demo
        base: {reference: {kind: path3d}}
        matrix:
          controller: [{kind: pid}, {kind: mpc, label: fast, q: 10.0}]
          horizon: [3, 4]
          seed: [0, 7]
    """,
        )
    )
    ids = [case.id for case in study.cases]
    # the horizon axis does not apply to the PID: its duplicates collapse
    assert ids == [
        "demo-pid-s0",
        "demo-pid-s7",
        "demo-fast-N3-s0",
        "demo-fast-N3-s7",
        "demo-fast-N4-s0",
        "demo-fast-N4-s7",
    ]
    fast = study.cases[3]
    assert fast.controller.horizon == 3 and fast.controller.q == 10.0 and fast.seed == 7
    assert fast.axes == {"controller": "fast", "horizon": "N3", "seed": "s7"}


def test_paper_studies_expand(tmp_path):
    paper = load_study("studies/paper.yaml")
    assert paper.name == "paper" and len(paper.cases) == 32
    assert {case.study for case in paper.cases} == {
        "step_response",
        "chirp_tracking",
        "path_tracking",
        "disturbance",
        "horizon_sweep",
        "stability",
    }
    assert all(case.parameters.mass == 20.0 for case in paper.cases)  # Table 1, resolved
    match = load_study("studies/paper_match.yaml")
    masses = {(case.controller.kind, case.parameters.mass) for case in match.cases}
    assert masses == {("pid", 20.0), ("mpc", 2.0)}
    assert [c.id for c in match.cases] == [c.id for c in paper.cases]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            "study: s\nbase: {sample_time: -1}\n",
            "study.yaml: base.sample_time: must be greater than 0 (got -1)",
        ),
        (
            "study: s\nbase: {controller: {kind: mpc, horizn: 3}}\n",
            "study.yaml: base.controller.horizn: unknown key; did you mean 'horizon'?",
        ),
        (
            "study: s\nmatrix: {horizon: [5, 0]}\n",
            "study.yaml: matrix.horizon[1]: must be greater than 0 (got 0)",
        ),
        (
            "study: s\nmatrix: {backend: [gurobi]}\n",
            "study.yaml: matrix.backend[0]: expected one of 'proxsuite', 'cvxpy', 'daqp', got the string "
            "'gurobi'",
        ),
        ("study: s\nmatrix: {horizon: []}\n", "study.yaml: matrix.horizon: expected at least 1 entry, got 0"),
        (
            "study: s\nbase: {parameters: {mass: -2}}\n",
            "study.yaml: base.parameters.mass: must be greater than 0 (got -2)",
        ),
        (
            "study: s\nbase: {reference: {kind: spiral}}\n",
            "study.yaml: base.reference.kind: unknown kind 'spiral' (kinds: hover",
        ),
        ("base: {}\n", "study.yaml: study: missing (required)"),
        (
            "study: s\nbase: {controller: {kind: mpc, horizon: 2.5}}\n",
            "study.yaml: base.controller.horizon: expected a whole number, got the number 2.5",
        ),
        ("study: s\nbase:\n  duration: [1\n", "study.yaml:4: invalid YAML"),
        ("- just\n- a list\n", "study.yaml: expected a mapping"),
    ],
)
def test_bad_files_give_one_line_naming_file_and_key(tmp_path, text, expected):
    lines = errors(tmp_path, text)
    assert len(lines) == 1, lines
    assert lines[0].startswith(str(tmp_path / expected.split(":")[0]))
    assert expected.split(" ", 1)[1] in lines[0], lines[0]


def test_every_problem_is_reported(tmp_path):
    lines = errors(tmp_path, "study: s\nbase: {sample_time: 0, duration: -1}\nmatrix: {seed: [-1]}\n")
    assert len(lines) == 3


def test_yaml_is_data_not_code(tmp_path):
    lines = errors(tmp_path, "study: !!python/object/apply:os.system ['echo hi']\n")
    assert "tag !!python/object/apply:os.system is not allowed" in lines[0]


# --- the corpus of bad study files ---------------------------------------------------------------

BAD = Path(__file__).parent / "bad_studies"


def expected_lines(path: Path) -> list[str]:
    """The ``# expect:`` header lines of a corpus file, FILE and DIR standing for its path and folder."""
    lines = [
        line.removeprefix("# expect: ")
        for line in path.read_text().splitlines()
        if line.startswith("# expect: ")
    ]
    return [line.replace("FILE", str(path)).replace("DIR", str(path.parent)) for line in lines]


@pytest.mark.parametrize("path", sorted(BAD.glob("*.yaml")), ids=lambda p: p.stem)
@pytest.mark.usefixtures("each_parser")
def test_bad_study_corpus(path):
    """Every file of tests/bad_studies gives exactly the error lines its header announces."""
    expected = expected_lines(path)
    assert expected, f"{path.name} has no '# expect:' line"
    with pytest.raises(StudyError) as caught:
        load_study(path)
    assert caught.value.lines == expected


def test_bad_study_corpus_through_the_cli():
    """validate: exit 2, the same lines on stderr, nothing on stdout, never a traceback."""
    runner = CliRunner()
    for path in sorted(BAD.glob("*.yaml")):
        result = runner.invoke(app, ["validate", str(path)])
        assert result.exit_code == 2, (path.name, result.output)
        assert result.stderr.splitlines() == expected_lines(path), path.name
        assert result.stdout == "", path.name
        assert result.exception is None or isinstance(result.exception, SystemExit), path.name  # no traceback


def test_numbers_in_exponent_form_are_numbers(tmp_path):
    """PyYAML alone reads 1e-9 as the string '1e-9'; a study file means the number."""
    study = load_study(
        write(
            tmp_path,
            """
        study: s
        base: {controller: {kind: mpc, q: 1e3, solver_settings: {eps_abs: 1e-10}}}
    """,
        )
    )
    controller = study.cases[0].controller
    assert controller.q == 1000.0 and controller.solver_settings == {"eps_abs": 1e-10}


def test_merge_keys_may_override_but_plain_keys_may_not_repeat(tmp_path):
    study = load_study(
        write(
            tmp_path,
            """
        study: s
        matrix:
          controller:
            - &fast {kind: mpc, horizon: 3, label: fast}
            - {<<: *fast, horizon: 6, label: slow}
    """,
        )
    )
    assert [case.controller.horizon for case in study.cases] == [3, 6]
    lines = errors(tmp_path, "study: s\nmatrix:\n  controller:\n    - {kind: pid, kind: mpc}\n")
    assert lines == [f"{tmp_path / 'study.yaml'}:4: duplicate key 'kind' (first given on line 4)"]


def test_case_ids_are_plain_file_names(tmp_path):
    """Every id of the shipped studies (and of automatic labels) is one path component."""
    import re

    from quadstudy.naming import NAME_PATTERN

    ids = [case.id for name in ("paper", "paper_match") for case in load_study(f"studies/{name}.yaml").cases]
    ids += [
        case.id
        for case in load_study(
            write(
                tmp_path,
                """
        study: auto
        matrix:
          reference: [{kind: step, value: 2.0}, {kind: hover, position: [1, 2, 3]}]
    """,
            )
        ).cases
    ]
    assert all(re.fullmatch(NAME_PATTERN.strip("^$"), case_id.replace("-", "_")) for case_id in ids), ids


def _undescribed(node, where: str = "") -> list[str]:
    """Key paths of every property in a JSON Schema (any depth, $defs included) with no description."""
    if isinstance(node, list):
        return [path for item in node for path in _undescribed(item, where)]
    if not isinstance(node, dict):
        return []
    missing = [
        f"{where}.{name}"
        for name, prop in node.get("properties", {}).items()
        if not str(prop.get("description", "")).strip()
    ]
    return missing + [path for key, value in node.items() for path in _undescribed(value, f"{where}/{key}")]


def test_every_schema_property_has_a_description():
    missing = _undescribed(json_schema())
    assert not missing, f"{len(missing)} properties of `quadstudy schema` have no description: {missing}"
