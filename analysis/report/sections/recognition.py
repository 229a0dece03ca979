"""The report's "Recognition and agreement" section: the raw hit rates with their Wilson intervals, and
Cohen's and Fleiss' kappa.
"""

from __future__ import annotations

from ..html import Column, ci, table_html
from ..page import LEGEND, Page, note_col


def section(page: Page) -> str:
    """The hit rates (``hit_rates``) and the agreement tables (``cohen_kappa``, ``fleiss_kappa``)."""
    lead = ("How often each emotion was recognised. The raw hit rate of emotion i is H<sub>i</sub> = "
            "a<sub>ii</sub> / n<sub>i.</sub>, the share of the faces showing i that were labelled i (Wagner "
            f"1993); its interval is Wilson's (1927) score interval ({page.level}), which treats the trials as "
            f"independent. Chance is 1/k = {1 / max(page.k, 1):.3f}. The row <code>(all)</code> pools every "
            "emotion (overall accuracy).")
    content = page.skipped("hit_rates")
    for level, rows in page.parts("hit_rates"):
        content += page.part_heading(level) + table_html(rows, [
            *page.split_col(), Column("emotion", "emotion"), Column("n", "faces answered", kind="int"),
            Column("hits", "hits", kind="int"), Column("estimate", "H"), ci(title=f"{page.level} CI (Wilson)"),
            Column("chance", "chance 1/k"), note_col()], scroll=False)
    content += f"<p class=\"tablefoot\">{LEGEND} {page.download('hit_rates')}</p>" if "hit_rates" in page.tables \
        else ""
    agree = ("<h3>Agreement: Cohen's and Fleiss' kappa</h3><p>Cohen's (1960) kappa compares each "
             "participant's labels with the intended labels, kappa = (p<sub>o</sub> - p<sub>e</sub>) / "
             "(1 - p<sub>e</sub>): the mean over participants and the kappa of the pooled matrix "
             "(statsmodels <code>cohens_kappa</code>). Fleiss' (1971) kappa measures how much the "
             "participants agree with each other about each stimulus, whatever its intended label; its "
             "first row counts every answered showing as a rating, so a participant who saw a stimulus twice "
             "is two raters of it (and agreeing with themself raises kappa), its second row counts only each "
             "participant's first showing of each stimulus, one rater per participant as Fleiss' formula "
             "assumes. "
             f"Intervals: percentile bootstrap over participants ({page.level}, "
             f"{page.config['n_boot']} resamples).</p>")
    for level, rows in page.parts("cohen_kappa"):
        agree += table_html(rows, [*page.split_col(), Column("level", "Cohen's kappa"),
                                   Column("n", "trials", kind="int"),
                                   Column("n_participants", "participants", kind="int"),
                                   Column("estimate", "kappa"), ci(title=f"{page.level} CI"),
                                   Column("sd", "SD over participants"),
                                   Column("se_asymptotic", "asymptotic SE"), note_col()], scroll=False)
    for level, rows in page.parts("fleiss_kappa"):
        agree += "<p></p>" + table_html(rows, [*page.split_col(), Column("showings", "Fleiss' kappa of"),
                                                Column("n_stimuli", "stimuli", kind="int"),
                                                Column("n_ratings", "ratings", kind="int"),
                                                Column("ratings_min", "ratings per stimulus, min", kind="int"),
                                                Column("ratings_max", "max", kind="int"),
                                                Column("n_participants", "participants", kind="int"),
                                                Column("estimate", "Fleiss' kappa"), ci(title=f"{page.level} CI"),
                                                note_col()], scroll=False)
    agree += f"<p class=\"tablefoot\">{LEGEND} Each participant's kappa: " + (
        page.download("cohen_kappa_participants") if "cohen_kappa_participants" in page.tables else "n/a") + "</p>"
    return page.section("overall", "Recognition and agreement", lead, content + agree)
