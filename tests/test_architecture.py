"""The layout is the architecture: the import rule between the package's rooms, no import circles, and
the read side (report, plots) loading neither the simulator nor a solver.

The rule: cli/api -> {report, plots, run} -> {study, results, analysis} -> {controllers, backends,
vehicle, signals}; ``errors`` and ``naming`` are leaves every room may use. A room may use its own
rank or a lower one (report may use plots, analysis may use results) as long as the rooms' graph has
no circle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "quadstudy"
RANK = {
    "cli": 0,
    "api": 0,
    "__init__": 0,
    "__main__": 0,
    "entry": 0,
    "report": 1,
    "plots": 1,
    "run": 1,
    "study": 2,
    "results": 2,
    "analysis": 2,
    "controllers": 3,
    "backends": 3,
    "vehicle": 3,
    "signals": 3,
    "errors": 4,
    "naming": 4,
}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def imports(path: Path, top_level_only: bool) -> set[str]:
    """The quadstudy modules ``path`` imports (relative imports resolved); with ``top_level_only``,
    only those run when the module is imported (not inside functions or ``if TYPE_CHECKING``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            if base.startswith("quadstudy"):
                found.add(base)
                found.update(f"{base}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names if alias.name.startswith("quadstudy"))
    return found


def modules() -> dict[str, Path]:
    return {module_name(path): path for path in PACKAGE.rglob("*.py")}


def known(names: set[str], all_modules: dict[str, Path]) -> set[str]:
    """The names that are modules of the package, less its root (which runs before any of them)."""
    return {name for name in names if name in all_modules and name != "quadstudy"}


def test_every_room_has_a_rank():
    assert {room(name) for name in modules()} <= set(RANK)


def test_no_room_imports_a_higher_one():
    problems = []
    for name, path in modules().items():
        for target in known(imports(path, top_level_only=False), modules()):
            if RANK[room(target)] < RANK[room(name)]:
                problems.append(f"{name} imports {target}")
    assert problems == []


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One circle of ``graph`` as a list of nodes, or []."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        stack.append(node)
        for successor in sorted(graph.get(node, ())):
            if state.get(successor) == 1:
                return stack[stack.index(successor) :] + [successor]
            if successor not in state:
                cycle = visit(successor)
                if cycle:
                    return cycle
        state[node] = 2
        stack.pop()
        return []

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return []


def test_find_cycle_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) == []


def test_no_import_circle_between_modules():
    all_modules = modules()
    graph = {}
    for name, path in all_modules.items():
        # importing a.b.c runs a and a.b first: count the parent packages as imported too
        targets = set()
        for target in known(imports(path, top_level_only=True), all_modules):
            parts = target.split(".")
            targets.update(".".join(parts[:i]) for i in range(2, len(parts) + 1))
        graph[name] = {t for t in targets if t in all_modules and t != name and not name.startswith(t + ".")}
    assert find_cycle(graph) == []


def test_no_circle_between_rooms():
    graph: dict[str, set[str]] = {}
    for name, path in modules().items():
        for target in known(imports(path, top_level_only=False), modules()):
            if room(target) != room(name):
                graph.setdefault(room(name), set()).add(room(target))
    assert find_cycle(graph) == []


READ_SIDE = """
import sys
import quadstudy.report, quadstudy.plots
forbidden = ("quadstudy.run", "quadstudy.controllers.mpc", "quadstudy.controllers.pid",
             "quadstudy.backends.proxsuite_", "quadstudy.backends.cvxpy_", "quadstudy.backends.daqp_",
             "quadstudy.backends.polish", "quadstudy.vehicle.plants", "proxsuite", "cvxpy", "daqp", "clarabel",
             "scipy.linalg", "scipy.optimize", "scipy.integrate", "scipy.signal", "scipy.sparse.linalg")
print(sorted(m for m in sys.modules if any(m == f or m.startswith(f + ".") or m.startswith(f + "_") for f in forbidden)))
"""


def test_report_and_plots_load_no_simulator_backend_or_scipy_solver():
    process = subprocess.run([sys.executable, "-c", READ_SIDE], capture_output=True, text=True, timeout=120)
    assert process.returncode == 0, process.stderr
    assert process.stdout.strip().splitlines()[-1] == "[]"
