"""Where exported rows become scoreable trials: the test rows of a tidy trial table, checked and coded once.

Input: the tidy trial table of :func:`study.export.tidy_table` (one row per face shown; its columns are
documented in :mod:`study.export.columns`), after the study's exclusions. Every score reads these columns:

===================  ==================================================================================
``participant``      who answered (one rater); must not be empty
``stimulus_id``      the face shown (the ``id`` of the stimulus set's manifest)
``phase``            only ``"test"`` rows are scored (practice and attention checks are left out)
``correct_label``    the intended label (the emotion shown); empty for a face without one (a morph or a
                     domain-map point): such rows count for agreement and choice proportions, not for hits
``response_label``   the label chosen; empty for a time-out (left out of every score, and counted)
``button_order``     the labels offered, joined by ``|``: their union is the label set (unless ``labels`` is
                     given), whose size is ``k``
===================  ==================================================================================

Other tables need more: ``factor.intensity`` (psychometric functions, ratings per level), ``rating.<name>``
(ratings), ``factor.map_x`` / ``factor.map_y`` (domain maps), the ``factor.`` columns of a model.

:func:`prepare_trials` checks all this once and codes the rows as integer arrays (participants, stimuli,
intended and chosen labels as indices into the label tuple), which every table then counts with
``numpy.bincount``: no per-row Python. Every public table function takes either the DataFrame or the
:class:`Trials` that :func:`prepare_trials` made from it.

The label order is the one given, else alphabetical with ``neutral`` and ``none`` (the "other" choice) last.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pandas as pd

from .errors import AnalysisError
from .results import not_estimable

__all__ = ["Trials", "prepare_trials", "require_columns", "numeric_column", "rating_names", "factor_names",
           "group_codes", "check_stimuli", "REQUIRED_COLUMNS"]

#: The columns every score needs.
REQUIRED_COLUMNS = ("participant", "stimulus_id", "phase", "correct_label", "response_label")

_LAST = ("neutral", "none")


def require_columns(frame: pd.DataFrame, columns: Iterable[str], needed_by: str) -> None:
    """Raise :class:`AnalysisError` naming the first of ``columns`` that ``frame`` lacks (with up to three
    column names it has that are close: a prefix of the name, or similar)."""
    have = [str(c) for c in frame.columns]
    for column in columns:
        if column not in frame.columns:
            close = [c for c in have if c and (column.startswith(c) or c.startswith(column))]
            close += [c for c in difflib.get_close_matches(column, have, n=3, cutoff=0.6) if c not in close]
            hint = f"; did you mean {' or '.join(repr(c) for c in close[:3])}?" if close else ""
            shown = ", ".join(have[:25]) + (", ..." if len(have) > 25 else "")
            raise AnalysisError(f"{needed_by} needs the column {column!r}, which the trial table lacks{hint} "
                                f"(its columns: {shown or 'none'})", column=column)


def numeric_column(frame: pd.DataFrame, column: str, needed_by: str) -> np.ndarray:
    """The column as float64, NaN where empty; :class:`AnalysisError` naming it when it is not numeric."""
    require_columns(frame, [column], needed_by)
    series = frame[column]
    if pd.api.types.is_bool_dtype(series.dtype):
        raise AnalysisError(f"column {column!r} holds booleans; {needed_by} needs numbers", column=column)
    try:
        values = pd.to_numeric(series, errors="raise")
    except (ValueError, TypeError) as exc:
        bad = series[pd.to_numeric(series, errors="coerce").isna() & series.notna()]
        raise AnalysisError(f"column {column!r} must hold numbers ({needed_by}); it holds e.g. "
                            f"{bad.iloc[0]!r}" if len(bad) else f"column {column!r} must hold numbers: {exc}",
                            column=column) from exc
    return values.to_numpy(dtype=float, na_value=np.nan)


def rating_names(frame: pd.DataFrame) -> list[str]:
    """The names of the ratings of a trial table: ``<name>`` of each ``rating.<name>`` value column (the
    ``.start``, ``.moved`` and ``.rt_ms`` columns aside), in table order."""
    names = []
    for c in map(str, frame.columns):
        if c.startswith("rating.") and not c.endswith((".start", ".moved", ".rt_ms")):
            names.append(c[len("rating."):])
    return names


def factor_names(frame: pd.DataFrame) -> list[str]:
    """The ``factor.<name>`` columns of a trial table, in table order."""
    return [str(c) for c in frame.columns if str(c).startswith("factor.")]


def check_stimuli(frame: pd.DataFrame, manifest) -> None:
    """Raise :class:`AnalysisError` when a ``stimulus_id`` of ``frame`` is not in ``manifest`` (a manifest
    DataFrame with its ``id`` column, or an iterable of ids), naming up to five of them and the count."""
    require_columns(frame, ["stimulus_id"], "checking stimulus ids against the manifest")
    if isinstance(manifest, pd.DataFrame):
        if "id" not in manifest.columns:
            raise AnalysisError("the manifest has no 'id' column (is it a stimulus set's manifest.csv?)",
                                column="id")
        known = pd.Index(manifest["id"].dropna().astype(str).unique())
    else:
        known = pd.Index([str(i) for i in manifest])
    ids = pd.Index(frame["stimulus_id"].dropna().astype(str).unique())
    unknown = ids.difference(known)
    if len(unknown):
        shown = ", ".join(repr(u) for u in sorted(unknown)[:5])
        raise AnalysisError(f"{len(unknown)} stimulus id(s) of the trial table are not in the manifest: {shown}"
                            f"{', ...' if len(unknown) > 5 else ''} (wrong stimulus set, or a table from "
                            "another study?)", column="stimulus_id")


def _label_order(labels: Iterable[str]) -> tuple[str, ...]:
    labels = set(labels)
    head = sorted(lab for lab in labels if lab not in _LAST)
    return tuple(head + [lab for lab in _LAST if lab in labels])


def _codes(series: pd.Series, labels: tuple[str, ...], column: str) -> np.ndarray:
    """Indices of the values in ``labels``; -1 for an empty cell; an error for a value not among them."""
    codes = pd.Index(list(labels)).get_indexer(series.astype("string")).astype(np.int64)
    unknown = (codes < 0) & series.notna().to_numpy()
    if unknown.any():
        bad = pd.unique(series[unknown].astype(str))
        shown = ", ".join(repr(b) for b in bad[:5])
        raise AnalysisError(f"column {column!r} holds label(s) not among the labels offered ({', '.join(labels)}): "
                            f"{shown}{', ...' if len(bad) > 5 else ''}; pass labels=[...] if the table's "
                            "button_order does not list them", column=column)
    return codes


@dataclass(frozen=True, eq=False)
class Trials:
    """The test trials of a trial table, coded for counting.

    ``frame``: the test rows (index 0..n-1). ``labels``: the k labels (confusion-matrix columns).
    ``participants``, ``stimuli``: the distinct ids, sorted. Per row (int64 arrays of length n):
    ``participant`` and ``stimulus`` (indices into those tuples), ``intended`` and ``response`` (indices into
    ``labels``; -1 where the row has no intended label, or no response).
    """

    frame: pd.DataFrame
    labels: tuple[str, ...]
    participants: tuple[str, ...]
    stimuli: tuple[str, ...]
    participant: np.ndarray
    stimulus: np.ndarray
    intended: np.ndarray
    response: np.ndarray

    @property
    def k(self) -> int:
        """The number of labels offered."""
        return len(self.labels)

    @property
    def n_participants(self) -> int:
        return len(self.participants)

    @cached_property
    def scored(self) -> np.ndarray:
        """Rows with an intended label and a response (the rows of the confusion matrix)."""
        return (self.intended >= 0) & (self.response >= 0)

    @cached_property
    def emotions(self) -> tuple[str, ...]:
        """The labels some scored row intended (the rows of the confusion matrix that are not empty), in
        label order."""
        present = np.bincount(self.intended[self.scored], minlength=self.k) > 0
        return tuple(lab for lab, p in zip(self.labels, present) if p)

    def never_shown_note(self, label: str) -> str:
        """The note of a row for ``label``, a label offered that no scored face showed: not estimable, never
        shown (how often it was chosen for other faces is said too)."""
        chosen = int((self.response[self.scored] == self.labels.index(label)).sum())
        return not_estimable(f"never shown: no face of {label} was among the scored trials ({label} was offered "
                             f"as an answer only, chosen {chosen} time(s) for other faces)")

    @cached_property
    def n_no_response(self) -> int:
        """Test rows with an intended label but no response (time-outs), left out of the scores."""
        return int(((self.intended >= 0) & (self.response < 0)).sum())

    def confusion(self, mask: "np.ndarray | None" = None) -> np.ndarray:
        """Per-participant confusion matrices, ``(P, k, k)`` float: ``[p, i, j]`` = times participant p chose
        label j for a face intended as label i (scored rows, and ``mask`` if given)."""
        sel = self.scored if mask is None else self.scored & mask
        k = self.k
        key = (self.participant[sel] * k + self.intended[sel]) * k + self.response[sel]
        return np.bincount(key, minlength=self.n_participants * k * k).reshape(
            self.n_participants, k, k).astype(float)

    def no_response_note(self) -> str:
        """A note for tables built from scored rows, when time-outs were left out."""
        n = self.n_no_response
        return f"{n} trial(s) without a response (time-outs) left out" if n else ""


def prepare_trials(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None,
                   manifest=None, phase: str = "test") -> Trials:
    """Check a tidy trial table and code its test rows (see the module docstring for the columns).

    ``labels``: the labels offered, in the order the tables should use (default: the union of
    ``button_order``). ``manifest``: a manifest DataFrame or a list of stimulus ids; when given, every
    ``stimulus_id`` must be in it. ``phase``: the phase scored (``"test"``).

    Raises :class:`AnalysisError` for a missing column (named, with the closest column the table has), an
    empty participant or stimulus id, a correct or chosen label not among the labels, or no test rows.
    """
    if isinstance(trials, Trials):
        if labels is None or tuple(labels) == trials.labels:
            if manifest is not None:
                check_stimuli(trials.frame, manifest)
            return trials
        trials = trials.frame
    if not isinstance(trials, pd.DataFrame):
        raise AnalysisError(f"the trials must be a pandas DataFrame (the tidy trial table), got "
                            f"{type(trials).__name__}")
    require_columns(trials, REQUIRED_COLUMNS, "scoring")
    if manifest is not None:
        check_stimuli(trials, manifest)
    test = trials[(trials["phase"] == phase).fillna(False).to_numpy(dtype=bool)].reset_index(drop=True)
    if test.empty:
        seen = ", ".join(sorted(map(str, trials["phase"].dropna().unique()))) or "none"
        raise AnalysisError(f"the trial table has no {phase} rows (phase == {phase!r}); phases present: {seen}",
                            column="phase")
    for column in ("participant", "stimulus_id"):
        empty = int(test[column].isna().sum())
        if empty:
            raise AnalysisError(f"column {column!r} is empty in {empty} test row(s)", column=column)

    if labels is None:
        if "button_order" not in test.columns:
            raise AnalysisError("the label set comes from the column 'button_order', which the trial table "
                                "lacks: pass labels=[...]", column="button_order")
        orders = pd.unique(test["button_order"].dropna().astype(str))
        found = {lab for order in orders for lab in order.split("|") if lab}
        if len(found) < 2:
            raise AnalysisError(f"column 'button_order' names {len(found)} label(s); a forced choice needs at "
                                "least 2: pass labels=[...]", column="button_order")
        labels_t = _label_order(found)
    else:
        labels_t = tuple(str(lab) for lab in labels)
        if len(labels_t) < 2 or len(set(labels_t)) != len(labels_t):
            raise AnalysisError(f"labels must be at least 2 distinct names, got {list(labels_t)}")

    participant, participants = pd.factorize(test["participant"].astype(str), sort=True)
    stimulus, stimuli = pd.factorize(test["stimulus_id"].astype(str), sort=True)
    return Trials(frame=test, labels=labels_t, participants=tuple(map(str, participants)),
                  stimuli=tuple(map(str, stimuli)), participant=participant.astype(np.int64),
                  stimulus=stimulus.astype(np.int64),
                  intended=_codes(test["correct_label"], labels_t, "correct_label"),
                  response=_codes(test["response_label"], labels_t, "response_label"))


def group_codes(trials: Trials, by: "Sequence[str] | str | None", needed_by: str) -> tuple[np.ndarray, pd.DataFrame]:
    """Groups of the rows of ``trials`` by the columns ``by`` (``"emotion"`` names ``correct_label``).

    Returns ``(codes, keys)``: per row its group number 0..G-1 (sorted by key, emotions in label order, the
    order of every table; an empty cell is a level of its own, last) and a ``(G, len(by))`` frame of the keys.
    No ``by``: one group, ``keys`` has one row, no column.
    """
    if by is None:
        return np.zeros(len(trials.frame), dtype=np.int64), pd.DataFrame(index=range(1))
    by = [by] if isinstance(by, str) else list(by)
    columns = ["correct_label" if b == "emotion" else b for b in by]
    require_columns(trials.frame, columns, needed_by)
    grouped = trials.frame.groupby(columns, dropna=False, sort=True)
    codes = grouped.ngroup().to_numpy(dtype=np.int64)
    first = np.full(int(codes.max()) + 1 if len(codes) else 0, -1, dtype=np.int64)
    first[codes[::-1]] = np.arange(len(codes))[::-1]
    keys = trials.frame.iloc[first][columns].reset_index(drop=True)
    if "correct_label" in columns and len(keys):
        # the groups in label order rather than alphabetical: re-sort the (few) keys, then renumber the rows
        rank = {lab: i for i, lab in enumerate(trials.labels)}
        ordinals = []
        for c in columns:
            if c == "correct_label":
                ordinals.append(keys[c].map(lambda v: rank.get(v, len(rank))).to_numpy(np.int64))
            else:
                o, _ = pd.factorize(keys[c], sort=True, use_na_sentinel=True)
                ordinals.append(np.where(o < 0, o.max() + 1, o))
        order = np.lexsort(ordinals[::-1])
        renumber = np.empty(len(order), dtype=np.int64)
        renumber[order] = np.arange(len(order))
        codes = renumber[codes]
        keys = keys.iloc[order].reset_index(drop=True)
    keys.columns = by
    return codes, keys
