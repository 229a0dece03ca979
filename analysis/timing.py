"""Dynamic stimuli: recognition, Hu, confusion, ratings and response times by the clip's timeline factors, and
psychometric functions of recognition against rise time.

A clip of a dynamic design runs from neutral to the expression's apex in ``factor.rise_ms`` ms, holds it for
``factor.apex_ms`` and returns to neutral in ``factor.offset_ms`` (``factor.easing`` names the curve);
``factor.motion`` is ``"dynamic"`` for a clip and ``"static"`` for the apex frame shown as a still, whose
timing factors are empty. A trial table has timeline factors when it has ``factor.motion`` or
``factor.rise_ms`` and some face is dynamic (:func:`has_timeline`).

Every table here groups the scored rows by **motion x rise**: one level per rise time of the dynamic faces (in
numeric order: 200 before 1000) and one level ``motion == "static"`` (its ``rise_ms`` empty) for the stills;
a dynamic face without a rise time is its own level (``rise_ms`` empty, said in the note). Without
``factor.motion`` a face is dynamic when it has a rise time.

* :func:`timing_recognition` -- raw hit rate per emotion and level (Wilson), as :func:`~analysis.scores.hits.hit_rates`;
* :func:`timing_unbiased` -- Wagner's Hu per level (:func:`~analysis.scores.unbiased.unbiased_hit_rates` of the
  level's trials: each level's own confusion matrix);
* :func:`timing_confusion` -- the confusion matrix per level;
* :func:`timing_ratings` -- mean ratings per emotion and level;
* :func:`timing_rt` -- response times per emotion and level: the median from the clip's onset (``rt_ms``,
  the first presented frame) and from its apex (``rt_apex_ms``, the first frame at or after
  ``clip.apex_onset_ms``; empty when the answer came before it), with counts;
* :func:`rise_psychometric` -- psychometric functions of recognition against rise time (in seconds) per
  emotion, with the fit of :mod:`analysis.models.psychometric`, where an emotion was shown at two or more rise
  times. Recognition may rise or fall with rise time (sadness is recognised better in slow clips, happiness
  and surprise in fast ones: Kamachi et al. 2001): the fit's F rises, so an emotion whose observed recognition
  falls with rise time (a negative weighted least-squares slope of its observed proportions) is fitted against
  ``-rise`` and reported back on the rise axis: ``direction == "falling"``, a negative ``slope``, the threshold
  still the rise time where F = 0.5. A Weibull function needs x >= 0 and cannot fall: such an emotion is not
  estimable under ``psychometric_function = "weibull"``.

Factor effects of ``motion`` and ``rise_ms`` come from :func:`analysis.models.effects.factor_effects`, whose
numeric levels sort numerically and whose empty rise (the stills) is a level of its own, last (confounded
with ``motion == "static"`` when both are modelled, and then said not estimable).

Kamachi, M., Bruce, V., Mukaida, S., Gyoba, J., Yoshikawa, S., & Akamatsu, S. (2001). Dynamic properties
influence the perception of facial expressions. *Perception*, 30(7), 875-887.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pandas as pd

from .errors import AnalysisError
from .models.psychometric import psychometric_fits, psychometric_points
from .results import join_notes, not_estimable
from .scores.confusion import confusion_matrix
from .scores.hits import hit_rates
from .scores.ratings import rating_means
from .scores.unbiased import unbiased_hit_rates
from .trials import Trials, group_codes, numeric_column, prepare_trials

__all__ = ["has_timeline", "timeline_reason", "rise_reason", "timing_recognition", "timing_unbiased",
           "timing_confusion", "timing_ratings", "timing_rt", "rise_psychometric", "rise_points", "rt_columns",
           "TIMELINE_FACTORS", "RT_ONSET_COLUMNS", "RT_APEX_COLUMNS", "STATIC", "DYNAMIC", "RISE_COLUMNS"]

#: The tidy table's timeline factor columns (the issue-21 contract's names).
TIMELINE_FACTORS = ("factor.motion", "factor.rise_ms", "factor.apex_ms", "factor.offset_ms", "factor.easing")
#: Where the response time from the clip's onset is read, the first column the table has.
RT_ONSET_COLUMNS = ("rt_ms", "rt")
#: Where the response time from the clip's apex is read, the first column the table has.
RT_APEX_COLUMNS = ("rt_apex_ms", "rt_apex")
#: ``factor.motion`` of a still (the apex frame) and of a clip.
STATIC, DYNAMIC = "static", "dynamic"
#: The level columns every table here leads with (after ``emotion`` where it has one).
RISE_COLUMNS = ("motion", "rise_ms")

_MOTION, _RISE = "timing.motion", "timing.rise_ms"


def _motion_and_rise(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Per row its motion (text) and rise time (ms, NaN for a still or where there is none)."""
    n = len(frame)
    rise = numeric_column(frame, "factor.rise_ms", "the timing tables") if "factor.rise_ms" in frame else \
        np.full(n, np.nan)
    if "factor.motion" in frame:
        motion = frame["factor.motion"].astype("string").str.strip().str.lower()
        bad = sorted(set(motion.dropna()) - {STATIC, DYNAMIC})
        if bad:
            raise AnalysisError(f"column 'factor.motion' holds {', '.join(map(repr, bad[:5]))}; its levels are "
                                f"{STATIC!r} and {DYNAMIC!r}", column="factor.motion")
        motion = motion.fillna(pd.Series(np.where(np.isfinite(rise), DYNAMIC, STATIC), index=frame.index))
        motion = motion.to_numpy(dtype=object)
    else:
        motion = np.where(np.isfinite(rise), DYNAMIC, STATIC).astype(object)
    rise = np.where(motion == STATIC, np.nan, rise)
    return motion, rise


def has_timeline(frame: "pd.DataFrame | Trials") -> bool:
    """Whether a trial table has timeline factors: ``factor.motion`` or ``factor.rise_ms`` with some face
    dynamic (a clip)."""
    frame = frame.frame if isinstance(frame, Trials) else frame
    if "factor.motion" not in frame and "factor.rise_ms" not in frame:
        return False
    motion, _ = _motion_and_rise(frame)
    return bool((motion == DYNAMIC).any())


def timeline_reason(t: Trials) -> str:
    """Why the timing tables do not apply to ``t`` (``""`` when they do)."""
    if "factor.motion" not in t.frame and "factor.rise_ms" not in t.frame:
        return "the trial table has no timeline factors (factor.motion, factor.rise_ms)"
    return "" if has_timeline(t) else "no face of the trial table is dynamic (factor.motion is static throughout)"


def rise_reason(t: Trials) -> str:
    """Why the psychometric functions of rise time do not apply (``""`` when some emotion was shown at two or
    more rise times)."""
    reason = timeline_reason(t)
    if reason:
        return reason
    _, rise = _motion_and_rise(t.frame)
    ok = t.scored & np.isfinite(rise)
    levels = pd.DataFrame({"e": t.intended[ok], "x": rise[ok]}).groupby("e")["x"].nunique()
    return "" if (levels >= 2).any() else "no emotion was shown at two or more rise times"


def _coded(trials, labels) -> Trials:
    """The trials with the level columns added (the frame keeps its rows and order)."""
    t = prepare_trials(trials, labels=labels)
    motion, rise = _motion_and_rise(t.frame)
    return replace(t, frame=t.frame.assign(**{_MOTION: motion, _RISE: rise}))


def _levels(t: Trials) -> tuple[np.ndarray, pd.DataFrame]:
    """Per row its motion x rise level (dynamic levels by rise, then the stills) and the levels' keys."""
    codes, keys = group_codes(t, [_MOTION, _RISE], "the timing tables")
    return codes, keys.rename(columns={_MOTION: "motion", _RISE: "rise_ms"})


def _level_note(motion, rise) -> str:
    if motion == STATIC:
        return "static: the apex frame as a still (no rise time)"
    if not np.isfinite(rise):
        return "dynamic faces without a rise time (factor.rise_ms empty)"
    return ""


def _renamed(table: pd.DataFrame) -> pd.DataFrame:
    out = table.rename(columns={_MOTION: "motion", _RISE: "rise_ms"})
    if "motion" in out:
        notes = [_level_note(m, r) for m, r in zip(out["motion"], out["rise_ms"].astype(float))]
        # the level's own note says why its rise time is empty
        out["note"] = [join_notes(_without_empty_key(n), x) for n, x in zip(out["note"], notes)]
    return out


def _without_empty_key(note) -> str:
    if not isinstance(note, str):
        return ""
    parts = [p for p in note.split("; ") if not p.startswith(f"{_RISE} empty")]
    return "; ".join(parts)


def timing_recognition(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None,
                       alpha: float = 0.05) -> pd.DataFrame:
    """Raw hit rate per emotion and motion x rise level, with Wilson intervals.

    Parameters
    ----------
    trials : DataFrame or Trials
        The tidy trial table (scoring columns, ``factor.motion`` and/or ``factor.rise_ms``).
    labels : sequence of str, optional
        The labels offered (default: the table's ``button_order``).
    alpha : float
        Intervals at level ``1 - alpha``.

    Returns
    -------
    DataFrame
        The columns of :func:`~analysis.scores.hits.hit_rates` with ``motion`` and ``rise_ms`` (ms; empty for
        the stills) after ``emotion``: one row per emotion shown at each level, then ``(all)``.
    """
    t = _coded(trials, labels)
    return _renamed(hit_rates(t, by=[_MOTION, _RISE], alpha=alpha))


def _per_level(t: Trials, make) -> pd.DataFrame:
    codes, keys = _levels(t)
    parts = []
    for g in range(len(keys)):
        rows = codes == g
        sub = prepare_trials(t.frame[rows].drop(columns=[_MOTION, _RISE]), labels=t.labels)
        part = make(sub)
        motion, rise = keys["motion"].iloc[g], float(keys["rise_ms"].iloc[g])
        part.insert(1, "motion", motion)
        part.insert(2, "rise_ms", rise)
        part["note"] = [join_notes(n, _level_note(motion, rise)) for n in part["note"]]
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


def timing_unbiased(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None,
                    alpha: float = 0.05, n_boot: int = 2000, seed: "int | None" = 0) -> pd.DataFrame:
    """Wagner's Hu per emotion and motion x rise level: :func:`~analysis.scores.unbiased.unbiased_hit_rates`
    of each level's trials (its own confusion matrix: a label chosen often for the faces of one level lowers Hu
    at that level only), participant mean and pooled, with participant-bootstrap intervals.

    Parameters
    ----------
    trials : DataFrame or Trials
        The tidy trial table.
    labels : sequence of str, optional
        The labels offered.
    alpha, n_boot, seed
        As for :func:`~analysis.scores.unbiased.unbiased_hit_rates`.

    Returns
    -------
    DataFrame
        Its columns with ``motion`` and ``rise_ms`` after ``emotion``.
    """
    t = _coded(trials, labels)
    return _per_level(t, lambda s: unbiased_hit_rates(s, alpha=alpha, n_boot=n_boot, seed=seed))


def timing_confusion(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None) -> pd.DataFrame:
    """The confusion matrix of each motion x rise level, in long form: the columns of
    :func:`~analysis.scores.confusion.confusion_matrix` with ``motion`` and ``rise_ms`` after ``emotion``.

    Parameters
    ----------
    trials : DataFrame or Trials
        The tidy trial table.
    labels : sequence of str, optional
        The labels offered.

    Returns
    -------
    DataFrame
    """
    t = _coded(trials, labels)
    return _per_level(t, confusion_matrix)


def timing_ratings(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None,
                   alpha: float = 0.05) -> pd.DataFrame:
    """Mean of each rating per emotion and motion x rise level (t intervals over participant means), as
    :func:`~analysis.scores.ratings.rating_means` with ``by = (emotion, motion, rise_ms)``.

    Parameters
    ----------
    trials : DataFrame or Trials
        The tidy trial table with ``rating.<name>`` columns.
    labels : sequence of str, optional
        The labels offered.
    alpha : float
        Intervals at level ``1 - alpha``.

    Returns
    -------
    DataFrame
    """
    t = _coded(trials, labels)
    return _renamed(rating_means(t, by=("emotion", _MOTION, _RISE), alpha=alpha))


def rt_columns(frame: pd.DataFrame) -> tuple["str | None", "str | None"]:
    """The columns of the response time from onset and from apex: the first of :data:`RT_ONSET_COLUMNS` and of
    :data:`RT_APEX_COLUMNS` the table has (None where it has none)."""
    onset = next((c for c in RT_ONSET_COLUMNS if c in frame.columns), None)
    apex = next((c for c in RT_APEX_COLUMNS if c in frame.columns), None)
    return onset, apex


#: The columns of :func:`timing_rt`, in order.
RT_COLUMNS = ("emotion", "motion", "rise_ms", "n", "n_participants", "rt_onset_median", "rt_onset_q25",
              "rt_onset_q75", "rt_onset_median_correct", "n_correct", "n_apex", "rt_apex_median",
              "rt_apex_median_correct", "n_before_apex", "estimable", "note")


def timing_rt(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None) -> pd.DataFrame:
    """Response times per emotion and motion x rise level: from the clip's onset and from its apex.

    Parameters
    ----------
    trials : DataFrame or Trials
        The tidy trial table: scoring columns, the timeline factors, ``rt_ms`` (from the measured onset of the
        first frame; ``rt`` is read where ``rt_ms`` is absent) and ``rt_apex_ms`` (from the measured apex frame,
        empty when the answer came before it; or ``rt_apex``).

    labels : sequence of str, optional
        The labels offered.

    Returns
    -------
    DataFrame
        Per emotion (label order, then ``(all)``) and level, the columns :data:`RT_COLUMNS`: ``n`` answered faces
        with a response time, ``rt_onset_median`` (ms) with the quartiles, the median of the correct answers
        and their count ``n_correct``; ``n_apex`` answers with a time from the apex, their median
        ``rt_apex_median`` (and of the correct ones), and ``n_before_apex``: dynamic faces answered before the
        apex was shown (a time from onset, none from the apex). A still has no apex: its apex columns are not
        applicable.

    Raises
    ------
    AnalysisError
        A table without any response-time column, or one that does not hold numbers.
    """
    t = _coded(trials, labels)
    onset_col, apex_col = rt_columns(t.frame)
    if onset_col is None:
        raise AnalysisError(f"timing_rt needs a response time column ({' or '.join(RT_ONSET_COLUMNS)}), which the "
                            "trial table lacks", column=RT_ONSET_COLUMNS[0])
    rt = numeric_column(t.frame, onset_col, "timing_rt")
    apex = numeric_column(t.frame, apex_col, "timing_rt") if apex_col else np.full(len(rt), np.nan)
    codes, keys = _levels(t)
    answered = (t.intended >= 0) & (t.response >= 0) & np.isfinite(rt)
    correct = t.response == t.intended
    rows = []
    emotions = [(e, t.intended == t.labels.index(e)) for e in t.emotions] + [("(all)", t.intended >= 0)]
    for g in range(len(keys)):
        motion, rise = keys["motion"].iloc[g], float(keys["rise_ms"].iloc[g])
        for name, of_emotion in emotions:
            sel = answered & of_emotion & (codes == g)
            if not sel.any():
                continue
            r, a = rt[sel], apex[sel]
            has_a = np.isfinite(a)
            c = correct[sel]
            dynamic = motion == DYNAMIC
            q25, med, q75 = np.percentile(r, [25, 50, 75])
            note = _level_note(motion, rise)
            if dynamic and apex_col is None:
                note = join_notes(note, f"no time from the apex: the table has no {' or '.join(RT_APEX_COLUMNS)} "
                                        "column")
            rows.append({
                "emotion": name, "motion": motion, "rise_ms": rise, "n": int(sel.sum()),
                "n_participants": int(len(np.unique(t.participant[sel]))), "rt_onset_median": float(med),
                "rt_onset_q25": float(q25), "rt_onset_q75": float(q75),
                "rt_onset_median_correct": float(np.median(r[c])) if c.any() else np.nan, "n_correct": int(c.sum()),
                "n_apex": int(has_a.sum()) if dynamic else 0,
                "rt_apex_median": float(np.median(a[has_a])) if dynamic and has_a.any() else np.nan,
                "rt_apex_median_correct": float(np.median(a[has_a & c])) if dynamic and (has_a & c).any() else
                np.nan,
                "n_before_apex": int((~has_a).sum()) if dynamic and apex_col else 0,
                "estimable": True, "note": note})
    if not rows:
        return pd.DataFrame([{**{c: np.nan for c in RT_COLUMNS}, "emotion": None, "motion": None, "n": 0,
                              "estimable": False,
                              "note": not_estimable("no answered face with a correct label has a response time")}],
                            columns=list(RT_COLUMNS))
    return pd.DataFrame(rows, columns=list(RT_COLUMNS))


# ------------------------------------------------------------------------------------------------ rise psychometric
def _rise_seconds(t: Trials) -> Trials:
    """``t`` with ``timing.rise_s``: the rise time in seconds (NaN for the stills)."""
    _, rise = _motion_and_rise(t.frame)
    return replace(t, frame=t.frame.assign(**{"timing.rise_s": rise / 1000.0}))


def _directions(t: Trials) -> dict[str, str]:
    """Per emotion shown at two or more rise times, ``rising`` or ``falling``: the sign of the weighted
    least-squares slope of its observed recognition against rise time (ties: rising)."""
    x = t.frame["timing.rise_s"].to_numpy(dtype=float)
    out = {}
    for e_name in t.emotions:
        e = t.labels.index(e_name)
        sel = t.scored & (t.intended == e) & np.isfinite(x)
        if len(np.unique(x[sel])) < 2:
            continue
        hit = (t.response[sel] == e).astype(float)
        xs = x[sel] - x[sel].mean()
        out[e_name] = "falling" if float((xs * hit).sum()) < 0 else "rising"
    return out


def _flip(rows: pd.DataFrame) -> pd.DataFrame:
    """A fit against -rise reported on the rise axis: threshold and slope negated, intervals swapped, bounds
    mirrored."""
    rows = rows.copy()
    flip = rows["parameter"].isin(["threshold", "slope"])
    for col in ("estimate", "fitted"):
        rows.loc[flip, col] = -rows.loc[flip, col]
    lo, hi = rows.loc[flip, "ci_low"].copy(), rows.loc[flip, "ci_high"].copy()
    rows.loc[flip, "ci_low"], rows.loc[flip, "ci_high"] = -hi, -lo
    mirror = {"upper bound": "lower bound", "lower bound": "upper bound"}
    rows.loc[flip, "identified"] = rows.loc[flip, "identified"].map(lambda v: mirror.get(v, v))

    def bound(text):
        if not isinstance(text, str) or not text:
            return text
        sign, value = text.split(" ", 1)
        return f"{'>=' if sign == '<=' else '<='} {-float(value):.4g}"

    rows.loc[flip, "bound"] = rows.loc[flip, "bound"].map(bound)
    x_min, x_max = rows["x_min"].copy(), rows["x_max"].copy()
    rows["x_min"], rows["x_max"] = -x_max, -x_min
    return rows


def rise_psychometric(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None,
                      method: str = "bayes", function: str = "logistic", lapse="free", max_lapse: float = 0.1,
                      alpha: float = 0.05, n_boot: int = 2000, seed: "int | None" = 0) -> pd.DataFrame:
    """Psychometric functions of recognition against rise time (seconds), per emotion shown at two or more rise
    times (the stills left out), fitted by :func:`~analysis.models.psychometric.psychometric_fits`; an emotion
    whose recognition falls with rise time is fitted against ``-rise`` and reported back (module docstring).

    Parameters
    ----------
    trials : DataFrame or Trials
        The tidy trial table with ``factor.rise_ms``.
    labels : sequence of str, optional
        The labels offered.
    method, function, lapse, max_lapse, alpha, n_boot, seed
        As for :func:`~analysis.models.psychometric.psychometric_fits`.

    Returns
    -------
    DataFrame
        Its columns (``threshold``: the rise time in s where F = 0.5; ``slope``: dF/d(rise) there, per second,
        negative for a falling emotion; ``x_min``, ``x_max``: the tested rise times in s) and ``direction``
        (``rising`` or ``falling``) after ``emotion``.
    """
    t = _rise_seconds(prepare_trials(trials, labels=labels))
    t = replace(t, frame=t.frame.assign(**{"timing.rise_neg_s": -t.frame["timing.rise_s"]}))
    directions = _directions(t)
    common = dict(labels=t.labels, method=method, function=function, lapse=lapse, max_lapse=max_lapse, alpha=alpha,
                  n_boot=n_boot, seed=seed)
    rising = psychometric_fits(t, over="timing.rise_s", **common)
    falling = [e for e, d in directions.items() if d == "falling"]
    parts = []
    if falling and function == "logistic":
        flipped = _flip(psychometric_fits(t, over="timing.rise_neg_s", **common))
        flipped = flipped[flipped["emotion"].isin(falling)].copy()
        free = flipped["parameter"].isin(["threshold", "slope"]) & (flipped["note"] != "")
        flipped.loc[free, "note"] = ["fitted against -rise (recognition falls with rise time), whose bounds "
                                     f"and levels this note quotes: {n}" for n in flipped.loc[free, "note"]]
        parts.append(flipped)
    elif falling:
        down = rising[rising["emotion"].isin(falling)].copy()
        free = down["parameter"] != "guess"
        down.loc[free, ["estimate", "ci_low", "ci_high", "fitted"]] = np.nan
        down.loc[free, "identified"] = "no"
        down.loc[free, "estimable"] = False
        down.loc[free, "note"] = not_estimable("recognition falls with rise time, and a Weibull function (x >= 0) "
                                               "cannot fall: use psychometric_function = \"logistic\"")
        parts.append(down)
    parts.append(rising[~rising["emotion"].isin(falling)])
    out = pd.concat(parts, ignore_index=True)
    order = {e: i for i, e in enumerate(t.labels)}
    out = out.sort_values("emotion", key=lambda s: s.map(lambda v: order.get(v, len(order))), kind="stable")
    out.insert(1, "direction", out["emotion"].map(lambda e: directions.get(e, "")))
    out["note"] = [n.replace("timing.rise_neg_s", "rise time").replace("timing.rise_s", "rise time")
                   .replace("intensity tested", "rise time tested (s)") if isinstance(n, str) else n
                   for n in out["note"]]
    return out.reset_index(drop=True)


def rise_points(trials: "pd.DataFrame | Trials", *, labels: "Sequence[str] | None" = None,
                alpha: float = 0.05) -> pd.DataFrame:
    """The observed recognition per emotion and rise time a psychometric plot shows as points: the columns of
    :func:`~analysis.models.psychometric.psychometric_points`, the rise time (s) in ``intensity`` (the x the
    plot and :func:`~analysis.models.psychometric.psychometric_curve` use) and in ``rise_ms``.

    Parameters
    ----------
    trials : DataFrame or Trials
        The tidy trial table with ``factor.rise_ms``.
    labels : sequence of str, optional
        The labels offered.
    alpha : float
        Wilson intervals at level ``1 - alpha``.

    Returns
    -------
    DataFrame
    """
    t = _rise_seconds(prepare_trials(trials, labels=labels))
    out = psychometric_points(t, over="timing.rise_s", alpha=alpha)
    out.insert(2, "rise_ms", np.round(out["intensity"].to_numpy(dtype=float) * 1000.0, 6))
    return out
