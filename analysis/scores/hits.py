"""Raw hit rates per emotion, with Wilson intervals.

The raw hit rate of emotion i is H_i = a_ii / n_i. (Wagner 1993): the share of the faces intended as
i that were labelled i. Its interval is Wilson's (1927) score interval (statsmodels ``proportion_confint``),
which treats the trials as independent (they are not quite: a participant answers many; the participant
bootstrap of :mod:`analysis.scores.unbiased` does not assume it). Chance is 1/k for k labels offered.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .._stats import divide, wilson
from ..results import join_notes, not_estimable
from ..trials import Trials, group_codes, prepare_trials

__all__ = ["hit_rates", "ALL_EMOTIONS"]

#: The ``emotion`` of the row that pools every emotion (overall accuracy).
ALL_EMOTIONS = "(all)"


def hit_rates(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None,
              by: "Sequence[str] | str | None" = None, alpha: float = 0.05) -> pd.DataFrame:
    """Raw hit rate per emotion (and per group of ``by``, e.g. ``"factor.intensity"``), with Wilson intervals.

    Input: the trial table (``participant, stimulus_id, phase, correct_label, response_label``, the
    ``button_order`` or ``labels``, and the ``by`` columns). Scored rows: test rows with a correct label and a
    response.

    Output, one row per emotion (label order) and group, then a row ``emotion == "(all)"`` per group
    (overall accuracy, all emotions pooled); without ``by`` every label offered has a row, one never shown
    not estimable ("never shown"): ``emotion, <by...>, n, hits, k, chance, estimate, ci_low,
    ci_high, method, ci_method, estimable, note``; ``estimate = hits / n``, ``chance = 1 / k``.
    """
    t = prepare_trials(trials, labels=labels)
    codes, keys = group_codes(t, by, "hit_rates")
    sel = t.scored
    g, e = codes[sel], t.intended[sel]
    hit = (t.response[sel] == e).astype(float)
    n_groups, k = len(keys), t.k
    n = np.bincount(g * k + e, minlength=n_groups * k).reshape(n_groups, k)
    hits = np.bincount(g * k + e, weights=hit, minlength=n_groups * k).reshape(n_groups, k)
    rows = []
    for gi in range(n_groups):
        key = keys.iloc[gi].to_dict() if len(keys.columns) else {}
        # without groups every label offered has a row, a label never shown too (its note says so)
        present = [i for i in range(k) if n[gi, i] > 0 or (by is None and t.labels[i] not in t.emotions)]
        for i in present:
            rows.append({"emotion": t.labels[i], **key, "n": int(n[gi, i]), "hits": int(hits[gi, i])})
        rows.append({"emotion": ALL_EMOTIONS, **key, "n": int(n[gi].sum()), "hits": int(hits[gi].sum())})
    out = pd.DataFrame(rows, columns=["emotion", *keys.columns, "n", "hits"])
    nn, hh = out["n"].to_numpy(float), out["hits"].to_numpy(float)
    lo, hi = wilson(hh, nn, alpha)
    out["k"] = t.k
    out["chance"] = 1.0 / t.k
    out["estimate"] = divide(hh, nn)
    out["ci_low"], out["ci_high"] = lo, hi
    out["method"] = "raw hit rate a_ii / n_i. (Wagner 1993)"
    out["ci_method"] = f"Wilson score interval, {100 * (1 - alpha):g}%, trials as independent"
    out["estimable"] = nn > 0
    base = t.no_response_note()
    empty = [", ".join(f"{c} empty" for c in keys.columns if pd.isna(row[c])) for _, row in out.iterrows()]
    out["note"] = [join_notes(base, f"{e} for these faces" if e else "") if ok else
                   t.never_shown_note(emotion) if emotion in t.labels else
                   not_estimable("no scored trials (no face with a correct label was answered)")
                   for ok, e, emotion in zip(out["estimable"], empty, out["emotion"])]
    return out
