"""Writers of a :class:`~svrbench.reports.tables.Table`: cell texts, CSV, Markdown (with caption) and LaTeX
(booktabs). Best values per column in bold; ``n`` and ``missing`` rows; notes as a numbered list."""

from __future__ import annotations

import csv
import io
import math
from typing import Iterable

from svrbench.reports.tables import TIME_HEADER, Table

def decimals(values: Iterable[float]) -> int:
    """Decimal places that show about three significant digits of the largest finite |value|."""
    finite = [abs(v) for v in values if math.isfinite(v) and v != 0]
    if not finite:
        return 2
    return int(min(6, max(1, 2 - math.floor(math.log10(max(finite))))))


def fmt_number(v: float, d: int) -> str:
    """``v`` with ``d`` decimals; ``inf`` / ``-inf`` / ``nan`` spelled out (never shown as a number)."""
    return f"{v:.{d}f}" if math.isfinite(v) else ("inf" if v > 0 else ("-inf" if v < 0 else "nan"))


def interval_text(mean: float, lo: float, hi: float, d: int) -> str:
    """``"0.0123 [0.0101, 0.0145]"``: mean and its 95% interval with ``d`` decimals."""
    return f"{fmt_number(mean, d)} [{fmt_number(lo, d)}, {fmt_number(hi, d)}]"


def cell_texts(t: Table, cell=interval_text, not_run: str | None = None) -> dict[tuple[str, int], str]:
    """Display text per (method, column): ``cell(mean, lo, hi, decimals)`` (decimals shared by the
    column), else ``"—"`` with the column's all-null reason; ``not_run`` for a method without records
    under the column's protocol, when given."""
    out = {}
    for j, s in enumerate(t.stats):
        ss = [c for m in t.methods if (c := t.cells.get((m, j))) is not None]
        d = decimals(x for c in ss for x in (c.mean, c.lo, c.hi))
        for m in t.methods:
            c = t.cells.get((m, j))
            if c is not None:
                out[(m, j)] = cell(c.mean, c.lo, c.hi, d)
            elif not_run is not None and m not in s.methods:
                out[(m, j)] = not_run
            else:
                out[(m, j)] = f"— ({s.all_null_reason})" if s.all_null_reason else "—"
    return out


def _time_text(v: float | None) -> str:
    return "—" if v is None else f"{v:.3g}"


def _rows(t: Table, bold: tuple[str, str] | None = None) -> tuple[list[str], list[list[str]]]:
    """Header and body rows (method rows, then "n" and "missing" rows) as display text."""
    texts = cell_texts(t)
    header = ["method"] + [t.header(j) for j in range(len(t.columns))] + [TIME_HEADER]
    rows = []
    best = [t.best(j) for j in range(len(t.columns))]
    for m in t.methods:
        row = [m]
        for j in range(len(t.columns)):
            s = texts[(m, j)]
            if bold and m in best[j]:
                s = bold[0] + s + bold[1]
            row.append(s)
        rows.append(row + [_time_text(t.times.get(m))])
    rows.append(["n"] + [str(s.n) for s in t.stats] + [""])
    rows.append(["missing"] + [str(s.missing) for s in t.stats] + [""])
    return header, rows


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


class SafeCsvWriter:
    """``csv.writer`` whose text cells cannot run as spreadsheet formulas: a text cell starting with
    ``= + - @``, tab or CR gets a leading ``'`` (numbers are written as they are)."""

    def __init__(self, buf):
        self._w = csv.writer(buf, lineterminator="\n")

    def writerow(self, row) -> None:
        self._w.writerow(["'" + c if isinstance(c, str) and c.startswith(_FORMULA_START) and not _is_number(c)
                          else c for c in row])


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def to_csv(t: Table) -> str:
    """Long ("tidy") CSV: one line per (method, protocol, metric), full precision."""
    buf = io.StringIO()
    w = SafeCsvWriter(buf)
    w.writerow(["method", "protocol", "metric", "label", "higher_is_better", "mean", "ci_lo", "ci_hi",
                "median", "n", "missing", "null_reason", "median_time_s"])
    for m in t.methods:
        for j, (c, s) in enumerate(zip(t.columns, t.stats)):
            cell = t.cells.get((m, j))
            vals = ["", "", "", ""] if cell is None else [repr(cell.mean), repr(cell.lo), repr(cell.hi), repr(cell.median)]
            hib = "" if c.higher_is_better is None else str(c.higher_is_better).lower()
            tm = t.times.get(m)
            w.writerow([m, c.protocol, c.metric, c.label, hib, *vals, s.n, s.missing,
                        s.all_null_reason or "", "" if tm is None else repr(tm)])
    return buf.getvalue()


def _md_escape(s: str) -> str:
    """A Markdown table cell: ``|`` escaped, HTML (``<``, ``>``, ``&``) as entities so a label cannot be
    markup in a renderer, newlines as spaces."""
    s = " ".join(str(s).splitlines())
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace("|", "\\|")


def caption(t: Table) -> str:
    """``"Protocol onet; n = 88; up to 12 item(s) left out per column, see notes"``."""
    names = ", ".join(p.name + (" (approximate)" if p.approximate else "") for p in t.protocols)
    ns = sorted({s.n for s in t.stats if not s.all_null_reason})
    head = f"Main table — protocols {names}" if t.multi_protocol else f"Protocol {names}"
    text = f"{head}; n = {'/'.join(map(str, ns)) if ns else 0}"
    worst = max((s.missing for s in t.stats if not s.all_null_reason), default=0)
    return text + (f"; up to {worst} item(s) left out per column, see notes" if worst else "")


def grid_markdown(title: str, header: list[str], rows: list[list[str]], notes: Iterable[str] = ()) -> str:
    """A GitHub pipe table (first column left-aligned) with a bold title line above and numbered notes below."""
    lines = [f"**{_md_escape(title)}**", "",
             "| " + " | ".join(map(_md_escape, header)) + " |",
             "|" + "|".join([":---"] + ["---:"] * (len(header) - 1)) + "|"]
    lines += ["| " + " | ".join(map(_md_escape, r)) + " |" for r in rows]
    lines.append("")
    lines += [f"{i}. {_md_escape(n)}" for i, n in enumerate(notes, 1)]
    return "\n".join(lines) + "\n"


def to_markdown(t: Table) -> str:
    """A GitHub pipe table with a caption line above and the notes below."""
    header, rows = _rows(t, ("**", "**"))
    return grid_markdown(caption(t), header, rows, t.notes)


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
        "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
        "↑": r"$\uparrow$", "↓": r"$\downarrow$", "—": "---", "×": r"$\times$"}


def tex_escape(s: str) -> str:
    return "".join(_TEX.get(ch, ch) for ch in s)


def grid_latex(title: str, header: list[str], rows: list[list[str]], notes: Iterable[str] = (), *,
               spans: Iterable[tuple[int, int, str]] = (), rules_before: Iterable[int] = (),
               escaped: bool = False) -> str:
    """A booktabs ``table`` environment, ready for ``\\input``: caption, ``\\toprule``/``\\midrule``/``\\bottomrule``.

    ``spans``: (first column, count, text) header groups (1-based after the row-label column) drawn as
    ``\\multicolumn`` + ``\\cmidrule`` above ``header``; ``rules_before``: body row indices preceded by a
    ``\\midrule``; ``escaped``: cells are already LaTeX (else every cell is escaped).
    """
    esc = (lambda x: x) if escaped else tex_escape
    ncol = len(header)
    out = [r"\begin{table}[t]", r"\centering", r"\small", f"\\caption{{{tex_escape(title)}}}",
           r"\begin{tabular}{l" + "r" * (ncol - 1) + "}", r"\toprule"]
    spans = list(spans)
    if spans:
        cells, col = [""], 1
        for s, k, text in spans:
            cells += [""] * (s - col) + [f"\\multicolumn{{{k}}}{{c}}{{{tex_escape(text)}}}"]
            col = s + k
        cells += [""] * (ncol - col)
        out.append(" & ".join(cells) + r" \\")
        out.append(" ".join(f"\\cmidrule(lr){{{s + 1}-{s + k}}}" for s, k, _ in spans))
    out.append(" & ".join(esc(h) for h in header) + r" \\")
    out.append(r"\midrule")
    before = set(rules_before)
    for i, r in enumerate(rows):
        if i in before and i:
            out.append(r"\midrule")
        out.append(" & ".join(esc(x) for x in r) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", r"\par\vspace{2pt}\footnotesize"]
    out += [f"{i}. {tex_escape(n)}\\\\" for i, n in enumerate(notes, 1)]
    out.append(r"\end{table}")
    return "\n".join(out) + "\n"


def to_latex(t: Table) -> str:
    """A booktabs table (``\\toprule``/``\\midrule``/``\\bottomrule``); needs ``\\usepackage{booktabs}``."""
    header, rows = _rows(t)
    best = [t.best(j) for j in range(len(t.columns))]
    spans = []
    if t.multi_protocol:
        start = 1
        for p in t.protocols:
            k = sum(1 for c in t.columns if c.protocol == p.name)
            if k:
                spans.append((start, k, p.name))
                start += k
        header = ["method"] + [f"{c.label} {c.arrow}".strip() for c in t.columns] + [TIME_HEADER]
    body = []
    for i, r in enumerate(rows):
        cells = [tex_escape(x) for x in r]
        if i < len(t.methods):
            cells = [c if j == 0 or j > len(t.columns) or r[0] not in best[j - 1] else f"\\textbf{{{c}}}"
                     for j, c in enumerate(cells)]
        body.append(cells)
    return grid_latex(caption(t), [tex_escape(h) for h in header], body, t.notes, spans=spans,
                      rules_before=[len(t.methods)], escaped=True)
