"""One look for every figure, and the Agg canvas that renders it (headless; pyplot is never imported).

Figures are plain ``matplotlib.figure.Figure`` objects with an Agg canvas attached, so nothing
touches matplotlib's global backend or figure manager and a figure is freed when it is dropped.
"""

from __future__ import annotations

import contextlib
import functools
import io
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.figure import Figure

from quadstudy.plots.png import png_bytes
from quadstudy.results.atomic import atomic_file

FORMATS = ("png", "svg", "pdf")

#: rc settings applied while a figure is built and saved.
RC = {
    "figure.facecolor": "white",
    "savefig.dpi": 150,
    "font.size": 9.5,
    "axes.titlesize": 10,
    "axes.labelsize": 9.5,
    "axes.grid": True,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "legend.fontsize": 8,
    "legend.framealpha": 0.85,
    "lines.linewidth": 1.6,
    "svg.hashsalt": "quadstudy",  # stable element ids, so an SVG only changes when its data does
}

#: The reference is always black and dashed; input bounds red and dotted.
REFERENCE = {"color": "black", "linestyle": "--", "linewidth": 1.2}
BOUND = {"color": "tab:red", "linestyle": ":", "linewidth": 1.3}
DIVERGED_MARKER = {
    "marker": "X",
    "markersize": 8,
    "color": "tab:red",
    "linestyle": "none",
    "zorder": 6,
}  # above legends (5)
TERMINAL_COLORS = {"dare": "tab:blue", "stage": "tab:orange", "none": "tab:green"}
HORIZON_COLORS = {3: "tab:red", 4: "tab:purple", 10: "tab:gray"}
SERIES_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive")
#: Stability verdict -> cell colour of the overview figure (green holds ... dark red diverged).
VERDICT_COLORS = {
    "decrease holds": "#1a9850",
    "V* non-increasing": "#a6d96a",
    "V* increases": "#fee08b",
    "not converging": "#fdae61",
    "growing": "#f46d43",
    "diverged": "#a50026",
    "lost": "#d73027",
}

TIME_LABEL = "time t (s)"
AXIS_LABELS = {"x": "x (m)", "y": "y (m)", "z": "altitude z (m)", "psi": "yaw ψ (rad)"}


_APPLIED: list = []  # the rc_context ``apply`` entered, while it holds


def apply() -> None:
    """Put ``RC`` in force until ``restore``: a plot run styles once, not once per figure (entering
    an rc_context copies every rc value)."""
    if not _APPLIED:
        context = matplotlib.rc_context(RC)
        context.__enter__()
        _APPLIED.append(context)


def restore() -> None:
    """Undo ``apply``; drop the figures kept for reuse (``reused``)."""
    _REUSED.clear()
    if _APPLIED:
        _APPLIED.pop().__exit__(None, None, None)


def _styling():
    return contextlib.nullcontext() if _APPLIED else matplotlib.rc_context(RC)


def styled(build):
    """Run a figure builder under ``RC`` (rc values are read when artists are created)."""

    @functools.wraps(build)
    def wrapper(*args, **kwargs):
        with _styling():
            return build(*args, **kwargs)

    return wrapper


#: Renderers kept for reuse, one per (width px, height px, dpi), the least recently used dropped first.
RENDERERS_KEPT = 8
_RENDERERS: OrderedDict[tuple, RendererAgg] = OrderedDict()


class SharedRendererCanvas(FigureCanvasAgg):
    """An Agg canvas that draws with the renderer of this process for its pixel size and dpi.

    matplotlib caches text extents and parsed mathtext per renderer, and a new canvas makes a new
    renderer: every figure measured its tick labels and titles again (a tenth of a plot run). Figures
    of a plot run come in a few sizes, so sharing renderers keeps those caches warm. A draw clears
    the renderer first, so a figure's pixels are valid until the next figure of its size is drawn.
    """

    def get_renderer(self):
        width, height = self.get_width_height(physical=True)
        key = (width, height, self.figure.dpi)
        renderer = _RENDERERS.pop(key, None) or RendererAgg(width, height, self.figure.dpi)
        _RENDERERS[key] = renderer
        while len(_RENDERERS) > RENDERERS_KEPT:
            _RENDERERS.popitem(last=False)
        self.renderer = renderer
        return renderer


def new_figure(width: float, height: float, fixed: bool = False) -> Figure:
    """A figure of ``width`` x ``height`` inches on an Agg canvas (``SharedRendererCanvas``);
    constrained layout, or none when ``fixed`` (the caller places its axes with ``fixed_layout``).
    The layout is set here, not by an rc value: saving resets a figure's layout engine to the rc
    default, which would turn a reused fixed figure (``reused``) into a constrained one."""
    figure = Figure(figsize=(width, height), layout="none" if fixed else "constrained")
    SharedRendererCanvas(figure)
    return figure


#: Figures kept for reuse during a plot run (``reused``), the least recently used dropped first.
FIGURES_KEPT = 12
_REUSED: OrderedDict[tuple, Figure] = OrderedDict()


def reused(key: tuple, make: Callable[[], Figure]) -> Figure:
    """During a plot run (between ``apply`` and ``restore``): the figure ``make`` built for ``key``
    before, emptied (``empty``), or a new one; otherwise always a new one (``make()``).

    ``key`` must name everything ``make`` depends on (the builder and its layout arguments). New axes
    create their ticks (five artists each) when first drawn, which was a fifth of a plot run; a reused
    figure keeps its axes and ticks. A figure returned during a plot run is therefore only valid until
    the next figure of the same ``key`` is built: save it first (the plot workers do).
    """
    if not _APPLIED:
        return make()
    figure = _REUSED.pop(key, None)
    if figure is None:
        figure = make()
    else:
        empty(figure)
    _REUSED[key] = figure
    while len(_REUSED) > FIGURES_KEPT:
        _REUSED.popitem(last=False)
    return figure


def empty(figure: Figure) -> None:
    """Remove what a builder drew on ``figure`` (lines, patches, collections, texts, legends, titles)
    and let every axes autoscale again to what is drawn next; the axes, their layout, labels, scales and
    ticks stay."""
    for artist in [*figure.legends, *figure.texts]:  # texts: the suptitle too
        artist.remove()
    for ax in figure.axes:
        legend = ax.get_legend()
        for artist in [
            *ax.lines,
            *ax.patches,
            *ax.collections,
            *ax.texts,
            *ax.images,
            *([legend] if legend else []),
        ]:
            artist.remove()
        for loc in ("left", "center", "right"):
            if ax.get_title(loc):
                ax.set_title("", loc=loc)
        ax.relim()
        ax.set_autoscale_on(True)


def fixed_layout(
    figure: Figure,
    rows: int,
    columns: int = 1,
    *,
    left: float = 0.95,
    right: float = 0.3,
    top: float = 0.55,
    bottom: float = 0.5,
    gap: float = 0.45,
    column_gap: float = 0.9,
) -> None:
    """Margins and the gaps between a grid of ``rows`` x ``columns`` axes (``gap`` between rows,
    ``column_gap`` between columns), in inches, without a layout engine: a constrained layout draws
    a figure twice when it is saved, which doubled the cost of the per-case figures."""
    width, height = figure.get_size_inches()
    axes_height = (height - top - bottom - gap * (rows - 1)) / rows
    axes_width = (width - left - right - column_gap * (columns - 1)) / columns
    figure.subplots_adjust(
        left=left / width,
        right=1 - right / width,
        bottom=bottom / height,
        top=1 - top / height,
        hspace=gap / axes_height,
        wspace=column_gap / axes_width,
    )


#: Deflate level of PNG files (``png.png_bytes``): 1, several times faster than zlib's default 6.
PNG_COMPRESS_LEVEL = 1


def save(figure: Figure, path: Path) -> Path:
    """Write the figure; the format is the file suffix. PNG: the Agg pixels at ``savefig.dpi``
    encoded by ``png.png_bytes``. Dates are left out of SVG and PDF files so the same logs give the
    same bytes."""
    fmt = path.suffix.lstrip(".")
    path.parent.mkdir(parents=True, exist_ok=True)
    with _styling():
        if fmt == "png":
            data = _png(figure)
            with atomic_file(path) as stream:
                stream.write(data)
        else:
            metadata = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}[fmt]
            with atomic_file(path) as stream:
                figure.savefig(stream, format=fmt, metadata=metadata)
    return path


def _png(figure: Figure) -> bytes:
    """The figure drawn at ``savefig.dpi`` as PNG bytes (``savefig`` to raw RGBA, then encoded)."""
    dpi = matplotlib.rcParams["savefig.dpi"]
    raw = io.BytesIO()
    figure.savefig(raw, format="rgba", dpi=dpi)
    renderer = figure.canvas.renderer  # the one the pixels were drawn with
    pixels = np.frombuffer(raw.getbuffer(), np.uint8).reshape(int(renderer.height), int(renderer.width), 4)
    return png_bytes(pixels, dpi, PNG_COMPRESS_LEVEL)
