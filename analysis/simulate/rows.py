"""Simulated answers as the export writes them: the tidy table of :mod:`study.export.columns`, every column in
its order and nullable dtype, built from whole arrays (no per-row Python).

:meth:`analysis.simulate.observer.Observer.simulate` draws a population's answers (:class:`Drawn`) and
:func:`tidy_rows` lays them out: the participant, session, trial and stimulus columns, the trial list's
``factor.*`` columns, the response, the buttons, the timings, each rating's four columns and the client
columns of a desktop Chrome at 60 Hz, with ``phase == "test"`` and ``simulated`` true.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["Drawn", "tidy_rows"]


@dataclass(frozen=True)
class Drawn:
    """A population's answers, one entry per row of the table (participant by participant, each in the order
    they answered)."""

    participant: np.ndarray  # the participant's index, 0..P-1
    trial_row: np.ndarray  # the index of the face into the trial list
    trial_no: np.ndarray  # the trial's number within the participant's session, from 1
    response: np.ndarray  # index into the labels
    correct: np.ndarray  # the index of the face's correct label, -1: none
    is_correct: np.ndarray  # response == correct
    button_code: np.ndarray  # per row, the index of its button order in ``button_orders``
    button_orders: np.ndarray  # each button order as text, labels joined by ``|``
    button_position: np.ndarray  # the position of the button chosen
    rt: np.ndarray  # ms
    onset: np.ndarray  # ms
    ratings: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]  # name -> (value, start, rt)
    rt_apex: "np.ndarray | None" = None  # ms from a clip's apex (NaN: a still, or answered before it); None: no clips


def tidy_rows(trials: pd.DataFrame, drawn: Drawn, labels: Sequence[str], *, n_participants: int, seeds: np.ndarray,
              study: str, condition: str, protocol_hash: str, first_participant: int) -> pd.DataFrame:
    """The tidy table of the answers ``drawn`` to ``trials`` (the trial list, indexed from 0).

    Parameters
    ----------
    trials : DataFrame
        The trial list: ``stimulus_id``, optional ``block``, and ``factor.*`` columns copied to every row.
    drawn : Drawn
        The answers.
    labels : sequence of str
        The labels offered, in the order the indices of ``drawn`` use.
    n_participants : int
        P: participants ``sim-<first_participant>`` to ``sim-<first_participant + P - 1>`` (5 digits).
    seeds : ndarray
        Each participant's plan seed.
    study, condition, protocol_hash : str
        The values of those columns on every row.
    first_participant : int
        The number of the first participant.

    Returns
    -------
    DataFrame
        The columns of :mod:`study.export.columns` in its order (the ``factor.*`` columns after the leading
        ones, each rating's columns after the response's) and dtypes; ``rt_apex_ms`` holds a clip's time from
        its apex where ``drawn`` has it, and a column of the export the simulation does not draw is written
        empty.
    """
    # study.export loads the image writers: imported when a table is made
    from study.export.columns import DTYPES, LEADING, RATING_PARTS, RESPONSE, TRAILING

    N, P, k = len(drawn.response), int(n_participants), len(labels)
    pid, tix = drawn.participant, drawn.trial_row
    stim_codes, stim_ids = pd.factorize(trials["stimulus_id"].astype(str))
    names = np.array([f"sim-{first_participant + i:05d}" for i in range(P)], dtype=object)
    sessions = np.array([f"ses-{first_participant + i:05d}" for i in range(P)], dtype=object)
    labels_arr = np.array(labels, dtype=object)
    has_correct = drawn.correct >= 0
    onset, rt = drawn.onset, drawn.rt

    cols: dict[str, object] = {}
    cols["study"] = _const(study, N)
    cols["protocol_hash"] = _const(protocol_hash, N)
    cols["participant"] = _cat(pid, names)
    cols["session"] = _cat(pid, sessions)
    cols["condition"] = _const(condition, N)
    cols["status"] = _const("complete", N)
    cols["seed"] = seeds[pid]
    cols["phase"] = _const("test", N)
    cols["block"] = _take(trials, "block", tix) if "block" in trials.columns else _const("main", N)
    cols["trial"] = drawn.trial_no
    cols["node_index"] = drawn.trial_no + 2
    cols["stimulus_id"] = _cat(stim_codes[tix], np.asarray(stim_ids, dtype=object))
    factor_cols = [c for c in trials.columns if str(c).startswith("factor.")]
    for c in factor_cols:
        cols[c] = _take(trials, c, tix)
    response_text = np.array([lab.capitalize() for lab in labels], dtype=object)
    cols.update({
        "response_label": _cat(drawn.response, labels_arr),
        "response_text": _cat(drawn.response, response_text),
        "correct_label": _cat(drawn.correct, labels_arr),
        "correct": pd.array(np.where(has_correct, drawn.is_correct, False), dtype="boolean"),
        "button_position": drawn.button_position, "n_buttons": np.full(N, k),
        "button_order": _cat(drawn.button_code, drawn.button_orders),
        "rt_ms": rt, "onset_ms": onset, "offset_ms": onset + rt, "duration_ms": rt,
        "frame_interval_ms": np.full(N, 1000 / 60), "stimulus_ms": np.zeros(N, dtype=np.int64),
        # pictures: a clip's frame columns are empty
        **{c: _const(None, N) for c in ("rt_apex_ms", "apex_onset_ms", "frames_presented", "frames_dropped",
                                        "frames_repeated", "timing_source")},
    })
    cols["correct"][~has_correct] = pd.NA
    if drawn.rt_apex is not None:  # a clip trial's time from its apex (empty for stills)
        cols["rt_apex_ms"] = pd.array(drawn.rt_apex, dtype="Float64")
    for name, (value, start, rating_rt) in drawn.ratings.items():
        cols[f"rating.{name}"] = value
        cols[f"rating.{name}.start"] = start
        cols[f"rating.{name}.moved"] = np.ones(N, dtype=bool)
        cols[f"rating.{name}.rt_ms"] = rating_rt
    cols.update({
        "free_text": _const(None, N), "attention_passed": _const(None, N), "browser": _const("chrome", N),
        "browser_version": _const("120.0", N), "os": _const("linux", N), "mobile": np.zeros(N, dtype=bool),
        "screen_width": np.full(N, 1920), "screen_height": np.full(N, 1080), "window_width": np.full(N, 1920),
        "window_height": np.full(N, 1000), "fullscreen_exits": np.zeros(N, dtype=np.int64),
        "fullscreen_exits_total": np.zeros(N, dtype=np.int64), "simulated": np.ones(N, dtype=bool),
        "client_time_us": np.round((1.7e12 + onset) * 1e3).astype(np.int64),
        "server_time_us": np.round((1.7e9 + onset / 1000.0) * 1e6).astype(np.int64),
    })
    typed = {**{c: DTYPES[kind] for c, (kind, _) in {**LEADING, **RESPONSE, **TRAILING}.items()}}
    for name in drawn.ratings:
        for part, (kind, _) in RATING_PARTS.items():
            typed[f"rating.{name}{part}"] = DTYPES[kind]
    data = {c: _typed(v, typed.get(c)) for c, v in cols.items()}
    order_cols = [*LEADING, *factor_cols, *RESPONSE,
                  *(f"rating.{n}{part}" for n in drawn.ratings for part in RATING_PARTS), *TRAILING]
    # a column of the export the simulation does not draw (a newer one) is written empty, in its dtype
    empty = {c: pd.Series(pd.array([None] * N, dtype=typed.get(c) or "string")) for c in order_cols if c not in data}
    return pd.DataFrame({c: data[c] if c in data else empty[c] for c in order_cols})


def _const(value, n: int):
    """A column of ``n`` times ``value`` (categorical; ``None``: empty)."""
    if value is None:
        return np.full(n, None, dtype=object)
    return pd.Categorical.from_codes(np.zeros(n, dtype=np.int64), categories=[value])


def _cat(codes: np.ndarray, categories: np.ndarray):
    """A column from integer codes into ``categories`` (code -1: empty), built without per-row Python."""
    cats = pd.Index(categories)
    if cats.has_duplicates:
        uniq, inv = np.unique(np.asarray(categories, dtype=object).astype(str), return_inverse=True)
        codes = np.where(codes >= 0, inv[np.clip(codes, 0, None)], -1)
        cats = pd.Index(uniq)
    return pd.Categorical.from_codes(np.asarray(codes, dtype=np.int64), categories=cats)


def _take(trials: pd.DataFrame, column: str, index: np.ndarray):
    """The trial list's ``column`` at the rows ``index``: numbers as numbers, anything else categorical."""
    col = trials[column]
    if pd.api.types.is_integer_dtype(col.dtype) and not col.isna().any():
        return col.to_numpy(dtype=np.int64)[index]
    if pd.api.types.is_numeric_dtype(col.dtype) and not pd.api.types.is_bool_dtype(col.dtype):
        return col.to_numpy(dtype=float, na_value=np.nan)[index]
    codes, uniques = pd.factorize(col, use_na_sentinel=True)
    return _cat(codes[index], np.asarray(uniques, dtype=object))


def _typed(values, dtype: "str | None"):
    """A column in the export's nullable dtype (``string``, ``Int64``, ``Float64``, ``boolean``)."""
    if isinstance(values, pd.Categorical):
        if dtype is None:
            cats = values.categories
            if all(isinstance(c, bool) for c in cats):
                dtype = "boolean"
            elif all(isinstance(c, (int, np.integer)) and not isinstance(c, bool) for c in cats):
                dtype = "Int64"
            elif all(isinstance(c, (int, float, np.number)) and not isinstance(c, bool) for c in cats):
                dtype = "Float64"
            else:
                dtype = "string"
        if dtype == "string":
            cats = pd.Index([str(c) for c in values.categories])
            values = pd.Categorical.from_codes(values.codes, categories=cats)
        return pd.Series(values).astype(dtype)
    if isinstance(values, pd.arrays.BooleanArray) or (hasattr(values, "dtype") and str(values.dtype) in (
            "string", "boolean", "Int64", "Float64")):
        return pd.Series(values)
    arr = np.asarray(values)
    if arr.dtype == object and all(v is None for v in arr[:1]) and pd.isna(arr).all():
        return pd.Series(pd.array([None] * len(arr), dtype=dtype or "string"))
    if dtype is None:
        dtype = "Float64" if arr.dtype.kind == "f" else ("Int64" if arr.dtype.kind in "iu" else
                                                         "boolean" if arr.dtype.kind == "b" else "string")
    if dtype == "Int64":
        return pd.Series(arr.astype(np.int64), dtype="Int64")
    if dtype == "Float64":
        return pd.Series(pd.array(arr.astype(float), dtype="Float64"))
    return pd.Series(arr).astype(dtype)
