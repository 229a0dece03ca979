"""The Bayesian psychometric fit against psignifit 4 itself (Schütt et al. 2016; GPL-3, a test-only
dependency in the ``test`` extra) on the same counts: posterior medians and 95 % credible intervals of the
threshold, the width (psignifit's parameter; the slope is a function of it) and the lapse rate agree within
stated tolerances, psignifit run with its default priors, the guess rate fixed at 1/k (``kAFC``) and its
overdispersion ``eta`` fixed at 0 (binomial answers, as ours)."""

from __future__ import annotations

import numpy as np
import psignifit
import pytest

from analysis.models.functions import psi
from analysis.models.schutt2016 import posterior_fit, slope_from_width

X = np.array([0.2, 0.4, 0.6, 0.8, 1.0])
# (threshold, slope, lapse, trials per level): well identified, few trials, a shallow weak expression, and
# the default observer's sadness (threshold at the lowest level, lapse 0.25)
CASES = [(0.5, 3.0, 0.03, 300), (0.65, 2.0, 0.08, 20), (0.6, 0.8, 0.2, 60), (0.21, 1.0, 0.25, 60),
         (0.35, 4.0, 0.0, 100)]
# tolerances, in intensity units (tested span 0.8) for the threshold and width, absolute for the lapse
TOL = {"threshold": (0.015, 0.03), "width": (0.06, 0.12), "lambda": (0.01, 0.02)}
OURS = {"threshold": "threshold", "width": "width", "lambda": "lapse"}


def reference(k, n, k_labels):
    res = psignifit.psignifit(np.column_stack([X, k, n]), sigmoid="logistic", experiment_type=f"{k_labels}AFC",
                              fixed_parameters={"eta": 0.0}, confP=(0.95,), verbose=False)
    out = {}
    for p in TOL:
        v, m = np.asarray(res.parameter_values[p]), np.asarray(res.marginal_posterior_values[p], float)
        m = m / m.sum()
        out[p] = {"median": float(np.interp(0.5, np.cumsum(m) - m / 2, v)),
                  "ci": tuple(res.confidence_intervals[p]["0.95"])}
    return out


@pytest.mark.parametrize("case", range(len(CASES)))
def test_posterior_matches_psignifit(case):
    t, s, lam, trials = CASES[case]
    rng = np.random.default_rng(case)
    n = np.full(len(X), trials)
    k = rng.binomial(n, psi(X, t, s, lam, 0.2))
    ref = reference(k, n, 5)
    ours = posterior_fit(k, n, X, guess=0.2, max_lapse=0.5)
    for p, (tol_median, tol_ci) in TOL.items():
        mine = ours[OURS[p]]
        assert mine["estimate"] == pytest.approx(ref[p]["median"], abs=tol_median), (p, mine, ref[p])
        assert mine["ci_low"] == pytest.approx(ref[p]["ci"][0], abs=tol_ci), (p, mine, ref[p])
        assert mine["ci_high"] == pytest.approx(ref[p]["ci"][1], abs=tol_ci), (p, mine, ref[p])
    # the slope's median is the width's, transformed (a median follows a monotone map)
    assert ours["slope"]["estimate"] == pytest.approx(float(slope_from_width(0.0, ours["width"]["estimate"])),
                                                      rel=0.02)


def test_the_slope_of_a_width_is_psignifits():
    sig = psignifit.sigmoids.sigmoid_by_name("logistic")
    for w in (0.1, 0.5, 2.0):
        assert float(slope_from_width(0.4, w)) == pytest.approx(float(sig.slope(0.4, 0.4, w)), rel=1e-9)
