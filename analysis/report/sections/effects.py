"""The report's "Factor effects" section: the odds ratio of each factor level against its reference, and
a joint test per factor.
"""

from __future__ import annotations

import numpy as np

from .. import figures as fg
from ..html import Column, ci, esc, table_html
from ..page import LEGEND, Page, note_col


def section(page: Page) -> str:
    """The forest plot and table of the factor effects (``factor_effects``), with the model in words."""
    method = page.config["effects_method"]
    factors = page.config.get("factors")
    lead = ("Do the stimulus factors change recognition? A logistic model of a correct label on each scored "
            "face: logit P(correct) = cell(emotion &times; intensity) + the factors' effects, each factor "
            "treatment-coded against its reference level, so each estimate is the log odds ratio of a level "
            "against the reference, adjusted for emotion and intensity. ")
    if method == "gee":
        lead += ("Fitted as a GEE (Liang &amp; Zeger 1986) with an independence working correlation and the "
                 "sandwich covariance clustered on participant: a population-averaged effect whose interval "
                 "allows for each participant's answers being correlated; Wald intervals and tests.")
    else:
        lead += ("Fitted as a Bayesian logistic mixed model with crossed random intercepts for participants "
                 "and stimuli (statsmodels BinomialBayesMixedGLM, variational Bayes): intervals are posterior "
                 "mean &plusmn; z posterior SD.")
    derived = factors and page.study.protocol.model.analysis.factors is None
    lead += (f" Factors: {esc(', '.join(factors)) if factors else 'none'}"
             f"{' (the protocol crosses these at two or more levels)' if derived else ''}."
             " A joint Wald test per factor asks whether it matters at all.")
    content = page.skipped("factor_effects")
    for level, rows in page.parts("factor_effects"):
        contrasts = rows[(rows["kind"] == "contrast") & rows["estimable"]]
        if len(contrasts):
            content += page.figure(
                f"factor_effects{page.suffix(level)}", fg.effects_figure(rows, page.part_title(level)),
                "Forest plot of odds ratios of each factor level against its reference.",
                f"Odds ratio of a correct label for each level against its factor's reference, with {page.level} "
                "intervals, on a log scale; the dashed line is no effect (odds ratio 1).")
        content += table_html(rows, [*page.split_col(), Column(lambda r: _term(r["term"]), "factor"),
                                     Column(lambda r: _level(r["level"]), "level", missing_as="level"),
                                     Column(lambda r: _level(r["reference"]), "reference",
                                            missing_as="reference"), Column("kind", "kind"),
                                     Column("estimate", "log odds ratio", digits=2),
                                     ci(title=f"{page.level} CI", digits=2),
                                     Column("odds_ratio", "odds ratio", digits=2),
                                     ci("or_ci_low", "or_ci_high", f"OR {page.level} CI", digits=2),
                                     Column("statistic", "z / chi-square", digits=2),
                                     Column("df", "df", kind="g"), Column("p", "p", kind="p"),
                                     Column("n", "trials", kind="int"), note_col()])
    if "factor_effects" in page.tables:
        content += f"<p class=\"tablefoot\">{LEGEND} {page.download('factor_effects')}</p>"
    return page.section("effects", "Factor effects", lead, content)


def _term(term) -> "str | None":
    """A term for display: its factor's name without ``factor.``."""
    return None if term is None or (isinstance(term, float) and np.isnan(term)) else str(term).replace("factor.", "")


def _level(level) -> "str | None":
    """A factor level for display: the empty level (no tint, the default skin) as ``(none)``."""
    if level is None or (isinstance(level, float) and np.isnan(level)):
        return None
    return str(level) or "(none)"
