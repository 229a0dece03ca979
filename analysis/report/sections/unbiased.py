"""The report's "Hit rates and unbiased hit rates against chance" section: Wagner's (1993) Hu beside the
raw hit rate per emotion, with each one's chance level and the tests against chance.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .. import figures as fg
from ..html import Column, ci, esc, table_html
from ..page import LEGEND, Page, note_col
from ..tables import split_parts


def section(page: Page) -> str:
    """The hit rate and Hu figure, and one table per level of ``split_by`` joining ``hit_rates``,
    ``unbiased_hit_rates`` and ``unbiased_hit_rate_tests`` by emotion."""
    lead = (
        "A raw hit rate rises with how often a label is chosen at all: a participant who answers "
        "\u201chappiness\u201d to every face has a perfect hit rate for happiness. Wagner's (1993) unbiased hit "
        "rate corrects for this response bias: Hu<sub>i</sub> = a<sub>ii</sub><sup>2</sup> / "
        "(n<sub>i.</sub> n<sub>.i</sub>), "
        "the hit rate times the precision of label i (0 when label i was never chosen). Its chance level is "
        "pc<sub>i</sub> = (n<sub>i.</sub> / N)(n<sub>.i</sub> / N). Two estimates are given, because they differ "
        "and published values are usually the first: <b>participant mean</b>, the mean over participants of "
        "each participant's own Hu<sub>i</sub>, and <b>pooled</b>, Hu<sub>i</sub> of the confusion matrix "
        f"summed over participants. Intervals: percentile bootstrap over participants ({page.level}, "
        f"{page.config['n_boot']} resamples of whole participants). Test against chance (Wagner 1993): per "
        "participant, Hu and pc are arcsine-square-root transformed, and the differences are tested across "
        f"participants with a {'paired t test' if page.config['test'] == 't' else 'Wilcoxon signed-rank test'} "
        f"(alternative: {esc(page.config['alternative'])}); the p values are Holm (1979) corrected across "
        f"emotions, and <i>reject</i> means p<sub>Holm</sub> &lt; {page.alpha:g}.")
    content = page.skipped("unbiased_hit_rates")
    hits, hu, tests = (page.results.tables.get(n) for n in ("hit_rates", "unbiased_hit_rates",
                                                             "unbiased_hit_rate_tests"))
    if hits is None or hu is None:
        return page.section("hu", "Hit rates and unbiased hit rates against chance", lead, content)
    for level, h in split_parts(hits, page.split):
        u = hu if level is None else hu[hu[page.split] == level]
        if u["estimable"].any() and h["estimable"].any():
            fig = fg.recognition_figure(h[h["estimable"]], u[u["estimable"]], title=page.part_title(level))
            content += page.figure(
                f"hit_rates_hu{page.suffix(level)}", fig, "Dot plots per emotion: raw hit rate with chance 1/k, and "
                "unbiased hit rate (participant mean and pooled) with each one's chance level.",
                f"Left: raw hit rate H per emotion (blue circles) with its {page.level} Wilson interval; "
                "dashed line: chance 1/k. Right: Hu, participant mean (vermillion squares) and pooled (green "
                f"triangles), with {page.level} participant-bootstrap intervals; the grey bar beside each is "
                "its chance level pc (the participant mean of pc, or pc of the pooled matrix).")
        emotions = [e for e in dict.fromkeys(h["emotion"].dropna()) if e != "(all)"]
        if not emotions:
            notes = "; ".join(dict.fromkeys(n for n in h["note"] if n))
            content += page.part_heading(level) + f'<p class="warning">{esc(notes)}</p>'
            continue
        t = None if tests is None else tests if level is None else tests[tests[page.split] == level]
        frame = _by_emotion(emotions, h, u, t)
        content += page.part_heading(level) + table_html(frame, [
            Column("emotion", "emotion"), Column("H", "H"), ci("H_lo", "H_hi", f"H {page.level} CI"),
            Column("pm", "Hu, participant mean"), ci("pm_lo", "pm_hi", f"{page.level} CI"),
            Column("pm_chance", "chance pc (mean)"), Column("po", "Hu, pooled"),
            ci("po_lo", "po_hi", f"{page.level} CI"), Column("po_chance", "chance pc (pooled)"),
            Column("stat", "t" if page.config["test"] == "t" else "W", digits=2, missing_as="statistic"),
            Column("df", "df", kind="g"), Column("p", "p", kind="p"), Column("p_holm", "p (Holm)", kind="p"),
            Column("reject", "reject"), note_col()])
    content += (f"<p class=\"tablefoot\">{LEGEND} {page.download('unbiased_hit_rates')}; "
                + (page.download("unbiased_hit_rate_tests") if "unbiased_hit_rate_tests" in page.tables else "")
                + "</p>")
    return page.section("hu", "Hit rates and unbiased hit rates against chance", lead, content)


def _by_emotion(emotions: list, h: pd.DataFrame, u: pd.DataFrame, t: "pd.DataFrame | None") -> pd.DataFrame:
    """One row per emotion: its hit rate (from ``h``), Hu participant mean and pooled with their chance levels
    (``u``) and the test against chance (``t``), with their notes joined."""
    rows = []
    for e in emotions:
        hr = h[h["emotion"] == e].iloc[0]
        if not hr["estimable"] and "never shown" in hr["note"]:  # every cell of the row is empty, for one reason
            rows.append({"emotion": e, "note": hr["note"], "estimable": False})
            continue
        row = {"emotion": e, "H": hr["estimate"], "H_lo": hr["ci_low"], "H_hi": hr["ci_high"]}
        notes = [hr["note"]] if hr["note"] else []
        for lev, key in (("participant mean", "pm"), ("pooled", "po")):
            sel = u[(u["emotion"] == e) & (u["level"] == lev)]
            if len(sel):
                r = sel.iloc[0]
                row.update({key: r["estimate"], f"{key}_lo": r["ci_low"], f"{key}_hi": r["ci_high"],
                            f"{key}_chance": r["chance"]})
                if r["note"] and r["note"] not in notes:
                    notes.append(f"Hu {lev}: {r['note']}")
        if t is not None:
            sel = t[t["emotion"] == e]
            if len(sel):
                r = sel.iloc[0]
                row.update({"stat": r["statistic"], "df": r["df"], "p": r["p"], "p_holm": r["p_holm"],
                            "reject": bool(r["reject"]) if r["estimable"] else None})
                if r["note"]:
                    notes.append(f"test: {r['note']}")
                if r["test"] == "wilcoxon" and r["estimable"]:
                    notes.append("df: not applicable (Wilcoxon signed-rank test)")
        row["note"] = "; ".join(notes)
        row["estimable"] = True
        rows.append(row)
    frame = pd.DataFrame(rows)
    for c in ("pm", "pm_lo", "pm_hi", "pm_chance", "po", "po_lo", "po_hi", "po_chance", "stat", "df", "p",
              "p_holm", "reject"):
        if c not in frame:
            frame[c] = np.nan
    return frame
