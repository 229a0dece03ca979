"""Maximum-likelihood psychometric fits (Wichmann & Hill 2001a) with participant-bootstrap refits: the
``ml-bootstrap`` method of :func:`analysis.models.psychometric_fits`.

The answers at each intensity are binomial; the parameters (threshold, log slope, lapse) maximise the
likelihood (``scipy.optimize.minimize``, L-BFGS-B within bounds, from a grid of starting points). Intervals:
percentile bootstrap over participants (Wichmann & Hill 2001b use a parametric bootstrap; we resample
participants, which also carries their differences). The resampled counts are sums of per-participant counts,
and all resamples are refitted at once by a batched Fisher-scoring (Levenberg-Marquardt) iteration within the
same bounds, started from the estimate (:func:`fit_batch`): no Python loop over resamples.

Bounds (so that every resample has a maximum): threshold within the tested intensities widened by their span
on each side (Weibull: above 0), slope within 0.05/span .. 50/span, lapse within 0..``max_lapse``.

Wichmann, F. A., & Hill, N. J. (2001a). The psychometric function: I. Fitting, sampling, and goodness of fit.
*Perception & Psychophysics*, 63(8), 1293-1313. (2001b) II. Bootstrap-based confidence intervals and sampling,
1314-1329.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from .functions import core_gradient, psi, validate_function

__all__ = ["fit_psychometric", "fit_batch"]

_EPS = 1e-12


def _bounds(x: np.ndarray, function: str, max_lapse: float):
    lo_x, hi_x = float(x.min()), float(x.max())
    span = max(hi_x - lo_x, 1e-6)
    t_lo = lo_x - span if function == "logistic" else max(lo_x - span, 0.02 * max(hi_x, 1e-6))
    lower = np.array([t_lo, np.log(0.05 / span), 0.0])
    upper = np.array([hi_x + span, np.log(50.0 / span), max_lapse])
    return lower, upper


def _psi_jac(theta: np.ndarray, x: np.ndarray, guess: float, function: str):
    """psi (B, L) and d psi / d(threshold, log slope, lapse) (B, L, 3) for parameters (B, 3)."""
    t, u, lam = theta[:, 0:1], theta[:, 1:2], theta[:, 2:3]
    f, dt, du = core_gradient(x[None, :], t, u, function)
    scale = 1.0 - guess - lam
    p = guess + scale * f
    jac = np.stack([scale * dt, scale * du, -f * np.ones_like(scale)], axis=-1)
    return p, jac


def _nll(theta: np.ndarray, k: np.ndarray, n: np.ndarray, x: np.ndarray, guess: float, function: str):
    t, u, lam = theta[:, 0:1], theta[:, 1:2], theta[:, 2:3]
    p = np.clip(psi(x[None, :], t, np.exp(u), lam, guess, function), _EPS, 1 - _EPS)
    return -(k * np.log(p) + (n - k) * np.log1p(-p)).sum(1)


def fit_batch(k, n, x, theta0, lower, upper, free, guess, function, max_iter: int = 200):
    """Maximum-likelihood fits of many count sets at once: k, n (B, L), started from ``theta0`` (3,) or
    (B, 3); returns (theta (B, 3), nll (B,))."""
    B = k.shape[0]
    theta0 = np.asarray(theta0, float)
    th = np.tile(theta0, (B, 1)) if theta0.ndim == 1 else theta0.copy()
    nll = _nll(th, k, n, x, guess, function)
    mu = np.full(B, 1e-3)
    live = np.ones(B, dtype=bool)
    eye = np.eye(3)
    for _ in range(max_iter):
        idx = np.flatnonzero(live)
        if not len(idx):
            break
        th_l, k_l, n_l = th[idx], k[idx], n[idx]
        p, jac = _psi_jac(th_l, x, guess, function)
        p = np.clip(p, _EPS, 1 - _EPS)
        v = p * (1 - p)
        score = (((k_l - n_l * p) / v)[..., None] * jac).sum(1)
        info = np.einsum("bl,bli,blj->bij", n_l / v, jac, jac)
        # active set: a parameter on a bound whose score points outward, and fixed parameters, do not move
        at_lo = (th_l <= lower + 1e-12) & (score < 0)
        at_hi = (th_l >= upper - 1e-12) & (score > 0)
        hold = at_lo | at_hi | ~free[None, :]
        score = np.where(hold, 0.0, score)
        info = np.where(hold[:, :, None] | hold[:, None, :], 0.0, info) + hold[:, :, None] * eye
        diag = np.einsum("bii->bi", info)
        a = info + (mu[idx, None] * np.maximum(diag, 1e-9))[:, :, None] * eye
        step = np.linalg.solve(a, score[..., None])[..., 0]
        cand = np.clip(th_l + step, lower, upper)
        nll_c = _nll(cand, k_l, n_l, x, guess, function)
        better = nll_c <= nll[idx]
        gain = nll[idx] - nll_c
        th[idx[better]] = cand[better]
        nll[idx[better]] = nll_c[better]
        mu[idx] = np.where(better, np.maximum(mu[idx] / 10, 1e-10), mu[idx] * 10)
        done = (better & (gain < 1e-10 * (1 + np.abs(nll_c)))) | (mu[idx] > 1e10) | \
            (np.abs(step).max(1) < 1e-10)
        live[idx[done]] = False
    return th, nll


def fit_psychometric(k, n, x, *, guess: float, function: str = "logistic", lapse="free",
                     max_lapse: float = 0.1) -> dict:
    """Maximum-likelihood fit of one set of binomial counts: ``k`` correct of ``n`` at intensities ``x``.

    Returns ``{"threshold", "slope", "lapse", "nll", "deviance", "theta", "lower", "upper", "free"}``
    (``theta`` = threshold, log slope, lapse). ``lapse``: ``"free"`` (within 0..``max_lapse``) or a fixed
    value."""
    function = validate_function(function)
    k, n, x = (np.asarray(v, dtype=float) for v in (k, n, x))
    lower, upper = _bounds(x, function, max_lapse if lapse == "free" else 1.0)
    free = np.array([True, True, lapse == "free"])
    lam0 = min(0.02, max_lapse) if lapse == "free" else float(lapse)
    if lapse != "free":
        lower[2] = upper[2] = lam0

    def fun(th):
        th = th[None, :]
        val = _nll(th, k[None], n[None], x, guess, function)[0]
        p, jac = _psi_jac(th, x, guess, function)
        p = np.clip(p, _EPS, 1 - _EPS)
        grad = -(((k - n * p[0]) / (p[0] * (1 - p[0])))[:, None] * jac[0]).sum(0)
        return val, np.where(free, grad, 0.0)

    # a grid of starts, all refined at once; then scipy from the best of them (and the better of the two kept)
    span = max(float(x.max() - x.min()), 1e-6)
    starts = np.array([[t0, np.log(s0), lam0] for t0 in np.linspace(x.min(), x.max(), 5)
                       for s0 in (1.0 / span, 4.0 / span)])
    starts = np.clip(starts, lower, upper)
    many = len(starts)
    th, nll = fit_batch(np.repeat(k[None], many, 0), np.repeat(n[None], many, 0), x, starts, lower, upper, free,
                         guess, function)
    theta = th[int(np.argmin(nll))]
    res = minimize(fun, theta, jac=True, method="L-BFGS-B", bounds=list(zip(lower, upper)))
    if res.fun < nll.min():
        theta = np.clip(res.x, lower, upper)
    nll_v = float(_nll(theta[None], k[None], n[None], x, guess, function)[0])
    p = np.clip(psi(x, theta[0], np.exp(theta[1]), theta[2], guess, function), _EPS, 1 - _EPS)
    with np.errstate(divide="ignore", invalid="ignore"):
        dev = 2 * np.nansum(np.where(k > 0, k * np.log(k / (n * p)), 0.0)
                            + np.where(n - k > 0, (n - k) * np.log((n - k) / (n * (1 - p))), 0.0))
    return {"threshold": float(theta[0]), "slope": float(np.exp(theta[1])), "lapse": float(theta[2]),
            "nll": nll_v, "deviance": float(dev), "theta": theta, "lower": lower, "upper": upper, "free": free}
