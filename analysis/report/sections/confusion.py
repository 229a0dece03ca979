"""The report's "Confusion matrix" section: a heat map of the emotions shown by the labels chosen, and its
table of counts.
"""

from __future__ import annotations

from .. import figures as fg
from ..html import Column, esc, table_html
from ..page import Page, note_col


def section(page: Page) -> str:
    """The confusion matrix per level of ``split_by``: heat map and counts (``confusion`` table)."""
    if "confusion" not in page.results.tables:
        return page.section("confusion", "Confusion matrix", "Not made.", page.skipped("confusion"))
    lead = ("Which labels were chosen for which emotion: rows are the emotions shown, columns the labels "
            "chosen, a<sub>ij</sub> the number of faces of emotion i labelled j (Wagner's 1993 "
            "stimulus-response matrix), summed over participants. The colour and the upper number of each "
            "cell are the row proportion a<sub>ij</sub> / n<sub>i.</sub> (each row sums to 1); the lower "
            "number is the count. The diagonal holds the raw hit rates.")
    content = ""
    for level, rows in page.parts("confusion"):
        if not rows["estimable"].any():
            content += f"<p class=\"warning\">{esc(rows['note'].iloc[0])}</p>"
            continue
        fig = fg.confusion_figure(rows, title=page.part_title(level))
        content += page.figure(f"confusion{page.suffix(level)}", fig,
                               "Heat map of the confusion matrix: emotion shown by label chosen, coloured by row "
                               "proportion, each cell with its proportion and count.",
                               "Confusion matrix. Colour: row proportion on a fixed 0 to 1 scale (cividis). "
                               "Numbers: row proportion, and the count in brackets; n = faces of the emotion "
                               "answered.")
        wide = rows.pivot(index="emotion", columns="label", values="count")
        emotions = list(dict.fromkeys(rows["emotion"]))
        labels = list(dict.fromkeys(rows["label"]))
        wide = wide.loc[emotions, labels].reset_index()
        wide.insert(1, "n", rows.groupby("emotion", sort=False)["row_n"].first().reindex(emotions).to_numpy())
        wide["note"] = rows.groupby("emotion", sort=False)["note"].first().reindex(emotions).to_numpy()
        content += table_html(wide, [Column("emotion", "emotion shown"), Column("n", "n", kind="int"),
                                     *[Column(lab, f"chose {lab}", kind="int") for lab in labels], note_col()],
                              scroll=False)
    return page.section("confusion", "Confusion matrix", lead,
                        content + f"<p class=\"tablefoot\">{page.download('confusion')} (long form: count, row "
                                  "n, proportion)</p>")
