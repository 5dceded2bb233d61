"""The README as a newcomer uses it: its Python blocks run as written, its study validates to what it
says, its two set-up commands are what ``.ci/run`` runs, it stays a short front page, and every
relative link of it and of docs/ leads to a file."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from quadstudy.cli import app

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
#: The front page's budget (bytes): the long sections live in docs/.
MAX_README_BYTES = 12_000


def blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.DOTALL)


@pytest.mark.parametrize("index", range(len(blocks("python"))))
def test_the_python_blocks_run_as_written(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # a block may write results/: not into the checkout
    exec(compile(blocks("python")[index], f"README.md python block {index + 1}", "exec"), {})
    assert capsys.readouterr().out.strip()  # each block prints what it shows


def test_the_walk_through_study_validates_to_what_the_readme_says(tmp_path, monkeypatch):
    study = next(block for block in blocks("yaml") if block.startswith("study: my_eight"))
    (tmp_path / "my_eight.yaml").write_text(study)
    monkeypatch.chdir(tmp_path)
    said = re.search(r"quadstudy validate my_eight.yaml +# (.*)", README).group(1)
    result = CliRunner().invoke(app, ["validate", "my_eight.yaml"])
    assert result.exit_code == 0 and result.output.strip() == said


def test_ci_runs_exactly_the_two_set_up_commands():
    commands = [line for line in blocks("bash")[0].splitlines() if line and not line.startswith("#")]
    assert len(commands) == 2 and README.lstrip().startswith("# quadstudy\n\n```bash\n# 1.")
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line.startswith("python3 ")]
    assert ci == commands
    assert "pip install -e '.[test]'" in commands[1]  # the tests test the checkout being edited


def test_the_readme_is_a_short_front_page():
    assert len(README.encode()) <= MAX_README_BYTES


@pytest.mark.parametrize(
    "page", [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))], ids=lambda path: path.name
)
def test_relative_links_lead_to_files(page):
    text = page.read_text(encoding="utf-8")
    targets = [target.split("#")[0] for target in re.findall(r"\]\(([^)\s]+)\)", text)]
    missing = [
        target
        for target in targets
        if target and not re.match(r"[a-z]+:", target) and not (page.parent / target).exists()
    ]
    assert not missing, f"{page.name} links to missing files: {missing}"


def test_the_guide_names_every_key_and_kind_of_the_schema():
    """docs/studies.md teaches every study-file key: a key or kind added to the schema needs its line there."""
    from quadstudy.study.definition import json_schema

    guide = (ROOT / "docs" / "studies.md").read_text(encoding="utf-8")
    keys, kinds = set(), set()

    def walk(node):
        if isinstance(node, dict):
            keys.update(node.get("properties", {}))
            if "kind" in node.get("properties", {}):
                kinds.update(re.findall(r"'const': '([\w.-]+)'", str(node["properties"]["kind"])))
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(json_schema())
    missing = sorted(
        name for name in keys | kinds if not re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", guide)
    )
    assert not missing, f"docs/studies.md does not mention {missing}: add them to the guide"


def guide_chunks() -> list[str]:
    """Each top-level entry of each YAML example of the guide (a block may show one key several
    times, one way of writing it per line), as its own YAML text; a block that is a study is one chunk."""
    guide = (ROOT / "docs" / "studies.md").read_text(encoding="utf-8")
    chunks = []
    for block in re.findall(r"```yaml\n(.*?)```", guide, flags=re.DOTALL):
        if block.startswith("study:"):
            chunks.append(block)
            continue
        for line in block.splitlines(keepends=True):
            if re.match(r"[a-z_]+:", line):
                chunks.append(line)
            elif chunks:
                chunks[-1] += line
    return chunks


@pytest.mark.parametrize("chunk", guide_chunks(), ids=lambda chunk: chunk.split("\n")[0][:40])
def test_every_example_of_the_guide_validates(chunk, tmp_path, monkeypatch):
    """Taught by example: every example of docs/studies.md is valid where the guide says it goes."""
    from quadstudy.study.definition import load_study
    from quadstudy.study.reading import read_yaml

    monkeypatch.chdir(tmp_path)
    (tmp_path / "chunk.yaml").write_text(chunk)
    data, _ = read_yaml(tmp_path / "chunk.yaml")  # as study files are read (YAML 1.2: 1.0e3 is a number)
    if "study" in data:
        if "include" in data:  # the paper's files, beside it
            for name in data["include"]:
                (tmp_path / name).write_text((ROOT / "studies" / name).read_text())
    elif "matrix" in data or "base" in data:
        data = {"study": "guide", **data}
    else:  # a case setting
        if data.get("reference", {}).get("kind") == "file":
            (tmp_path / data["reference"]["path"]).write_text("t,x,y,z,psi\n0,0,0,0,0\n")
        data = {"study": "guide", "base": data}
    assert load_study(data).cases
