"""Agreement: Cohen's kappa of each participant with the intended labels, and Fleiss' kappa across participants.

Cohen's kappa (Cohen 1960) is computed **between each participant's labels and the intended labels**
(``response_label`` vs ``correct_label``, over the participant's faces that have an intended label)::

    kappa = (p_o - p_e) / (1 - p_e),  p_o = sum_i a_ii / N,  p_e = sum_i n_i. n_.i / N^2

and summarised as the mean over participants; the kappa of the pooled matrix (every participant's answers
against the intended labels, as one rater) is given beside it, from statsmodels
(``statsmodels.stats.inter_rater.cohens_kappa``, with its asymptotic standard error). Intervals: percentile
bootstrap over participants.

Fleiss' kappa (Fleiss 1971) measures how much the **participants agree with each other** about each
stimulus, whatever its intended label (faces without one, such as morphs, count too): the subjects are the
stimuli, the ratings the answered presentations of each::

    P_s = (sum_j n_sj^2 - n_s) / (n_s (n_s - 1)),  P = mean_s P_s,  p_j = sum_s n_sj / sum_s n_s,
    P_e = sum_j p_j^2,  kappa = (P - P_e) / (1 - P_e)

With the same number of ratings per stimulus this is ``statsmodels.stats.inter_rater.fleiss_kappa(table,
method="fleiss")``, which computes the point estimate then; with unequal numbers, each stimulus's P_s uses its
own n_s (the formula above). Stimuli with fewer than 2 ratings are left out. Repeated presentations of a
stimulus to one participant count as separate ratings in the first row of the table, and only the first
showing in the second (each participant then one rater per stimulus, as the formula assumes). Interval:
percentile bootstrap over participants.

Cohen, J. (1960). A coefficient of agreement for nominal scales. *Educational and Psychological Measurement*,
20, 37-46. Fleiss, J. L. (1971). Measuring nominal scale agreement among many raters. *Psychological Bulletin*,
76(5), 378-382.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import sparse

from .._stats import divide, participant_weights, percentile_interval, resample_sums, rng_for
from ..results import cell_not_estimable, join_notes, not_estimable
from ..trials import Trials, prepare_trials

__all__ = ["cohen_kappa", "cohen_kappa_participants", "fleiss_kappa", "SHOWINGS", "kappa_from_confusion",
           "fleiss_from_table"]

_COHEN_BETWEEN = "each participant's labels vs the intended labels (response_label vs correct_label)"


def kappa_from_confusion(confusion: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cohen's kappa, p_o and p_e of confusion matrices ``(..., k, k)`` (rows: one rater, columns: the
    other); each ``(...)``. NaN kappa where p_e = 1 (both raters used one and the same label only) or the
    matrix is empty."""
    a = np.asarray(confusion, dtype=float)
    n = a.sum((-2, -1))
    po = divide(np.trace(a, axis1=-2, axis2=-1), n)
    pe = divide((a.sum(-1) * a.sum(-2)).sum(-1), n * n)
    kappa = divide(po - pe, 1.0 - pe)
    return kappa, po, pe


def _interval_note(n_p: int, n_boot: int) -> str:
    if n_p < 2:
        return cell_not_estimable("interval", f"the participant bootstrap needs at least 2 participants, the table "
                                              f"has {n_p}")
    if n_boot <= 0:
        return cell_not_estimable("interval", "n_boot = 0")
    return ""


def cohen_kappa_participants(trials: "pd.DataFrame | Trials", *,
                             labels: "Sequence[str] | None" = None) -> pd.DataFrame:
    """Cohen's kappa of each participant with the intended labels.

    Output, one row per participant (sorted): ``participant, n, observed_agreement, chance_agreement, kappa,
    between, estimable, note``. Not estimable: a participant without scored trials, or whose answers and
    intended labels were all one and the same label (p_e = 1).
    """
    t = prepare_trials(trials, labels=labels)
    conf = t.confusion()
    kappa, po, pe = kappa_from_confusion(conf)
    n = conf.sum((1, 2))
    notes = np.where(n == 0, not_estimable("no scored trials"),
                     np.where(np.isfinite(kappa), "",
                              not_estimable("chance agreement is 1 (one label only, on both sides)")))
    return pd.DataFrame({"participant": list(t.participants), "n": n.astype(np.int64), "observed_agreement": po,
                         "chance_agreement": pe, "kappa": kappa, "between": _COHEN_BETWEEN,
                         "estimable": np.isfinite(kappa), "note": notes.astype(object)})


def cohen_kappa(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None, alpha: float = 0.05,
                n_boot: int = 2000, seed: "int | None" = 0) -> pd.DataFrame:
    """Cohen's kappa between each participant's labels and the intended labels: the mean over participants
    and the kappa of the pooled matrix, with participant-bootstrap intervals.

    Output, two rows (``level`` ``"participant mean"``, ``"pooled"``): ``between, level, n, n_participants,
    estimate, ci_low, ci_high, sd, se_asymptotic, ci_method, method, n_boot, estimable, note``. ``sd``: the
    SD of the participants' kappas (participant mean); ``se_asymptotic``: statsmodels' asymptotic standard
    error of the pooled kappa (trials as independent). Each is NaN in the other row ("not applicable" in the
    note).
    """
    from statsmodels.stats.inter_rater import cohens_kappa as sm_cohens_kappa  # statsmodels is heavy to import: loaded on first use

    t = prepare_trials(trials, labels=labels)
    conf = t.confusion()
    kappa, _, _ = kappa_from_confusion(conf)
    ok = np.isfinite(kappa)
    n_ok = int(ok.sum())
    pooled = conf.sum(0)
    n_total = int(pooled.sum())
    mean_k = float(kappa[ok].mean()) if n_ok else np.nan
    sd_k = float(kappa[ok].std(ddof=1)) if n_ok >= 2 else np.nan
    pool_k = pool_se = np.nan
    if n_total:
        k_pool, _, pe = kappa_from_confusion(pooled)
        if np.isfinite(k_pool):
            res = sm_cohens_kappa(pooled)
            pool_k, pool_se = float(res.kappa), float(res.std_kappa)
    lo = hi = np.full(2, np.nan)
    n_p = t.n_participants
    if n_p >= 2 and n_boot > 0 and n_total:
        rng = rng_for(seed, "cohen_kappa")
        s_k, s_ok, s_conf = resample_sums([np.where(ok, kappa, 0.0), ok, conf], n_boot, rng)
        boot = np.column_stack([divide(s_k, s_ok), kappa_from_confusion(s_conf)[0]])
        lo, hi, _ = percentile_interval(boot, alpha)
    ci_note = _interval_note(n_p, n_boot)
    base = t.no_response_note()
    rows = []
    for j, (level, est) in enumerate((("participant mean", mean_k), ("pooled", pool_k))):
        finite = bool(np.isfinite(est))
        if not n_total:
            reason = not_estimable("no scored trials (no face with a correct label was answered)")
        elif not finite:
            reason = not_estimable("chance agreement is 1 for every participant" if j == 0
                                   else "chance agreement of the pooled matrix is 1 (one label only)")
        else:
            reason = ""
        other = "se_asymptotic: not applicable (see the pooled row)" if j == 0 else \
            "sd: not applicable (see the participant-mean row)"
        if j == 0 and finite and n_ok < 2:
            other = join_notes(other, cell_not_estimable("sd", f"needs at least 2 participants, has {n_ok}"))
        rows.append({"between": _COHEN_BETWEEN, "level": level, "n": n_total,
                     "n_participants": n_ok if j == 0 else n_p, "estimate": est, "ci_low": float(lo[j]),
                     "ci_high": float(hi[j]), "sd": sd_k if j == 0 else np.nan,
                     "se_asymptotic": pool_se if j == 1 else np.nan,
                     "ci_method": f"percentile bootstrap over participants, {100 * (1 - alpha):g}%",
                     "method": ("Cohen (1960) kappa per participant, mean" if j == 0 else
                                "Cohen (1960) kappa of the pooled matrix (statsmodels cohens_kappa)"),
                     "n_boot": int(n_boot), "estimable": finite,
                     "note": join_notes(reason, ci_note if finite else "", other if finite else "", base)})
    return pd.DataFrame(rows)


def fleiss_from_table(table: np.ndarray) -> np.ndarray:
    """Fleiss' kappa of count tables ``(..., S, k)`` (stimuli x labels; each row's own number of ratings);
    stimuli with fewer than 2 ratings are left out. NaN where fewer than one such stimulus remains or P_e =
    1."""
    a = np.asarray(table, dtype=float)
    n_s = a.sum(-1)
    use = n_s >= 2
    p_s = np.where(use, divide((a * a).sum(-1) - n_s, n_s * (n_s - 1.0)), 0.0)
    p_bar = divide(p_s.sum(-1), use.sum(-1))
    counts = np.where(use[..., None], a, 0.0).sum(-2)
    p_j = divide(counts, counts.sum(-1, keepdims=True))
    p_e = (p_j * p_j).sum(-1)
    return divide(p_bar - p_e, 1.0 - p_e)


def _first_showings(t: Trials, answered: np.ndarray) -> np.ndarray:
    """Rows that are a participant's first answered showing of a stimulus (the lowest ``trial`` number where
    the table has one for every row, else the first in row order)."""
    trial = np.arange(len(t.frame), dtype=float)
    if "trial" in t.frame.columns:
        numbers = pd.to_numeric(t.frame["trial"], errors="coerce").to_numpy(float)
        if np.isfinite(numbers).all():
            trial = numbers
    idx = np.flatnonzero(answered)
    order = idx[np.lexsort((trial[idx], t.stimulus[idx], t.participant[idx]))]
    pair = t.participant[order].astype(np.int64) * max(len(t.stimuli), 1) + t.stimulus[order]
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = pair[1:] != pair[:-1]
    out = np.zeros(len(t.frame), dtype=bool)
    out[order[keep]] = True
    return out


def _fleiss_row(t: Trials, sel: np.ndarray, alpha: float, n_boot: int, rng) -> dict:
    from statsmodels.stats.inter_rater import fleiss_kappa as sm_fleiss_kappa  # statsmodels is heavy to import: loaded on first use

    S, k, P = len(t.stimuli), t.k, t.n_participants
    table = np.bincount(t.stimulus[sel] * k + t.response[sel], minlength=S * k).reshape(S, k).astype(float)
    n_s = table.sum(1)
    use = n_s >= 2
    est = float(fleiss_from_table(table))
    balanced = use.any() and n_s[use].min() == n_s[use].max()
    if balanced and np.isfinite(est):
        est = float(sm_fleiss_kappa(table[use], method="fleiss"))
    lo = hi = np.nan
    if P >= 2 and n_boot > 0 and use.any():
        key = (t.participant[sel] * S + t.stimulus[sel]) * k + t.response[sel]
        uniq, counts = np.unique(key, return_counts=True)
        per = sparse.csr_matrix((counts.astype(float), (uniq // (S * k), uniq % (S * k))), shape=(P, S * k))
        boot = np.empty(n_boot)
        row = 0
        for w in participant_weights(P, n_boot, rng, max_cells=2_000_000):
            tab = np.asarray(per.T @ w.T).T.reshape(w.shape[0], S, k)
            boot[row:row + w.shape[0]] = fleiss_from_table(tab)
            row += w.shape[0]
        lo, hi, _ = (float(v[0]) for v in percentile_interval(boot[:, None], alpha))
    dropped = int((~use & (n_s > 0)).sum())
    notes = []
    if not use.any():
        notes.append(not_estimable("no stimulus has 2 or more ratings"))
    elif not np.isfinite(est):
        notes.append(not_estimable("every rating is the same label (chance agreement 1)"))
    else:
        notes.append(_interval_note(P, n_boot))
    if dropped:
        notes.append(f"{dropped} stimulus(es) with a single rating left out")
    if int((t.response < 0).sum()):
        notes.append(f"{int((t.response < 0).sum())} trial(s) without a response left out")
    return {
        "n_stimuli": int(use.sum()), "n_ratings": int(n_s[use].sum()),
        "ratings_min": int(n_s[use].min()) if use.any() else 0, "ratings_max": int(n_s[use].max()) if use.any() else 0,
        "n_participants": P, "estimate": est, "ci_low": lo, "ci_high": hi,
        "ci_method": f"percentile bootstrap over participants, {100 * (1 - alpha):g}%",
        "method": ("Fleiss (1971) kappa over stimuli (statsmodels fleiss_kappa)" if balanced else
                   "Fleiss (1971) kappa over stimuli, each stimulus with its own number of ratings"),
        "n_boot": int(n_boot), "estimable": bool(np.isfinite(est)), "notes": notes}


#: The ``showings`` of the two rows of :func:`fleiss_kappa`.
SHOWINGS = ("every showing", "first showing")


def fleiss_kappa(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None, alpha: float = 0.05,
                 n_boot: int = 2000, seed: "int | None" = 0) -> pd.DataFrame:
    """Fleiss' kappa across participants over stimuli, with a participant-bootstrap interval, twice: every
    answered showing a rating, and each participant's first answered showing of each stimulus only.

    Input: the trial table's scoring columns (and ``trial``, the presentation number, to find first showings;
    without it the table's row order); every answered test row counts (with or without an intended label).
    Output, two rows (``showings`` in :data:`SHOWINGS`): ``showings, n_stimuli, n_ratings, ratings_min,
    ratings_max, n_participants, estimate, ci_low, ci_high, ci_method, method, n_boot, estimable, note``.
    Where a participant saw a stimulus more than once, the first row counts each showing as a rater of its
    own (a participant's agreement with themself then raises kappa; the note says how many repeats), the second
    counts each participant once per stimulus. Not estimable: no stimulus with 2 ratings, or every rating the
    same label (P_e = 1).
    """
    t = prepare_trials(trials, labels=labels)
    answered = t.response >= 0
    first = _first_showings(t, answered)
    repeats = int(answered.sum() - first.sum())
    rng = rng_for(seed, "fleiss_kappa")
    rows = []
    for showings, sel in zip(SHOWINGS, (answered, first)):
        row = _fleiss_row(t, sel, alpha, n_boot, rng)
        notes = row.pop("notes")
        if showings == SHOWINGS[0] and repeats:
            notes.append(f"{repeats} answered showing(s) repeat a stimulus a participant had already answered: "
                         "each counts as a rater of its own, so a participant agreeing with themself raises kappa "
                         "(the first-showing row counts each participant once per stimulus)")
        elif showings == SHOWINGS[1]:
            notes.append(f"each participant's first answered showing of each stimulus only ({repeats} repeat(s) "
                         "left out)" if repeats else "no stimulus was shown twice to a participant: the same as "
                         "every showing")
        rows.append({"showings": showings, **row, "note": join_notes(*notes)})
    return pd.DataFrame(rows)
