"""Figure builders: each takes cases read from their MCAP logs and returns a Figure.

Every line drawn is a logged series (sample times on x, the logged values on y; held inputs as
steps), so a figure can be checked against its log. A case that diverged is drawn up to its last
logged sample, marked with a red X and "diverged" in its legend entry.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from quadstudy.analysis import metrics
from quadstudy.analysis.stability import (
    CaseRecord,
    fallback_steps,
    stability_row,
    vstar_increase_steps,
)
from quadstudy.analysis.summary import step_columns
from quadstudy.plots.style import (
    AXIS_LABELS,
    BOUND,
    DIVERGED_MARKER,
    HORIZON_COLORS,
    REFERENCE,
    SERIES_COLORS,
    TERMINAL_COLORS,
    TIME_LABEL,
    VERDICT_COLORS,
    new_figure,
    styled,
)
from quadstudy.results.trajectory import FORCE_NAMES, INPUT_NAMES, OUTPUT_NAMES
from quadstudy.study.case import CaseSpec

OUTPUT_INDEX = {name: i for i, name in enumerate(OUTPUT_NAMES)}
WIDTH = 7.5
ROW_HEIGHT = 1.9


# ---------------------------------------------------------------- shared pieces


def input_bound(spec: CaseSpec) -> tuple[float | None, str]:
    """The per-rotor input bound |u_i| <= b of a case (N), and where it comes from.

    The case's resolved bound (``CaseSpec.input_bound``): the MPC's (null = unconstrained); for a PID
    m g / 4 of the plant, the bound of eq. 4.17 that the PID does not enforce.
    """
    bound = spec.input_bound
    if spec.controller.kind != "mpc":
        return bound, f"m g/4, m = {spec.vehicle.mass:g} kg, not enforced by the PID"
    if bound is None:
        return None, "none (input_bound: null)"
    return bound, f"input bound of the case, {bound:g} N"


def reference_description(record: CaseRecord) -> str:
    """What the case's reference is, in a few words (panel titles)."""
    reference = record.spec.reference
    if reference.kind == "hover":
        return "fixed point (" + ", ".join(f"{v:g}" for v in reference.position) + ")"
    if reference.kind == "step":
        return f"step {reference.axis} = {reference.value:g} from t = {reference.time:g} s"
    if reference.kind == "chirp":
        return f"chirp {reference.axis} = {reference.offset:g} + {reference.amplitude:g} sin({reference.rate:g} t²)"
    if reference.kind == "path3d":
        return "3-D path (eqs. 6.2-6.4, tracking)"
    return reference.kind


def case_label(record: CaseRecord) -> str:
    """A short legend label: the controller, N for an MPC, and the other axis labels."""
    spec = record.spec
    parts = [f"MPC N = {spec.controller.horizon}" if record.is_mpc else spec.controller.kind.upper()]
    parts += [label for axis, label in spec.axes.items() if axis not in ("horizon", "controller")]
    return ", ".join(parts)


def _diverged_note(record: CaseRecord) -> str:
    if record.trajectory.status != "diverged":
        return ""
    return f" (diverged after t = {record.trajectory.time[-1]:.1f} s)"


def _series(ax: Axes, record: CaseRecord, values: np.ndarray, label: str, t_max: float | None = None,
            note: bool = True, **style):
    """Plot one logged series against the sample times (up to ``t_max``); mark a divergence (and
    say so in the label when ``note``)."""
    time = record.trajectory.time
    keep = slice(None) if t_max is None else time <= t_max + 1e-9
    (line,) = ax.plot(time[keep], values[keep], label=label + (_diverged_note(record) if note else ""), **style)
    if record.trajectory.status == "diverged" and t_max is None and len(time):
        ax.plot(time[-1:], values[-1:], **DIVERGED_MARKER)
    return line


def _reference(ax: Axes, record: CaseRecord, column: int, t_max: float | None = None, label: str = "reference"):
    time = record.trajectory.time
    keep = slice(None) if t_max is None else time <= t_max + 1e-9
    return ax.plot(time[keep], record.trajectory.reference[keep, column], label=label, zorder=4, **REFERENCE)[0]


def _time_rows(rows: int, height: float = ROW_HEIGHT, width: float = WIDTH) -> tuple[Figure, list[Axes]]:
    figure = new_figure(width, 0.9 + height * rows)
    axes = list(np.atleast_1d(figure.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]))
    axes[-1].set_xlabel(TIME_LABEL)
    return figure, axes


def _legend(ax: Axes) -> None:
    """The legend outside the axes on the right, so it never hides data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _min_span(ax: Axes, span: float = 0.1) -> None:
    """Widen a y-range narrower than ``span`` around its middle, so round-off (1e-15 m) is not
    blown up to fill the axes."""
    low, high = ax.get_ylim()
    if high - low < span:
        middle = 0.5 * (low + high)
        ax.set_ylim(middle - span / 2, middle + span / 2)


def _note(ax: Axes, text: str) -> None:
    """Numbers about the panel, above it on the right (never over the data)."""
    ax.set_title(text, loc="right", fontsize=8, color="0.25")


def _shared_legend(figure: Figure, ax: Axes) -> None:
    """One legend for every row, under the time axis (the rows share what their lines mean)."""
    handles, labels = ax.get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 5))


def _title(figure: Figure, title: str, records: list[CaseRecord]) -> None:
    """The figure title, with the reason of any case that did not finish."""
    reasons = [f"{r.id}: {r.trajectory.message}" for r in records if r.trajectory.status != "ok"]
    figure.suptitle("\n".join([title, *reasons]))


def _step_note(record: CaseRecord) -> str:
    columns = step_columns(record.spec, record.trajectory)
    if np.isnan(columns["rise_time_s"]):
        return ""
    return (f"rise {columns['rise_time_s']:.3f} s, settling {columns['settling_time_s']:.3f} s, "
            f"overshoot {columns['overshoot_pct']:.2f} %")


# ---------------------------------------------------------------- per-case figures


@styled
def tracking_figure(record: CaseRecord, outputs=OUTPUT_NAMES, title: str | None = None) -> Figure:
    """The outputs (x, y, z, psi by default) against their reference, one row each.

    A step reference gets its step metrics, any other reference the RMSE of each row.
    """
    figure, axes = _time_rows(len(outputs))
    traj = record.trajectory
    step_axis = record.spec.reference.axis if record.spec.reference.kind == "step" else None
    for ax, name in zip(axes, outputs):
        column = OUTPUT_INDEX[name]
        _series(ax, record, traj.outputs[:, column], case_label(record), color=SERIES_COLORS[0])
        _reference(ax, record, column)
        ax.set_ylabel(AXIS_LABELS[name])
        _min_span(ax)
        unit = "rad" if name == "psi" else "m"
        note = _step_note(record) if name == step_axis else ""
        _note(ax, note or f"RMSE {metrics.rmse(traj.outputs[:, column], traj.reference[:, column]):.4g} {unit}")
    _title(figure, title or f"{record.id}: outputs and reference", [record])
    _shared_legend(figure, axes[0])
    return figure


@styled
def inputs_figure(records: list[CaseRecord], title: str | None = None) -> Figure:
    """Rotor thrust deviations u_k with the input bound (``input_bound``), one row per case.

    Held inputs (MPC, discrete PID) are drawn as steps over [t_k, t_k+1); the continuous PID's
    samples are joined by lines, its derivative kicks (impulses K_d dr at reference jumps, not part
    of the sampled input) are stated in a note. Rotors with identical logged inputs are drawn once,
    labelled together (F1 = F2 = F3 = F4).
    """
    figure, axes = _time_rows(len(records), height=2.1)
    for ax, record in zip(axes, records):
        u, spec = record.trajectory.input, record.spec
        held = spec.controller.kind == "mpc" or spec.controller.mode == "discrete"
        for group, color in zip(_identical_columns(u), SERIES_COLORS):
            label = " = ".join(INPUT_NAMES[i] for i in group)
            _series(ax, record, u[:, group[0]], label, note=False, drawstyle="steps-post" if held else "default",
                    color=color)
        bound, source = input_bound(spec)
        if bound is not None:
            ax.axhline(bound, label=f"bound ±{bound:.4g} N", **BOUND)
            ax.axhline(-bound, **BOUND)
        notes = [f"bound: {source}"] + ([] if held else [_kick_note(record)])
        ax.set_ylabel("rotor thrust\nfrom hover (N)")
        ax.set_title("\n".join([case_label(record) + _diverged_note(record), *(n for n in notes if n)]),
                     loc="left", fontsize=8.5)
        _legend(ax)
    _title(figure, title or "Inputs", records)
    return figure


def _kick_note(record: CaseRecord) -> str:
    """The continuous PID's derivative kicks K_d (r_k - r_k-1) per rotor, from the logged reference."""
    spec = record.spec
    if spec.controller.kind != "pid" or spec.controller.derivative != "error":
        return ""
    z_ref = record.trajectory.reference[:, OUTPUT_INDEX["z"]]
    jumps = np.diff(z_ref, prepend=spec.initial_state.get("z", 0.0))  # the PID starts from r = z_0
    kicks = spec.controller.kd * jumps
    if not np.any(kicks):
        return ""
    k = int(np.argmax(np.abs(kicks)))
    count = np.count_nonzero(kicks)
    what = f"derivative kicks (impulses, not drawn) at {count} samples, largest" if count > 1 else \
        "derivative kick (an impulse, not drawn) of"
    return f"{what} K_d Δr = {kicks[k]:.3g} N s per rotor at t = {record.trajectory.time[k]:.1f} s"


def _identical_columns(u: np.ndarray) -> list[list[int]]:
    groups: list[list[int]] = []
    for i in range(u.shape[1]):
        for group in groups:
            if np.array_equal(u[:, group[0]], u[:, i]):
                group.append(i)
                break
        else:
            groups.append([i])
    return groups


VSTAR_MARKERS = "▲ V* increased, ○ QP without solution (no V*; drawn at the last V*)"


def _last_finite(values: np.ndarray) -> np.ndarray:
    """values with each NaN replaced by the last finite value before it (NaN before the first)."""
    finite = np.isfinite(values)
    last = np.maximum.accumulate(np.where(finite, np.arange(len(values)), -1))
    return np.where(last >= 0, values[np.maximum(last, 0)], np.nan)


def _vstar_panel(ax: Axes, lines: list[tuple[CaseRecord, str, str]]) -> None:
    """V*(k) of each (record, label, colour) on a log axis, its increases marked with triangles, the
    steps where the QP had no solution (fallback plan, ``stability.fallback_steps``) with circles,
    and its verdict (``stability.verdict``) in the legend. V* <= 0 (round-off) is not drawn."""
    for record, label, color in lines:
        traj = record.trajectory
        increases = vstar_increase_steps(traj.cost)
        fallback = fallback_steps(traj)
        ax.plot(traj.time[fallback], _last_finite(traj.cost)[fallback], "o", markerfacecolor="none", color=color,
                markersize=5)
        verdict = stability_row(record)["verdict"]
        verdict = "" if verdict == "diverged" else f", {verdict}"  # _series says "diverged after ..."
        circles = f", {fallback.size} ○" if fallback.size else ""
        _series(ax, record, traj.cost, f"{label}: {len(increases)} ▲{circles}{verdict}", color=color)
        ax.plot(traj.time[increases], traj.cost[increases], "^", color=color, markersize=3.5, alpha=0.8)
    ax.set_yscale("log", nonpositive="mask")
    ax.set_ylabel("V*(k)")
    ax.legend(loc="best")


@styled
def vstar_figure(panels: dict[str, list[tuple[CaseRecord, str, str]]], title: str, columns: int = 1) -> Figure:
    """V*(k) over time: one panel per entry of ``panels`` (title -> [(record, label, colour)]),
    laid out in ``columns``; a triangle marks every k where V* rose above V*(k-1)."""
    rows = -(-len(panels) // columns)
    figure = new_figure(WIDTH if columns == 1 else 4.4 * columns, 0.9 + 2.6 * rows)
    axes = figure.subplots(rows, columns, squeeze=False, sharex=True)
    for ax, (panel_title, lines) in zip(axes.flat, panels.items()):
        _vstar_panel(ax, lines)
        ax.set_title(panel_title, loc="left")
    for ax in axes[-1]:
        ax.set_xlabel(TIME_LABEL)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    figure.suptitle(title)
    return figure


def case_vstar_figure(record: CaseRecord) -> Figure:
    """One MPC case's V*(k)."""
    panel = f"reference: {reference_description(record)}"
    return vstar_figure({panel: [(record, case_label(record), SERIES_COLORS[0])]},
                        f"{record.id}: optimal cost V*(k)\n{VSTAR_MARKERS}")


# ---------------------------------------------------------------- paper figures


@styled
def path3d_figure(record: CaseRecord, title: str) -> Figure:
    """The flown path against the reference path in 3-D, with start and end marked."""
    figure = new_figure(6.5, 5.6)
    ax = figure.add_subplot(projection="3d")
    position, reference = record.trajectory.outputs[:, :3], record.trajectory.reference[:, :3]
    ax.plot(*position.T, label=case_label(record) + _diverged_note(record), color=SERIES_COLORS[0])
    ax.plot(*reference.T, label="reference", **REFERENCE)
    if len(position):
        ax.plot(*position[:1].T, "o", color="black", markersize=4, label="start")
        ax.plot(*position[-1:].T, "s", color=SERIES_COLORS[0], markersize=4, label="end")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="upper left")
    figure.suptitle(title)
    return figure


def _describe_force(force) -> str:
    unit = " m g" if force.units == "weight" else " N"
    direction = force.direction
    if not isinstance(direction, str):
        direction = "(" + ", ".join(f"{v:g}" for v in direction) + ")"
    when = f", {force.start:g}-{force.end:g} s" if force.kind == "pulse" else ""
    return f"{force.kind} {force.magnitude:g}{unit} along {direction}{when}"


@styled
def disturbance_figure(records: list[CaseRecord], title: str) -> Figure:
    """One column per case: position x, y, z against the reference, then the force; the time the
    force acts is shaded."""
    figure = new_figure(4.3 * len(records), 0.9 + 1.8 * 4)
    grid = figure.subplots(4, len(records), sharex=True, sharey="row", squeeze=False)
    for column, record in enumerate(records):
        traj, axes = record.trajectory, grid[:, column]
        acting = np.any(traj.disturbance != 0.0, axis=1)
        for ax, name in zip(axes[:3], "xyz"):
            _series(ax, record, traj.outputs[:, OUTPUT_INDEX[name]], "position", color=SERIES_COLORS[0])
            _reference(ax, record, OUTPUT_INDEX[name])
            ax.set_ylabel(AXIS_LABELS[name])
        for i, name in enumerate(FORCE_NAMES):
            _series(axes[3], record, traj.disturbance[:, i], name, drawstyle="steps-post", color=SERIES_COLORS[i + 2])
        axes[3].set_ylabel("force (N)")
        axes[3].set_xlabel(TIME_LABEL)
        for ax in axes:
            _shade(ax, traj.time, acting, label="force acting" if ax is axes[3] else None)
        forces = "; ".join(_describe_force(force) for force in record.spec.disturbances) or "no force"
        axes[0].set_title(f"{record.spec.axes.get('disturbance', record.id)}: {forces}", loc="left", fontsize=9)
    for ax in grid[:3, 0]:
        _min_span(ax)
    _legend(grid[0, -1])
    _legend(grid[3, -1])
    figure.suptitle(title)
    return figure


def _shade(ax: Axes, time: np.ndarray, acting: np.ndarray, label: str | None = None) -> None:
    """Shade each held interval [t_k, t_k+1) in which the force acts (``label`` on the first)."""
    step = np.diff(time).min() if len(time) > 1 else 0.0
    for k in np.flatnonzero(acting):
        end = time[k + 1] if k + 1 < len(time) else time[k] + step
        ax.axvspan(time[k], end, color="0.6", alpha=0.18, linewidth=0, label=label)
        label = None


@styled
def horizon_sweep_figure(records: list[CaseRecord], title: str, t_max: float | None = None) -> Figure:
    """Position x, y, z of MPC cases that differ only in N, against the reference (up to ``t_max``).
    A case from another study than most of them is named in its legend entry."""
    records = sorted(records, key=lambda r: r.horizon)
    figure, axes = _time_rows(3, height=2.2)
    colors = _horizon_palette([r.horizon for r in records])
    studies = [r.spec.study for r in records]
    study = max(studies, key=studies.count)
    for ax, name in zip(axes, "xyz"):
        for record in records:
            label = f"N = {record.horizon}" + ("" if record.spec.study == study else f" ({record.id})")
            _series(ax, record, record.trajectory.outputs[:, OUTPUT_INDEX[name]], label,
                    t_max=t_max, color=colors[record.horizon], linewidth=1.2)
        _reference(ax, records[0], OUTPUT_INDEX[name], t_max=t_max)
        ax.set_ylabel(AXIS_LABELS[name])
    figure.suptitle(title)
    _shared_legend(figure, axes[0])
    return figure


def _horizon_palette(horizons: list[int]) -> dict[int, tuple]:
    """Sequential colours by N (viridis: short horizons dark, long ones yellow)."""
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    ordered = sorted(set(horizons))
    return {n: cmap(0.9 * i / max(len(ordered) - 1, 1)) for i, n in enumerate(ordered)}


@styled
def stability_overview_figure(rows: list[dict], title: str) -> Figure:
    """One cell per MPC case: a row per setup (case id without N), a column per N, coloured by
    the verdict and showing "V* increases / Lyapunov violations"."""
    setups = list(dict.fromkeys(row["setup"] for row in rows))
    horizons = sorted({row["horizon"] for row in rows})
    figure = new_figure(max(6.0, 3.2 + 1.1 * len(horizons)), 1.8 + 0.4 * len(setups))
    ax = figure.add_subplot()
    for row in rows:
        i, j = setups.index(row["setup"]), horizons.index(row["horizon"])
        color = VERDICT_COLORS[row["verdict"]]
        ax.add_patch(_cell_patch(j, i, color))
        extra = [f"○ {row['fallback_steps']}"] if row["fallback_steps"] else []
        if row["status"] == "diverged":
            extra.append(f"≤ {row['last_logged_s']:.1f} s")
        lines = [f"{row['vstar_increases']} / {row['lyapunov_violations']}"] + ([", ".join(extra)] if extra else [])
        text = "\n".join(lines)
        ax.text(j, i, text, ha="center", va="center", fontsize=7.5,
                color="white" if row["verdict"] == "diverged" else "black")
    ax.set_xlim(-0.5, len(horizons) - 0.5)
    ax.set_ylim(len(setups) - 0.5, -0.5)
    ax.set_xticks(range(len(horizons)), [f"N = {n}" for n in horizons])
    fixed = {row["setup"]: row["fixed_point"] for row in rows}
    ax.set_yticks(range(len(setups)), [s + (" (fixed point)" if fixed[s] else "") for s in setups])
    ax.grid(False)
    ax.tick_params(length=0)
    for side in ("left", "bottom"):
        ax.spines[side].set_visible(False)
    ax.set_xlabel("horizon N. Cell: steps where V* increased / Lyapunov decrease violations;\n"
                  "○ steps where the QP had no solution; ≤ t: diverged after the sample at t")
    present = [verdict for verdict in VERDICT_COLORS if any(row["verdict"] == verdict for row in rows)]
    ax.legend(handles=[Patch(color=VERDICT_COLORS[v], label=v) for v in present], loc="upper left",
              bbox_to_anchor=(1.01, 1.0), title="verdict")
    figure.suptitle(title)
    return figure


def _cell_patch(x: float, y: float, color: str):
    from matplotlib.patches import Rectangle

    return Rectangle((x - 0.48, y - 0.46), 0.96, 0.92, facecolor=color, edgecolor="white")


TERMINAL_LABELS = {"dare": "P = DARE", "stage": "P = Q_s", "none": "P = 0"}


def terminal_lines(records: list[CaseRecord]) -> list[tuple[CaseRecord, str, str]]:
    """(record, "P = ...", colour) for V* panels that compare terminal costs, in DARE, stage, none order."""
    order = list(TERMINAL_LABELS)
    records = sorted(records, key=lambda r: order.index(r.spec.controller.terminal))
    return [(r, TERMINAL_LABELS[r.spec.controller.terminal], TERMINAL_COLORS[r.spec.controller.terminal])
            for r in records]


def horizon_lines(records: list[CaseRecord]) -> list[tuple[CaseRecord, str, str]]:
    """(record, "N = n", colour) for V* panels that compare horizons."""
    return [(r, f"N = {r.horizon}", HORIZON_COLORS.get(r.horizon, SERIES_COLORS[r.horizon % 7]))
            for r in sorted(records, key=lambda r: r.horizon)]
