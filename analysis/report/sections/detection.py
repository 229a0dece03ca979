"""The report's "Signal detection" section: d' and c per emotion (Macmillan & Creelman 2005).
"""

from __future__ import annotations

from ..html import Column, ci, table_html
from ..page import LEGEND, Page, note_col


def section(page: Page) -> str:
    """d' and c per emotion (``signal_detection`` table); none when the table was not made."""
    if "signal_detection" not in page.results.tables:
        return ""
    lead = ("Per-emotion signal detection (Macmillan &amp; Creelman 2005): for emotion i the signal trials are "
            "its faces and the noise trials every other answered face; H = (hits + 0.5) / (signal + 1) and F = "
            "(false alarms + 0.5) / (noise + 1) (the log-linear correction of Hautus 1995), sensitivity d' = "
            "z(H) - z(F) and criterion c = -(z(H) + z(F)) / 2 (c &gt; 0: label i is used sparingly). As for Hu, "
            "the participant mean and the pooled value are given, with participant-bootstrap intervals.")
    content = ""
    for level, rows in page.parts("signal_detection"):
        content += table_html(rows, [*page.split_col(), Column("emotion", "emotion"), Column("measure", "measure"),
                                     Column("level", "estimate of"), Column("estimate", "value", digits=2),
                                     ci(title=f"{page.level} CI", digits=2),
                                     Column("hit_rate", "H (pooled, corrected)"),
                                     Column("false_alarm_rate", "F (pooled, corrected)"), note_col()])
    return page.section("detection", "Signal detection: d' and c", lead,
                        content + f"<p class=\"tablefoot\">{LEGEND} {page.download('signal_detection')}</p>")
