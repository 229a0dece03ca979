"""The report's "Timing" section, shown only when the data have timeline factors (some face a clip):
recognition per emotion against the clip's rise time, the stills against the clips, psychometric functions of
rise time, and response times from the clip's onset and from its apex (:mod:`analysis.timing`).
"""

from __future__ import annotations

import pandas as pd

from .. import figures as fg
from ..html import Column, ci, esc, table_html
from ..page import LEGEND, Page, note_col
from ..tables import split_parts


def _rise(r) -> str:
    """A level's rise time as the tables show it (``static`` for a still)."""
    if r.get("motion") == "static":
        return "static"
    value = r.get("rise_ms")
    return f"{float(value):g}" if value == value and value is not None else "(none)"


def section(page: Page) -> str:
    """The timing figures and tables (``timing_recognition``, ``psychometric_fits_by_rise``, ``timing_rt``,
    ``timing_unbiased``; ``timing_confusion`` and ``timing_ratings`` as downloads); ``""`` without timeline
    factors."""
    names = ("timing_recognition", "timing_unbiased", "timing_confusion", "timing_ratings", "timing_rt",
             "psychometric_fits_by_rise", "psychometric_points_by_rise")
    table = page.results.tables.get("timing_recognition")
    if table is None or "motion" not in table.columns:  # a split's empty level alone has a row, and no clips
        return ""
    lead = (
        "Recognition and response times by the clip's timeline: <code>factor.motion</code> (a clip, "
        "<i>dynamic</i>, or its apex frame shown as a still, <i>static</i>) and <code>factor.rise_ms</code> (the "
        "time from neutral to the apex). Every table groups the faces by motion and rise time: one level per rise "
        "time of the clips, in numeric order, and one level <i>static</i> for the stills, which have no rise "
        "time. Hit rates are raw (Wilson intervals, " + page.level + "); Hu is Wagner's (1993), from each level's "
        "own confusion matrix. Response times are medians: <b>from the onset</b>, ms from the clip's measured "
        "first frame to the answer (as for pictures); <b>from the apex</b>, ms from the first frame shown at or "
        "after the apex (<code>clip.apex_onset_ms</code>), empty for an answer given before the apex, which is "
        "counted. The factor effects of motion and rise time, when the design crosses them, are in the factor "
        "effects section (reference: the stills, and the shortest rise time).")
    content = "".join(page.skipped(n) for n in names)
    curves = page.tables.get("psychometric_curves_by_rise", pd.DataFrame())
    if len(curves):
        curves = curves.rename(columns={"rise_s": "intensity"})
    for level, rec in page.parts("timing_recognition"):
        content += page.part_heading(level)
        if rec["motion"].isna().all():
            content += table_html(rec, [*page.split_col(), note_col()], scroll=False)
            continue
        content += page.figure(
            f"timing_recognition{page.suffix(level)}", fg.timing_recognition_figure(rec, page.colours,
                                                                                    title=page.part_title(level)),
            "Raw hit rate per emotion against the clip's rise time, with the stills at their own tick.",
            f"Points: raw hit rate per emotion and rise time ({page.level} Wilson intervals), joined per emotion; "
            "open markers at <i>static</i>: the stills (the apex frame); dashed: chance 1/k.")
        if (rec["motion"] == "static").any() and (rec["motion"] == "dynamic").any():
            content += page.figure(
                f"timing_motion{page.suffix(level)}", fg.motion_figure(rec, title=page.part_title(level),
                                                                       alpha=page.alpha),
                "Raw hit rate per emotion of the stills beside the clips.",
                f"Per emotion, the stills and the clips (every rise time pooled: hits and faces summed), "
                f"{page.level} Wilson intervals; dashed: chance 1/k.")
        content += table_html(rec, [
            *page.split_col(), Column("emotion", "emotion"), Column("motion", "motion"),
            Column(_rise, "rise (ms)", css="num"), Column("n", "faces answered", kind="int"),
            Column("hits", "hits", kind="int"), Column("estimate", "H"), ci(title=f"{page.level} CI (Wilson)"),
            note_col()])
    content += f"<p class=\"tablefoot\">{LEGEND} {page.download('timing_recognition')}</p>"
    content += _hu(page) + _psychometric(page, curves) + _rt(page)
    extra = [f"{what}: {page.download(n)}" for n, what in (("timing_confusion", "confusion matrix per level"),
                                                           ("timing_ratings", "ratings per level"))
             if n in page.tables]
    if extra:
        content += f"<p class=\"tablefoot\">{'; '.join(extra)}</p>"
    return page.section("timing", "Timing", lead, content)


def _hu(page: Page) -> str:
    if "timing_unbiased" not in page.results.tables:
        return ""
    out = "<h3>Unbiased hit rate by motion and rise time</h3>"
    for level, rows in page.parts("timing_unbiased"):
        if "level" not in rows or rows["motion"].isna().all():
            continue
        rows = rows[rows["level"] == "pooled"]
        out += page.part_heading(level) + table_html(rows, [
            *page.split_col(), Column("emotion", "emotion"), Column("motion", "motion"),
            Column(_rise, "rise (ms)", css="num"), Column("n", "faces answered", kind="int"),
            Column("estimate", "Hu (pooled)"), ci(title=f"{page.level} CI (bootstrap)"), Column("chance", "chance"),
            note_col()])
    return out + (f"<p class=\"tablefoot\">{LEGEND} Participant means too: "
                  f"{page.download('timing_unbiased')}</p>")


def _psychometric(page: Page, curves: pd.DataFrame) -> str:
    fits = page.results.tables.get("psychometric_fits_by_rise")
    points = page.results.tables.get("psychometric_points_by_rise")
    if fits is None or points is None or "direction" not in fits.columns:
        return ""
    out = ("<h3>Psychometric functions of rise time</h3><p>Where an emotion was shown at two or more rise times, "
           "recognition against rise time (in seconds) is fitted as in the psychometric section: &psi;(x) = "
           "&gamma; + (1 - &gamma; - &lambda;) F(x; threshold, slope), F " + esc(page.config["psychometric_function"])
           + ". An emotion recognised worse in slower clips (<i>falling</i>) is fitted against -rise and reported "
           "on the rise axis: its slope is negative, its threshold the rise time where F = 0.5.</p>")
    for level, f in split_parts(fits, page.split):
        if f["direction"].isna().all():
            continue
        p = points if level is None else points[points[page.split] == level]
        c = curves if level is None or not len(curves) else curves[curves[page.split] == level]
        fitted = [e for e in dict.fromkeys(f["emotion"].dropna())
                  if f[(f["emotion"] == e) & (f["parameter"] == "threshold")]["fitted"].notna().any()]
        if fitted:
            fig = fg.psychometric_figure(p, f, c, fitted, page.colours, title=page.part_title(level),
                                         xlabel="Rise time of the clip (s, neutral to apex; the tested range)")
            out += page.figure(
                f"psychometric_rise{page.suffix(level)}", fig, "Psychometric functions of rise time per emotion.",
                f"Points: observed proportion correct per rise time ({page.level} Wilson intervals); line: the "
                "fitted function over the tested range (dashed where the threshold is not identified); dotted: "
                "guess rate 1/k; black bar: the threshold's interval.")
        out += page.part_heading(level) + table_html(f, [
            Column("emotion", "emotion"), Column("direction", "direction"), Column("parameter", "parameter"),
            Column("estimate", "estimate"), ci(title=f"{page.level} CI"), Column("identified", "identified"),
            Column("n", "trials", kind="int"), Column("n_levels", "rise times", kind="int"), note_col()])
    return out + (f"<p class=\"tablefoot\">{LEGEND} {page.download('psychometric_fits_by_rise')}; points: "
                  f"{page.download('psychometric_points_by_rise')}</p>")


def _rt(page: Page) -> str:
    if "timing_rt" not in page.results.tables:
        return ""
    out = "<h3>Response times from the onset and from the apex</h3>"
    for level, rows in page.parts("timing_rt"):
        if "rt_onset_median" not in rows or rows["motion"].isna().all():
            continue
        out += page.part_heading(level)
        out += page.figure(
            f"timing_rt{page.suffix(level)}", fg.timing_rt_figure(rows, page.colours, title=page.part_title(level)),
            "Median response time per emotion against rise time, from the clip's onset and from its apex.",
            "Median over the answered faces of each emotion and rise time; left: from the first frame (open "
            "markers at <i>static</i>: the stills), right: from the apex frame (answers before the apex left out; "
            "the table counts them).")
        out += table_html(rows, [
            *page.split_col(), Column("emotion", "emotion"), Column("motion", "motion"),
            Column(_rise, "rise (ms)", css="num"), Column("n", "answered", kind="int"),
            Column("rt_onset_median", "median RT from onset (ms)", digits=0),
            Column("rt_onset_median_correct", "correct only", digits=0),
            Column("n_apex", "with RT from apex", kind="int"),
            Column("rt_apex_median", "median RT from apex (ms)", digits=0),
            Column("n_before_apex", "answered before the apex", kind="int"), note_col()])
    return out + f"<p class=\"tablefoot\">{LEGEND} {page.download('timing_rt')}</p>"
