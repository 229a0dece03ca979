"""Models of recognition: psychometric functions of expression intensity (fitted the Bayesian way with
psignifit 4's priors, :mod:`~analysis.models.schutt2016`, or by maximum likelihood with a participant bootstrap,
:mod:`~analysis.models.wichmann2001`), and factor effects (GEE or a Bayesian mixed model)."""

from .effects import factor_effects
from .functions import FUNCTIONS, psi
from .psychometric import METHODS, fit_psychometric, psychometric_curve, psychometric_fits, psychometric_points

__all__ = ["psychometric_fits", "psychometric_points", "psychometric_curve", "fit_psychometric", "factor_effects",
           "FUNCTIONS", "METHODS", "psi"]
