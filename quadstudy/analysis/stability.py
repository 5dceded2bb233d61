"""Value-function analysis of a results folder, read back from the MCAP logs (paper section 5).

For every MPC case it answers: did V*(k) ever increase, does the Lyapunov decrease
``V*(k+1) - V*(k) + l(x_k, u_k) <= tol`` hold (a certificate only for a fixed-point reference), and did
the closed loop stay bounded. The numbers are ``summary.summarize`` applied to the trajectory rebuilt
from the log, so they equal the run's ``summary.csv`` by construction; the verdict is added here.

Reading a folder (``read_results``) is shared with ``quadstudy.plots``: a ``CaseRecord`` is one
log's validated case definition plus its trajectory.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadstudy.analysis.summary import summarize
from quadstudy.controllers.statuses import NO_QP, USABLE_STEPS
from quadstudy.results.atomic import write_atomic
from quadstudy.results.layout import SUMMARY_FILE
from quadstudy.results.mcaplog import read_case_log, to_trajectory
from quadstudy.results.trajectory import STOPPED_STATUSES, Trajectory
from quadstudy.study.case import CaseSpec

#: "growing": the final position error exceeds this many times the largest error of the first half
#: of the run (and GROWTH_FLOOR_M): the loop is blowing up but had not crossed divergence_limit.
GROWTH_FACTOR = 10.0
GROWTH_FLOOR_M = 1.0
#: "not converging" (fixed-point references): the final error exceeds this fraction of the largest.
CONVERGED_FRACTION = 0.1

TERMINAL_ORDER = ("dare", "stage", "none")

#: Verdicts, the first that applies wins, with what each means.
VERDICTS = {
    "diverged": "the run stopped: the state left divergence_limit (status diverged)",
    "lost": "the run stopped: the position error left tracking_limit (status lost)",
    "growing": f"final position error > {GROWTH_FACTOR:g} x the first half's largest "
    f"(and > {GROWTH_FLOOR_M:g} m)",
    "not converging": f"fixed-point reference, final error > {CONVERGED_FRACTION:g} x the largest error",
    "decrease holds": "V*(k+1) - V*(k) + l(k) <= tol at every checked step (eq. 5.2)",
    "V* non-increasing": "V* never increased, but the Lyapunov decrease fails at some step",
    "V* increases": "V*(k+1) > V*(k) at some step: the decrease is lost",
}

#: Columns of the stability table, in order.
COLUMNS = (
    "case_id",
    "setup",
    "study",
    "reference",
    "fixed_point",
    "terminal",
    "horizon",
    "model_mass",
    "status",
    "samples",
    "last_logged_s",
    "fallback_steps",
    "first_fallback_s",
    "vstar_increases",
    "vstar_max_increase",
    "lyapunov_violations",
    "lyapunov_worst",
    "final_error_m",
    "max_error_m",
    "verdict",
)


@dataclass(frozen=True)
class CaseRecord:
    """One case read back from its MCAP log: the validated definition and the trajectory."""

    path: Path
    spec: CaseSpec
    trajectory: Trajectory

    @property
    def id(self) -> str:
        return self.spec.id

    @property
    def is_mpc(self) -> bool:
        return self.spec.controller.kind == "mpc"

    @property
    def horizon(self) -> int | None:
        return self.spec.controller.horizon if self.is_mpc else None

    @property
    def setup(self) -> str:
        """The case id without its horizon label: the cases of one setup that differ only in N."""
        labels = [label for axis, label in self.spec.axes.items() if axis != "horizon"]
        return "-".join([self.spec.study, *labels])

    @property
    def reference_label(self) -> str:
        """The reference's axis label in the case id, else its kind."""
        return self.spec.axes.get("reference", self.spec.reference.kind)

    def same_setup(self, other: CaseRecord, *, except_horizon: bool = False) -> bool:
        """Whether two cases simulate the same thing (ids, study, labels aside; optionally N)."""
        return _setup(self.spec, except_horizon) == _setup(other.spec, except_horizon)


def _setup(spec: CaseSpec, except_horizon: bool) -> dict:
    data = spec.model_dump(mode="json", exclude={"id", "study", "profile", "axes", "may_diverge"})
    data["controller"].pop("label", None)
    data["reference"].pop("label", None)
    if except_horizon:
        data["controller"].pop("horizon", None)
    return data


def read_case(path: Path) -> CaseRecord:
    """Read one case log (raises ValueError for a log whose case definition does not validate)."""
    log = read_case_log(path)
    try:
        spec = CaseSpec.model_validate(log.definition)
    except Exception as error:  # pydantic's ValidationError: a log from another quadstudy version
        raise ValueError(f"{path}: the case definition does not validate: {error}") from None
    return CaseRecord(Path(path), spec, to_trajectory(log))


def read_results(
    folder: Path, select: Callable[[str], bool] | None = None
) -> tuple[list[CaseRecord], list[str]]:
    """The case logs (``*.mcap``) of one study folder, sorted by file name, and a message per log
    left out: unreadable, recording a case id other than its file name (figure names derive from the
    id), or not a case of the last run when the folder has its ``summary.csv`` (a log of a case since
    removed from the study stays in the folder; it is not the study's result).
    select: read only the logs whose case id (file stem) it accepts (the others, silently, not)."""
    records, problems = [], []
    last_run = _summary_case_ids(Path(folder) / SUMMARY_FILE)
    for path in sorted(Path(folder).glob("*.mcap")):
        if select is not None and not select(path.stem):
            continue
        if last_run is not None and path.stem not in last_run:
            problems.append(f"{path.name}: not a case of the last run ({SUMMARY_FILE}), left out")
            continue
        try:
            record = read_case(path)
        except (ValueError, OSError, KeyError) as error:
            problems.append(f"{path.name}: unreadable log: {error}")
            continue
        if record.id != path.stem:  # figure names derive from it: only the name the run gave
            problems.append(f"{path.name}: records case id {record.id!r}, not its file name; left out")
            continue
        records.append(record)
    return records, problems


def _summary_case_ids(path: Path) -> set[str] | None:
    """The ``case_id`` column of a summary table, or None without a readable one."""
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            return {row["case_id"] for row in csv.DictReader(handle)}
    except (OSError, KeyError, csv.Error, UnicodeDecodeError):
        return None


# ---------------------------------------------------------------- analysis


def position_error(trajectory: Trajectory) -> np.ndarray:
    """(K,) Euclidean distance between the position and the position reference (m)."""
    return np.linalg.norm(trajectory.outputs[:, :3] - trajectory.reference[:, :3], axis=1)


def vstar_increase_steps(cost: np.ndarray) -> np.ndarray:
    """The k + 1 where V*(k+1) > V*(k) + tol: the steps ``metrics.value_function_stats`` counts, with
    its tolerance (the V* figures mark them)."""
    cost = np.asarray(cost, dtype=float)
    finite = np.isfinite(cost)
    if finite.sum() < 2:
        return np.zeros(0, dtype=int)
    tol = 1e-9 * float(np.abs(cost[finite]).max()) + 1e-12
    valid = finite[:-1] & finite[1:]
    return np.flatnonzero(valid & (np.diff(cost) > tol)) + 1


def fallback_steps(trajectory: Trajectory) -> np.ndarray:
    """The k where the QP gave no usable solution (infeasible, iteration limit, solver error) and the
    MPC applied its fallback plan; the V* logged there is that plan's cost, not an optimum."""
    status = np.asarray(trajectory.solver_status, dtype=str)
    return np.flatnonzero(~np.isin(status, [*USABLE_STEPS, NO_QP]))


def is_fixed_point(trajectory: Trajectory) -> bool:
    """The reference does not move over the logged samples (regulation: eq. 5.2 applies)."""
    return trajectory.samples > 0 and bool(np.all(np.ptp(trajectory.reference, axis=0) == 0.0))


def verdict(row: dict, trajectory: Trajectory) -> str:
    """One of ``VERDICTS`` for a stability row (``stability_row``) and its trajectory."""
    if row["status"] in STOPPED_STATUSES:
        return row["status"]
    error = position_error(trajectory)
    if error.size >= 2:
        first_half = float(error[: (error.size + 1) // 2].max())
        if error[-1] > GROWTH_FACTOR * max(first_half, GROWTH_FLOOR_M):
            return "growing"
        if row["fixed_point"] and error[-1] > CONVERGED_FRACTION * error.max():
            return "not converging"
    if row["lyapunov_violations"] == 0:
        return "decrease holds"
    if row["vstar_increases"] == 0:
        return "V* non-increasing"
    return "V* increases"


def stability_row(record: CaseRecord) -> dict:
    """The value-function analysis of one MPC case (``COLUMNS``)."""
    traj = record.trajectory
    summary = summarize(record.spec, traj)
    error, fallback = position_error(traj), fallback_steps(traj)
    row = {name: summary.get(name) for name in COLUMNS}
    row.update(
        setup=record.setup,
        reference=record.reference_label,
        fixed_point=is_fixed_point(traj),
        last_logged_s=float(traj.time[-1]) if traj.status in STOPPED_STATUSES and traj.samples else math.nan,
        fallback_steps=int(fallback.size),
        first_fallback_s=float(traj.time[fallback[0]]) if fallback.size else math.nan,
        final_error_m=float(error[-1]) if error.size else math.nan,
        max_error_m=float(error.max()) if error.size else math.nan,
    )
    row["verdict"] = verdict(row, traj)
    return row


def stability_table(records: list[CaseRecord]) -> list[dict]:
    """Rows for every MPC case that logged a V*, sorted by study, reference, terminal
    (``TERMINAL_ORDER``), N."""
    rows = [stability_row(r) for r in records if r.is_mpc and np.any(np.isfinite(r.trajectory.cost))]
    return sorted(
        rows,
        key=lambda r: (
            r["study"],
            r["reference"],
            TERMINAL_ORDER.index(r["terminal"]),
            r["horizon"],
            r["case_id"],
        ),
    )


def verdict_counts(rows: list[dict]) -> dict[str, int]:
    """How many rows got each verdict (only the verdicts that occur, in ``VERDICTS`` order)."""
    counts = {name: sum(row["verdict"] == name for row in rows) for name in VERDICTS}
    return {name: count for name, count in counts.items() if count}


# ---------------------------------------------------------------- writing


def _cell(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.4g}"
    return "" if value is None else str(value)


def to_markdown(rows: list[dict]) -> str:
    """The table as GitHub markdown, followed by what each verdict means."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_cell(row[name]) for name in COLUMNS) + " |" for row in rows]
    lines += ["", "Verdicts (the first that applies):", ""]
    lines += [f"- **{name}**: {meaning}" for name, meaning in VERDICTS.items()]
    lines += [
        "",
        "tol: the summary's Lyapunov tolerance (1e-6 x max(1, max_k V*)); the decrease is a "
        "stability certificate only where fixed_point is yes.",
    ]
    return "\n".join(lines) + "\n"


def write_table(rows: list[dict], out_dir: Path) -> list[Path]:
    """Write ``stability.csv`` and ``stability.md`` into ``out_dir``; return their paths."""
    import csv
    import io

    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / "stability.csv", out_dir / "stability.md"
    stream = io.StringIO(newline="")
    writer = csv.DictWriter(stream, fieldnames=COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(csv_path, stream.getvalue())
    write_atomic(md_path, to_markdown(rows))
    return [csv_path, md_path]
