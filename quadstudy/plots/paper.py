"""The paper's figures (sections 5-6, figures 2-10), each rebuilt from the cases of the study part
that runs its experiment (``studies/<part>.yaml``, found by the case's ``study`` field).

``PAPER_FIGURES`` is the catalogue: the files an entry writes and the function building them. An
entry whose cases are not in the folder raises ``Missing`` and is skipped with that message.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from matplotlib.figure import Figure

from quadstudy.analysis.stability import TERMINAL_ORDER, CaseRecord
from quadstudy.errors import QuadstudyError
from quadstudy.plots import figures

SWEEP_T_MAX = 7.0  # figure 10: "the first ~7 seconds"


class Missing(QuadstudyError):
    """The cases a figure needs are not in the results folder."""


@dataclass(frozen=True)
class PaperFigure:
    names: tuple[str, ...]  # file names (without suffix), in the order ``build`` returns figures
    build: Callable[[list[CaseRecord]], list[Figure]]


def select(
    records: list[CaseRecord], study: str, what: str, keep: Callable[[CaseRecord], bool] = lambda r: True
) -> list[CaseRecord]:
    """The cases of ``study`` that ``keep`` accepts; Missing (naming ``what``) if there are none."""
    found = [r for r in records if r.spec.study == study and keep(r)]
    if not found:
        raise Missing(f"no {what} in study {study!r}")
    return found


def _controller(kind: str) -> Callable[[CaseRecord], bool]:
    return lambda r: r.spec.controller.kind == kind


def _altitude(study: str, kind: str, title: str) -> Callable[[list[CaseRecord]], list[Figure]]:
    """Altitude against its reference and the inputs, for the ``kind`` controller of ``study``."""

    def build(records):
        (record, *_) = select(records, study, f"{kind.upper()} case", _controller(kind))
        return [
            figures.tracking_figure(record, outputs=("z",), title=title),
            figures.inputs_figure([record], title=f"{title}: inputs"),
        ]

    return build


def _vstar_n10(records):
    cases = select(records, "stability", "MPC case with N = 10", lambda r: r.horizon == 10)
    panels = {}
    for label in dict.fromkeys(r.reference_label for r in cases):
        chosen = [r for r in cases if r.reference_label == label]
        panels[f"{label}: {figures.reference_description(chosen[0])}"] = figures.terminal_lines(chosen)
    return [
        figures.vstar_figure(
            panels,
            f"Fig. 2: optimal cost V*(k), N = 10, Ts = 0.2 s\n{figures.VSTAR_MARKERS}",
            columns=len(panels),
        )
    ]


def _vstar_short(records):
    cases = select(records, "stability", "MPC case with N = 3 or 4", lambda r: r.horizon in (3, 4))
    panels = {}
    terminals = [t for t in TERMINAL_ORDER if any(r.spec.controller.terminal == t for r in cases)]
    for label in dict.fromkeys(r.reference_label for r in cases):
        for terminal in terminals:
            chosen = [
                r for r in cases if r.reference_label == label and r.spec.controller.terminal == terminal
            ]
            if chosen:
                panels[f"{label}, terminal {figures.TERMINAL_LABELS[terminal]}"] = figures.horizon_lines(
                    chosen
                )
    columns = len(terminals)
    title = f"Fig. 3: optimal cost V*(k), N = 3 and 4, Ts = 0.2 s\n{figures.VSTAR_MARKERS}"
    return [figures.vstar_figure(panels, title, columns=columns)]


def _path(records):
    (record, *_) = select(records, "path_tracking", "MPC case", _controller("mpc"))
    title = f"Fig. 7: 3-D path tracking, MPC N = {record.horizon}"
    return [
        figures.tracking_figure(record, outputs=("x", "y", "z"), title=f"{title}, x, y, z"),
        figures.path3d_figure(record, title),
        figures.inputs_figure([record], title=f"{title}: inputs"),
    ]


def _disturbance(records):
    cases = select(records, "disturbance", "case")
    return [
        figures.disturbance_figure(cases, "Fig. 8: disturbance rejection (force unknown to the controller)"),
        figures.inputs_figure(cases, "Fig. 8: disturbance rejection, inputs"),
    ]


def sweep_cases(records: list[CaseRecord]) -> list[CaseRecord]:
    """The horizon_sweep cases plus any case elsewhere with the same setup and another N (the
    stability study's N = 3 path case, the horizon the paper's figure 9 also shows)."""
    sweep = select(records, "horizon_sweep", "MPC case", _controller("mpc"))
    horizons = {r.horizon for r in sweep}
    extra = {}
    for record in records:
        if (
            record.is_mpc
            and record.horizon not in horizons
            and record.same_setup(sweep[0], except_horizon=True)
        ):
            extra.setdefault(record.horizon, record)
    return sweep + list(extra.values())


def _sweep(records):
    cases = sweep_cases(records)
    return [
        figures.horizon_sweep_figure(cases, "Fig. 9: path tracking with various horizon lengths"),
        figures.horizon_sweep_figure(cases, f"Fig. 10: the same, first {SWEEP_T_MAX:g} s", t_max=SWEEP_T_MAX),
    ]


PAPER_FIGURES = (
    PaperFigure(("fig02_vstar_N10",), _vstar_n10),
    PaperFigure(("fig03_vstar_N3_N4",), _vstar_short),
    PaperFigure(
        ("fig04_step_pid_altitude", "fig04_step_pid_inputs"),
        _altitude("step_response", "pid", "Fig. 4: altitude step, PID"),
    ),
    PaperFigure(
        ("fig05_chirp_pid_altitude", "fig05_chirp_pid_inputs"),
        _altitude("chirp_tracking", "pid", "Fig. 5: altitude chirp tracking, PID"),
    ),
    PaperFigure(
        ("fig05b_chirp_mpc_altitude", "fig05b_chirp_mpc_inputs"),
        _altitude("chirp_tracking", "mpc", "Fig. 5b (section 6.1.2): altitude chirp tracking, MPC"),
    ),
    PaperFigure(
        ("fig06_step_mpc_altitude", "fig06_step_mpc_inputs"),
        _altitude("step_response", "mpc", "Fig. 6: altitude step, MPC"),
    ),
    PaperFigure(("fig07_path_xyz", "fig07_path_3d", "fig07_path_inputs"), _path),
    PaperFigure(("fig08_disturbance_position", "fig08_disturbance_inputs"), _disturbance),
    PaperFigure(("fig09_horizon_sweep_path", "fig10_horizon_sweep_path_first_7s"), _sweep),
)
