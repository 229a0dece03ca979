"""Bayesian psychometric fitting on a parameter grid, with the priors of psignifit 4 (Schütt, Harmeling, Macke &
Wichmann 2016): where binomial counts become a posterior over threshold, slope and lapse.

Model: ``psi(x) = guess + (1 - guess - lapse) F(x; threshold, width)`` (:mod:`analysis.models.functions`),
``guess`` fixed at 1/k, answers binomial at each intensity (psignifit with its overdispersion ``eta`` fixed at
0). ``width`` is psignifit's: the intensity span over which F rises from 0.05 to 0.95; the reported ``slope``
(dF/dx at the threshold) is a function of it (logistic: ``slope = ln 19 / (2 width)``).

Priors, set from the tested intensities ``x_min..x_max`` (span ``r``, smallest step between tested levels
``d``), as psignifit's defaults:

* threshold: flat on ``x_min..x_max``, falling with a raised cosine to 0 at ``r / 2`` beyond either end (a
  Weibull threshold is also kept above 0);
* width: flat on ``2 d..r``, rising with a cosine from 0 at ``d`` and falling to 0 at ``3 r``;
* lapse: Beta(1, 10) on ``0..max_lapse`` (psignifit: 0.5), or a fixed value.

The posterior is evaluated on a grid over the priors' support, then again on a finer grid over the region that
holds all but 1e-5 of the first one's mass per parameter. Estimates are marginal posterior medians and the
intervals central credible intervals (psignifit's ``percentiles``), both weighted quantiles over the grid, so an
estimate always lies inside its interval.

Identification: an end of an interval that lies where the prior, not the data, decides is reported as such
(:func:`identification`): a threshold whose interval runs past the tested intensities, a width (slope) whose
interval reaches where its prior has fallen below half its plateau (steeper than the spacing of the levels
resolves, or shallower than 2 r).

Schütt, H. H., Harmeling, S., Macke, J. H., & Wichmann, F. A. (2016). Painfree and accurate Bayesian estimation
of psychometric functions for (potentially) overdispersed data. *Vision Research*, 122, 105-123.
"""

from __future__ import annotations

import numpy as np
from scipy.special import expit, xlog1py, xlogy
from scipy.stats import beta as beta_dist

from .functions import validate_function

__all__ = ["WIDTH_ALPHA", "LAPSE_PRIOR", "stimulus_range", "threshold_prior", "width_prior", "lapse_prior",
           "slope_from_width", "posterior_fit", "identification"]

#: F rises from WIDTH_ALPHA to 1 - WIDTH_ALPHA over one width (psignifit's default).
WIDTH_ALPHA = 0.05
#: The Beta(a, b) prior of the lapse rate (psignifit's default).
LAPSE_PRIOR = (1.0, 10.0)

_Z = float(np.log((1 - WIDTH_ALPHA) / WIDTH_ALPHA))  # logistic: width = 2 * _Z * scale
_LN2 = float(np.log(2.0))
_STEPS = (48, 48, 40)  # threshold, width, lapse: each pass
_TAIL = 1e-5


def stimulus_range(x) -> tuple[float, float, float]:
    """``(x_min, x_max, d)`` of the tested intensities ``x``: their range and the smallest step between two
    distinct levels (the range when there is one level)."""
    levels = np.unique(np.asarray(x, dtype=float))
    d = float(np.diff(levels).min()) if len(levels) > 1 else 0.0
    return float(levels[0]), float(levels[-1]), d


def _cosine_ramp(u):
    """0 at u <= 0 rising to 1 at u >= 1 along a raised cosine."""
    u = np.clip(u, 0.0, 1.0)
    return (1.0 - np.cos(np.pi * u)) / 2.0


def threshold_prior(t, x_min: float, x_max: float) -> np.ndarray:
    """Unnormalised prior density of the threshold: 1 on ``x_min..x_max``, a raised cosine to 0 at half the
    span beyond either end."""
    t = np.asarray(t, dtype=float)
    half = (x_max - x_min) / 2.0
    return _cosine_ramp((t - (x_min - half)) / half) * _cosine_ramp(((x_max + half) - t) / half)


def width_prior(w, span: float, d: float) -> np.ndarray:
    """Unnormalised prior density of the width: 1 on ``2 d..span``, a cosine from 0 at ``d`` and to 0 at
    ``3 span``."""
    w = np.asarray(w, dtype=float)
    return _cosine_ramp((w - d) / d) * _cosine_ramp((3 * span - w) / (2 * span))


def lapse_prior(lam, max_lapse: float) -> np.ndarray:
    """Prior density of the lapse rate: Beta(1, 10) on ``0..max_lapse`` (0 outside)."""
    lam = np.asarray(lam, dtype=float)
    return np.where((lam >= 0) & (lam <= max_lapse), beta_dist.pdf(lam, *LAPSE_PRIOR), 0.0)


def _weibull_exponent(t, w):
    """The Weibull exponent b (F = 1 - exp(-ln2 (x/t)^b)) whose 0.05..0.95 span is ``w`` at threshold ``t``,
    by bisection in log b (vectorised)."""
    t, w = np.broadcast_arrays(np.asarray(t, float), np.asarray(w, float))
    hi_q, lo_q = np.log(-np.log(WIDTH_ALPHA) / _LN2), np.log(-np.log(1 - WIDTH_ALPHA) / _LN2)
    lo, hi = np.full(t.shape, -8.0), np.full(t.shape, 8.0)
    for _ in range(60):
        mid = (lo + hi) / 2
        b = np.exp(mid)
        span = t * (np.exp(hi_q / b) - np.exp(lo_q / b))
        wide = span > w  # too wide: a larger exponent narrows it
        lo, hi = np.where(wide, mid, lo), np.where(wide, hi, mid)
    return np.exp((lo + hi) / 2)


def slope_from_width(t, w, function: str = "logistic") -> np.ndarray:
    """The slope dF/dx at the threshold of a function with threshold ``t`` and width ``w``."""
    if function == "logistic":
        return _Z / (2.0 * np.asarray(w, float)) + 0.0 * np.asarray(t, float)
    b = _weibull_exponent(t, w)
    return b * _LN2 / (2.0 * np.asarray(t, float))


def _core(x, t, w, function):
    """F at intensities x (L,) for thresholds t (T,) and widths w (W,): (T, W, L)."""
    t, w = t[:, None, None], w[None, :, None]
    if function == "logistic":
        return expit(2.0 * _Z / w * (x[None, None, :] - t))
    b = _weibull_exponent(t, w)
    return -np.expm1(-_LN2 * np.power(np.clip(x[None, None, :], 0.0, None) / t, b))


def _log_posterior(k, n, x, t, w, lam, guess, function, prior_args):
    x_min, x_max, span, d, max_lapse = prior_args
    f = _core(x, t, w, function)  # (T, W, L)
    p = guess + (1.0 - guess - lam[None, None, :, None]) * f[:, :, None, :]  # (T, W, Lam, L)
    p = np.clip(p, 1e-12, 1 - 1e-12)
    ll = (xlogy(k, p) + xlog1py(n - k, -p)).sum(-1)
    with np.errstate(divide="ignore"):
        lp = (np.log(threshold_prior(t, x_min, x_max))[:, None, None]
              + np.log(width_prior(w, span, d))[None, :, None]
              + np.log(lapse_prior(lam, max_lapse) if len(lam) > 1 else np.ones(1))[None, None, :])
    return ll + lp


def _weighted_quantiles(values, mass, q):
    order = np.argsort(values, kind="stable")
    v, m = values[order], mass[order]
    cdf = np.cumsum(m) - m / 2
    return np.interp(q, cdf, v)


def _marginal_quantiles(mass, axis, grid, q):
    """Quantiles ``q`` of one parameter's marginal on its grid, each grid point's mass spread over its cell
    (linear interpolation of the cumulative mass at the cells' centres)."""
    if len(grid) == 1:
        return (float(grid[0]),) * len(q)
    marg = mass.sum(tuple(a for a in range(mass.ndim) if a != axis))
    return tuple(float(v) for v in np.interp(q, np.cumsum(marg) - marg / 2, grid))


def _axis_region(mass, axis, grid):
    """The grid values holding all but _TAIL of the marginal mass along ``axis``, widened by one step."""
    other = tuple(a for a in range(mass.ndim) if a != axis)
    marg = mass.sum(other)
    keep = np.flatnonzero(marg > _TAIL * marg.max())
    i0, i1 = max(keep[0] - 1, 0), min(keep[-1] + 1, len(grid) - 1)
    return grid[i0], grid[i1]


def posterior_fit(k, n, x, *, guess: float, function: str = "logistic", lapse="free", max_lapse: float = 0.5,
                  alpha: float = 0.05) -> dict:
    """The posterior of one set of binomial counts: ``k`` correct of ``n`` at intensities ``x`` (each (L,),
    intensity the recipe's blend weight; at least 2 distinct levels, Weibull: x >= 0 and some x > 0).

    Returns ``{"threshold", "slope", "lapse", "width"}`` each a dict ``{"estimate" (median), "ci_low",
    "ci_high"}`` (``1 - alpha`` central credible interval), plus ``"range"`` ``(x_min, x_max, d)``,
    ``"prior"`` (the width prior's ``d`` and ``span``, the lapse's support), ``"map"`` (the grid point of
    highest posterior density: threshold, width, slope, lapse) and ``"deviance"`` at the medians."""
    function = validate_function(function)
    k, n, x = (np.asarray(v, dtype=float) for v in (k, n, x))
    x_min, x_max, d = stimulus_range(x)
    span = x_max - x_min
    if span <= 0:
        raise ValueError("a psychometric posterior needs at least 2 distinct intensities")
    prior_args = (x_min, x_max, span, d, max_lapse)
    t_lo, t_hi = x_min - span / 2, x_max + span / 2
    if function == "weibull":
        t_lo = max(t_lo, 0.02 * x_max)
    bounds = [(t_lo, t_hi), (d, 3 * span), (0.0, max_lapse) if lapse == "free" else (float(lapse), float(lapse))]
    for _ in range(2):
        grids = [np.linspace(lo, hi, s) if hi > lo else np.array([lo]) for (lo, hi), s in zip(bounds, _STEPS)]
        logp = _log_posterior(k, n, x, *grids, guess, function, prior_args)
        mass = np.exp(logp - logp.max())
        mass /= mass.sum()
        bounds = [_axis_region(mass, a, g) if len(g) > 1 else (g[0], g[0]) for a, g in enumerate(grids)]
    q = np.array([0.5, alpha / 2, 1 - alpha / 2])
    out = {}
    for axis, name in enumerate(("threshold", "width", "lapse")):
        est, lo, hi = _marginal_quantiles(mass, axis, grids[axis], q)
        out[name] = {"estimate": est, "ci_low": lo, "ci_high": hi}
    t, w, lam = np.broadcast_arrays(*(g.reshape(shape) for g, shape in
                                      zip(grids, ((-1, 1, 1), (1, -1, 1), (1, 1, -1)))))
    slope = slope_from_width(t, w, function)
    if function == "logistic":  # the slope falls as the width grows: its quantiles are the width's, mapped
        wd = out["width"]
        est, lo, hi = (float(slope_from_width(0.0, wd[c])) for c in ("estimate", "ci_high", "ci_low"))
    else:
        est, lo, hi = (float(v) for v in _weighted_quantiles(slope.ravel(), mass.ravel(), q))
    out["slope"] = {"estimate": est, "ci_low": lo, "ci_high": hi}
    best = np.unravel_index(int(np.argmax(mass)), mass.shape)
    out["map"] = {"threshold": float(t[best]), "width": float(w[best]), "slope": float(slope[best]),
                  "lapse": float(lam[best])}
    out["range"] = (x_min, x_max, d)
    out["prior"] = {"d": d, "span": span, "max_lapse": max_lapse}
    med = out["threshold"]["estimate"], out["width"]["estimate"], out["lapse"]["estimate"]
    p = guess + (1 - guess - med[2]) * _core(x, np.array([med[0]]), np.array([med[1]]), function)[0, 0]
    p = np.clip(p, 1e-12, 1 - 1e-12)
    dev = 2 * (xlogy(k, k / (n * p)) + xlogy(n - k, (n - k) / (n * (1 - p))))
    out["deviance"] = float(np.sum(dev))
    return out


def identification(fit: dict) -> dict:
    """Which ends of the threshold's and the slope's intervals the data set, from a :func:`posterior_fit`:
    ``{"threshold": side, "slope": side}`` with side one of ``"both"`` (identified), ``"upper"`` (only an
    upper bound is set by the data), ``"lower"`` (only a lower bound), ``"none"``, and ``"why"``: per
    parameter, the reason for each end the data do not set.

    Threshold: an end beyond the tested intensities (the threshold is then placed by the prior's flank, not by
    a tested face). Slope: the width's interval reaching below ``1.5 d`` (steeper than the spacing of the
    levels resolves: the slope has no upper bound) or above ``2 r`` (shallower than the tested range shows: no
    lower bound); there the width prior has fallen below half its plateau."""
    x_min, x_max, d = fit["range"]
    span = fit["prior"]["span"]
    th, wd = fit["threshold"], fit["width"]
    eps = 1e-9 * max(span, 1e-9)
    why = {"threshold": [], "slope": []}
    low_ok, high_ok = th["ci_low"] >= x_min - eps, th["ci_high"] <= x_max + eps
    if not low_ok:
        why["threshold"].append(f"its interval runs below the lowest intensity tested ({x_min:g})")
    if not high_ok:
        why["threshold"].append(f"its interval runs above the highest intensity tested ({x_max:g})")
    sides = {"threshold": _side(low_ok, high_ok)}
    steep_ok, shallow_ok = wd["ci_low"] >= 1.5 * d, wd["ci_high"] <= 2 * span
    if not steep_ok:
        why["slope"].append(f"the data allow a rise steeper than the spacing of the levels ({d:g}) resolves")
    if not shallow_ok:
        why["slope"].append("the data allow a rise shallower than the tested range shows")
    # a steep rise is a high slope: the width's lower end is the slope's upper end
    sides["slope"] = _side(shallow_ok, steep_ok)
    sides["why"] = why
    return sides


def _side(low_ok: bool, high_ok: bool) -> str:
    return {(True, True): "both", (False, True): "upper", (True, False): "lower", (False, False): "none"}[
        (bool(low_ok), bool(high_ok))]
