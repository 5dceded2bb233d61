"""The report as one self-contained HTML page (``quadstudy report --format html``).

One file, nothing fetched: the style sheet is inline, every figure is a ``data:`` URI, there is no
script. It holds a contents list; per profile the paper's tables (ours beside the paper's, each
cell coloured by its relative difference, ``DIFFERENCE_CLASSES``) and each study's own table; per
study folder the stability overview (its table and figure) and the figures ``quadstudy plot`` draws,
the per-case ones folded away. The figures come in as ``FigureSet`` (files already drawn): this
module draws nothing.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from quadstudy.analysis.stability import COLUMNS as STABILITY_COLUMNS
from quadstudy.analysis.stability import VERDICTS
from quadstudy.report.frames import FrameTable
from quadstudy.report.render import fmt, table_grid
from quadstudy.report.tables import MISSING, Table

#: |relative difference| up to each bound -> the CSS class of the cell (the last: anything larger).
DIFFERENCE_CLASSES = ((0.05, "close"), (0.20, "near"), (float("inf"), "far"))
IMAGE_TYPES = {".png": "image/png", ".svg": "image/svg+xml"}
CASE_FIGURES = "cases"  # the sub-folder of per-case figures (``plots.CASES_DIR``)

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2rem auto; max-width: 80rem; padding: 0 1rem;
       color: #222; }
h1 { font-size: 1.6rem; } h2 { border-bottom: 1px solid #ccc; margin-top: 2.5rem; } h3 { margin-top: 1.8rem; }
table { border-collapse: collapse; font-size: 0.85rem; margin: 0.5rem 0; display: block; overflow-x: auto; }
th, td { border: 1px solid #ddd; padding: 0.2rem 0.5rem; text-align: right; white-space: nowrap; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
.close { background: #dff3df; } .near { background: #fff2c6; } .far { background: #f9d3d0; }
td.missing { background: #eee; color: #777; } td.bad { color: #a00; font-weight: 600; }
.notes { font-size: 0.8rem; color: #555; } .legend span { padding: 0 0.4rem; margin-right: 0.5rem; }
figure { display: inline-block; margin: 0.5rem; vertical-align: top; max-width: 48%; }
figure img { max-width: 100%; border: 1px solid #eee; } figcaption { font-size: 0.8rem; color: #555; }
nav ol { columns: 2; font-size: 0.9rem; }
"""


@dataclass
class FigureSet:
    """What ``quadstudy plot`` drew for one study folder: figures as (name, data URI), and the
    stability rows (``stability.COLUMNS``) of its MPC cases."""

    folder: str
    figures: list[tuple[str, str]]
    stability_rows: list[dict] = field(default_factory=list)

    @classmethod
    def read(cls, folder: str, files: list[Path], out_dir: Path, stability_rows: list[dict]) -> FigureSet:
        """The image ``files`` (under ``out_dir``) embedded as data URIs, named by their path below it."""
        figures = [
            (path.relative_to(out_dir).with_suffix("").as_posix(), data_uri(path))
            for path in files
            if path.suffix in IMAGE_TYPES
        ]
        return cls(folder, figures, stability_rows)


def data_uri(path: Path) -> str:
    return f"data:{IMAGE_TYPES[path.suffix]};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _slug(*parts: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", "-".join(parts)).strip("-").lower()


def _escape(text) -> str:
    return html.escape(str(text), quote=True)


class _Page:
    """Sections in order, and the contents list that links to them."""

    def __init__(self) -> None:
        self.parts: list[str] = []
        self.contents: list[tuple[int, str, str]] = []  # (level, anchor, title)

    def heading(self, level: int, title: str, *anchor_parts: str) -> None:
        anchor = _slug(*anchor_parts)
        self.contents.append((level, anchor, title))
        self.parts.append(f'<h{level} id="{anchor}">{_escape(title)}</h{level}>')

    def add(self, text: str) -> None:
        self.parts.append(text)

    def contents_list(self) -> str:
        items = [
            f'<li class="level{level}"><a href="#{anchor}">{_escape(title)}</a></li>'
            for level, anchor, title in self.contents
        ]
        return '<nav id="contents"><h2>Contents</h2><ol>' + "".join(items) + "</ol></nav>"


# --- paper tables --------------------------------------------------------------------------------


def difference_class(cell) -> str:
    """The CSS class of a paper-table cell: its |relative difference| band, ``missing`` or ``bad``."""
    if cell is None:
        return ""
    if cell.status == MISSING:
        return "missing"
    if cell.status not in ("ok", ""):
        return "bad"
    if cell.rel_diff is None:
        return ""
    return next(name for bound, name in DIFFERENCE_CLASSES if abs(cell.rel_diff) <= bound)


def _paper_table(table: Table) -> str:
    (header, *body), notes = table_grid(table)
    lines = [
        '<table class="paper"><thead><tr>'
        + "".join(f"<th>{_escape(t)}</th>" for t in header)
        + "</tr></thead><tbody>"
    ]
    for i, row in enumerate(body):
        cells = [f"<td>{_escape(row[0])}</td>"]
        for j, text in enumerate(row[1:]):
            cell = table.cell(table.rows[i], table.columns[j]) if table.key != "1" else None
            css = difference_class(cell)
            cells.append(f'<td class="{css}">{_escape(text)}</td>' if css else f"<td>{_escape(text)}</td>")
        lines.append("<tr>" + "".join(cells) + "</tr>")
    lines.append("</tbody></table>")
    footnotes = [f"[{i}] {text}" for i, text in enumerate(notes, 1)] + [text for text in table.notes if text]
    return "".join(lines) + _notes(footnotes)


def _notes(lines: list[str]) -> str:
    return "".join(f'<p class="notes">{_escape(line)}</p>' for line in lines)


def _legend() -> str:
    bands, low = [], 0.0
    for bound, name in DIFFERENCE_CLASSES:
        text = f"|difference| &le; {100 * bound:g} %" if bound != float("inf") else f"&gt; {100 * low:g} %"
        bands.append(f'<span class="{name}">{text}</span>')
        low = bound
    return (
        '<p class="legend">Paper tables: each cell reads <em>ours / paper (relative difference)</em>, '
        f"coloured by the difference: {''.join(bands)}</p>"
    )


def _profile(page: _Page, report) -> None:
    page.heading(2, f"Profile {report.profile}", "profile", report.profile)
    if report.description:
        page.add(f"<p>{_escape(report.description)}</p>")
    page.add(
        f"<p>Results: {_escape(', '.join(str(s) for s in report.sources))} ({report.case_count} cases).</p>"
    )
    page.add(_notes(report.notes))
    for table in report.tables:
        page.heading(3, table.title, report.profile, "table", table.key)
        page.add(_notes([f"Missing: {table.missing}."]) if table.missing else _paper_table(table))
    for table in report.study_tables:
        _frame(page, table, report.profile)


def _frame(page: _Page, table: FrameTable, profile: str) -> None:
    page.heading(3, table.title.replace("`", ""), profile, table.kind, table.study)
    page.add(_grid_html(page, table.grid, table.axis_count, f"study {table.kind}") + _notes(table.notes))


def _grid_html(page: _Page, grid: pd.DataFrame, axis_count: int, css_class: str) -> str:
    """A grid of display text through pandas' ``Styler.to_html``: the first ``axis_count`` columns (what
    names a row) left-aligned, the numbers right-aligned. Its element ids come from its place in the
    page (pandas would draw a random one per table): the same results give the same page, byte for byte."""
    styler = grid.style.format(escape="html").hide(axis="index").set_table_attributes(f'class="{css_class}"')
    styler = styler.set_uuid(f"part{len(page.parts)}")
    if axis_count:
        styler = styler.set_properties(subset=list(grid.columns[:axis_count]), **{"text-align": "left"})
    return styler.to_html()


# --- figures -------------------------------------------------------------------------------------


def _stability(page: _Page, figures: FigureSet) -> None:
    overview = [uri for name, uri in figures.figures if name == "stability_overview"]
    if not figures.stability_rows and not overview:
        return
    page.heading(3, f"Stability overview: {figures.folder}", "stability", figures.folder)
    if figures.stability_rows:
        frame = pd.DataFrame(figures.stability_rows, columns=list(STABILITY_COLUMNS))
        page.add(_grid_html(page, frame.map(_stability_text), 1, "stability"))
        page.add(_notes([f"{name}: {meaning}" for name, meaning in VERDICTS.items()]))
    page.add("".join(_figure("stability_overview", uri) for uri in overview))


def _stability_text(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    return value if isinstance(value, str) else fmt(None if pd.isna(value) else value)


def _figure(name: str, uri: str) -> str:
    return (
        f'<figure><img src="{uri}" alt="{_escape(name)}" loading="eager">'
        f"<figcaption>{_escape(name)}</figcaption></figure>"
    )


def _figures(page: _Page, figures: FigureSet) -> None:
    page.heading(2, f"Figures: {figures.folder}", "figures", figures.folder)
    _stability(page, figures)
    shared = [
        (n, u)
        for n, u in figures.figures
        if not n.startswith(f"{CASE_FIGURES}/") and n != "stability_overview"
    ]
    per_case = [(n, u) for n, u in figures.figures if n.startswith(f"{CASE_FIGURES}/")]
    if shared:
        page.heading(3, f"Figures of the paper: {figures.folder}", "paper-figures", figures.folder)
        page.add("".join(_figure(name, uri) for name, uri in shared))
    if per_case:
        page.heading(3, f"Per-case figures: {figures.folder}", "case-figures", figures.folder)
        page.add(
            f"<details><summary>{len(per_case)} figures (tracking, inputs, V*) of every case</summary>"
            + "".join(_figure(name.split("/", 1)[1], uri) for name, uri in per_case)
            + "</details>"
        )


def html_page(reports, figure_sets: list[FigureSet], source: str = "") -> str:
    """The whole page: contents, every profile's tables, every folder's figures."""
    page = _Page()
    for report in reports:
        _profile(page, report)
    for figures in figure_sets:
        _figures(page, figures)
    head = (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>quadstudy report</title>'
        f"<style>{STYLE}</style></head><body><h1>quadstudy report</h1>"
    )
    intro = f"<p>From <code>{_escape(source)}</code>.</p>" if source else ""
    legend = _legend() if any(report.tables for report in reports) else ""
    return head + intro + legend + page.contents_list() + "\n".join(page.parts) + "</body></html>\n"
