"""Per-emotion signal detection: sensitivity d' and criterion c, with the log-linear correction.

For emotion i, the signal trials are the faces of i and the noise trials every other answered face; a hit is
label i on a face of i, a false alarm label i on any other face (Macmillan & Creelman 2005, ch. 2)::

    H = (hits + 0.5) / (n_signal + 1)        F = (false alarms + 0.5) / (n_noise + 1)
    d' = z(H) - z(F)                         c = -(z(H) + z(F)) / 2          (z = the standard normal quantile)

The 0.5 / 1 terms are the log-linear correction (Hautus 1995), which keeps z finite at rates of 0 and 1.
Like Hu (:mod:`analysis.scores.unbiased`), both are given per participant and averaged (``level`` =
``"participant mean"``) and from the pooled counts (``"pooled"``), with percentile-bootstrap intervals over
participants.

Hautus, M. J. (1995). Corrections for extreme proportions and their biasing effects on estimated values of
d'. *Behavior Research Methods, Instruments, & Computers*, 27(1), 46-51.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy.special import ndtri

from .._stats import divide, percentile_interval, resample_sums, rng_for
from ..results import cell_not_estimable, join_notes, not_estimable
from ..trials import Trials, prepare_trials

__all__ = ["signal_detection", "dprime_criterion"]


def dprime_criterion(confusion: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """d', c, corrected hit rate H and false-alarm rate F of every emotion of confusion matrices
    ``(..., k, k)``; each ``(..., k)``. NaN where the emotion has no signal or no noise trials."""
    a = np.asarray(confusion, dtype=float)
    hits = np.diagonal(a, axis1=-2, axis2=-1)
    n_signal = a.sum(-1)
    n_noise = a.sum((-2, -1))[..., None] - n_signal
    fa = a.sum(-2) - hits
    ok = (n_signal > 0) & (n_noise > 0)
    h = np.where(ok, (hits + 0.5) / (n_signal + 1.0), np.nan)
    f = np.where(ok, (fa + 0.5) / (n_noise + 1.0), np.nan)
    zh, zf = ndtri(h), ndtri(f)
    return zh - zf, -(zh + zf) / 2.0, h, f


def _correction_note(e: str, hits: int, n_signal: int, fa: int, n_noise: int) -> str:
    """What a pooled d' or c rests on when a rate is 0 or 1 (z would be infinite): the correction alone."""
    extremes = []
    if hits in (0, n_signal):
        extremes.append(f"{hits} hit(s) of {n_signal}")
    if fa in (0, n_noise):
        extremes.append(f"{fa} false alarm(s) of {n_noise}")
    if not extremes:
        return ""
    never = f" (label {e} was never chosen)" if hits == 0 and fa == 0 else ""
    h, f = (hits + 0.5) / (n_signal + 1), (fa + 0.5) / (n_noise + 1)
    return (f"{' and '.join(extremes)}{never}: a rate of 0 or 1 has no finite z, so the value rests on the "
            f"log-linear correction (Hautus 1995): H = (hits + 0.5) / (n_signal + 1) = {h:.4g}, "
            f"F = (false alarms + 0.5) / (n_noise + 1) = {f:.4g}")


def signal_detection(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None,
                     alpha: float = 0.05, n_boot: int = 2000, seed: "int | None" = 0) -> pd.DataFrame:
    """d' and c per emotion, participant mean and pooled, with participant-bootstrap intervals.

    Input: the trial table's scoring columns (:mod:`analysis.trials`). Output, per emotion shown, four rows
    (``measure`` ``"d_prime"`` / ``"c"`` x ``level`` ``"participant mean"`` / ``"pooled"``): ``emotion,
    measure, level, n_signal, n_noise, hits, false_alarms, hit_rate, false_alarm_rate, n_participants,
    estimate, ci_low, ci_high, ci_method, method, n_boot, estimable, note``. The counts and the (corrected)
    rates are the pooled ones. Every label offered has rows, one never shown not estimable ("never shown").
    Not estimable: an emotion without noise trials (only one emotion shown). A rate of 0 or 1 (a label never
    chosen: 0 hits and 0 false alarms) has no finite z: the note says the value rests on the correction.
    """
    t = prepare_trials(trials, labels=labels)
    conf = t.confusion()
    pooled = conf.sum(0)
    d_p, c_p, _, _ = dprime_criterion(conf)
    d_pool, c_pool, h_pool, f_pool = dprime_criterion(pooled)
    ok = np.isfinite(d_p)
    n_ok = ok.sum(0)
    mean_d = divide(np.where(ok, d_p, 0).sum(0), n_ok)
    mean_c = divide(np.where(ok, c_p, 0).sum(0), n_ok)
    nan = np.full(t.k, np.nan)
    lo = {key: nan for key in ("dm", "cm", "dp", "cp")}
    hi = dict(lo)
    n_p = t.n_participants
    if n_p >= 2 and n_boot > 0:
        rng = rng_for(seed, "signal_detection")
        s_d, s_c, s_ok, s_conf = resample_sums([np.where(ok, d_p, 0), np.where(ok, c_p, 0), ok, conf], n_boot, rng)
        bd, bc, _, _ = dprime_criterion(s_conf)
        for key, boot in (("dm", divide(s_d, s_ok)), ("cm", divide(s_c, s_ok)), ("dp", bd), ("cp", bc)):
            lo[key], hi[key], _ = percentile_interval(boot, alpha)
    hits = np.diagonal(pooled)
    n_signal = pooled.sum(1)
    n_noise = pooled.sum() - n_signal
    fa = pooled.sum(0) - hits
    rows = []
    base = t.no_response_note()
    if n_p < 2:
        ci_note = cell_not_estimable("interval", f"the participant bootstrap needs at least 2 participants, the "
                                                 f"table has {n_p}")
    elif n_boot <= 0:
        ci_note = cell_not_estimable("interval", "n_boot = 0")
    else:
        ci_note = ""
    p_hits = np.diagonal(conf, axis1=1, axis2=2)
    p_signal = conf.sum(2)
    p_fa = conf.sum(1) - p_hits
    p_noise = conf.sum((1, 2))[:, None] - p_signal
    p_extreme = ok & ((p_hits == 0) | (p_hits == p_signal) | (p_fa == 0) | (p_fa == p_noise))
    for e in t.labels:
        i = t.labels.index(e)
        if e not in t.emotions:
            for measure in ("d_prime", "c"):
                for level in ("participant mean", "pooled"):
                    rows.append({"emotion": e, "measure": measure, "level": level, "n_signal": 0,
                                 "n_noise": int(n_noise[i]), "hits": 0, "false_alarms": int(fa[i]),
                                 "hit_rate": np.nan, "false_alarm_rate": np.nan, "n_participants": 0,
                                 "estimate": np.nan, "ci_low": np.nan, "ci_high": np.nan, "ci_method": "",
                                 "method": "d' and c (no signal trials)", "n_boot": int(n_boot), "estimable": False,
                                 "note": t.never_shown_note(e)})
            continue
        pooled_note = _correction_note(e, int(hits[i]), int(n_signal[i]), int(fa[i]), int(n_noise[i]))
        mean_note = (f"{int(p_extreme[:, i].sum())} of {int(n_ok[i])} participant(s) had a hit or false-alarm "
                     "rate of 0 or 1: their values rest on the log-linear correction (Hautus 1995)"
                     if p_extreme[:, i].any() else "")
        for measure, level, est, key in (("d_prime", "participant mean", mean_d, "dm"),
                                         ("d_prime", "pooled", d_pool, "dp"),
                                         ("c", "participant mean", mean_c, "cm"), ("c", "pooled", c_pool, "cp")):
            finite = bool(np.isfinite(est[i]))
            note = "" if finite else not_estimable(f"no noise trials for {e} (only one emotion was shown)")
            rows.append({"emotion": e, "measure": measure, "level": level, "n_signal": int(n_signal[i]),
                         "n_noise": int(n_noise[i]), "hits": int(hits[i]), "false_alarms": int(fa[i]),
                         "hit_rate": float(h_pool[i]), "false_alarm_rate": float(f_pool[i]),
                         "n_participants": int(n_ok[i]), "estimate": float(est[i]), "ci_low": float(lo[key][i]),
                         "ci_high": float(hi[key][i]),
                         "ci_method": f"percentile bootstrap over participants, {100 * (1 - alpha):g}%",
                         "method": "z(H) - z(F), log-linear correction (Hautus 1995)" if measure == "d_prime"
                         else "-(z(H) + z(F)) / 2, log-linear correction (Hautus 1995)",
                         "n_boot": int(n_boot), "estimable": finite,
                         "note": join_notes(note, ci_note if finite else "",
                                            (pooled_note if level == "pooled" else mean_note) if finite else "",
                                            base)})
    if not rows:
        return pd.DataFrame([{"emotion": None, "measure": None, "level": None, "n_signal": 0, "n_noise": 0,
                              "hits": 0, "false_alarms": 0, "hit_rate": np.nan, "false_alarm_rate": np.nan,
                              "n_participants": 0, "estimate": np.nan, "ci_low": np.nan, "ci_high": np.nan,
                              "ci_method": "", "method": "d' and c", "n_boot": 0, "estimable": False,
                              "note": not_estimable("no scored trials (no face with a correct label was "
                                                    "answered)")}])
    return pd.DataFrame(rows)
