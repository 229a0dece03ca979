"""The report's "Tables, figures and files" section: every table with its download, the tables not made
and why, and every figure.
"""

from __future__ import annotations

import pandas as pd

from stimuli.output.files import csv_text

from ..html import Column, download_html, esc, table_html
from ..page import Page


def section(page: Page) -> str:
    """Every report table with its size and download, the tables not made with the reason, and a link to
    every figure drawn (so it comes after every section that draws one)."""
    rows = []
    for name, table in page.tables.items():
        rows.append({"table": name, "rows": len(table), "columns": len(table.columns),
                     "download": download_html(name, csv_text(table)),
                     "estimable": True, "note": ""})
    listing = table_html(pd.DataFrame(rows), [Column("table", "table"), Column("rows", "rows", kind="int"),
                                              Column("columns", "columns", kind="int"),
                                              Column("download", "file", html=True)], scroll=False)
    skipped = page.tables["skipped"]
    skip_html = table_html(skipped, [Column("table", "table"), Column("reason", "why not made")], scroll=False) \
        if len(skipped) else "<p>Every table applied.</p>"
    figs = "".join(f"<li><a href=\"#fig-{esc(n)}\">figures/{esc(n)}.png</a></li>" for n in page.figures)
    lead = ("Every table of this report is written as CSV and as JSON under <code>tables/</code> (JSON: columns, "
            "dtypes and rows, an empty value as null; the <code>estimable</code> and <code>note</code> columns "
            "say why a value is missing), and the whole analysis as <code>results.json</code>.")
    return page.section("files", "Tables, figures and files", lead,
                        listing + "<h3>Tables not made, and why</h3>" + skip_html +
                        f"<h3>Figures</h3><ul>{figs}</ul>")
