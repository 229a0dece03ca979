"""The sections of the report page, one module each, in the page's order: what each shows, how it was
computed (with its sources), its figures and its tables.

* :mod:`~analysis.report.sections.overview` -- the header: the study, its files, provenance and settings;
* :mod:`~analysis.report.sections.exclusions` -- participants and exclusions;
* :mod:`~analysis.report.sections.recognition` -- hit rates, Cohen's and Fleiss' kappa;
* :mod:`~analysis.report.sections.confusion` -- the confusion matrix;
* :mod:`~analysis.report.sections.unbiased` -- hit rates and unbiased hit rates against chance;
* :mod:`~analysis.report.sections.detection` -- d' and c;
* :mod:`~analysis.report.sections.psychometric` -- psychometric functions of intensity;
* :mod:`~analysis.report.sections.timing` -- dynamic stimuli: recognition and response times by motion and rise
  time, psychometric functions of rise time (only when the data have timeline factors);
* :mod:`~analysis.report.sections.ratings` -- the ratings;
* :mod:`~analysis.report.sections.effects` -- the factor effects;
* :mod:`~analysis.report.sections.domain` -- the domain control map;
* :mod:`~analysis.report.sections.stimuli` -- the per-stimulus table;
* :mod:`~analysis.report.sections.files` -- every table, figure and file;
* :mod:`~analysis.report.sections.references` -- the references.

Each module's ``section`` (the header's ``header``) takes the :class:`~analysis.report.page.Page` and returns
its HTML, ``""`` for a section that does not apply.
"""

from __future__ import annotations

from ..html import esc
from ..page import Page
from . import (confusion, detection, domain, effects, exclusions, files, overview, psychometric, ratings,
               recognition, references, stimuli, timing, unbiased)

__all__ = ["page_body", "SECTIONS"]

#: The sections in the page's order (``files`` after every section that draws a figure: it lists them).
SECTIONS = (exclusions, recognition, confusion, unbiased, detection, psychometric, timing, ratings, effects, domain,
            stimuli, files, references)


def page_body(page: Page) -> str:
    """The page's body: the header, the contents and every section that applies, in order.

    Parameters
    ----------
    page : Page
        The page of the report's results, study and tables; its ``figures`` collect the figures drawn.

    Returns
    -------
    str
        The HTML inside ``<body>`` (:func:`analysis.report.html.page` makes the document).
    """
    sections = [module.section(page) for module in SECTIONS]
    head = overview.header(page)
    nav = "<nav><h2>Contents</h2><ol>" + "".join(
        f'<li><a href="#{a}">{esc(t)}</a></li>' for a, t in page.nav) + "</ol></nav>"
    return head + nav + "".join(s for s in sections if s)
