"""The report's "Domain control map" section: recognition and each label's share of the answers over the
points of Alkawaz et al.'s (2015) control domain.
"""

from __future__ import annotations

from .. import figures as fg
from ..html import Column, ci, table_html
from ..page import LEGEND, Page, note_col, slug
from ..tables import split_parts


def section(page: Page) -> str:
    """Heat maps of recognition and of each label's share over the map, per pole set and level of ``split_by``,
    and the ``domain_recognition`` table; none without domain-map faces."""
    rec = page.results.tables.get("domain_recognition")
    choices = page.results.tables.get("domain_choices")
    if rec is None or choices is None:
        return ""
    lead = ("Domain-map faces are points (x, y) of Alkawaz et al.'s (2015) control domain, blends of at most two "
            "pole expressions (Algorithm 1: E1 at +y, E2 at -y, E3 at +x, E4 at -x, each weighted by |y| or "
            "|x|). <b>Recognition</b> at a point is the share of answers naming its dominant pole (the larger "
            "weight; both on a diagonal; neutral at the centre); the modal label is the most chosen one. The "
            "choice maps show, for each label, the share of answers choosing it at each point (Wilson "
            "intervals in the table).")
    content = ""
    for level, r in split_parts(rec, page.split):
        ch = choices if level is None else choices[choices[page.split] == level]
        r = r[r["estimable"] | r["map_x"].notna()]
        for poles_text in dict.fromkeys(r["poles"].dropna()):
            poles = str(poles_text).split(",")
            rr, cc = r[r["poles"] == poles_text], ch[ch["poles"] == poles_text]
            name = f"domain_{slug(level) + '_' if level is not None else ''}{slug(poles_text)}"
            label = (f"Poles: +y {poles[0]}, -y {poles[1]}, +x {poles[2]}, -x {poles[3]}"
                     + (f"; {page.part_title(level)}" if level is not None else ""))
            content += page.figure(f"{name}_recognition", fg.domain_recognition_figure(rr, poles, label),
                                   "Heat map of dominant-pole recognition over the domain control map.",
                                   "Share of answers naming the dominant pole at each point (colour, upper "
                                   "number, fixed 0 to 1 scale) and the modal label (lower text).")
            labels = [lab for lab in page.labels if lab in set(cc["label"])]
            content += page.figure(f"{name}_choices", fg.domain_choice_figure(cc, poles, labels, label),
                                   "Small multiples: the share of answers choosing each label over the map.",
                                   "Share of answers choosing each label at each point of the map (fixed 0 to 1 "
                                   "scale).")
    for level, rows in page.parts("domain_recognition"):
        content += table_html(rows, [*page.split_col(), Column("map_x", "x", kind="g"),
                                     Column("map_y", "y", kind="g"),
                                     Column("dominant", "dominant pole"), Column("n", "answers", kind="int"),
                                     Column("recognition", "recognition"), ci(title=f"{page.level} CI"),
                                     Column("blend_share", "share naming an active pole"),
                                     Column("modal_label", "modal label"),
                                     Column("modal_proportion", "modal share"), note_col()])
    content += (f"<p class=\"tablefoot\">{LEGEND} {page.download('domain_recognition')}; choices: "
                f"{page.download('domain_choices')}</p>")
    return page.section("domain", "Domain control map", lead, content)
