"""The confusion matrix: counts and row proportions, displayed emotion x chosen label.

A is k x k over the labels offered: a_ij = times a face intended as emotion i was labelled j (Wagner 1993's
stimulus-response matrix). Rows are the emotions shown (labels that were never an intended label have no row);
columns are every label offered, the ``none`` choice included. Row proportions a_ij / n_i. sum to 1 per row.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .._stats import divide
from ..errors import AnalysisError
from ..results import not_estimable
from ..trials import Trials, prepare_trials

__all__ = ["confusion_matrix", "confusion_wide"]


def confusion_matrix(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None) -> pd.DataFrame:
    """The pooled confusion matrix in long form, one row per (emotion shown, label chosen).

    Input: the trial table's scoring columns (see :mod:`analysis.trials`). Output columns: ``emotion, label,
    count, row_n, proportion, estimable, note`` (``proportion = count / row_n``, ``row_n`` = faces of that
    emotion answered). Rows: emotions shown x labels offered, both in label order. :func:`confusion_wide`
    turns it into a matrix.
    """
    t = prepare_trials(trials, labels=labels)
    total = t.confusion().sum(0)
    rows_i = [t.labels.index(e) for e in t.emotions]
    k = t.k
    if not rows_i:
        return pd.DataFrame({"emotion": [None], "label": [None], "count": [0], "row_n": [0],
                             "proportion": [np.nan], "estimable": [False],
                             "note": [not_estimable("no scored trials (no face with a correct label was answered)")]})
    sub = total[rows_i]
    row_n = sub.sum(1, keepdims=True)
    out = pd.DataFrame({
        "emotion": np.repeat([t.labels[i] for i in rows_i], k),
        "label": np.tile(list(t.labels), len(rows_i)),
        "count": sub.ravel().astype(np.int64),
        "row_n": np.repeat(row_n.ravel(), k).astype(np.int64),
        "proportion": divide(sub, row_n).ravel(),
    })
    out["estimable"] = True
    out["note"] = t.no_response_note()
    return out


def confusion_wide(table: pd.DataFrame, value: str = "count") -> pd.DataFrame:
    """A :func:`confusion_matrix` table as a matrix: emotions shown as the index, labels as the columns,
    ``value`` (``"count"`` or ``"proportion"``) in the cells, both in the table's order."""
    if value not in ("count", "proportion"):
            raise AnalysisError(f"unknown confusion value {value!r}; valid values: count, proportion")
    emotions = list(dict.fromkeys(table["emotion"]))
    labels = list(dict.fromkeys(table["label"]))
    wide = table.pivot(index="emotion", columns="label", values=value)
    return wide.loc[emotions, labels]
