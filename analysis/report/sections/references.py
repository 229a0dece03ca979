"""The report's "References" section: the sources of the methods, cited where the sections use them."""

from __future__ import annotations

from ..page import Page

#: The works cited on the page, by key, as HTML (in the order listed).
_REFERENCES = {
    "alkawaz": "Alkawaz, M. H., Mohamad, D., Basori, A. H., &amp; Saba, T. (2015). Blend shape interpolation and "
               "FACS for realistic avatar. <i>3D Research</i>, 6(1), 6.",
    "cohen": "Cohen, J. (1960). A coefficient of agreement for nominal scales. <i>Educational and Psychological "
             "Measurement</i>, 20, 37-46.",
    "fleiss": "Fleiss, J. L. (1971). Measuring nominal scale agreement among many raters. <i>Psychological "
              "Bulletin</i>, 76(5), 378-382.",
    "hautus": "Hautus, M. J. (1995). Corrections for extreme proportions and their biasing effects on estimated "
              "values of d'. <i>Behavior Research Methods, Instruments, &amp; Computers</i>, 27(1), 46-51.",
    "holm": "Holm, S. (1979). A simple sequentially rejective multiple test procedure. <i>Scandinavian Journal of "
            "Statistics</i>, 6, 65-70.",
    "liang": "Liang, K.-Y., &amp; Zeger, S. L. (1986). Longitudinal data analysis using generalized linear "
             "models. <i>Biometrika</i>, 73(1), 13-22.",
    "macmillan": "Macmillan, N. A., &amp; Creelman, C. D. (2005). <i>Detection theory: A user's guide</i> (2nd "
                 "ed.). Erlbaum.",
    "nunez": "Nuñez, J. R., Anderton, C. R., &amp; Renslow, R. S. (2018). Optimizing colormaps with consideration "
             "for color vision deficiency to enable accurate interpretation of scientific data. <i>PLOS ONE</i>, "
             "13(7), e0199239.",
    "okabe": "Okabe, M., &amp; Ito, K. (2008). Color universal design (CUD): How to make figures and presentations "
             "that are friendly to colorblind people.",
    "schutt": "Sch&uuml;tt, H. H., Harmeling, S., Macke, J. H., &amp; Wichmann, F. A. (2016). Painfree and accurate "
              "Bayesian estimation of psychometric functions for (potentially) overdispersed data. <i>Vision "
              "Research</i>, 122, 105-123.",
    "wagner": "Wagner, H. L. (1993). On measuring performance in category judgment studies of nonverbal "
              "behavior. <i>Journal of Nonverbal Behavior</i>, 17(1), 3-28.",
    "wichmann": "Wichmann, F. A., &amp; Hill, N. J. (2001). The psychometric function: I. Fitting, sampling, and "
                "goodness of fit; II. Bootstrap-based confidence intervals and sampling. <i>Perception &amp; "
                "Psychophysics</i>, 63(8), 1293-1313 and 1314-1329.",
    "wilson": "Wilson, E. B. (1927). Probable inference, the law of succession, and statistical inference. "
              "<i>Journal of the American Statistical Association</i>, 22(158), 209-212.",
}


def section(page: Page) -> str:
    """The reference list, and where the colours come from."""
    items = "".join(f"<li>{v}</li>" for v in _REFERENCES.values())
    lead = ("Methods are cited where they are used. Colours: the Okabe &amp; Ito (2008) palette, with a marker "
            "per series; heat maps: cividis (Nuñez et al. 2018), both readable with colour-vision deficiencies.")
    return page.section("references", "References", lead, f"<ol class=\"refs\">{items}</ol>")
