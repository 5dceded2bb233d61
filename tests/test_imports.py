"""Import only what is used: ``quadstudy --help`` imports no solver, a proxsuite run never imports
cvxpy, a ``--jobs`` worker no study reading (checked in a fresh interpreter, by sys.modules)."""

import subprocess
import sys
import textwrap

HELP = """
import runpy, sys
sys.argv = ["quadstudy", "--help"]
try:
    runpy.run_module("quadstudy", run_name="__main__")
except SystemExit:
    pass
print(sorted(name for name in ("cvxpy", "proxsuite", "daqp", "clarabel", "scipy", "pandas") if name in sys.modules))
"""

RUN = """
import sys
from typer.testing import CliRunner
from quadstudy.cli import app
result = CliRunner().invoke(app, ["run", sys.argv[1], "--out", sys.argv[2]])
assert result.exit_code == 0, result.output
print(sorted(name for name in ("cvxpy", "proxsuite", "daqp") if name in sys.modules))
"""

WORKER = """
import sys
from quadstudy.run.runner import warm_up
warm_up()
print(sorted(name for name in ("yaml", "quadstudy.study.definition", "typer") if name in sys.modules))
"""

STUDY = """
study: tiny
base:
  duration: 2.0
  parameters: {mass: 2.0}
  reference: {kind: path3d}
  controller: {kind: mpc, horizon: 5}
"""


def python(code: str, *args: str) -> str:
    process = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)
    assert process.returncode == 0, process.stderr
    return process.stdout.strip().splitlines()[-1]


def test_help_imports_no_solver():
    assert python(HELP) == "[]"


def test_proxsuite_run_never_imports_cvxpy(tmp_path):
    study = tmp_path / "tiny.yaml"
    study.write_text(textwrap.dedent(STUDY))
    assert python(RUN, str(study), str(tmp_path / "out")) == "['proxsuite']"


def test_a_worker_imports_no_study_reading():
    """A --jobs worker gets its cases as objects: the YAML reader and the study file's models (about
    30 ms of its start-up) and the CLI stay unloaded."""
    assert python(WORKER) == "[]"
