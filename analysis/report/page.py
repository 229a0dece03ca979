"""The report page being built: what every section reads (the results, the study, the report's tables, the
settings a section quotes) and the pieces every section is made of (a section with its lead, a figure, a
download link, a table per level of ``split_by``, the tables that were not made).

Each section is a function of a :class:`Page` in :mod:`analysis.report.sections`; ``Page.figures`` collects
the figures they draw, by name, for the folder's ``figures/``.
"""

from __future__ import annotations

import pandas as pd

from stimuli.output.files import csv_text

from ..load import StudyData
from ..run import AnalysisResults
from . import figures as fg
from .html import Column, download_html, esc, figure_html
from .tables import split_parts

__all__ = ["Page", "LEGEND", "NO_LABEL", "note_col", "slug"]

#: What an empty cell says, under each table that has them.
LEGEND = ("<b>n/e</b>: not estimable, <b>n/a</b>: not applicable; the row's note says why (hover over the cell "
          "to read it).")

#: The emotion cell of a face without an intended label.
NO_LABEL = "(none: a map point or morph)"


def note_col() -> Column:
    """The ``note`` column of a table, in its own style."""
    return Column("note", "note", css="note")


def slug(value) -> str:
    """``value`` as a file-name part: lower case, every run of other characters than letters and digits one
    ``-`` (``none`` when nothing is left)."""
    text = "".join(ch if ch.isalnum() else "-" for ch in str(value).lower()).strip("-")
    while "--" in text:
        text = text.replace("--", "-")
    return text or "none"


class Page:
    """The page's state while its sections are built: ``results`` and ``study``, the report's ``tables`` (by
    name, as :func:`analysis.report.tables.report_tables` makes them), the settings sections quote, ``nav``
    (each section's anchor and title, in order) and ``figures`` (every PNG drawn, by name)."""

    def __init__(self, results: AnalysisResults, study: StudyData, tables: dict[str, pd.DataFrame]):
        self.results, self.study, self.tables = results, study, tables
        self.config = results.config
        self.split = self.config.get("split_by")
        self.labels = list(results.provenance.get("labels") or self.config.get("labels") or [])
        self.k = len(self.labels)
        self.alpha = float(self.config["alpha"])
        self.level = f"{100 * (1 - self.alpha):g}%"
        self.figures: dict[str, bytes] = {}
        self.colours = {lab: fg.colour_of(i) for i, lab in enumerate(self.labels)}
        self.nav: list[tuple[str, str]] = []

    def figure(self, name: str, fig, alt: str, caption: str) -> str:
        """The figure ``fig`` as ``figures/<name>.png`` (kept in ``figures``) and its HTML, with ``alt`` text
        and ``caption``."""
        data = fg.png(fig)
        self.figures[name] = data
        return figure_html(data, alt, f"{caption} <span class=\"tablefoot\">(figures/{esc(name)}.png)</span>",
                           anchor=f"fig-{name}")

    def section(self, anchor: str, title: str, lead: str, content: str) -> str:
        """A section of the page (listed in ``nav``): its title, the ``lead`` paragraph (HTML) and ``content``."""
        self.nav.append((anchor, title))
        return f'<section id="{anchor}"><h2>{esc(title)}</h2><p class="lead">{lead}</p>{content}</section>'

    def download(self, name: str) -> str:
        """``Download:`` and a link to the report table ``name`` as CSV."""
        return "Download: " + download_html(name, csv_text(self.tables[name]))

    def parts(self, name: str) -> list:
        """``(level or None, rows)`` of the result table ``name`` per level of ``split_by`` (none: no table)."""
        table = self.results.tables.get(name)
        if table is None:
            return []
        return list(split_parts(table, self.split))

    def part_title(self, level) -> str:
        """``split_by = level``, or ``""`` for the one part of an unsplit table."""
        return "" if level is None else f"{self.split} = {level}"

    def part_heading(self, level) -> str:
        """An ``<h3>`` of :meth:`part_title` (none for an unsplit table)."""
        return f"<h3>{esc(self.part_title(level))}</h3>" if level is not None else ""

    def suffix(self, level) -> str:
        """The figure-name suffix of a level of ``split_by`` (``_<slug>``; none for an unsplit table)."""
        return f"_{slug(level)}" if level is not None else ""

    def split_col(self) -> list[Column]:
        """The ``split_by`` column, first in a table of a split analysis."""
        return [Column(self.split, self.split)] if self.split else []

    def skipped(self, name: str) -> str:
        """A warning listing why the table ``name`` (or one of its parts) was not made; ``""`` if it was."""
        reasons = {k: v for k, v in self.results.skipped.items() if k == name or k.startswith(name + " [")}
        if not reasons:
            return ""
        items = "".join(f"<li><code>{esc(k)}</code>: {esc(v)}</li>" for k, v in reasons.items())
        return f'<div class="warning">Not made: <ul>{items}</ul></div>'
