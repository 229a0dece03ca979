"""Psychometric functions of recognition against expression intensity, per emotion: the fits' table, the
observed points and the fitted curves.

Model (Wichmann & Hill 2001): the probability that a face of emotion e at intensity x (``factor.intensity``,
the recipe's blend weight) gets the label e is ``psi(x) = guess + (1 - guess - lapse) F(x; threshold,
slope)`` (:mod:`analysis.models.functions`): ``guess`` = 1/k is fixed (k labels offered), ``lapse`` is
estimated in ``0..max_lapse`` (or fixed), ``threshold`` is the intensity where F = 0.5 and ``slope`` is dF/dx
there. Two methods (:data:`METHODS`):

``bayes`` (the default)
    The field's reference method, psignifit 4's: a posterior on a grid with priors set from the tested
    intensities, marginal medians and central credible intervals (:mod:`analysis.models.schutt2016`).
``ml-bootstrap``
    Maximum likelihood with percentile intervals from refits of participant resamples
    (:mod:`analysis.models.wichmann2001`); the interval then carries participants' differences.

Either way a threshold or slope that the data do not identify is not reported as a point estimate: the row is
not estimable, ``identified`` says ``upper bound``, ``lower bound`` or ``no``, ``bound`` holds a one-sided
bound where there is one (``"<= 0.2266"``), and the note says why (an interval that runs past the tested intensities, a rise
steeper than the levels' spacing resolves, an estimate outside its own interval...). The ``fitted`` column
holds the parameters of the curve drawn, which describe the data inside the tested range even then.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .._stats import choose, divide, participant_weights, percentile_interval, rng_for, wilson
from ..errors import AnalysisError
from ..results import join_notes, not_estimable
from ..trials import Trials, numeric_column, prepare_trials
from .functions import psi, validate_function
from .schutt2016 import identification, posterior_fit
from .wichmann2001 import fit_batch, fit_psychometric

__all__ = ["psychometric_fits", "psychometric_points", "psychometric_curve", "fit_psychometric", "PARAMETERS",
           "METHODS", "COLUMNS"]

#: The rows of each emotion in :func:`psychometric_fits`, in order.
PARAMETERS = ("threshold", "slope", "lapse", "guess")

#: The fitting methods, by name.
METHODS = {
    "bayes": "Bayesian posterior on a grid with psignifit 4's priors from the tested range (Schütt et al. 2016)",
    "ml-bootstrap": "maximum likelihood, percentile bootstrap over participants (Wichmann & Hill 2001)",
}

#: The columns of :func:`psychometric_fits`, in order.
COLUMNS = ("emotion", "parameter", "estimate", "ci_low", "ci_high", "identified", "bound", "fitted", "function",
           "n", "n_levels", "x_min", "x_max", "n_participants", "k", "deviance", "n_boot", "ci_method", "method",
           "estimable", "note")


def _emotion_counts(t: Trials, intensity: np.ndarray, e: int):
    sel = t.scored & (t.intended == e) & np.isfinite(intensity)
    levels, lvl = np.unique(intensity[sel], return_inverse=True)
    L, P = len(levels), t.n_participants
    key = t.participant[sel] * L + lvl
    hit = (t.response[sel] == e).astype(float)
    n = np.bincount(key, minlength=P * L).reshape(P, L).astype(float)
    k = np.bincount(key, weights=hit, minlength=P * L).reshape(P, L)
    return levels, k, n


def _g(v: float) -> str:
    return f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"


def _cell(par: str, est, lo, hi, fitted, side: str, why: Sequence[str], what: str) -> dict:
    """One parameter's cells from its estimate, interval, and which of the interval's ends the data set
    (``side``: both, upper, lower, none)."""
    reason = "; ".join(why)
    if side == "both":
        return {"estimate": est, "ci_low": lo, "ci_high": hi, "identified": "yes", "bound": "",
                "fitted": fitted, "estimable": True, "note": ""}
    base = {"estimate": np.nan, "ci_low": np.nan, "ci_high": np.nan, "fitted": fitted, "estimable": False}
    if side == "upper":
        return {**base, "identified": "upper bound", "bound": f"<= {hi:.4g}",
                "note": not_estimable(f"only an upper bound: {par} <= {_g(hi)} (the {what} interval's upper end); "
                                      f"{reason}")}
    if side == "lower":
        return {**base, "identified": "lower bound", "bound": f">= {lo:.4g}",
                "note": not_estimable(f"only a lower bound: {par} >= {_g(lo)} (the {what} interval's lower end); "
                                      f"{reason}")}
    return {**base, "identified": "no", "bound": "",
            "note": not_estimable(f"the data do not identify the {par} ({what} interval "
                                  f"[{_g(lo)}, {_g(hi)}]): {reason}")}


def _lapse_cell(est, lo, hi, fitted, max_lapse: float, what: str) -> dict:
    if hi >= max_lapse * (1 - 1e-3):
        # a lower bound of 0 says nothing: the interval then spans the whole range the lapse rate may take
        return _cell("lapse", est, lo, hi, fitted, "lower" if lo > 1e-3 * max_lapse else "none",
                     [f"the interval reaches max_lapse ({max_lapse:g}), the end of the range the lapse rate is "
                      "fitted in: the data allow a higher lapse rate"], what)
    return _cell("lapse", est, lo, hi, fitted, "both", [], what)


def _bayes(kk, nn, levels, guess, function, lapse, max_lapse, alpha, level_text):
    fit = posterior_fit(kk, nn, levels, guess=guess, function=function, lapse=lapse, max_lapse=max_lapse,
                        alpha=alpha)
    ident = identification(fit)
    cells = {}
    for par in ("threshold", "slope"):
        f = fit[par]
        cells[par] = _cell(par, f["estimate"], f["ci_low"], f["ci_high"], f["estimate"], ident[par],
                           ident["why"][par], level_text)
    f = fit["lapse"]
    cells["lapse"] = (_lapse_cell(f["estimate"], f["ci_low"], f["ci_high"], f["estimate"], max_lapse, level_text)
                      if lapse == "free" else None)
    return cells, fit["deviance"]


def _ml(kk, nn, k_p, n_p, levels, guess, function, lapse, max_lapse, alpha, n_boot, rng, n_participants):
    fit = fit_psychometric(kk, nn, levels, guess=guess, function=function, lapse=lapse, max_lapse=max_lapse)
    lo = hi = np.full(3, np.nan)
    boot_note = ""
    P_e = int((n_p.sum(1) > 0).sum())
    if P_e >= 2 and n_boot > 0:
        boot = np.empty((n_boot, 3))
        row = 0
        kn = np.concatenate([k_p, n_p], axis=1)
        L = len(levels)
        for w in participant_weights(n_participants, n_boot, rng):
            sums = w @ kn
            th, _ = fit_batch(sums[:, :L], sums[:, L:], levels, fit["theta"], fit["lower"], fit["upper"],
                              fit["free"], guess, function)
            boot[row:row + len(th)] = th
            row += len(th)
        boot[:, 1] = np.exp(boot[:, 1])
        lo, hi, _ = percentile_interval(boot, alpha)
        lower, upper = fit["lower"], fit["upper"]
        at_bound = (np.isclose(boot[:, 0], lower[0]) | np.isclose(boot[:, 0], upper[0]) |
                    np.isclose(boot[:, 1], np.exp(lower[1])) | np.isclose(boot[:, 1], np.exp(upper[1])))
        if at_bound.any():
            boot_note = f"{int(at_bound.sum())} of {n_boot} bootstrap fits ended on a threshold or slope bound"
    elif P_e < 2:
        boot_note = f"interval not estimable: the participant bootstrap needs at least 2 participants, has {P_e}"
    else:
        boot_note = "interval not estimable: n_boot = 0"
    x_min, x_max = float(levels.min()), float(levels.max())
    values = {"threshold": fit["threshold"], "slope": fit["slope"], "lapse": fit["lapse"]}
    bounds = {"threshold": (fit["lower"][0], fit["upper"][0]),
              "slope": (np.exp(fit["lower"][1]), np.exp(fit["upper"][1])), "lapse": (0.0, max_lapse)}
    cells = {}
    for j, par in enumerate(("threshold", "slope", "lapse")):
        if par == "lapse" and lapse != "free":
            cells[par] = None
            continue
        est, l, h = values[par], float(lo[j]), float(hi[j])
        b_lo, b_hi = bounds[par]
        low_ok = not (np.isclose(est, b_lo) or (np.isfinite(l) and np.isclose(l, b_lo)))
        high_ok = not (np.isclose(est, b_hi) or (np.isfinite(h) and np.isclose(h, b_hi)))
        why = []
        if par == "lapse":
            low_ok = True
        if not low_ok:
            why.append("the fit or its interval reaches the lower bound of the search")
        if not high_ok:
            why.append("the fit or its interval reaches the upper bound of the search")
        if par == "threshold" and np.isfinite(l) and l < x_min:
            low_ok = False
            why.append(f"its interval runs below the lowest intensity tested ({x_min:g})")
        if par == "threshold" and np.isfinite(h) and h > x_max:
            high_ok = False
            why.append(f"its interval runs above the highest intensity tested ({x_max:g})")
        if np.isfinite(l) and np.isfinite(h) and not l <= est <= h:
            low_ok = high_ok = False
            why.append(f"the estimate {_g(est)} lies outside its own interval")
        side = {(True, True): "both", (False, True): "upper", (True, False): "lower", (False, False): "none"}[
            (low_ok, high_ok)]
        if not (np.isfinite(l) and np.isfinite(h)) and side == "both":
            cell = _cell(par, est, l, h, est, "both", [], "bootstrap")
        elif not (np.isfinite(l) and np.isfinite(h)):
            cell = _cell(par, est, est, est, est, "none", why, "bootstrap")
        else:
            cell = _cell(par, est, l, h, est, side, why, "bootstrap")
        if par == "lapse" and side == "lower":
            cell = _lapse_cell(est, l, h, est, max_lapse, "bootstrap")
        if cell["estimable"]:
            cell["note"] = join_notes(cell["note"], boot_note)
        cells[par] = cell
    return cells, fit["deviance"]


def psychometric_fits(trials: "pd.DataFrame | Trials", *, method: str = "bayes", function: str = "logistic",
                      lapse="free", max_lapse: float = 0.5, labels: "Sequence[str] | None" = None,
                      alpha: float = 0.05, n_boot: int = 2000, seed: "int | None" = 0,
                      over: str = "factor.intensity") -> pd.DataFrame:
    """Psychometric function of recognition against ``factor.intensity`` (or the numeric factor ``over``, e.g.
    ``factor.rise_ms``: rows where it is empty are left out) per emotion, with an interval for every free
    parameter.

    Input: the trial table's scoring columns and ``factor.intensity`` (numbers; neutral faces have 0).
    ``method``: one of :data:`METHODS`; ``function``: ``logistic`` or ``weibull``; ``lapse``: ``"free"``
    (estimated in 0..``max_lapse``; psignifit's range is 0..0.5) or a fixed rate. ``n_boot`` and ``seed``
    serve ``ml-bootstrap`` only.

    Output, per emotion shown, four rows (``parameter`` in :data:`PARAMETERS`), the columns :data:`COLUMNS`:
    ``estimate`` (posterior median or ML estimate) with ``ci_low``, ``ci_high`` where the data identify the
    parameter; ``identified`` (``yes``, ``upper bound``, ``lower bound``, ``no``, ``fixed``), ``bound`` (the
    one-sided bound as text, ``"<= 0.2266"`` or ``">= 0.5888"``; ``""`` otherwise), ``fitted`` (the curve's parameter), the tested range ``x_min``, ``x_max``. ``guess``
    (and a fixed ``lapse``) has no interval (the note says it is fixed). Not estimable: fewer intensity levels
    than free parameters (e.g. ``neutral``, shown at one level), or what the data do not identify.
    """
    method = choose("psychometric method", method, tuple(METHODS))
    function = validate_function(function)
    if lapse != "free":
        try:
            lapse = float(lapse)
        except (TypeError, ValueError) as exc:
            raise AnalysisError(f"lapse must be 'free' or a rate in 0..1, got {lapse!r}") from exc
        if not 0.0 <= lapse < 1.0:
            raise AnalysisError(f"a fixed lapse rate must lie in 0..1, got {lapse}")
    if not 0.0 < max_lapse < 1.0:
        raise AnalysisError(f"max_lapse must lie in (0, 1), got {max_lapse}")
    t = prepare_trials(trials, labels=labels)
    intensity = numeric_column(t.frame, over, "psychometric_fits")
    what = "intensity" if over == "factor.intensity" else over
    guess = 1.0 / t.k
    if guess + max_lapse >= 1.0:
        raise AnalysisError(f"max_lapse ({max_lapse:g}) plus the guess rate 1/k ({guess:g}) must stay below 1")
    n_free = 2 + (lapse == "free")
    rows = []
    rng = rng_for(seed, "psychometric_fits")
    level_text = f"{100 * (1 - alpha):g}%"
    if method == "bayes":
        ci_method = f"central {level_text} credible interval of the marginal posterior"
        desc = (f"Bayesian (psignifit 4 priors from the tested range; Schütt et al. 2016), estimate the "
                f"posterior median; psi = 1/k + (1 - 1/k - lapse) F, F {function}")
    else:
        ci_method = f"percentile bootstrap over participants, {level_text}"
        desc = f"maximum likelihood, psi = 1/k + (1 - 1/k - lapse) F, F {function} (Wichmann & Hill 2001)"
    for e_name in t.emotions:
        e = t.labels.index(e_name)
        levels, k_p, n_p = _emotion_counts(t, intensity, e)
        kk, nn = k_p.sum(0), n_p.sum(0)
        P_e = int((n_p.sum(1) > 0).sum())
        common = {"emotion": e_name, "function": function, "n": int(nn.sum()), "n_levels": len(levels),
                  "x_min": float(levels.min()) if len(levels) else np.nan,
                  "x_max": float(levels.max()) if len(levels) else np.nan, "n_participants": P_e, "k": t.k,
                  "n_boot": int(n_boot) if method == "ml-bootstrap" else 0, "ci_method": ci_method,
                  "method": desc}
        guess_row = {"parameter": "guess", "estimate": guess, "ci_low": np.nan, "ci_high": np.nan,
                     "identified": "fixed", "bound": "", "fitted": guess, "estimable": True,
                     "note": "fixed at 1/k: no interval"}
        if len(levels) < n_free or (function == "weibull" and levels.max() <= 0):
            reason = not_estimable(f"{len(levels)} {what} level(s) ({', '.join(f'{v:g}' for v in levels)}); "
                                   f"the fit needs at least {n_free}" if len(levels) < n_free
                                   else "every intensity is 0 (a Weibull function needs x > 0)")
            for par in PARAMETERS[:3]:
                rows.append({**common, "parameter": par, "estimate": np.nan, "ci_low": np.nan, "ci_high": np.nan,
                             "identified": "no", "bound": "", "fitted": np.nan, "deviance": np.nan,
                             "estimable": False, "note": reason})
            rows.append({**common, **guess_row, "deviance": np.nan})
            continue
        if method == "bayes":
            cells, deviance = _bayes(kk, nn, levels, guess, function, lapse, max_lapse, alpha, level_text)
        else:
            cells, deviance = _ml(kk, nn, k_p, n_p, levels, guess, function, lapse, max_lapse, alpha, n_boot, rng,
                                  t.n_participants)
        if cells["lapse"] is None:
            cells["lapse"] = {"estimate": float(lapse), "ci_low": np.nan, "ci_high": np.nan, "identified": "fixed",
                              "bound": "", "fitted": float(lapse), "estimable": True,
                              "note": f"fixed at {lapse:g}: no interval"}
        for par in PARAMETERS[:3]:
            rows.append({**common, "parameter": par, **cells[par], "deviance": deviance})
        rows.append({**common, **guess_row, "deviance": deviance})
    if not rows:
        return pd.DataFrame([{"emotion": None, "parameter": None, "estimate": np.nan, "ci_low": np.nan,
                              "ci_high": np.nan, "identified": "no", "bound": "", "fitted": np.nan,
                              "function": function, "n": 0, "n_levels": 0, "x_min": np.nan, "x_max": np.nan,
                              "n_participants": 0, "k": t.k, "deviance": np.nan, "n_boot": 0,
                              "ci_method": ci_method, "method": desc, "estimable": False,
                              "note": not_estimable("no scored trials (no face with a correct label was "
                                                    "answered)")}])[list(COLUMNS)]
    return pd.DataFrame(rows)[list(COLUMNS)]


def psychometric_points(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None,
                        alpha: float = 0.05, over: str = "factor.intensity") -> pd.DataFrame:
    """The observed proportions a psychometric plot shows as points: per emotion and intensity, ``emotion,
    intensity, n, hits, proportion, ci_low, ci_high (Wilson), n_participants, estimable, note``. With ``over``
    (a numeric factor column such as ``factor.rise_ms``) the points are at its levels, still in the column
    ``intensity`` (the plot's x), and rows where it is empty are left out."""
    t = prepare_trials(trials, labels=labels)
    intensity = numeric_column(t.frame, over, "psychometric_points")
    parts = []
    for e_name in t.emotions:
        e = t.labels.index(e_name)
        levels, k_p, n_p = _emotion_counts(t, intensity, e)
        kk, nn = k_p.sum(0), n_p.sum(0)
        lo, hi = wilson(kk, nn, alpha)
        parts.append(pd.DataFrame({"emotion": e_name, "intensity": levels, "n": nn.astype(np.int64),
                                   "hits": kk.astype(np.int64), "proportion": divide(kk, nn), "ci_low": lo,
                                   "ci_high": hi, "n_participants": (n_p > 0).sum(0).astype(np.int64)}))
    if not parts:
        return pd.DataFrame([{"emotion": None, "intensity": np.nan, "n": 0, "hits": 0, "proportion": np.nan,
                              "ci_low": np.nan, "ci_high": np.nan, "n_participants": 0, "estimable": False,
                              "note": not_estimable("no scored trials with an intensity")}])
    out = pd.concat(parts, ignore_index=True)
    out["estimable"] = True
    out["note"] = ""
    return out


def psychometric_curve(fits: pd.DataFrame, x: "Sequence[float] | None" = None) -> pd.DataFrame:
    """The fitted curves of a :func:`psychometric_fits` table at intensities ``x`` (default: each emotion's
    tested range ``x_min..x_max`` in 101 steps; no curve is drawn where no face was tested): ``emotion,
    intensity, p, identified`` (the threshold's) for each emotion with a fit. The curve's parameters are the
    ``fitted`` column (the ``estimate`` in tables without it)."""
    parts = []
    for emotion, rows in fits.groupby("emotion", sort=False):
        col = "fitted" if "fitted" in rows.columns else "estimate"
        par = dict(zip(rows["parameter"], rows[col]))
        if not np.isfinite([par.get(p, np.nan) for p in PARAMETERS]).all():
            continue
        if x is not None:
            xs = np.asarray(x, dtype=float)
        elif "x_min" in rows.columns:
            xs = np.linspace(float(rows["x_min"].iloc[0]), float(rows["x_max"].iloc[0]), 101)
        else:
            xs = np.linspace(0.0, 1.0, 101)
        function = validate_function(rows["function"].iloc[0])
        p = psi(xs, par["threshold"], par["slope"], par["lapse"], par["guess"], function)
        ident = rows.loc[rows["parameter"] == "threshold", "identified"].iloc[0] if "identified" in rows else "yes"
        parts.append(pd.DataFrame({"emotion": emotion, "intensity": xs, "p": p, "identified": ident}))
    if not parts:
        return pd.DataFrame({"emotion": pd.Series([], dtype=object), "intensity": pd.Series([], dtype=float),
                             "p": pd.Series([], dtype=float), "identified": pd.Series([], dtype=object)})
    return pd.concat(parts, ignore_index=True)
