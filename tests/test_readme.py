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


@pytest.mark.parametrize("page", [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))],
                         ids=lambda path: path.name)
def test_relative_links_lead_to_files(page):
    text = page.read_text(encoding="utf-8")
    targets = [target.split("#")[0] for target in re.findall(r"\]\(([^)\s]+)\)", text)]
    missing = [target for target in targets
               if target and not re.match(r"[a-z]+:", target) and not (page.parent / target).exists()]
    assert not missing, f"{page.name} links to missing files: {missing}"
