"""Figure builders: each takes cases read from their MCAP logs and returns a Figure.

Every line drawn is a logged series (sample times on x, the logged values on y; held inputs as
steps), so a figure can be checked against its log. A case that diverged (or was lost) is drawn up
to its last logged sample, marked with a red X and "diverged" (or "lost") in its legend entry.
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
    fixed_layout,
    new_figure,
    reused,
    styled,
)
from quadstudy.results.trajectory import (
    FORCE_NAMES,
    INPUT_NAMES,
    OUTPUT_NAMES,
    STOPPED_STATUSES,
)
from quadstudy.study.case import CaseSpec

OUTPUT_INDEX = {name: i for i, name in enumerate(OUTPUT_NAMES)}
WIDTH = 7.5
TITLE_Y = (
    1.0  # axes titles at a fixed height: matplotlib's automatic one measures every tick label at each draw
)
ROW_HEIGHT = 1.9


# ---------------------------------------------------------------- shared pieces


def input_bound(spec: CaseSpec) -> tuple[float | None, str]:
    """The per-rotor input bound |u_i| <= b of a case (N), and where it comes from.

    The case's resolved bound (``CaseSpec.input_bound``): the controller's (null = unconstrained); for
    the altitude PID m g / 4 of the plant, the bound of eq. 4.17 that it does not enforce.
    """
    bound = spec.input_bound
    if spec.controller.kind == "pid" and spec.controller.loops == "altitude":
        return bound, f"m g/4, m = {spec.vehicle.mass:g} kg, not enforced by the altitude PID"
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
        offset, amplitude, rate = reference.offset, reference.amplitude, reference.rate
        return f"chirp {reference.axis} = {offset:g} + {amplitude:g} sin({rate:g} t²)"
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
    status = record.trajectory.status
    if status not in STOPPED_STATUSES:
        return ""
    return f" ({status} after t = {record.trajectory.time[-1]:.1f} s)"


def _series(
    ax: Axes,
    record: CaseRecord,
    values: np.ndarray,
    label: str,
    t_max: float | None = None,
    note: bool = True,
    **style,
):
    """Plot one logged series against the sample times (up to ``t_max``); mark a divergence (and
    say so in the label when ``note``)."""
    time = record.trajectory.time
    keep = slice(None) if t_max is None else time <= t_max + 1e-9
    (line,) = ax.plot(
        time[keep], values[keep], label=label + (_diverged_note(record) if note else ""), **style
    )
    if record.trajectory.status in STOPPED_STATUSES and t_max is None and len(time):
        ax.plot(time[-1:], values[-1:], **DIVERGED_MARKER)
    return line


def _reference(
    ax: Axes, record: CaseRecord, column: int, t_max: float | None = None, label: str = "reference"
):
    time = record.trajectory.time
    keep = slice(None) if t_max is None else time <= t_max + 1e-9
    return ax.plot(time[keep], record.trajectory.reference[keep, column], label=label, zorder=4, **REFERENCE)[
        0
    ]


def _time_rows(
    rows: int,
    height: float = ROW_HEIGHT,
    width: float = WIDTH,
    *,
    title_lines: int = 1,
    right: float = 0.3,
    bottom: float = 0.5,
    gap: float = 0.45,
    row_title_lines: int = 1,
) -> tuple[Figure, list[Axes]]:
    """``rows`` axes sharing the time axis, placed by ``fixed_layout`` (margins in inches; room
    above the first row for the figure's title and the row's own title of ``row_title_lines``);
    reused within a plot run (``style.reused``)."""
    top = 0.2 + 0.2 * title_lines + 0.16 * row_title_lines

    def make() -> Figure:
        figure = new_figure(width, top + bottom + height * rows + gap * (rows - 1), fixed=True)
        axes = figure.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
        fixed_layout(figure, rows, right=right, top=top, bottom=bottom, gap=gap)
        axes[-1].set_xlabel(TIME_LABEL)
        return figure

    figure = reused(("time rows", rows, height, width, top, right, bottom, gap), make)
    return figure, list(figure.axes)


def _title_lines(title: str, records: list[CaseRecord]) -> int:
    """How many lines ``_title`` writes."""
    return title.count("\n") + 1 + sum(r.trajectory.status != "ok" for r in records)


def _shade_disturbance(axes: list[Axes], record: CaseRecord) -> None:
    """Shade, on every axis, the held intervals in which the case's external force acts."""
    traj = record.trajectory
    acting = np.any(traj.disturbance != 0.0, axis=1)
    for i, ax in enumerate(axes):
        _shade(ax, traj.time, acting, label="force acting" if i == 0 else None)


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
    ax.set_title(text, loc="right", fontsize=8, color="0.25", y=TITLE_Y)


def _shared_legend(figure: Figure, axes: list[Axes], columns: int = 3) -> None:
    """One legend for every row (each label once), under the time axis; the figure's bottom margin
    (``legend_rows``) leaves it the room."""
    entries: dict[str, object] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=False):
            entries.setdefault(label, handle)
    figure.legend(
        list(entries.values()),
        list(entries),
        loc="lower center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=min(len(entries), columns),
        frameon=False,
    )


def _legend_bottom(labels: int, columns: int = 3) -> float:
    """The bottom margin (in) for the time label and a shared legend of ``labels`` entries."""
    return 0.55 + 0.2 * -(-labels // columns)


def _title(figure: Figure, title: str, records: list[CaseRecord]) -> None:
    """The figure title, with the reason of any case that did not finish (after its id when the
    figure shows several cases; one case's figure names it in ``title``)."""
    reasons = [
        r.trajectory.message if len(records) == 1 else f"{r.id}: {r.trajectory.message}"
        for r in records
        if r.trajectory.status != "ok"
    ]
    figure.suptitle("\n".join([title, *reasons]))


def _mark_step(ax: Axes, record: CaseRecord, column: int) -> bool:
    """On the stepped output, the summary's step metrics (``metrics.step_info``): the rise interval
    shaded, the settling band around the final value with the settling time, the peak marked, each
    with its number in the legend. False when the response has no step metrics."""
    traj, start = record.trajectory, record.spec.reference.initial[column]
    y = traj.outputs[:, column]
    info = metrics.step_info(traj.time, y, y_initial=start)
    if np.isnan(info.rise_time_s):
        return False
    low, high = metrics.rise_interval(traj.time, y, y_initial=start)
    band = metrics.SETTLING_THRESHOLD * abs(y[-1] - start)
    levels = "-".join(f"{100 * level:g}" for level in metrics.RISE_LIMITS)
    ax.axvspan(
        low,
        high,
        color="tab:green",
        alpha=0.15,
        linewidth=0,
        label=f"rise {levels} %: {info.rise_time_s:.3f} s",
    )
    ax.axhspan(
        y[-1] - band,
        y[-1] + band,
        color="tab:purple",
        alpha=0.12,
        linewidth=0,
        label=f"±{100 * metrics.SETTLING_THRESHOLD:g} % band, settled at {info.settling_time_s:.3f} s",
    )
    ax.axvline(info.settling_time_s, color="tab:purple", linestyle=":", linewidth=1.0)
    k = int(np.argmax(np.abs(y)))
    ax.plot(
        traj.time[k : k + 1],
        y[k : k + 1],
        "v",
        color="tab:red",
        markersize=6,
        zorder=5,
        label=f"peak {info.peak:.4g} at {info.peak_time_s:.2f} s, overshoot {info.overshoot_pct:.2f} %",
    )
    return True


# ---------------------------------------------------------------- per-case figures


@styled
def tracking_figure(record: CaseRecord, outputs=OUTPUT_NAMES, title: str | None = None) -> Figure:
    """The outputs (x, y, z, psi by default) against their reference, one row each.

    A step reference's stepped output gets its step metrics marked (``_mark_step``), every other
    row its RMSE; the intervals in which an external force acts are shaded.
    """
    title = title or f"{record.id}: outputs and reference"
    traj = record.trajectory
    step_axis = record.spec.reference.axis if record.spec.reference.kind == "step" else None
    acting = bool(np.any(traj.disturbance != 0.0))
    labels = 2 + acting + (3 if step_axis in outputs else 0)
    figure, axes = _time_rows(
        len(outputs), title_lines=_title_lines(title, [record]), bottom=_legend_bottom(labels)
    )
    for ax, name in zip(axes, outputs, strict=False):
        column = OUTPUT_INDEX[name]
        _series(ax, record, traj.outputs[:, column], case_label(record), color=SERIES_COLORS[0])
        _reference(ax, record, column)
        ax.set_ylabel(AXIS_LABELS[name])
        _min_span(ax)
        unit = "rad" if name == "psi" else "m"
        if not (name == step_axis and _mark_step(ax, record, column)):
            _note(ax, f"RMSE {metrics.rmse(traj.outputs[:, column], traj.reference[:, column]):.4g} {unit}")
    _shade_disturbance(axes, record)
    _title(figure, title, [record])
    _shared_legend(figure, axes)
    return figure


@styled
def inputs_figure(records: list[CaseRecord], title: str | None = None) -> Figure:
    """Rotor thrust deviations u_k with the input bound (``input_bound``), one row per case.

    Held inputs (MPC, discrete PID) are drawn as steps over [t_k, t_k+1); the continuous PID's
    samples are joined by lines, its derivative kicks (impulses K_d dr at reference jumps, not part
    of the sampled input) are stated in a note. Rotors whose logged inputs agree to ``SAME_INPUT``
    are drawn once (the first one's series), labelled together: F1 = F2 = F3 = F4 when equal,
    F1 ≈ F2 ≈ F3 ≈ F4 (within d N) when they differ by round-off, so the legend lists what is seen.
    The intervals in which an external force acts are shaded.
    """
    title = title or "Inputs"
    notes = [_input_notes(record) for record in records]
    figure, axes = _time_rows(
        len(records),
        height=2.1,
        title_lines=_title_lines(title, records),
        right=1.9,
        gap=0.35 + 0.16 * max(len(n) for n in notes),
        row_title_lines=len(notes[0]),
    )
    for ax, record, lines in zip(axes, records, notes, strict=False):
        u, spec = record.trajectory.input, record.spec
        held = _held(record)
        for group, color in zip(_matching_columns(u), SERIES_COLORS, strict=False):
            _series(
                ax,
                record,
                u[:, group[0]],
                _group_label(u, group),
                note=False,
                drawstyle="steps-post" if held else "default",
                color=color,
            )
        bound, _ = input_bound(spec)
        if bound is not None:
            ax.axhline(bound, label=f"bound ±{bound:.4g} N", **BOUND)
            ax.axhline(-bound, **BOUND)
        ax.set_ylabel("rotor thrust\nfrom hover (N)")
        ax.set_title("\n".join(lines), loc="left", fontsize=8.5, y=TITLE_Y)
        _shade_disturbance([ax], record)
        _legend(ax)
    _title(figure, title, records)
    return figure


def _held(record: CaseRecord) -> bool:
    """The input is held over [t_k, t_k+1) (MPC, discrete PID), so it is drawn as steps."""
    return record.spec.controller.kind == "mpc" or record.spec.controller.mode == "discrete"


def _input_notes(record: CaseRecord) -> list[str]:
    """The title lines of a case's inputs row: the case, where its bound comes from, PID kicks."""
    notes = [f"bound: {input_bound(record.spec)[1]}"] + ([] if _held(record) else [_kick_note(record)])
    return [case_label(record) + _diverged_note(record), *(n for n in notes if n)]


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
    what = (
        f"derivative kicks (impulses, not drawn) at {count} samples, largest"
        if count > 1
        else "derivative kick (an impulse, not drawn) of"
    )
    return f"{what} K_d Δr = {kicks[k]:.3g} N s per rotor at t = {record.trajectory.time[k]:.1f} s"


SAME_INPUT = 1e-9  # N: rotor inputs closer than this at every sample are drawn as one line


def _matching_columns(u: np.ndarray) -> list[list[int]]:
    """Groups of the columns of (K, 4) ``u`` within ``SAME_INPUT`` of the group's first column."""
    groups: list[list[int]] = []
    for i in range(u.shape[1]):
        for group in groups:
            if np.all(np.abs(u[:, group[0]] - u[:, i]) <= SAME_INPUT):
                group.append(i)
                break
        else:
            groups.append([i])
    return groups


def _group_label(u: np.ndarray, group: list[int]) -> str:
    """'F1 = F2' for identical series, 'F1 ≈ F2 (within d N)' for series apart by round-off."""
    names = [INPUT_NAMES[i] for i in group]
    spread = float(max(np.abs(u[:, group[0]] - u[:, i]).max(initial=0.0) for i in group))
    if spread == 0.0:
        return " = ".join(names)
    return " ≈ ".join(names) + f"\n(within {spread:.0e} N)"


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
        ax.plot(
            traj.time[fallback],
            _last_finite(traj.cost)[fallback],
            "o",
            markerfacecolor="none",
            color=color,
            markersize=5,
        )
        verdict = stability_row(record)["verdict"]
        verdict = "" if verdict == "diverged" else f", {verdict}"  # _series says "diverged after ..."
        circles = f", {fallback.size} ○" if fallback.size else ""
        _series(ax, record, traj.cost, f"{label}: {len(increases)} ▲{circles}{verdict}", color=color)
        ax.plot(traj.time[increases], traj.cost[increases], "^", color=color, markersize=3.5, alpha=0.8)
    ax.set_yscale("log", nonpositive="mask")
    ax.set_ylabel("V*(k)")
    ax.legend(loc="best")


@styled
def vstar_figure(
    panels: dict[str, list[tuple[CaseRecord, str, str]]], title: str, columns: int = 1
) -> Figure:
    """V*(k) over time: one panel per entry of ``panels`` (title -> [(record, label, colour)]),
    laid out in ``columns``; a triangle marks every k where V* rose above V*(k-1). Reused within a
    plot run (``style.reused``)."""
    rows = -(-len(panels) // columns)
    top = 0.2 + 0.2 * (title.count("\n") + 1) + 0.2

    def make() -> Figure:
        figure = new_figure(WIDTH if columns == 1 else 4.4 * columns, 0.9 + 2.6 * rows, fixed=True)
        axes = figure.subplots(rows, columns, squeeze=False, sharex=True)
        fixed_layout(figure, rows, columns, left=0.8, right=0.2, top=top, gap=0.4, column_gap=0.85)
        for ax in axes[-1]:
            ax.set_xlabel(TIME_LABEL)
        for ax in list(axes.flat)[len(panels) :]:
            ax.set_visible(False)
        return figure

    figure = reused(("vstar", rows, columns, len(panels), top), make)
    for ax, (panel_title, lines) in zip(figure.axes, panels.items(), strict=False):
        _vstar_panel(ax, lines)
        ax.set_title(panel_title, loc="left", y=TITLE_Y)
    figure.suptitle(title)
    return figure


def case_vstar_figure(record: CaseRecord) -> Figure:
    """One MPC case's V*(k)."""
    panel = f"reference: {reference_description(record)}"
    figure = vstar_figure(
        {panel: [(record, case_label(record), SERIES_COLORS[0])]},
        f"{record.id}: optimal cost V*(k)\n{VSTAR_MARKERS}",
    )
    _shade_disturbance(figure.axes, record)
    return figure


@styled
def xy_figure(record: CaseRecord, title: str | None = None) -> Figure:
    """The path seen from above: the flown (x, y) against the reference's, equal scales, the start
    and the end marked."""

    def make() -> Figure:
        figure = new_figure(6.2, 5.6, fixed=True)
        figure.add_subplot()
        fixed_layout(figure, 1, left=0.85, right=0.3, top=0.6, bottom=0.55)
        return figure

    figure = reused(("xy",), make)
    (ax,) = figure.axes
    position, reference = record.trajectory.outputs[:, :2], record.trajectory.reference[:, :2]
    ax.plot(*reference.T, label="reference", zorder=4, **REFERENCE)
    ax.plot(*position.T, label=case_label(record) + _diverged_note(record), color=SERIES_COLORS[0])
    ax.plot(*position[:1].T, "o", color="black", markersize=4, label="start")
    ax.plot(*position[-1:].T, "s", color=SERIES_COLORS[0], markersize=4, label="end")
    if record.trajectory.status in STOPPED_STATUSES:
        ax.plot(*position[-1:].T, **DIVERGED_MARKER)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(AXIS_LABELS["x"])
    ax.set_ylabel(AXIS_LABELS["y"])
    ax.legend(loc="best")
    _title(figure, title or f"{record.id}: path in the x-y plane", [record])
    return figure


def moves_in_plane(record: CaseRecord, span: float = 1e-6) -> bool:
    """The reference moves in both x and y (by more than ``span`` m): an x-y view says something."""
    reference = record.trajectory.reference[:, :2]
    return bool(len(reference) and np.all(np.ptp(reference, axis=0) > span))


# ---------------------------------------------------------------- paper figures


@styled
def path3d_figure(record: CaseRecord, title: str) -> Figure:
    """The flown path against the reference path in 3-D, with start and end marked."""
    figure = new_figure(6.5, 5.6, fixed=True)
    ax = figure.add_subplot(projection="3d")
    fixed_layout(figure, 1, left=0.05, right=0.3, top=0.35, bottom=0.1)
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
    figure = new_figure(4.3 * len(records), 0.9 + 1.8 * 4, fixed=True)
    grid = figure.subplots(4, len(records), sharex=True, sharey="row", squeeze=False)
    fixed_layout(figure, 4, len(records), left=0.8, right=1.3, top=0.62, gap=0.3, column_gap=0.5)
    for column, record in enumerate(records):
        traj, axes = record.trajectory, grid[:, column]
        acting = np.any(traj.disturbance != 0.0, axis=1)
        for ax, name in zip(axes[:3], "xyz", strict=False):
            _series(ax, record, traj.outputs[:, OUTPUT_INDEX[name]], "position", color=SERIES_COLORS[0])
            _reference(ax, record, OUTPUT_INDEX[name])
            ax.set_ylabel(AXIS_LABELS[name])
        for i, name in enumerate(FORCE_NAMES):
            _series(
                axes[3],
                record,
                traj.disturbance[:, i],
                name,
                drawstyle="steps-post",
                color=SERIES_COLORS[i + 2],
            )
        axes[3].set_ylabel("force (N)")
        axes[3].set_xlabel(TIME_LABEL)
        for ax in axes:
            _shade(ax, traj.time, acting, label="force acting" if ax is axes[3] else None)
        forces = "; ".join(_describe_force(force) for force in record.spec.disturbances) or "no force"
        axes[0].set_title(
            f"{record.spec.axes.get('disturbance', record.id)}: {forces}", loc="left", fontsize=9
        )
    for ax in grid[:3, 0]:
        _min_span(ax)
    _legend(grid[0, -1])
    _legend(grid[3, -1])
    figure.suptitle(title)
    return figure


def _shade(ax: Axes, time: np.ndarray, acting: np.ndarray, label: str | None = None) -> None:
    """Shade the held intervals [t_k, t_k+1) in which the force acts, one span per run of
    consecutive ones (``label`` on the first)."""
    for start, end in acting_spans(time, acting):
        ax.axvspan(start, end, color="0.6", alpha=0.18, linewidth=0, label=label)
        label = None


def acting_spans(time: np.ndarray, acting: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) in s of each run of consecutive held intervals [t_k, t_k+1) where ``acting``
    (K bools, one per sample time of the (K,) ``time``); the last interval ends one step after t_K-1."""
    step = np.diff(time).min() if len(time) > 1 else 0.0
    ends = np.append(time[1:], time[-1:] + step)
    edges = np.diff(np.concatenate(([0], np.asarray(acting, dtype=int), [0])))
    first, last = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(time[a]), float(ends[b])) for a, b in zip(first, last, strict=True)]


@styled
def horizon_sweep_figure(records: list[CaseRecord], title: str, t_max: float | None = None) -> Figure:
    """Position x, y, z of MPC cases that differ only in N, against the reference (up to ``t_max``),
    each N its own colour and dash; below, the RMSE of x, y, z and of the 3-D position against N
    over the same time window (hollow markers: a case that diverged, over its logged samples).
    A case from another study than most of them is named in its legend entry."""
    records = sorted(records, key=lambda r: r.horizon)
    figure = new_figure(WIDTH, 1.1 + 2.0 * 3 + 0.4 + 2.3, fixed=True)
    grid = figure.add_gridspec(5, 1, height_ratios=[1, 1, 1, 0.2, 1.15], hspace=0.16)
    axes = [figure.add_subplot(grid[0])]
    axes += [figure.add_subplot(grid[i], sharex=axes[0]) for i in (1, 2)]
    summary = figure.add_subplot(grid[4])
    fixed_layout(figure, 1, right=1.75, top=0.55, bottom=0.55)
    styles = _horizon_styles([r.horizon for r in records])
    studies = [r.spec.study for r in records]
    study = max(studies, key=studies.count)
    for ax, name in zip(axes, "xyz", strict=False):
        for record in records:
            label = f"N = {record.horizon}" + ("" if record.spec.study == study else f" ({record.id})")
            _series(
                ax,
                record,
                record.trajectory.outputs[:, OUTPUT_INDEX[name]],
                label,
                t_max=t_max,
                linewidth=1.3,
                **styles[record.horizon],
            )
        _reference(ax, records[0], OUTPUT_INDEX[name], t_max=t_max)
        ax.set_ylabel(AXIS_LABELS[name])
    for ax in axes[:2]:
        ax.tick_params(labelbottom=False)
    axes[2].set_xlabel(TIME_LABEL)
    _legend(axes[0])
    _rmse_panel(summary, records, t_max)
    figure.suptitle(title)
    return figure


def _horizon_styles(horizons: list[int]) -> dict[int, dict]:
    """A qualitative colour and, alternately, a solid or dash-dot line per N (neighbours differ in both)."""
    palette = (
        "tab:blue",
        "tab:orange",
        "tab:green",
        "tab:red",
        "tab:purple",
        "tab:brown",
        "tab:pink",
        "tab:olive",
        "tab:cyan",
        "tab:gray",
    )
    ordered = sorted(set(horizons))
    return {
        n: {"color": palette[i % len(palette)], "linestyle": "-" if i % 2 == 0 else "-."}
        for i, n in enumerate(ordered)
    }


def _rmse_panel(ax: Axes, records: list[CaseRecord], t_max: float | None) -> None:
    """RMSE (m) of x, y, z and of the position error norm against N, over t <= t_max."""
    horizons = [r.horizon for r in records]
    window = [r.trajectory.time <= t_max + 1e-9 if t_max is not None else slice(None) for r in records]
    flown = [
        (r.trajectory.outputs[keep, :3], r.trajectory.reference[keep, :3])
        for r, keep in zip(records, window, strict=False)
    ]
    diverged = np.array([r.trajectory.status in STOPPED_STATUSES for r in records])
    series = {name: [metrics.rmse(y[:, i], ref[:, i]) for y, ref in flown] for i, name in enumerate("xyz")}
    series["position"] = [float(np.sqrt(np.mean(np.sum((y - ref) ** 2, axis=1)))) for y, ref in flown]
    for (name, values), color in zip(series.items(), SERIES_COLORS, strict=False):
        values = np.array(values)
        style = {
            "color": "black" if name == "position" else color,
            "linewidth": 1.8 if name == "position" else 1.1,
        }
        ax.plot(horizons, values, "-", label=f"RMSE {name}", **style)
        ax.plot(np.array(horizons)[~diverged], values[~diverged], "o", markersize=4, color=style["color"])
        ax.plot(
            np.array(horizons)[diverged],
            values[diverged],
            "o",
            markersize=5,
            markerfacecolor="none",
            color=style["color"],
        )
    ax.set_xticks(sorted(set(horizons)))
    ax.set_xlabel("horizon N")
    ax.set_ylabel("RMSE (m)")
    window_text = "whole run" if t_max is None else f"t ≤ {t_max:g} s"
    ax.set_title(f"tracking error against N ({window_text})", loc="left", fontsize=9, y=TITLE_Y)
    _legend(ax)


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
        if row["status"] in STOPPED_STATUSES:
            extra.append(f"≤ {row['last_logged_s']:.1f} s")
        lines = [f"{row['vstar_increases']} / {row['lyapunov_violations']}"] + (
            [", ".join(extra)] if extra else []
        )
        text = "\n".join(lines)
        ax.text(
            j,
            i,
            text,
            ha="center",
            va="center",
            fontsize=7.5,
            color="white" if row["verdict"] in STOPPED_STATUSES else "black",
        )
    ax.set_xlim(-0.5, len(horizons) - 0.5)
    ax.set_ylim(len(setups) - 0.5, -0.5)
    ax.set_xticks(range(len(horizons)), [f"N = {n}" for n in horizons])
    fixed = {row["setup"]: row["fixed_point"] for row in rows}
    ax.set_yticks(range(len(setups)), [s + (" (fixed point)" if fixed[s] else "") for s in setups])
    ax.grid(False)
    ax.tick_params(length=0)
    for side in ("left", "bottom"):
        ax.spines[side].set_visible(False)
    ax.set_xlabel(
        "horizon N. Cell: steps where V* increased / Lyapunov decrease violations;\n"
        "○ steps where the QP had no solution; ≤ t: diverged after the sample at t"
    )
    present = [verdict for verdict in VERDICT_COLORS if any(row["verdict"] == verdict for row in rows)]
    ax.legend(
        handles=[Patch(color=VERDICT_COLORS[v], label=v) for v in present],
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        title="verdict",
    )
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
    return [
        (r, TERMINAL_LABELS[r.spec.controller.terminal], TERMINAL_COLORS[r.spec.controller.terminal])
        for r in records
    ]


def horizon_lines(records: list[CaseRecord]) -> list[tuple[CaseRecord, str, str]]:
    """(record, "N = n", colour) for V* panels that compare horizons."""
    return [
        (r, f"N = {r.horizon}", HORIZON_COLORS.get(r.horizon, SERIES_COLORS[r.horizon % 7]))
        for r in sorted(records, key=lambda r: r.horizon)
    ]
