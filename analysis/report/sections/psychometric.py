"""The report's "Psychometric functions" section: recognition against intensity per emotion, the fitted
curves and their parameters (Wichmann & Hill 2001), fitted the Bayesian way with psignifit 4's priors (Schütt et
al. 2016) or by maximum likelihood with a participant bootstrap, and what the data do not identify said so.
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
    method = page.config.get("psychometric_method", "bayes")
    max_lapse = page.config["max_lapse"]
    lapse_text = (f"the lapse rate &lambda; is estimated within 0 to {max_lapse:g}" if lapse == "free"
                  else f"the lapse rate &lambda; is fixed at {float(lapse):g}")
    if method == "bayes":
        how = ("Fitted the Bayesian way, as psignifit 4 does (Sch&uuml;tt et al. 2016): the posterior of threshold, "
               "width and &lambda; on a grid, binomial answers per intensity, with psignifit's priors set from the "
               "tested intensities (threshold: flat over the tested range, falling to 0 half the range beyond it; "
               "width, the span over which F rises from 0.05 to 0.95: flat from twice the smallest step between "
               f"levels to the range; &lambda;: Beta(1, 10) on 0 to {max_lapse:g}). Estimates are posterior "
               f"medians, intervals central {page.level} credible intervals. Every trial counts as independent "
               "given the curve: differences between participants are not in these intervals (the "
               "<code>ml-bootstrap</code> method resamples participants).")
        interval = f"{page.level} credible interval"
    else:
        how = ("Fitted by maximum likelihood on the binomial counts per intensity; intervals: percentile bootstrap "
               f"over participants ({page.level}, {page.config['n_boot']} resamples, every resample refitted).")
        interval = f"{page.level} bootstrap interval"
    lead = (
        "Recognition against expression intensity (the recipe's blend weight), per emotion. The model (Wichmann "
        "&amp; Hill 2001) is &psi;(x) = &gamma; + (1 - &gamma; - &lambda;) F(x; threshold, slope), with "
        f"F {esc(fn)}; the guess rate &gamma; = 1/k is fixed, {lapse_text}. The <b>threshold</b> is the "
        "intensity where F = 0.5 (halfway between the guess rate and 1 - &lambda;); the <b>slope</b> is dF/dx "
        f"there (per unit of intensity). {how} A threshold or slope the data do not identify has no estimate: "
        "where its interval runs past the tested intensities (or allows a rise steeper than the levels' spacing "
        "resolves, or shallower than the tested range shows) the table gives only the bound the data set "
        "(&le; or &ge;) or says it is not identified, and why. An emotion shown at fewer intensity levels than "
        "free parameters (such as neutral) has no fit.")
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
                  if f[(f["emotion"] == e) & (f["parameter"] == "threshold")][
                      "fitted" if "fitted" in f.columns else "estimate"].notna().any()]
        unfitted = [e for e in dict.fromkeys(f["emotion"].dropna()) if e not in fitted]
        if fitted:
            fig = fg.psychometric_figure(p, f, c, fitted, page.colours, title=page.part_title(level))
            why = "; ".join(f"{e}: {f[f['emotion'] == e]['note'].iloc[0]}" for e in unfitted)
            content += page.figure(
                f"psychometric{page.suffix(level)}", fig, "Psychometric functions: proportion correct against "
                "intensity per emotion, with observed points, fitted curves and thresholds.",
                f"The axis spans the tested intensities (5% margin). Points: observed proportion correct per "
                f"intensity with {page.level} Wilson intervals; line: the fitted {esc(fn)} function over the tested "
                "range (dashed where the data do not identify its threshold); dotted: guess rate 1/k; black bar: "
                f"the threshold's {interval}, drawn at the curve's midpoint, clipped to the axis with a triangle "
                "where it runs past it (a one-sided bound runs past it on its open side)."
                + (f" Not fitted: {esc(why)}." if unfitted else ""))
        content += page.part_heading(level) + table_html(f, [
            Column("emotion", "emotion"), Column("parameter", "parameter"), Column("estimate", "estimate"),
            ci(title=f"{page.level} CI"), Column("identified", "identified"),
            Column(lambda r: _bound(r.get("bound")), "bound", css="num"),
            Column("n", "trials", kind="int"), Column("n_levels", "levels", kind="int"),
            Column(lambda r: f"{r['x_min']:g} to {r['x_max']:g}" if r.get("x_min") == r.get("x_min") else None,
                   "tested", missing_as="x_min", css="num"),
            Column("n_participants", "participants", kind="int"), Column("deviance", "deviance", digits=2),
            note_col()])
    content += (f"<p class=\"tablefoot\">{LEGEND} {page.download('psychometric_fits')}; points: "
                f"{page.download('psychometric_points')}"
                + (f"; curves: {page.download('psychometric_curves')}" if "psychometric_curves" in page.tables
                   else "")
                + (f"; hit rates per intensity: {page.download('hit_rates_by_intensity')}"
                   if "hit_rates_by_intensity" in page.tables else "") + "</p>")
    return page.section("psychometric", "Psychometric functions", lead, content)


def _bound(value) -> str:
    """A one-sided bound (``"<= 0.505"``) as the page shows it (``≤ 0.505``); ``""`` where there is none."""
    return value.replace("<=", "≤").replace(">=", "≥") if isinstance(value, str) else ""
