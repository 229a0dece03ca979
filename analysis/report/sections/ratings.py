"""The report's "Ratings" section: the mean of each rating against intensity and per emotion.
"""

from __future__ import annotations

from .. import figures as fg
from ..html import Column, ci, table_html
from ..page import LEGEND, NO_LABEL, Page, note_col
from ..tables import split_parts


def section(page: Page) -> str:
    """The ratings' figure against intensity and the ``ratings_by_emotion`` table; none without ratings."""
    if "ratings_by_emotion" not in page.results.tables:
        return ""
    lead = ("The ratings asked after each choice. A participant rates many faces, so each rating is averaged "
            "within each participant first, then across participants: the estimate is the mean of the "
            f"participant means, its interval the {page.level} t interval over them (df = participants - 1).")
    content = ""
    by_level = page.results.tables.get("ratings_by_level")
    if by_level is not None and "factor.intensity" in by_level:
        for level, rows in split_parts(by_level, page.split):
            rows = rows[rows["emotion"].notna()]
            if rows["estimable"].any():
                fig = fg.ratings_figure(rows, page.colours, page.part_title(level), _rating_scales(page))
                content += page.figure(f"ratings{page.suffix(level)}", fig,
                                       "Mean rating against intensity, one line per emotion.",
                                       f"Mean rating per emotion and intensity, {page.level} t intervals over "
                                       "participant means.")
    for level, rows in page.parts("ratings_by_emotion"):
        content += table_html(rows, [*page.split_col(), Column("rating", "rating"),
                                     Column("emotion", "emotion", empty=NO_LABEL),
                                     Column("n", "ratings", kind="int"),
                                     Column("n_participants", "participants", kind="int"),
                                     Column("estimate", "mean", digits=2), ci(title=f"{page.level} CI", digits=2),
                                     Column("sd", "SD of participant means", digits=2), note_col()])
    content += (f"<p class=\"tablefoot\">{LEGEND} {page.download('ratings_by_emotion')}"
                + (f"; per intensity: {page.download('ratings_by_level')}" if "ratings_by_level" in page.tables
                   else "") + "</p>")
    return page.section("ratings", "Ratings", lead, content)


def _rating_scales(page: Page) -> dict[str, str]:
    """Each rating's scale in words, for the axis titles (``slider 0 to 100``, ``Likert 1 to 7``)."""
    out = {}
    for r in page.study.protocol.model.responses.ratings:
        out[r.name] = f"slider {r.min} to {r.max}" if r.scale == "slider" else f"Likert 1 to {r.points}"
    return out
