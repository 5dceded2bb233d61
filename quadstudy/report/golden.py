"""Golden tables: the report of both SPEC profiles, checked in under ``tests/golden/`` and compared
cell by cell with per-column tolerances (``TOLERANCES``), so a change of any number is noticed.

``tests/golden/<profile>.csv`` is ``quadstudy report --format csv`` of that profile's cells after
running ``studies/<profile>.yaml`` with the default backend; ``versions.json`` records the packages
that produced them. Regenerate on purpose, from the repository root::

    python scripts/regenerate_golden.py

Compared per cell: ``value`` (with the tolerance of its table and column), ``paper_value``,
``status``, ``study`` and ``case_id`` exactly. ``note`` and ``rel_diff`` are not compared: the first
is wording, the second follows from ``value``.
"""

from __future__ import annotations

import json
import math
import platform
from dataclasses import dataclass
from pathlib import Path

from quadstudy.backends import DEFAULT_BACKEND
from quadstudy.report import build_report
from quadstudy.report.collect import PROFILE_STUDIES
from quadstudy.report.render import csv_text, parse_csv
from quadstudy.report.tables import is_number
from quadstudy.results.versions import package_versions

VERSIONS_FILE = "versions.json"
COMMAND = "python scripts/regenerate_golden.py"
EXACT_FIELDS = ("paper_value", "status", "study", "case_id")


@dataclass(frozen=True)
class Tolerance:
    """|ours - golden| <= max(rel |golden|, abs); ``reason`` says why it is not the default."""

    rel: float
    abs: float
    reason: str


#: Every number of Tables 2-4 and the summaries comes from linear algebra on exact ZOH models and
#: QPs solved to 1e-9 (SPEC section 2): run to run on one machine they agree to about 5e-9.
DEFAULT = Tolerance(1e-6, 0.0, "exact computation (QPs solved to 1e-9, SPEC 2)")
EXACT = Tolerance(0.0, 0.0, "configuration or count: nothing is rounded")
#: The V* columns of the stability table, relative: on the path cases that cannot follow it (stage
#: path3d N=4: the thrust limit active at all 101 steps), ProxQP's answers to 1e-9 residuals move by up to
#: 2e-3 N from one OpenBLAS kernel to another (its iterations at step 8 by 13), and V*'s largest growth
#: (8.8e4) by 5.6e-6 (this golden file's Intel machine against AMD Zen or OPENBLAS_CORETYPE=Haswell) to
#: 9.2e-6 (Sandybridge); the same on b7f2f9c's code. 1e-4 holds them ten times over.
STABILITY_REL = 1e-4
STABILITY_REASON = "their V* moves by up to 1e-5 between CPUs' BLAS kernels"
#: (table, column) -> tolerance; (table, "*") for a whole table; anything else ``DEFAULT``.
TOLERANCES = {
    ("1", "*"): EXACT,  # parameters read back from the logged case definitions
    ("stability", "status"): EXACT,
    ("stability", "samples"): EXACT,
    ("stability", "vstar_increases"): EXACT,
    ("stability", "lyapunov_violations"): EXACT,
    ("diverged", "*"): EXACT,
    ("stability", "vstar_max_increase"): Tolerance(
        STABILITY_REL,
        1e-6,
        "a difference of V* values of 1e2..1e5 on loops that cannot follow the path "
        f"({STABILITY_REASON}); where V* does not grow it is round-off (1e-11 .. 1e-8, varying run to "
        "run), which no relative tolerance pins; 1e-6 in cost units",
    ),
    ("stability", "lyapunov_worst"): Tolerance(
        STABILITY_REL,
        1e-6,
        f"V*(k+1) - V*(k) + l of 1e2..1e5 on loops that cannot follow the path ({STABILITY_REASON}); "
        "on cases that decrease as they should it is round-off (1e-11 .. 1e-8, varying run to run); "
        "1e-6 in cost units",
    ),
    ("disturbance", "final_deviation_m"): Tolerance(
        1e-6, 1e-9, "after recovery the error is round-off (1e-12 m) or a decaying tail; 1 nm absolute"
    ),
}
#: A diverged case is compared by its status only.
DIVERGED_REASON = (
    "a diverged case's numbers measure how fast round-off grows in an unstable loop: proxsuite and "
    "cvxpy (both to 1e-9) give up to 100 % different values and divergence times"
)


def tolerance(table: str, column: str) -> Tolerance:
    return TOLERANCES.get((table, column)) or TOLERANCES.get((table, "*")) or DEFAULT


def _key(record: dict) -> tuple[str, str, str]:
    return (str(record["table"]), str(record["row"]), str(record["column"]))


def _value_drift(actual, expected, limit: Tolerance) -> str:
    """Why ``actual`` is not ``expected`` within ``limit`` ("" if it is)."""
    if is_number(actual) and is_number(expected):
        error = abs(actual - expected)
        bound = max(limit.rel * abs(expected), limit.abs)
        if error <= bound:
            return ""
        relative = error / abs(expected) if expected else math.inf
        return (
            f"{actual!r} != golden {expected!r} (relative {relative:.2e}; allowed rel {limit.rel:g}, "
            f"abs {limit.abs:g}: {limit.reason})"
        )
    return "" if actual == expected else f"{actual!r} != golden {expected!r}"


def compare(actual: list[dict], golden: list[dict], profile: str) -> list[str]:
    """One line per drifted, missing or unexpected cell, naming profile, table, row and column."""
    ours = {_key(record): record for record in actual}
    theirs = {_key(record): record for record in golden}
    lines = []
    for key, expected in theirs.items():
        where = f"{profile}: table {key[0]}, row {key[1]!r}, column {key[2]!r}"
        record = ours.get(key)
        if record is None:
            lines.append(f"{where}: cell no longer produced (golden value {expected['value']!r})")
            continue
        for name in EXACT_FIELDS:
            if record[name] != expected[name]:
                lines.append(f"{where}: {name} {record[name]!r} != golden {expected[name]!r}")
        if expected["status"] == "diverged":
            continue  # DIVERGED_REASON
        table, _, column = key
        drift = _value_drift(record["value"], expected["value"], tolerance(table, column))
        if drift:
            lines.append(f"{where}: value {drift}")
    lines += [
        f"{profile}: table {key[0]}, row {key[1]!r}, column {key[2]!r}: new cell not in the golden file "
        f"(value {ours[key]['value']!r})"
        for key in ours
        if key not in theirs
    ]
    return lines


def records_by_profile(results_root: Path) -> dict[str, list[dict]]:
    """The report's records per SPEC profile, as they read back from CSV (the golden file's types)."""
    return {
        report.profile: parse_csv(csv_text(report.records()))
        for report in build_report(results_root)
        if report.profile in PROFILE_STUDIES
    }


def read_golden(golden_dir: Path, profile: str) -> list[dict]:
    return parse_csv((golden_dir / f"{profile}.csv").read_text(encoding="utf-8"))


def read_versions(golden_dir: Path) -> dict[str, str]:
    return json.loads((golden_dir / VERSIONS_FILE).read_text(encoding="utf-8"))


def current_versions() -> dict[str, str]:
    return {**package_versions(), "backend": DEFAULT_BACKEND, "machine": platform.machine()}


def version_differences(golden_dir: Path) -> list[str]:
    """Packages whose version differs from the one that made the golden files (to explain a drift)."""
    recorded, now = read_versions(golden_dir), current_versions()
    return [
        f"{name}: golden {recorded.get(name)}, now {now.get(name)}"
        for name in sorted((set(recorded) | set(now)) - {"generated_by"})
        if recorded.get(name) != now.get(name)
    ]
