"""Rendering a report: markdown for humans, LaTeX (booktabs) for papers, CSV and JSON one record per cell.

In markdown and LaTeX a cell of Tables 2-4 reads ``ours / paper (relative difference)``; a cell with a
note gets a numbered marker and the note below its table. CSV and JSON carry every cell as one record
with the fields ``tables.RECORD_FIELDS``; floats are written exactly (``repr``), missing values empty
(CSV) or null (JSON).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re

from quadstudy.report.published import TABLE1
from quadstudy.report.tables import (
    EXTRA_TABLE1_ROWS,
    RECORD_FIELDS,
    Cell,
    Table,
    is_number,
)

FORMATS = ("markdown", "csv", "latex", "json")


def fmt(value, table1: bool = False) -> str:
    """Our value for display: 4 decimals, scientific outside [1e-3, 1e4); integers and text as they are."""
    if value is None:
        return "—"
    if isinstance(value, str) or (isinstance(value, int) and not isinstance(value, bool)):
        return str(value)
    if table1 or value == 0 or not math.isfinite(value):
        return f"{value:g}"
    return f"{value:.4f}" if 1e-3 <= abs(value) < 1e4 else f"{value:.3e}"


def fmt_paper(value) -> str:
    """A published value as printed (shortest form: 0.608, 14.5639, 7.5e-07)."""
    return "—" if value is None else (f"{value:g}" if is_number(value) else str(value))


def fmt_percent(fraction: float) -> str:
    """A relative difference as a signed percentage: +12.3 %, scientific from 1e4 %; one that rounds
    to zero reads +0.0 %, never -0.0 %."""
    percent = 100 * fraction
    if abs(percent) >= 1e4:
        return f"{percent:+.2e} %"
    return f"{round(percent, 1) + 0.0:+.1f} %"  # + 0.0: -0.0 becomes 0.0


def fmt_diff(cell: Cell) -> str:
    diff = cell.rel_diff
    return "" if diff is None else fmt_percent(diff)


class _Notes:
    """Numbered notes of one table: identical notes share a number."""

    def __init__(self) -> None:
        self.texts: list[str] = []

    def mark(self, note: str) -> str:
        if not note:
            return ""
        if note not in self.texts:
            self.texts.append(note)
        return f" [{self.texts.index(note) + 1}]"


def _cell_text(cell: Cell | None, notes: _Notes, with_status: bool = True, with_note: bool = True) -> str:
    if cell is None:
        return ""
    text = fmt(cell.value)
    if cell.paper_value is not None:
        diff = fmt_diff(cell) or cell.status
        text = f"{text} / {fmt_paper(cell.paper_value)}" + (f" ({diff})" if diff and diff != "ok" else "")
    elif with_status and cell.status not in ("ok", ""):
        text += f" ({cell.status})"
    return text + (notes.mark(cell.note) if with_note else "")


def _grid(table: Table, notes: _Notes) -> list[list[str]]:
    """Header row, then one row per table row: [title, cell texts...]. A note shared by every cell
    of a row (a case's status or solver trouble) is marked once, on the row title."""
    header = ["", *(table.title_of(column) for column in table.columns)]
    with_status = "status" not in table.columns
    body = []
    for row in table.rows:
        cells = [table.cell(row, column) for column in table.columns]
        row_notes = {cell.note for cell in cells if cell is not None}
        shared = len(cells) > 1 and len(row_notes) == 1
        texts = [_cell_text(cell, notes, with_status, not shared) for cell in cells]
        body.append([table.title_of(row) + (notes.mark(row_notes.pop()) if shared else ""), *texts])
    return [header, *body]


def _table1_grid(table: Table, notes: _Notes) -> list[list[str]]:
    """Table 1: Parameter, Symbol, Unit, Paper, PID cases, MPC cases (a row's note marks its symbol)."""
    described = {row.symbol: (row.name, row.unit, row.value) for row in TABLE1}
    described.update({symbol: (name, unit, None) for symbol, name, unit in EXTRA_TABLE1_ROWS})
    rows = [["Parameter", "Symbol", "Unit", "Paper", "PID cases", "MPC cases"]]
    for symbol in table.rows:
        name, unit, paper = described[symbol]
        cells = [table.cell(symbol, column) for column in ("PID", "MPC")]
        note = next((cell.note for cell in cells if cell is not None and cell.note), "")
        texts = [fmt(cell.value, table1=True) if cell is not None else "" for cell in cells]
        rows.append([name, symbol + notes.mark(note), unit, fmt_paper(paper), *texts])
    return rows


def _rows_of(table: Table, notes: _Notes) -> list[list[str]]:
    return _table1_grid(table, notes) if table.key == "1" else _grid(table, notes)


def table_grid(table: Table) -> tuple[list[list[str]], list[str]]:
    """A paper table as display text: the header row, then one row per table row (Tables 2-4: body row
    i, column j >= 1 shows ``table.cell(table.rows[i], table.columns[j - 1])``); and the notes that
    the ``[n]`` markers in it number."""
    notes = _Notes()
    return _rows_of(table, notes), notes.texts


# --- markdown -------------------------------------------------------------------------------------------


def _markdown_row(texts: list[str]) -> str:
    return "| " + " | ".join(text.replace("|", r"\|") for text in texts) + " |"


def _markdown_table(table: Table) -> list[str]:
    lines = [f"### {table.title}", ""]
    if table.missing:
        return [*lines, f"_Missing: {table.missing}._", ""]
    notes = _Notes()
    header, *body = _rows_of(table, notes)
    lines += [_markdown_row(header), "|" + "---|" * len(header), *(_markdown_row(row) for row in body), ""]
    lines += [f"[{i}] {text}" + "  " for i, text in enumerate(notes.texts, 1)]
    lines += [text + "  " for text in table.notes if text]
    return [*lines, ""]


def _frame_markdown(table) -> list[str]:
    """A study table (``frames.FrameTable``) through pandas' ``to_markdown`` (tabulate)."""
    rest = table.grid.shape[1] - table.axis_count
    body = table.grid.to_markdown(
        index=False, disable_numparse=True, colalign=["left"] * table.axis_count + ["right"] * rest
    )
    return [f"### {table.title}", "", body, "", *(note + "  " for note in table.notes), ""]


def markdown(reports) -> str:
    if any(report.tables for report in reports):
        lines = [
            "# quadstudy report: the paper's tables regenerated from results",
            "",
            "Tables 2-4: each cell reads *ours / paper (relative difference)*. "
            "Profiles: docs/SPEC.md section 6.",
            "",
        ]
    else:
        lines = ["# quadstudy report: the studies' own tables", ""]
    for report in reports:
        lines += [
            f"## Profile `{report.profile}`",
            "",
            report.description + "  " if report.description else "",
            f"Results: {', '.join(str(s) for s in report.sources)} ({report.case_count} cases).",
            "",
        ]
        notes = [*report.notes, *(f"no table: {line}" for line in report.skipped)]
        lines += [f"- {note}" for note in notes] + ([""] if notes else [])
        for table in report.tables:
            lines += _markdown_table(table)
        for table in report.study_tables:
            lines += _frame_markdown(table)
    return "\n".join(lines).rstrip() + "\n"


# --- LaTeX (booktabs) ------------------------------------------------------------------------------------

_LATEX_ESCAPES = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "—": "--",
    "|": r"\textbar{}",
    "<": r"\textless{}",
    ">": r"\textgreater{}",
    "`": "",
}


def latex_escape(text: str) -> str:
    """``text`` with LaTeX's special characters escaped and "->" as an arrow ($\\rightarrow$)."""
    return r"$\rightarrow$".join(
        "".join(_LATEX_ESCAPES.get(char, char) for char in part) for part in text.split("->")
    )


#: A number with an exponent (7.5e-07, -1.234e+05, 1e3) not inside a word or a longer number.
_EXPONENT = re.compile(r"(?<![\w.])(-?\d+(?:\.\d+)?)e([+-]?)0*(\d+)(?![\w.])")


def latex_text(text: str) -> str:
    """``text`` escaped for LaTeX, its numbers with an exponent in math mode:
    7.5e-07 -> $7.5 \\times 10^{-7}$."""
    return _EXPONENT.sub(
        lambda m: rf"${m[1]} \times 10^{{{'-' if m[2] == '-' else ''}{m[3]}}}$", latex_escape(text)
    )


def _latex_columns(table: Table, count: int) -> str:
    return "l" * count if table.key == "1" else "l" + "r" * (count - 1)


#: "Table 2: " at the start of a title: LaTeX's \\caption numbers the table itself.
_TABLE_NUMBER = re.compile(r"^Table \d+: ")


def _latex_caption(title: str, profile: str) -> str:
    return latex_text(f"{_TABLE_NUMBER.sub('', title)} (profile {profile})")


def _latex_footnotes(texts: list[str]) -> list[str]:
    return [r"\par\smallskip\footnotesize", *(latex_text(text) + r"\par" for text in texts)] if texts else []


def _latex_table(table: Table, profile: str) -> list[str]:
    caption = _latex_caption(table.title, profile)
    if table.missing:
        return [f"% {caption}: missing: {latex_escape(table.missing)}", ""]
    notes = _Notes()
    header, *body = _rows_of(table, notes)
    lines = [
        r"\begin{table}[htbp]",
        r"\centering",
        rf"\caption{{{caption}}}",
        rf"\begin{{tabular}}{{{_latex_columns(table, len(header))}}}",
        r"\toprule",
        " & ".join(latex_text(text) for text in header) + r" \\",
        r"\midrule",
    ]
    lines += [" & ".join(latex_text(text) for text in row) + r" \\" for row in body]
    lines += [r"\bottomrule", r"\end{tabular}"]
    footnotes = [f"[{i}] {text}" for i, text in enumerate(notes.texts, 1)] + [
        text for text in table.notes if text
    ]
    return [*lines, *_latex_footnotes(footnotes), r"\end{table}", ""]


def _frame_latex(table) -> list[str]:
    """A study table (``frames.FrameTable``) through pandas' ``Styler.to_latex`` (booktabs rules)."""
    grid = table.grid.map(latex_text)
    grid.columns = [latex_text(column) for column in grid.columns]
    alignment = "l" * table.axis_count + "r" * (grid.shape[1] - table.axis_count)
    text = grid.style.hide(axis="index").to_latex(
        hrules=True,
        caption=_latex_caption(table.title, table.profile),
        column_format=alignment,
        position="htbp",
        position_float="centering",
    )
    head = text.rstrip("\n").removesuffix(r"\end{table}").rstrip("\n")
    return [head, *_latex_footnotes(table.notes), r"\end{table}", ""]


def latex(reports) -> str:
    paper = (
        ". Cells of Tables 2-4: ours / paper (rel. diff.)" if any(report.tables for report in reports) else ""
    )
    lines = [f"% quadstudy report; needs \\usepackage{{booktabs}}{paper}", ""]
    for report in reports:
        for table in report.tables:
            lines += _latex_table(table, report.profile)
        for table in report.study_tables:
            lines += _frame_latex(table)
    return "\n".join(lines).rstrip() + "\n"


# --- CSV and JSON ------------------------------------------------------------------------------------------


def csv_text(records: list[dict], fields: tuple[str, ...] = RECORD_FIELDS) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    writer.writerows(
        {key: "" if value is None else value for key, value in record.items()} for record in records
    )
    return buffer.getvalue()


#: Record fields that hold a number, text or nothing; every other field is text.
VALUE_FIELDS = ("value", "paper_value", "rel_diff")


def parse_csv(text: str) -> list[dict]:
    """Records back from ``csv_text``. In ``VALUE_FIELDS``: "" -> None, "68" -> int, "0.36" -> float,
    other text stays text; the other fields stay text."""
    return [
        {key: _parse(value) if key in VALUE_FIELDS else value for key, value in row.items()}
        for row in csv.DictReader(io.StringIO(text))
    ]


def _parse(text: str):
    if text == "":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            continue
    return text


def json_text(records: list[dict]) -> str:
    return "[\n" + ",\n".join(json.dumps(record, allow_nan=False) for record in records) + "\n]\n"


def _records(reports) -> tuple[list[dict], tuple[str, ...]]:
    """Every cell's record and their fields: the paper's and the case tables' (``RECORD_FIELDS``), or,
    for a report of pivots and comparisons only, theirs (the fields of all, in order of appearance)."""
    own = [t for report in reports for t in report.study_tables if t.kind != "cases"]
    if not own:
        return [
            *(r for report in reports for r in report.records()),
            *(r for report in reports for t in report.study_tables for r in t.records),
        ], RECORD_FIELDS
    records = [{"table": t.kind, **record} for t in own for record in t.records]
    return records, tuple(dict.fromkeys(name for record in records for name in record))


def render(reports, format: str) -> str:
    """The report in ``format`` (one of ``FORMATS``)."""
    if format == "markdown":
        return markdown(reports)
    if format == "latex":
        return latex(reports)
    records, fields = _records(reports)
    if format == "csv":
        return csv_text(records, fields)
    if format == "json":
        return json_text(records)
    raise ValueError(f"unknown format {format!r}; one of {', '.join(FORMATS)}")
