"""The report's "Psychometric functions" section: recognition against intensity per emotion, the fitted
curves and their parameters (Wichmann & Hill 2001).
"""

from __future__ import annotations

import pandas as pd

from .. import figures as fg
from ..html import Column, ci, esc, table_html
from ..page import LEGEND, Page, note_col
from ..tables import split_parts


def section(page: Page) -> str:
    """The psychometric figure and the fits' table per level of ``split_by``, with the model in words."""
    fn = page.config["psychometric_function"]
    lapse = page.config["lapse"]
    lapse_text = (f"the lapse rate &lambda; is fitted within 0 to {page.config['max_lapse']:g}" if lapse == "free"
                  else f"the lapse rate &lambda; is fixed at {float(lapse):g}")
    lead = (
        "Recognition against expression intensity (the recipe's blend weight), per emotion. The model (Wichmann "
        "&amp; Hill 2001) is &psi;(x) = &gamma; + (1 - &gamma; - &lambda;) F(x; threshold, slope), with "
        f"F {esc(fn)}; the guess rate &gamma; = 1/k is fixed, {lapse_text}. The <b>threshold</b> is the "
        "intensity where F = 0.5 (halfway between the guess rate and 1 - &lambda;); the <b>slope</b> is dF/dx "
        "there (per unit of intensity). Fitted by maximum likelihood on the binomial counts per intensity; "
        f"intervals: percentile bootstrap over participants ({page.level}, {page.config['n_boot']} "
        "resamples, every resample refitted). An emotion shown at fewer intensity levels than free parameters "
        "(such as neutral) has no fit.")
    content = page.skipped("psychometric_fits") + page.skipped("psychometric_points")
    fits = page.results.tables.get("psychometric_fits")
    points = page.results.tables.get("psychometric_points")
    curves = page.tables.get("psychometric_curves", pd.DataFrame())
    if fits is None or points is None:
        return page.section("psychometric", "Psychometric functions", lead, content)
    for level, f in split_parts(fits, page.split):
        p = points if level is None else points[points[page.split] == level]
        c = curves if level is None or not len(curves) else curves[curves[page.split] == level]
        fitted = [e for e in dict.fromkeys(f["emotion"].dropna())
                  if f[(f["emotion"] == e) & (f["parameter"] == "threshold")]["estimable"].any()]
        unfitted = [e for e in dict.fromkeys(f["emotion"].dropna()) if e not in fitted]
        if fitted:
            fig = fg.psychometric_figure(p, f, c, fitted, page.colours, title=page.part_title(level))
            why = "; ".join(f"{e}: {f[f['emotion'] == e]['note'].iloc[0]}" for e in unfitted)
            content += page.figure(
                f"psychometric{page.suffix(level)}", fig, "Psychometric functions: proportion correct against "
                "intensity per emotion, with observed points, fitted curves and thresholds.",
                f"Points: observed proportion correct per intensity with {page.level} Wilson intervals; line: the "
                f"fitted {esc(fn)} function; dashed: guess rate 1/k; black bar: the threshold with its "
                f"{page.level} bootstrap interval, drawn at the curve's midpoint."
                + (f" Not fitted: {esc(why)}." if unfitted else ""))
        content += page.part_heading(level) + table_html(f, [
            Column("emotion", "emotion"), Column("parameter", "parameter"), Column("estimate", "estimate"),
            ci(title=f"{page.level} CI"), Column("n", "trials", kind="int"),
            Column("n_levels", "levels", kind="int"),
            Column("n_participants", "participants", kind="int"), Column("deviance", "deviance", digits=2),
            note_col()])
    content += (f"<p class=\"tablefoot\">{LEGEND} {page.download('psychometric_fits')}; points: "
                f"{page.download('psychometric_points')}"
                + (f"; curves: {page.download('psychometric_curves')}" if "psychometric_curves" in page.tables
                   else "")
                + (f"; hit rates per intensity: {page.download('hit_rates_by_intensity')}"
                   if "hit_rates_by_intensity" in page.tables else "") + "</p>")
    return page.section("psychometric", "Psychometric functions", lead, content)
