"""HTML for the report: one self-contained page, valid under a strict Content-Security-Policy.

The page has no script and loads nothing: figures are PNGs in ``data:`` URIs, the tables' downloads are
``data:`` URIs too, links are in-page anchors, and the one stylesheet is inline with its SHA-256 in the page's
own policy (``default-src 'none'; img-src data:; style-src 'sha256-...'``), so no ``'unsafe-inline'`` is
needed. Cells are escaped; a cell without a value never shows ``nan``: it reads ``n/e`` (not estimable) or
``n/a`` (not applicable), and the row's note says why (:func:`cell`).
"""

from __future__ import annotations

import base64
import hashlib
import html
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd

__all__ = ["esc", "cell", "missing_word", "p_text", "Column", "ci", "table_html", "figure_html", "download_html",
           "page", "STYLE"]

#: The page's stylesheet (its hash is in the page's Content-Security-Policy).
STYLE = """
body { font-family: "DejaVu Sans", "Helvetica Neue", Arial, sans-serif; margin: 0 auto; max-width: 72rem;
       padding: 1.5rem 2rem 4rem; color: #1a1a1a; line-height: 1.45; }
h1 { font-size: 1.7rem; margin-bottom: 0.2rem; }
h2 { font-size: 1.3rem; margin-top: 2.6rem; border-bottom: 2px solid #0072B2; padding-bottom: 0.2rem; }
h3 { font-size: 1.05rem; margin-top: 1.6rem; }
p, li { max-width: 60rem; }
.lead { color: #333; font-size: 1.02rem; }
.method { background: #f3f6f9; border-left: 4px solid #0072B2; padding: 0.5rem 0.9rem; margin: 0.8rem 0; }
.warning { background: #fff4e5; border-left: 4px solid #D55E00; padding: 0.5rem 0.9rem; margin: 0.8rem 0; }
figure { margin: 1rem 0 1.4rem; }
figure img { max-width: 100%; height: auto; border: 1px solid #e2e2e2; }
figcaption { font-size: 0.9rem; color: #333; max-width: 60rem; }
.scroll { max-height: 34rem; overflow: auto; border: 1px solid #e2e2e2; margin: 0.6rem 0 0.3rem; }
table { border-collapse: collapse; font-size: 0.84rem; }
th, td { border-bottom: 1px solid #e6e6e6; padding: 0.25rem 0.55rem; text-align: left; vertical-align: top; }
th { background: #f0f0f0; position: sticky; top: 0; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.na { color: #8a4b00; text-align: center; font-style: italic; }
td.note { color: #444; font-size: 0.78rem; min-width: 14rem; }
tr.flagged td { background: #fdeee6; }
tr.excluded td { color: #777; }
td img { display: block; width: 48px; height: 48px; image-rendering: auto; }
.tablefoot { font-size: 0.8rem; color: #444; margin-bottom: 1.2rem; }
dl.meta { display: grid; grid-template-columns: 13rem 1fr; gap: 0.2rem 1rem; font-size: 0.92rem; }
dl.meta dt { font-weight: 600; }
dl.meta dd { margin: 0; word-break: break-all; }
nav ol { columns: 2; font-size: 0.95rem; }
code { font-size: 0.88em; background: #f4f4f4; padding: 0 0.2em; }
.refs li { margin-bottom: 0.35rem; }
@page { size: A4 landscape; margin: 12mm; }
@media print {
  body { max-width: none; padding: 0; font-size: 9pt; }
  .scroll { max-height: none; overflow: visible; border: none; }
  table { width: 100%; font-size: 7pt; }
  th { position: static; }
  th, td { padding: 0.1rem 0.25rem; }
  td:not(.num) { overflow-wrap: anywhere; }
  td.num { white-space: nowrap; }
  td.note { min-width: 0; }
  td img { width: 28px; height: 28px; }
  tr, figure { break-inside: avoid; }
  h2, h3 { break-after: avoid; }
}
"""


def esc(text: object) -> str:
    """``text`` escaped for HTML (quotes too)."""
    return html.escape(str(text), quote=True)


def _is_missing(value) -> bool:
    if value is None or value is pd.NA or value is pd.NaT:
        return True
    return isinstance(value, (float, np.floating)) and math.isnan(value)


def missing_word(column: str, note: str, estimable: bool) -> str:
    """What an empty cell of ``column`` says: ``n/a`` where the row's note calls it not applicable (or
    fixed), else ``n/e`` (not estimable; the note says why)."""
    if not estimable:
        return "n/e"
    low = (note or "").lower()
    keys = [column.lower()]
    if column in ("ci_low", "ci_high", "or_ci_low", "or_ci_high", "ci"):
        keys.append("interval")
    for part in low.split(";"):
        if any(k in part for k in keys):
            if "not applicable" in part or "fixed at" in part or "no interval" in part:
                return "n/a"
            if "not estimable" in part:
                return "n/e"
    return "n/a" if "not applicable" in low and "not estimable" not in low else "n/e"


def _number(value: float, digits: int) -> str:
    """``value`` with ``digits`` decimals, never in scientific notation: a value too small to show that way
    gets two significant digits (up to 6 decimals), so that ``-0.0081`` does not read ``-0.01`` or ``-8.06e-03``
    beside a ``0.18``."""
    if math.isinf(value):
        return "∞" if value > 0 else "-∞"
    if value != 0 and abs(value) < 0.5 * 10 ** -digits:
        decimals = min(6, 1 - math.floor(math.log10(abs(value))))
        return f"{value:.{decimals}f}"
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    return f"{value:.{digits}f}"


def p_text(value: float) -> str:
    """A p value: three decimals, ``< 0.001`` below that."""
    return "< 0.001" if value < 0.001 else f"{value:.3f}"


def cell(value, column: str = "", note: str = "", estimable: bool = True, *, digits: int = 3,
         kind: "str | None" = None) -> tuple[str, str]:
    """``(html, css class)`` of one value: numbers right-aligned (``digits`` decimals; ``kind="p"`` for p
    values, ``"int"`` for counts, ``"g"`` for a factor level), booleans yes/no, text escaped, a missing value
    as :func:`missing_word`."""
    if _is_missing(value):
        return missing_word(column, note, estimable), "na"
    if isinstance(value, (bool, np.bool_)):
        return ("yes" if value else "no"), ""
    if isinstance(value, (int, np.integer)):
        return f"{int(value):,}" if kind != "g" else str(int(value)), "num"
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if kind == "p":
            return p_text(v), "num"
        if kind == "int" and v.is_integer():
            return f"{int(v):,}", "num"
        if kind == "g":
            return f"{v:g}", "num"
        return _number(v, digits), "num"
    text = str(value)
    return (esc(text) if text else ""), ""


class Column:
    """A displayed column: ``key`` (a table column, or a function of the row), ``title``, how to show it
    (``kind`` for :func:`cell`, ``digits``), ``html`` (the value is HTML already, e.g. an image), and
    ``empty``: the text of a missing value in a descriptive column (a condition, a label: "(none)"), where
    a missing value is a fact of the data rather than a value that could not be computed."""

    def __init__(self, key: "str | Callable", title: str, *, kind: "str | None" = None, digits: int = 3,
                 missing_as: "str | None" = None, html: bool = False, css: str = "", empty: "str | None" = None):
        self.key, self.title, self.kind, self.digits = key, title, kind, digits
        self.missing_as = missing_as or (key if isinstance(key, str) else title)
        self.html, self.css, self.empty = html, css, empty


def _ci_text(row: Mapping, lo: str, hi: str, note: str, estimable: bool, digits: int) -> tuple[str, str]:
    a, b = row.get(lo), row.get(hi)
    if _is_missing(a) or _is_missing(b):
        return missing_word(lo, note, estimable), "na"
    return f"[{_number(float(a), digits)}, {_number(float(b), digits)}]", "num"


def ci(lo: str = "ci_low", hi: str = "ci_high", title: str = "95% CI", digits: int = 3) -> Column:
    """A column showing the interval ``[lo, hi]`` of a row."""
    col = Column(lambda row: None, title, digits=digits, missing_as=lo)
    col.ci = (lo, hi)  # type: ignore[attr-defined]
    return col


def table_html(frame: pd.DataFrame, columns: Sequence[Column], *, row_class: "Callable | None" = None,
               caption: str = "", scroll: bool = True) -> str:
    """An HTML table of ``frame`` with the ``columns`` given; the row's ``note`` and ``estimable`` (when the
    table has them) decide what an empty cell says."""
    head = "".join(f"<th>{esc(c.title)}</th>" for c in columns)
    body = []
    for row in frame.to_dict("records"):
        note = row.get("note") if isinstance(row.get("note"), str) else ""
        estimable = bool(row.get("estimable", True)) if not _is_missing(row.get("estimable", True)) else True
        cells = []
        for c in columns:
            if hasattr(c, "ci"):
                text, css = _ci_text(row, *c.ci, note, estimable, c.digits)
            else:
                value = c.key(row) if callable(c.key) else row.get(c.key)
                if c.html and not _is_missing(value):
                    text, css = str(value), c.css
                elif c.empty is not None and _is_missing(value):
                    text, css = esc(c.empty), c.css
                else:
                    text, css = cell(value, c.missing_as, note, estimable, digits=c.digits, kind=c.kind)
                    css = " ".join(x for x in (css, c.css) if x)
            title = f' title="{esc(note)}"' if css.startswith("na") and note else ""
            cells.append(f'<td class="{css}"{title}>{text}</td>' if css else f"<td>{text}</td>")
        cls = row_class(row) if row_class else ""
        body.append(f'<tr class="{cls}">' + "".join(cells) + "</tr>" if cls else "<tr>" + "".join(cells) + "</tr>")
    table = f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
    out = f'<div class="scroll">{table}</div>' if scroll else table
    if caption:
        out += f'<p class="tablefoot">{caption}</p>'
    return out


def figure_html(png: bytes, alt: str, caption: str, anchor: str = "") -> str:
    """A figure: the PNG in a ``data:`` URI, its alternative text and caption."""
    data = base64.b64encode(png).decode("ascii")
    ident = f' id="{esc(anchor)}"' if anchor else ""
    return (f'<figure{ident}><img src="data:image/png;base64,{data}" alt="{esc(alt)}">'
            f"<figcaption>{caption}</figcaption></figure>")


def download_html(name: str, csv_text: str, limit: int = 2_000_000) -> str:
    """A link that downloads the table as CSV from a ``data:`` URI (nothing above ``limit`` bytes: then the
    file name under ``tables/`` only)."""
    raw = csv_text.encode("utf-8")
    if len(raw) > limit:
        return f"<code>tables/{esc(name)}.csv</code>"
    data = base64.b64encode(raw).decode("ascii")
    return (f'<a download="{esc(name)}.csv" href="data:text/csv;base64,{data}">{esc(name)}.csv</a> '
            f"(<code>tables/{esc(name)}.csv</code>, <code>.json</code>)")


def page(title: str, body: str) -> str:
    """The whole document, with its Content-Security-Policy."""
    digest = base64.b64encode(hashlib.sha256(STYLE.encode("utf-8")).digest()).decode("ascii")
    policy = (f"default-src 'none'; img-src data:; style-src 'sha256-{digest}'; base-uri 'none'; "
              "form-action 'none'")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<meta http-equiv=\"Content-Security-Policy\" content=\"{policy}\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{esc(title)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n{body}\n</body>\n</html>\n")
