"""Simulated participants with a known confusion structure: the ground truth the scores are tested against.

An :class:`Observer` answers forced-choice trials as a population of participants would whose parameters are
known exactly:

* per emotion, a psychometric function of intensity (:class:`Psychometric`: threshold, slope, lapse; guess
  rate 1/k, k the labels offered; shape from :mod:`analysis.models.functions`), or a fixed probability of a
  correct label (a float: e.g. for ``neutral``, which has no intensity);
* an error matrix E (k x k over the labels; row i: how the errors on faces of emotion i spread over the other
  labels, the diagonal ignored; default uniform): a face of emotion i at intensity x gets label i with
  probability p_i(x) and label j != i with probability (1 - p_i(x)) E_ij / sum_l!=i E_il;
* optional per-participant variation (threshold shift, log-slope shift, a logit offset), per-stimulus logit
  offsets, and factor effects: log-odds added to the probability of a correct label for a factor level
  (``effects={"factor.tints": {"anger-flush:1@expression": 0.8}}``);
* optional ratings (:class:`Rating`): value = intercept + slope * intensity + offset of the emotion + noise;
* an optional dependence on a clip's timing (:class:`Timing`): log-odds added to the probability of a correct
  label of a dynamic face (``factor.motion == "dynamic"``), per emotion linear in its rise time
  (``factor.rise_ms``), plus a dynamic advantage over the stills; and response times that wait for the
  clip (from onset: the base time plus a share of the time to the apex; from the apex: that minus the apex's
  onset, empty when the answer came before it).

Faces without a single intended label: a domain-map point (``factor.map_x``, ``factor.map_y``) is seen as pole
e with probability w_e / sum w (Algorithm 1's weights, poles from ``factor.poles``), then answered as pole e
at intensity w_e; the centre (all w = 0) is answered as ``neutral`` (or uniformly at random when the observer
has no neutral). A morph from a to b at t is seen as a with probability 1 - t and as b with probability t, at
``factor.intensity``.

:meth:`Observer.simulate` turns a list of trials (one row per face of the design: ``stimulus_id``,
``factor.expression``, ``factor.intensity``, ...; :func:`factorial_trials` makes one) into the rows of the tidy
export for ``n_participants`` participants, every column of :mod:`study.export.columns` with its dtype
(:mod:`analysis.simulate.rows`), reproducibly from ``seed``, without per-row Python. One participant at a time (for
``facsim simulate``, which answers each participant's own plan): :meth:`Observer.draw_participant` draws a
participant's deviations from the typical one, :meth:`Observer.sample` draws their answers to a list of trials.
The analytic truth:
:meth:`Observer.response_probabilities`, :meth:`Observer.expected_confusion`,
:meth:`Observer.true_unbiased_hit_rates` (Wagner's Hu of the expected confusion matrix), for a typical
participant (no variation).
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.special import expit, logit

from ..errors import AnalysisError
from ..models.functions import psi, validate_function
from .rows import Drawn, tidy_rows

__all__ = ["Observer", "Psychometric", "Rating", "Timing", "factorial_trials", "map_trials", "DEFAULT_POLES",
           "DEFAULT_RISE_LOGITS"]
# also public, for Observer.draw_participant and Observer.sample: ParticipantEffects, Answers

#: Algorithm 1's default poles: +y, -y, +x, -x (as in :mod:`stimuli.blend.domain_map`).
DEFAULT_POLES = ("happiness", "anger", "sadness", "fear")


@dataclass(frozen=True)
class Psychometric:
    """An emotion's psychometric function: ``threshold`` (intensity where F = 0.5), ``slope`` (dF/dx there,
    > 0), ``lapse`` (0 <= lapse < 1 - 1/k). See :mod:`analysis.models.functions`."""

    threshold: float
    slope: float
    lapse: float = 0.0

    def __post_init__(self):
        if not np.isfinite(self.threshold) or not self.slope > 0 or not 0 <= self.lapse < 1:
            raise AnalysisError(f"a psychometric function needs a finite threshold, slope > 0 and 0 <= lapse < 1, "
                                f"got {self}")


@dataclass(frozen=True)
class Rating:
    """A simulated rating ``rating.<name>``: ``intercept + slope * intensity + by_emotion[emotion]``, plus a
    participant offset (sd ``participant_sd``) and trial noise (sd ``sd``), rounded to ``step`` and clipped
    to ``minimum..maximum``."""

    intercept: float = 20.0
    slope: float = 60.0
    sd: float = 10.0
    participant_sd: float = 0.0
    minimum: float = 0.0
    maximum: float = 100.0
    step: float = 1.0
    by_emotion: Mapping[str, float] = field(default_factory=dict)

    def mean(self, emotion: str, intensity: float) -> float:
        """The expected rating before rounding and clipping."""
        return self.intercept + self.slope * intensity + float(self.by_emotion.get(emotion, 0.0))


#: :class:`Timing`'s default log-odds per second of rise time: sadness recognised better in slow clips, disgust
#: (and, in Kamachi et al. 2001, happiness and surprise) in fast ones. Illustrative sizes, for the tests to
#: recover, not estimates from a study.
DEFAULT_RISE_LOGITS = {"sadness": 1.5, "disgust": -1.5}


@dataclass(frozen=True)
class Timing:
    """How recognition and response times depend on a clip's timeline (dynamic faces only; a still, and a
    face of a table without timeline factors, is answered as without it).

    The log-odds of a correct label of a dynamic face of emotion e with rise time r (ms) gain::

        dynamic_logit + rise_logits[e] * (r - reference_ms) / 1000

    (``rise_logits``: per emotion, log-odds per second of rise; an emotion not listed has none, a dynamic
    face without a rise time gets the dynamic term only). The response time from the clip's onset is the
    observer's base time plus ``rt_wait`` times the clip's apex onset a (``clip.apex_onset_ms`` where the
    trial list has it, else the rise time): the time from the apex is that minus a, empty when negative
    (answered before the apex).

    Defaults (:data:`DEFAULT_RISE_LOGITS`): sadness +1.5 and disgust -1.5 log-odds per second of rise around
    500 ms, a dynamic advantage of 0.3 log-odds, and responses that wait for 60 % of the time to the apex.
    The directions follow the literature on the speed of facial motion (sadness is recognised best when slow,
    happiness and surprise when fast: Kamachi et al. 2001); the sizes are illustrative.

    Kamachi, M., Bruce, V., Mukaida, S., Gyoba, J., Yoshikawa, S., & Akamatsu, S. (2001). Dynamic properties
    influence the perception of facial expressions. *Perception*, 30(7), 875-887.
    """

    rise_logits: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_RISE_LOGITS))
    reference_ms: float = 500.0
    dynamic_logit: float = 0.3
    rt_wait: float = 0.6

    def __post_init__(self):
        values = [self.reference_ms, self.dynamic_logit, self.rt_wait, *self.rise_logits.values()]
        if not np.isfinite(np.asarray(values, dtype=float)).all():
            raise AnalysisError(f"a timing dependence needs finite values, got {self}")
        if not 0 <= self.rt_wait <= 1:
            raise AnalysisError(f"rt_wait (the share of the time to the apex a response waits for) must lie in "
                                f"0..1, got {self.rt_wait}")

    def logits(self, emotion: np.ndarray, motion: np.ndarray, rise_ms: np.ndarray) -> np.ndarray:
        """The log-odds added per face: ``emotion`` (names, None for none), ``motion`` (``"dynamic"`` or not)
        and ``rise_ms`` (NaN where there is none), arrays of one length.

        Parameters
        ----------
        emotion, motion : ndarray of object
            Per face its intended emotion and motion level.
        rise_ms : ndarray of float
            Per face its rise time in ms.

        Returns
        -------
        ndarray
            Float log-odds, 0 for every face that is not dynamic.
        """
        dynamic = np.asarray(motion, dtype=object) == "dynamic"
        per_s = np.array([float(self.rise_logits.get(e, 0.0)) if e is not None else 0.0 for e in emotion])
        rise = np.nan_to_num((np.asarray(rise_ms, dtype=float) - self.reference_ms) / 1000.0, nan=0.0)
        return np.where(dynamic, self.dynamic_logit + per_s * rise, 0.0)


@dataclass(frozen=True)
class ParticipantEffects:
    """One simulated participant's deviations from the typical one (:meth:`Observer.draw_participant`):
    ``threshold_shift`` and ``log_slope_shift`` per label (arrays of length k, in the observer's label order),
    and ``logit_offset`` added to the log-odds of every correct answer."""

    threshold_shift: np.ndarray
    log_slope_shift: np.ndarray
    logit_offset: float = 0.0


@dataclass(frozen=True)
class Answers:
    """What :meth:`Observer.sample` drew, one entry per trial row: ``response`` (index into the observer's
    labels), ``emotion`` (the label index the face was *seen* as: a map point or morph is seen as one of its
    components; -1 = answered at random), ``intensity`` (of that component), ``p_correct`` (the probability of
    answering ``emotion``, or NaN)."""

    response: np.ndarray
    emotion: np.ndarray
    intensity: np.ndarray
    p_correct: np.ndarray


def _opaque_id(parts) -> str:
    return "s" + hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


def factorial_trials(expressions: Sequence[str], intensities: Sequence[float] = (1.0,), *,
                     neutral: bool = True, factors: "Mapping[str, Sequence] | None" = None,
                     repetitions: int = 1, block: str = "main") -> pd.DataFrame:
    """A factorial trial list: every expression at every intensity, crossed with every level of each factor.

    Parameters
    ----------
    expressions : sequence of str
        The expressions shown.
    intensities : sequence of float
        Their intensities.
    neutral : bool
        Add ``neutral`` (intensity 0) once per combination of the factors' levels.
    factors : mapping of str to sequence, optional
        Factor name -> its levels (e.g. ``{"tints": ["", "anger-flush:1@expression"]}``): ``factor.<name>``.
    repetitions : int
        How many times each face is listed (``factor.repetition`` 0, 1, ...).
    block : str
        The ``block`` and ``factor.block`` of every row.

    Returns
    -------
    DataFrame
        One row per face: ``stimulus_id`` (opaque, like a manifest's), ``block``, ``factor.block,
        factor.design, factor.expression, factor.intensity, factor.<name>..., factor.repetition``.
    """
    factors = dict(factors or {})
    rows = []
    names = list(factors)
    for combo in itertools.product(*(factors[n] for n in names)):
        extra = dict(zip(names, combo))
        faces = [(e, float(x)) for e in expressions for x in intensities]
        if neutral:
            faces.append(("neutral", 0.0))
        for (e, x), rep in itertools.product(faces, range(repetitions)):
            row = {"factor.block": block, "factor.design": "factorial", "factor.expression": e,
                   "factor.intensity": x, **{f"factor.{n}": v for n, v in extra.items()}, "factor.repetition": rep}
            row["stimulus_id"] = _opaque_id(sorted(row.items()))
            row["block"] = block
            rows.append(row)
    frame = pd.DataFrame(rows)
    first = ["stimulus_id", "block"]
    return frame[first + [c for c in frame.columns if c not in first]]


def map_trials(n: int = 5, *, poles: Sequence[str] = DEFAULT_POLES, block: str = "grid") -> pd.DataFrame:
    """The trial list of an ``n`` x ``n`` domain-map grid over [-1, 1]^2 (row-major in y, then x, as
    :func:`stimuli.protocol.design.grid_points`).

    Parameters
    ----------
    n : int
        Points per side.
    poles : sequence of str
        The four pole expressions: +y, -y, +x, -x.
    block : str
        The ``block`` and ``factor.block`` of every row.

    Returns
    -------
    DataFrame
        One row per point: ``stimulus_id, block, factor.block, factor.design, factor.map_x, factor.map_y,
        factor.poles, factor.repetition``.
    """
    coords = [(2 * i - (n - 1)) / (n - 1) for i in range(n)]
    rows = []
    for y in coords:
        for x in coords:
            row = {"factor.block": block, "factor.design": "domain-map", "factor.map_x": x, "factor.map_y": y,
                   "factor.poles": ",".join(poles), "factor.repetition": 0}
            row["stimulus_id"] = _opaque_id(sorted(row.items()))
            row["block"] = block
            rows.append(row)
    frame = pd.DataFrame(rows)
    return frame[["stimulus_id", "block"] + [c for c in frame.columns if c.startswith("factor.")]]


def _column(frame: pd.DataFrame, name: str, numeric: bool = False):
    if name not in frame.columns:
        return np.full(len(frame), np.nan) if numeric else np.full(len(frame), None, dtype=object)
    col = frame[name]
    if numeric:
        return pd.to_numeric(col, errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    return col.astype(object).where(col.notna(), None).to_numpy(dtype=object)


class Observer:
    """A population of simulated participants with known parameters (see the module docstring).

    Parameters
    ----------
    labels : sequence of str
        The labels offered (k, at least 2, distinct; the guess rate is 1/k).
    emotions : mapping of str to Psychometric or float
        Emotion (one of ``labels``) -> its psychometric function, or a fixed probability correct.
    errors : array or mapping, optional
        A ``(k, k)`` array over ``labels``, or emotion -> {label: weight}; the diagonal is ignored; default
        uniform over the other labels.
    function : str
        The shape of F: ``logistic`` or ``weibull``.
    threshold_sd, log_slope_sd, participant_logit_sd : float
        Per-participant variation (0: every participant is the typical one).
    stimulus_logit_sd : float
        The SD of per-stimulus logit offsets.
    effects : mapping, optional
        Column -> {level: log-odds added to the probability correct}.
    ratings : mapping of str to Rating, optional
        Name -> the model of ``rating.<name>``.
    timing : Timing, optional
        The dependence on a clip's timeline (:class:`Timing`); None: recognition ignores it, and the response
        times of the clips wait for nothing (their time from the apex is still written).

    Raises
    ------
    AnalysisError
        Fewer than 2 or repeated labels, an emotion that is not a label, a lapse that leaves no room above
        1/k, a probability outside 0..1, an unknown function, or an error matrix of the wrong shape, with a
        negative weight or a row without weight.
    """

    def __init__(self, labels: Sequence[str], emotions: Mapping[str, "Psychometric | float"], *,
                 errors=None, function: str = "logistic", threshold_sd: float = 0.0, log_slope_sd: float = 0.0,
                 participant_logit_sd: float = 0.0, stimulus_logit_sd: float = 0.0,
                 effects: "Mapping[str, Mapping] | None" = None, ratings: "Mapping[str, Rating] | None" = None,
                 timing: "Timing | None" = None):
        self.labels = tuple(str(lab) for lab in labels)
        if len(self.labels) < 2 or len(set(self.labels)) != len(self.labels):
            raise AnalysisError(f"an observer needs at least 2 distinct labels, got {list(self.labels)}")
        self.k = len(self.labels)
        self.guess = 1.0 / self.k
        self.function = validate_function(function)
        self.emotions = dict(emotions)
        for e, spec in self.emotions.items():
            if e not in self.labels:
                raise AnalysisError(f"emotion {e!r} of the observer is not one of its labels "
                                    f"({', '.join(self.labels)})")
            if isinstance(spec, Psychometric):
                if spec.lapse >= 1 - self.guess:
                    raise AnalysisError(f"lapse {spec.lapse} of {e!r} leaves no room above the guess rate 1/{self.k}")
            elif not 0 <= float(spec) <= 1:
                raise AnalysisError(f"the probability correct of {e!r} must lie in 0..1, got {spec}")
        self.errors = self._error_matrix(errors)
        self.threshold_sd, self.log_slope_sd = float(threshold_sd), float(log_slope_sd)
        self.participant_logit_sd, self.stimulus_logit_sd = float(participant_logit_sd), float(stimulus_logit_sd)
        self.effects = {str(c): dict(levels) for c, levels in (effects or {}).items()}
        self.ratings = dict(ratings or {})
        if timing is not None and not isinstance(timing, Timing):
            raise AnalysisError(f"timing must be a Timing, got {type(timing).__name__}")
        self.timing = timing

    # ------------------------------------------------------------------------------------------ parameters
    def _error_matrix(self, errors) -> np.ndarray:
        k = self.k
        if errors is None:
            m = np.ones((k, k))
        elif isinstance(errors, Mapping):
            m = np.ones((k, k))
            for e, row in errors.items():
                if e not in self.labels:
                    raise AnalysisError(f"error row {e!r} is not one of the labels ({', '.join(self.labels)})")
                i = self.labels.index(e)
                m[i] = 0.0
                for lab, w in row.items():
                    if lab not in self.labels:
                        raise AnalysisError(f"error label {lab!r} (row {e!r}) is not one of the labels")
                    m[i, self.labels.index(lab)] = float(w)
        else:
            m = np.array(errors, dtype=float)
            if m.shape != (k, k):
                raise AnalysisError(f"the error matrix must be {k} x {k} (the labels), got {m.shape}")
        np.fill_diagonal(m, 0.0)
        if (m < 0).any() or not np.isfinite(m).all():
            raise AnalysisError("error weights must be finite and >= 0")
        sums = m.sum(1, keepdims=True)
        if (sums == 0).any():
            bad = [self.labels[i] for i in np.flatnonzero(sums.ravel() == 0)]
            raise AnalysisError(f"error rows without any weight off the diagonal: {', '.join(bad)}")
        return m / sums

    def p_correct(self, emotion: str, intensity) -> np.ndarray:
        """The typical participant's probability of labelling a face of ``emotion`` at ``intensity``
        correctly (no factor effects).

        Parameters
        ----------
        emotion : str
            One of the observer's emotions.
        intensity : float or array_like
            Expression intensity (ignored for an emotion with a fixed probability).

        Returns
        -------
        ndarray
            The probabilities, in the shape of ``intensity``.

        Raises
        ------
        AnalysisError
            An emotion the observer has no parameters for.
        """
        spec = self._spec(emotion)
        x = np.asarray(intensity, dtype=float)
        if isinstance(spec, Psychometric):
            return psi(x, spec.threshold, spec.slope, spec.lapse, self.guess, self.function)
        return np.full(x.shape, float(spec))

    def _spec(self, emotion: str):
        if emotion not in self.emotions:
            raise AnalysisError(f"the observer has no parameters for emotion {emotion!r} (it knows "
                                f"{', '.join(self.emotions)})")
        return self.emotions[emotion]

    # ------------------------------------------------------------------------------------------ the trials
    def _components(self, trials: pd.DataFrame):
        """Per trial row: up to two (emotion index, intensity, weight) components; emotion -1 = uniform."""
        if "stimulus_id" not in trials.columns:
            raise AnalysisError("the trial list needs a 'stimulus_id' column", column="stimulus_id")
        n = len(trials)
        expr = _column(trials, "factor.expression")
        inten = _column(trials, "factor.intensity", numeric=True)
        mx, my = _column(trials, "factor.map_x", True), _column(trials, "factor.map_y", True)
        poles = _column(trials, "factor.poles")
        mfrom, mto = _column(trials, "factor.morph_from"), _column(trials, "factor.morph_to")
        mt = _column(trials, "factor.morph_t", True)
        emo = np.full((n, 2), -1, dtype=np.int64)
        x = np.zeros((n, 2))
        w = np.zeros((n, 2))
        w[:, 0] = 1.0
        correct = np.full(n, None, dtype=object)
        index = {lab: i for i, lab in enumerate(self.labels)}

        def code(name, where):
            if name not in index:
                raise AnalysisError(f"{where} names {name!r}, which is not one of the observer's labels "
                                    f"({', '.join(self.labels)})")
            self._spec(name)
            return index[name]

        is_expr = np.array([e is not None for e in expr], dtype=bool)
        for name in pd.unique(expr[is_expr]):
            rows = is_expr & (expr == name)
            emo[rows, 0] = code(name, "factor.expression")
            correct[rows] = name
        x[is_expr, 0] = np.where(np.isnan(inten[is_expr]), 1.0, inten[is_expr])
        neutral = is_expr & (expr == "neutral")
        x[neutral, 0] = 0.0

        is_map = ~is_expr & np.isfinite(mx) & np.isfinite(my)
        if is_map.any():
            if (np.abs(mx[is_map]) > 1).any() or (np.abs(my[is_map]) > 1).any():
                raise AnalysisError("a domain-map point lies outside [-1, 1]^2", column="factor.map_x")
            wy = np.abs(my)  # E1 (+y) or E2 (-y)
            wx = np.abs(mx)  # E3 (+x) or E4 (-x)
            pole_y = np.where(my >= 0, 0, 1)
            pole_x = np.where(mx >= 0, 2, 3)
            for text in pd.unique(poles[is_map]):
                names = tuple(DEFAULT_POLES if text is None else str(text).split(","))
                if len(names) != 4:
                    raise AnalysisError(f"factor.poles must name 4 expressions, got {text!r}", column="factor.poles")
                codes = np.array([code(p, "factor.poles") for p in names])
                rows = is_map & (poles == text) if text is not None else is_map & np.array(
                    [p is None for p in poles])
                total = wy[rows] + wx[rows]
                centre = total == 0
                emo[rows, 0] = codes[pole_y[rows]]
                emo[rows, 1] = codes[pole_x[rows]]
                x[rows, 0], x[rows, 1] = wy[rows], wx[rows]
                safe = np.where(centre, 1.0, total)
                w[rows, 0], w[rows, 1] = wy[rows] / safe, wx[rows] / safe
                r_idx = np.flatnonzero(rows)[centre]
                if len(r_idx):
                    emo[r_idx, 1] = -1
                    w[r_idx, 0], w[r_idx, 1] = 1.0, 0.0
                    if "neutral" in self.emotions:
                        emo[r_idx, 0], x[r_idx, 0] = index["neutral"], 0.0
                    else:
                        emo[r_idx, 0] = -1

        is_morph = ~is_expr & ~is_map & np.array([f is not None for f in mfrom], dtype=bool)
        if is_morph.any():
            for a, b in set(zip(mfrom[is_morph], mto[is_morph])):
                rows = is_morph & (mfrom == a) & (mto == b)
                emo[rows, 0], emo[rows, 1] = code(a, "factor.morph_from"), code(b, "factor.morph_to")
                t = np.clip(np.nan_to_num(mt[rows]), 0, 1)
                lvl = np.where(np.isnan(inten[rows]), 1.0, inten[rows])
                x[rows, 0] = x[rows, 1] = lvl
                w[rows, 0], w[rows, 1] = 1 - t, t
        rest = ~(is_expr | is_map | is_morph)
        if rest.any():
            i = int(np.flatnonzero(rest)[0])
            raise AnalysisError(f"trial row {i} (stimulus {trials['stimulus_id'].iloc[i]!r}) has no "
                                "factor.expression, domain-map point or morph: the observer cannot answer it")
        if "correct_label" in trials.columns:
            correct = _column(trials, "correct_label")
        return emo, x, w, correct

    def _timeline(self, trials: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per trial row its motion (``"dynamic"`` for a clip; without ``factor.motion``: where it has a rise
        time), rise time (ms, NaN where none) and apex onset (``clip.apex_onset_ms``, else the rise time)."""
        rise = _column(trials, "factor.rise_ms", numeric=True)
        if "factor.motion" in trials.columns:
            motion = np.array([None if m is None else str(m).strip().lower()
                               for m in _column(trials, "factor.motion")], dtype=object)
            motion = np.where(pd.isna(motion), np.where(np.isfinite(rise), "dynamic", "static"), motion)
        else:
            motion = np.where(np.isfinite(rise), "dynamic", "static").astype(object)
        apex = _column(trials, "clip.apex_onset_ms", numeric=True)
        apex = np.where(np.isfinite(apex), apex, rise)
        return motion, rise, np.where(motion == "dynamic", apex, np.nan)

    def _effect_logits(self, trials: pd.DataFrame) -> np.ndarray:
        eta = np.zeros(len(trials))
        if self.timing is not None:
            motion, rise, _ = self._timeline(trials)
            eta += self.timing.logits(_column(trials, "factor.expression"), motion, rise)
        for column, levels in self.effects.items():
            if column not in trials.columns:
                raise AnalysisError(f"the observer has effects of {column!r}, a column the trial list lacks",
                                    column=column)
            values = trials[column].astype(object).to_numpy()
            for level, beta in levels.items():
                eta += np.where(values == level, float(beta), 0.0)
        return eta

    def _p_matrix(self, emo: np.ndarray, x: np.ndarray, shift_t=None, shift_s=None) -> np.ndarray:
        """Probability correct per (row, component), vectorised over emotions."""
        p = np.full(emo.shape, np.nan)
        for name, spec in self.emotions.items():
            i = self.labels.index(name)
            m = emo == i
            if not m.any():
                continue
            if isinstance(spec, Psychometric):
                thr = spec.threshold + (0.0 if shift_t is None else shift_t[m])
                slope = spec.slope * (1.0 if shift_s is None else np.exp(shift_s[m]))
                p[m] = psi(x[m], thr, slope, spec.lapse, self.guess, self.function)
            else:
                p[m] = float(spec)
        return p

    def draw_participant(self, rng: np.random.Generator) -> ParticipantEffects:
        """One participant's deviations (``threshold_sd``, ``log_slope_sd``, ``participant_logit_sd``), drawn
        from ``rng`` in that order (a zero sd draws nothing).

        Parameters
        ----------
        rng : numpy.random.Generator
            The participant's stream.

        Returns
        -------
        ParticipantEffects
        """
        k = self.k
        shift_t = rng.normal(0.0, self.threshold_sd, k) if self.threshold_sd else np.zeros(k)
        shift_s = rng.normal(0.0, self.log_slope_sd, k) if self.log_slope_sd else np.zeros(k)
        u = float(rng.normal(0.0, self.participant_logit_sd)) if self.participant_logit_sd else 0.0
        return ParticipantEffects(shift_t, shift_s, u)

    def sample(self, trials: pd.DataFrame, rng: np.random.Generator, *,
               participant: "ParticipantEffects | None" = None, logit_offsets=None) -> Answers:
        """One participant's answers to the rows of ``trials`` (each answered once, in the given order), drawn
        from ``rng``: which component each face is seen as, then a correct answer with probability p (the
        psychometric function with ``participant``'s deviations, plus the factor effects, ``logit_offsets``
        per row and the participant's logit offset on the log-odds), else a wrong label drawn from the error
        row. Same trials, same rng state, same answers.

        Parameters
        ----------
        trials : DataFrame
            The trial rows, as for :meth:`simulate`.
        rng : numpy.random.Generator
            The stream the answers are drawn from.
        participant : ParticipantEffects, optional
            The participant's deviations (:meth:`draw_participant`); None: the typical participant.
        logit_offsets : array_like, optional
            Per row, log-odds added to the probability correct (a stimulus's own offset).

        Returns
        -------
        Answers

        Raises
        ------
        AnalysisError
            A trial the observer cannot answer, or an effect's column the trials lack.
        """
        trials = trials.reset_index(drop=True)
        emo_t, x_t, w_t, _ = self._components(trials)
        n = len(trials)
        eta = self._effect_logits(trials)
        if logit_offsets is not None:
            eta = eta + np.asarray(logit_offsets, dtype=float)
        comp = (rng.random(n) >= w_t[:, 0]).astype(np.int64)
        rows = np.arange(n)
        emo, x = emo_t[rows, comp], x_t[rows, comp]
        known = emo >= 0
        e_safe = np.where(known, emo, 0)
        st = ss = None
        if participant is not None:
            st = np.asarray(participant.threshold_shift, dtype=float)[e_safe][:, None]
            ss = np.asarray(participant.log_slope_shift, dtype=float)[e_safe][:, None]
            eta = eta + float(participant.logit_offset)
        p = self._p_matrix(emo[:, None], x[:, None], st, ss)[:, 0]
        if np.any(eta != 0):
            p = np.where(known, expit(logit(np.clip(np.nan_to_num(p, nan=0.5), 1e-12, 1 - 1e-12)) + eta), p)
        hit = rng.random(n) < np.where(known, p, 0.0)
        cum = np.cumsum(self.errors, axis=1)
        u = rng.random(n)
        err_label = np.minimum((u[:, None] >= cum[e_safe]).sum(1), self.k - 1)
        uniform = rng.integers(0, self.k, n)
        response = np.where(known, np.where(hit, emo, err_label), uniform)
        return Answers(response.astype(np.int64), emo.astype(np.int64), x.astype(float),
                       np.where(known, p, np.nan))

    def response_probabilities(self, trials: pd.DataFrame) -> np.ndarray:
        """The typical participant's probability of each label for each trial row (factor effects included; no
        participant or stimulus variation).

        Parameters
        ----------
        trials : DataFrame
            The trial rows, as for :meth:`simulate`.

        Returns
        -------
        ndarray
            ``(len(trials), k)``, each row summing to 1, columns in the order of ``labels``.
        """
        emo, x, w, _ = self._components(trials)
        p = self._p_matrix(emo, x)
        eta = self._effect_logits(trials)
        if np.any(eta != 0):
            p = np.where(emo >= 0, expit(logit(np.clip(p, 1e-12, 1 - 1e-12)) + eta[:, None]), p)
        out = np.zeros((len(trials), self.k))
        for c in range(2):
            e = emo[:, c]
            known = e >= 0
            pc = np.where(known, p[:, c], 0.0)
            err = self.errors[np.where(known, e, 0)] * (1 - pc)[:, None]
            err[np.arange(len(e)), np.where(known, e, 0)] += pc
            err[~known] = 1.0 / self.k
            out += w[:, c, None] * err
        return out

    def expected_confusion(self, trials: pd.DataFrame, repetitions: int = 1) -> np.ndarray:
        """The expected confusion matrix of one typical participant answering ``trials`` ``repetitions``
        times.

        Parameters
        ----------
        trials : DataFrame
            The trial rows, as for :meth:`simulate`.
        repetitions : int
            How many times each row is answered.

        Returns
        -------
        ndarray
            ``(k, k)`` expected counts: row = the trial's correct label (rows without one left out), column =
            the label chosen.
        """
        probs = self.response_probabilities(trials)
        _, _, _, correct = self._components(trials)
        out = np.zeros((self.k, self.k))
        for lab in set(c for c in correct if c is not None):
            out[self.labels.index(lab)] += probs[correct == lab].sum(0)
        return out * repetitions

    def true_unbiased_hit_rates(self, trials: pd.DataFrame) -> dict[str, float]:
        """Wagner's Hu_i = a_ii^2 / (n_i. n_.i) of :meth:`expected_confusion`: the value the pooled Hu
        converges to (and, for many trials per participant, the participant mean too).

        Parameters
        ----------
        trials : DataFrame
            The trial rows, as for :meth:`simulate`.

        Returns
        -------
        dict of str to float
            Per label with trials (a row of the expected confusion matrix), its Hu.
        """
        a = self.expected_confusion(trials)
        row, col = a.sum(1), a.sum(0)
        return {lab: float(a[i, i] ** 2 / (row[i] * col[i])) for i, lab in enumerate(self.labels) if row[i] > 0}

    # ------------------------------------------------------------------------------------------ simulation
    def simulate(self, trials: pd.DataFrame, n_participants: int, *, seed: int = 0, repetitions: int = 1,
                 shuffle: bool = True, button_order: str = "participant", study: str = "simulated",
                 condition: str = "", protocol_hash: str = "0" * 64, first_participant: int = 0) -> pd.DataFrame:
        """The tidy rows of a population answering a trial list, as the export writes them.

        Parameters
        ----------
        trials : DataFrame
            The trial list (:func:`factorial_trials`, :func:`map_trials`, or a manifest's rows): one row per
            face, ``stimulus_id`` and its ``factor.*`` columns, optionally ``block`` and ``correct_label``.
        n_participants : int
            How many participants answer (at least 1).
        seed : int
            The seed of every draw: same arguments and seed, same table.
        repetitions : int
            How many times each participant answers every row of ``trials``.
        shuffle : bool
            Each participant answers in their own random order (else in the order of ``trials``).
        button_order : str
            ``participant`` (one shuffle of the buttons each), ``trial`` (one per trial) or ``fixed``.
        study, condition, protocol_hash : str
            The values of those columns.
        first_participant : int
            The number of the first participant (``sim-00000`` for 0).

        Returns
        -------
        DataFrame
            The columns of :mod:`study.export.columns`, in its order and dtypes
            (:func:`~analysis.simulate.rows.tidy_rows`), ``phase == "test"``, ``simulated`` true; a trial list
            with timeline factors (``factor.motion`` or ``factor.rise_ms``) adds ``rt_apex_ms`` after ``rt_ms``
            (:class:`Timing`).

        Raises
        ------
        AnalysisError
            ``n_participants`` below 1, an unknown ``button_order``, or a trial the observer cannot answer (an
            emotion or label it does not know, no expression, map point or morph).
        """
        if n_participants < 1:
            raise AnalysisError(f"n_participants must be at least 1, got {n_participants}")
        if button_order not in ("participant", "trial", "fixed"):
            raise AnalysisError(f"unknown button_order {button_order!r}; valid values: participant, trial, fixed")
        trials = trials.reset_index(drop=True)
        drawn = self._draw(trials, int(n_participants), np.random.default_rng(seed), repetitions=repetitions,
                           shuffle=shuffle, button_order=button_order)
        return tidy_rows(trials, drawn, self.labels, n_participants=n_participants,
                         seeds=np.random.default_rng([seed, 1]).integers(0, 2**31, int(n_participants)),
                         study=study, condition=condition, protocol_hash=protocol_hash,
                         first_participant=first_participant)

    def _draw(self, trials: pd.DataFrame, P: int, rng: np.random.Generator, *, repetitions: int, shuffle: bool,
              button_order: str) -> Drawn:
        """Every draw of :meth:`simulate`, from ``rng`` in a fixed order: the trial orders, the stimulus and
        participant deviations, the component each face is seen as, the answers, the button orders, the
        response times and onsets, then each rating."""
        emo_t, x_t, w_t, correct_t = self._components(trials)
        eta_t = self._effect_logits(trials)
        n_t = len(trials)
        per = n_t * repetitions
        N = P * per
        base = np.tile(np.arange(per) % n_t, (P, 1))
        order = rng.permuted(base, axis=1) if shuffle else base
        tix = order.ravel()
        pid = np.repeat(np.arange(P), per)

        stim_codes, stim_ids = pd.factorize(trials["stimulus_id"].astype(str))
        v_stim = rng.normal(0.0, self.stimulus_logit_sd, len(stim_ids)) if self.stimulus_logit_sd else None
        ne = self.k
        shift_t = rng.normal(0.0, self.threshold_sd, (P, ne)) if self.threshold_sd else None
        shift_s = rng.normal(0.0, self.log_slope_sd, (P, ne)) if self.log_slope_sd else None
        u_p = rng.normal(0.0, self.participant_logit_sd, P) if self.participant_logit_sd else None

        # which component each row is seen as
        comp = (rng.random(N) >= w_t[tix, 0]).astype(np.int64)
        emo = emo_t[tix, comp]
        x = x_t[tix, comp]
        known = emo >= 0
        e_safe = np.where(known, emo, 0)
        st = None if shift_t is None else shift_t[pid, e_safe][:, None]
        ss = None if shift_s is None else shift_s[pid, e_safe][:, None]
        p = self._p_matrix(emo[:, None], x[:, None], st, ss)[:, 0]
        eta = eta_t[tix].copy()
        if v_stim is not None:
            eta += v_stim[stim_codes[tix]]
        if u_p is not None:
            eta += u_p[pid]
        if np.any(eta != 0):
            p = np.where(known, expit(logit(np.clip(np.nan_to_num(p, nan=0.5), 1e-12, 1 - 1e-12)) + eta), p)
        hit = rng.random(N) < np.where(known, p, 0.0)
        cum = np.cumsum(self.errors, axis=1)
        u = rng.random(N)
        err_label = (u[:, None] >= cum[e_safe]).sum(1)
        err_label = np.minimum(err_label, self.k - 1)
        uniform = rng.integers(0, self.k, N)
        response = np.where(known, np.where(hit, emo, err_label), uniform)

        # buttons
        k = self.k
        if button_order == "trial":  # one shuffle per row; the distinct orders become the categories
            strings, perm_code = np.unique(rng.permuted(np.tile(np.arange(k), (N, 1)), axis=1), axis=0,
                                           return_inverse=True)
            perm_code = perm_code.ravel()
        else:
            strings = np.tile(np.arange(k), (P, 1))
            if button_order == "participant":
                strings = rng.permuted(strings, axis=1)
            perm_code = pid
        order_text = np.array(["|".join(self.labels[j] for j in s) for s in strings], dtype=object)
        inverse = np.argsort(strings, axis=1)
        position = inverse[perm_code, response]

        correct_idx = np.full(n_t, -1)
        for i, c in enumerate(correct_t):
            if c is not None:
                if c not in self.labels:
                    raise AnalysisError(f"correct_label {c!r} of trial row {i} is not one of the observer's labels",
                                        column="correct_label")
                correct_idx[i] = self.labels.index(c)

        trial_no = np.tile(np.arange(1, per + 1), P)
        rt = rng.lognormal(7.0, 0.35, N)
        rt_apex = None
        if "factor.motion" in trials.columns or "factor.rise_ms" in trials.columns:
            # a clip's answer waits for part of its rise; the time from the apex is empty when it came first
            _, _, apex_t = self._timeline(trials)
            apex = apex_t[tix]
            wait = self.timing.rt_wait if self.timing is not None else 0.0
            rt = np.where(np.isfinite(apex), rt + wait * np.nan_to_num(apex), rt)
            rt_apex = np.where(np.isfinite(apex) & (rt >= np.nan_to_num(apex)), rt - np.nan_to_num(apex), np.nan)
        onset = trial_no * 3000.0 + rng.uniform(0, 16.7, N)
        ratings = {}
        for name, model in self.ratings.items():
            noise = rng.normal(0.0, model.sd, N) if model.sd else np.zeros(N)
            if model.participant_sd:
                noise += rng.normal(0.0, model.participant_sd, P)[pid]
            offset = np.zeros(N)
            for e_name, off in model.by_emotion.items():
                if e_name in self.labels:
                    offset += np.where(emo == self.labels.index(e_name), float(off), 0.0)
            value = model.intercept + model.slope * x + offset + noise
            value = np.clip(np.round(value / model.step) * model.step, model.minimum, model.maximum)
            start = np.round(rng.uniform(model.minimum, model.maximum, N))
            ratings[name] = (value, start, rng.lognormal(7.3, 0.3, N))
        return Drawn(participant=pid, trial_row=tix, trial_no=trial_no, response=response,
                     correct=correct_idx[tix], is_correct=response == correct_idx[tix], button_code=perm_code,
                     button_orders=order_text, button_position=position, rt=rt, onset=onset, ratings=ratings,
                     rt_apex=rt_apex)
