"""Observer files: a simulated population of participants written as TOML, for ``facsim simulate``.

An observer file says how simulated participants answer a study's faces: how well they recognise each emotion
as a function of intensity, which wrong labels they choose, how fast they answer, how they rate, how much they
differ from each other and how often they pass an attention check. ``protocols/observers/default.toml`` is the
documented example (and the default); every key is optional except ``facsim_observer``::

    facsim_observer = 1                 # the format version (required)
    name = "default"                    # shown in messages
    description = "..."
    function = "logistic"               # the shape of F: logistic or weibull (analysis.models.functions)

    [emotions.happiness]                # one table per emotion a face can show
    threshold = 0.15                    # the intensity (blend weight) where F = 0.5
    slope = 2.5                         # dF/dx at the threshold, per unit intensity, > 0
    lapse = 0.03                        # errors at full visibility, 0 <= lapse < 1 - 1/k
    [emotions.neutral]                  # a face without intensity: a fixed probability correct
    p_correct = 0.8

    [confusions]                        # how errors spread over the wrong labels
    other = 1.0                         # the weight of every pair not listed (>= 0)
    [confusions.fear]                   # a face of fear, answered wrongly, is called ...
    surprise = 8.0                      # ... surprise 8 times as often as a label of weight 1

    [participants]                      # per-participant variation (normal, sd; 0 = none)
    threshold_sd = 0.05                 # added to every threshold (one draw per participant and emotion)
    log_slope_sd = 0.15                 # added to log(slope)
    logit_sd = 0.3                      # added to the log-odds of every correct answer
    rt_sd = 0.15                        # log-scale sd of a participant's speed (a factor on the base RT)

    [stimuli]
    logit_sd = 0.0                      # per-stimulus log-odds offsets, shared by all participants

    [rt]                                # response time from the face's onset, whole ms
    distribution = "exgaussian"         # exgaussian: normal(mu, sigma) + exponential(tau); lognormal:
    mu = 700                            #   exp(normal(log(mu), sigma)): mu the median (ms), sigma log-scale
    sigma = 120
    tau = 350
    intensity = -250                    # ms per unit intensity (stronger faces are answered faster)
    error = 150                         # ms added to a wrong answer
    minimum = 250                       # the shortest RT
    [rt.shift]                          # ms added per emotion seen
    happiness = -120

    [ratings.default]                   # every rating of the protocol without its own table
    intercept = 0.15                    # in units of the scale's range: 0 = its minimum, 1 = its maximum
    slope = 0.65                        # per unit intensity
    sd = 0.10                           # trial noise
    participant_sd = 0.05               # one offset per participant
    rt_ms = 1400                        # median time to answer the rating (lognormal)
    rt_sigma = 0.3
    [ratings.default.by_emotion]        # added per emotion seen
    happiness = 0.05
    [ratings.intensity]                 # a rating named "intensity" (same keys)

    [attention]
    pass_probability = 0.97             # an attention check gets the instructed label; else another one

    [free_text]
    probability = 0.9                   # a free-text question gets the chosen label's word; else nothing

    [demographics]                      # the optional demographic questions (age; choices at random)
    age_mean = 30
    age_sd = 9
    age_min = 18
    age_max = 75

    [effects.tints]                     # log-odds added to a correct answer for a factor level (as text)
    "anger-flush:1@expression" = 0.4

    [timing]                            # a clip's timeline (analysis.simulate.observer.Timing); absent: none
    dynamic_logit = 0.3                 # log-odds added to a correct answer to a clip (factor.motion dynamic)
    reference_ms = 500                  # the rise time at which rise_logits add nothing
    rt_wait = 0.6                       # a clip's answer waits for this share of the time to its apex (0..1)
    [timing.rise_logits]                # log-odds per second of rise time, per emotion (Kamachi et al. 2001)
    sadness = 1.5                       # better when slow
    disgust = -1.5                      # better when fast

A value of a rating is ``min + (max - min) * clip(intercept + slope * intensity + by_emotion[e] + participant
offset + noise, 0, 1)``, rounded to a whole point (a Likert scale's min..max is 1..points). Answers to a
face of emotion ``e`` at intensity ``x``: label ``e`` with probability ``psi(x) = 1/k + (1 - 1/k - lapse)
F(x)`` (k the labels offered), another label ``j`` with probability ``(1 - psi) w_ej / sum_l w_el`` (the
confusion weights of row e, listed or ``other``). A domain-map point or morph is seen as one of its
components, as in :class:`~analysis.simulate.Observer`.

:func:`load_observer` reads and checks a file: every problem at once, each as ``FILE: key.path: message``
(an unknown key gets a "did you mean"), as an :class:`ObserverFileError`.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stimuli.errors import FacsimError

from ..models.functions import FUNCTIONS
from .observer import Observer, Psychometric, Rating, Timing

__all__ = ["ObserverFile", "ObserverFileError", "RTModel", "RatingModel", "load_observer", "parse_observer",
           "DEFAULT_OBSERVER", "FORMAT_VERSION", "OTHER"]

#: The version this facsim reads (``facsim_observer = 1``).
FORMAT_VERSION = 1
#: The default observer file.
DEFAULT_OBSERVER = Path(__file__).resolve().parents[2] / "protocols" / "observers" / "default.toml"
#: The name of the weight of every confusion pair not listed.
OTHER = "other"
#: The rating table used for a rating without its own.
DEFAULT_RATING = "default"
RT_DISTRIBUTIONS = ("exgaussian", "lognormal")


class ObserverFileError(FacsimError, ValueError):
    """An observer file that cannot be used; ``problems`` lists every ``FILE: key: message``."""

    def __init__(self, problems: Sequence[str]):
        self.problems = list(problems)
        text = self.problems[0] if len(self.problems) == 1 else (
            f"{len(self.problems)} problems in the observer file:\n  " + "\n  ".join(self.problems))
        super().__init__(text)


@dataclass(frozen=True)
class RTModel:
    """Response times (whole ms from the face's onset): a base draw from ``distribution`` (``exgaussian``:
    normal(mu, sigma) + exponential(tau); ``lognormal``: median ``mu``, log-scale ``sigma``), times the
    participant's speed factor, plus ``shift[emotion]``, ``intensity`` ms per unit intensity and ``error`` ms
    for a wrong answer; never below ``minimum``."""

    distribution: str = "exgaussian"
    mu: float = 700.0
    sigma: float = 120.0
    tau: float = 350.0
    intensity: float = -250.0
    error: float = 150.0
    minimum: float = 250.0
    shift: Mapping[str, float] = field(default_factory=dict)

    def base(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` base draws (ms), two arrays' worth of ``rng`` (normal, then exponential) for exgaussian."""
        if self.distribution == "lognormal":
            return np.exp(rng.normal(math.log(self.mu), self.sigma, n))
        return rng.normal(self.mu, self.sigma, n) + (rng.exponential(self.tau, n) if self.tau > 0 else 0.0)

    def mean_base(self) -> float:
        """The expected base draw (ms)."""
        if self.distribution == "lognormal":
            return self.mu * math.exp(self.sigma ** 2 / 2)
        return self.mu + self.tau


@dataclass(frozen=True)
class RatingModel:
    """A rating in units of its scale's range (see the module docstring)."""

    intercept: float = 0.15
    slope: float = 0.65
    sd: float = 0.10
    participant_sd: float = 0.05
    rt_ms: float = 1400.0
    rt_sigma: float = 0.3
    by_emotion: Mapping[str, float] = field(default_factory=dict)

    def fraction(self, emotion: str, intensity: float) -> float:
        """The expected position on the scale (0..1, before noise and clipping)."""
        return self.intercept + self.slope * intensity + float(self.by_emotion.get(emotion, 0.0))

    def on_scale(self, minimum: float, maximum: float) -> Rating:
        """The same model as an :class:`~analysis.simulate.Rating` in the units of a ``minimum..maximum``
        scale (its ``mean`` is the analytic truth before rounding and clipping)."""
        span = float(maximum) - float(minimum)
        return Rating(intercept=float(minimum) + span * self.intercept, slope=span * self.slope, sd=span * self.sd,
                      participant_sd=span * self.participant_sd, minimum=float(minimum), maximum=float(maximum),
                      by_emotion={e: span * v for e, v in self.by_emotion.items()})


@dataclass(frozen=True)
class ObserverFile:
    """A checked observer file (:func:`load_observer`). :meth:`observer` makes the
    :class:`~analysis.simulate.Observer` of a study's labels."""

    source: str
    name: str
    description: str
    function: str
    emotions: Mapping[str, "Psychometric | float"]
    confusions: Mapping[str, Mapping[str, float]]
    other_weight: float
    threshold_sd: float
    log_slope_sd: float
    logit_sd: float
    rt_sd: float
    stimulus_logit_sd: float
    rt: RTModel
    ratings: Mapping[str, RatingModel]
    attention_pass: float
    free_text_probability: float
    demographics: Mapping[str, float]
    effects: Mapping[str, Mapping[str, float]]
    timing: "Timing | None" = None

    def error_matrix(self, labels: Sequence[str]) -> np.ndarray:
        """The ``(k, k)`` confusion weights over ``labels`` (diagonal 0): listed pairs, ``other`` elsewhere; a
        row whose weights are all 0 falls back to uniform."""
        k = len(labels)
        m = np.full((k, k), float(self.other_weight))
        for i, e in enumerate(labels):
            for j, lab in enumerate(labels):
                if lab in self.confusions.get(e, {}):
                    m[i, j] = float(self.confusions[e][lab])
        np.fill_diagonal(m, 0.0)
        for i in range(k):
            if m[i].sum() == 0:
                m[i] = 1.0
                m[i, i] = 0.0
        return m

    def observer(self, labels: Sequence[str], shown: "Sequence[str] | None" = None) -> Observer:
        """The :class:`~analysis.simulate.Observer` answering among ``labels`` (guess rate 1/k), with this file's
        psychometric functions, confusions, variation and effects. ``shown``: the emotions the faces show;
        one without an ``[emotions.NAME]`` table is an :class:`ObserverFileError` naming the key."""
        labels = [str(lab) for lab in labels]
        missing = [e for e in (shown or ()) if e not in self.emotions]
        if missing:
            raise ObserverFileError([f"{self.source}: emotions.{e}: the study shows {e} faces, and the observer "
                                     f"file has no [emotions.{e}] table (it has "
                                     f"{', '.join(self.emotions) or 'none'})" for e in missing])
        k = len(labels)
        problems = []
        for e in labels:
            spec = self.emotions.get(e)
            if isinstance(spec, Psychometric) and spec.lapse >= 1 - 1 / k:
                problems.append(f"{self.source}: emotions.{e}.lapse: {spec.lapse:g} leaves no room above the "
                                f"guess rate 1/{k} of this study's {k} labels (it must be below {1 - 1 / k:.3g})")
        if problems:
            raise ObserverFileError(problems)
        emotions = {e: spec for e, spec in self.emotions.items() if e in labels}
        effects = {f"factor.{name}": dict(levels) for name, levels in self.effects.items()}
        return Observer(labels, emotions, errors=self.error_matrix(labels), function=self.function,
                        threshold_sd=self.threshold_sd, log_slope_sd=self.log_slope_sd,
                        participant_logit_sd=self.logit_sd, stimulus_logit_sd=self.stimulus_logit_sd,
                        effects=effects, timing=self.timing)

    def rating(self, name: str) -> RatingModel:
        """The model of rating ``name``: its own table, else ``[ratings.default]``, else the built-in one."""
        return self.ratings.get(name) or self.ratings.get(DEFAULT_RATING) or RatingModel()


# ------------------------------------------------------------------------------------------------ checking

_TOP = ("facsim_observer", "name", "description", "function", "emotions", "confusions", "participants", "stimuli",
        "rt", "ratings", "attention", "free_text", "demographics", "effects", "timing")
_TIMING = ("dynamic_logit", "reference_ms", "rt_wait", "rise_logits")
_PSYCHOMETRIC = ("threshold", "slope", "lapse")
_FIXED = ("p_correct",)
_PARTICIPANTS = ("threshold_sd", "log_slope_sd", "logit_sd", "rt_sd")
_STIMULI = ("logit_sd",)
_RT = ("distribution", "mu", "sigma", "tau", "intensity", "error", "minimum", "shift")
_RATING = ("intercept", "slope", "sd", "participant_sd", "rt_ms", "rt_sigma", "by_emotion")
_ATTENTION = ("pass_probability",)
_FREE_TEXT = ("probability",)
_DEMOGRAPHICS = ("age_mean", "age_sd", "age_min", "age_max")
_DEMOGRAPHIC_DEFAULTS = {"age_mean": 30.0, "age_sd": 9.0, "age_min": 18.0, "age_max": 75.0}


class _Checker:
    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []

    def bad(self, key: str, message: str) -> None:
        self.problems.append(f"{self.source}: {key}: {message}" if key else f"{self.source}: {message}")

    def table(self, value: Any, key: str, allowed: "Sequence[str] | None" = None) -> dict:
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            self.bad(key, f"must be a table, got {_type(value)}")
            return {}
        if allowed is not None:
            for name in value:
                if name not in allowed:
                    close = difflib.get_close_matches(str(name), allowed, n=1, cutoff=0.6)
                    hint = f"; did you mean {close[0]!r}?" if close else ""
                    self.bad(_join(key, name), f"unknown key{hint} (valid keys: {', '.join(allowed)})")
        return dict(value)

    def number(self, table: Mapping, name: str, key: str, default: float, *, low: float | None = None,
               high: float | None = None, low_open: bool = False, high_open: bool = False) -> float:
        if name not in table:
            return default
        value = table[name]
        where = _join(key, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.bad(where, f"must be a finite number, got {_show(value)}")
            return default
        value = float(value)
        if low is not None and (value <= low if low_open else value < low):
            self.bad(where, f"must be {'>' if low_open else '>='} {low:g}, got {value:g}")
            return default
        if high is not None and (value >= high if high_open else value > high):
            self.bad(where, f"must be {'<' if high_open else '<='} {high:g}, got {value:g}")
            return default
        return value

    def text(self, table: Mapping, name: str, key: str, default: str) -> str:
        if name not in table:
            return default
        value = table[name]
        if not isinstance(value, str):
            self.bad(_join(key, name), f"must be a string, got {_show(value)}")
            return default
        return value

    def weights(self, value: Any, key: str, *, low: float | None = 0.0) -> dict[str, float]:
        out = {}
        for name, v in self.table(value, key).items():
            where = _join(key, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                self.bad(where, f"must be a finite number, got {_show(v)}")
            elif low is not None and v < low:
                self.bad(where, f"must be >= {low:g}, got {v:g}")
            else:
                out[str(name)] = float(v)
        return out


def _join(key: str, name: object) -> str:
    name = str(name)
    bare = name.replace("_", "").replace("-", "").isalnum()
    part = name if bare else f'"{name}"'
    return f"{key}.{part}" if key else part


def _type(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    return type(value).__name__


def _show(value: Any) -> str:
    return f"{_type(value)} ({value!r})" if not isinstance(value, (Mapping, list)) else _type(value)


def parse_observer(data: Mapping, source: str = "<observer>") -> ObserverFile:
    """An :class:`ObserverFile` from parsed TOML ``data`` (see the module docstring); every problem at once
    as an :class:`ObserverFileError`."""
    c = _Checker(source)
    top = c.table(data, "", _TOP)
    version = top.get("facsim_observer")
    if version is None:
        c.bad("facsim_observer", f"missing: an observer file starts with facsim_observer = {FORMAT_VERSION}")
    elif isinstance(version, bool) or version != FORMAT_VERSION:
        c.bad("facsim_observer", f"this facsim reads version {FORMAT_VERSION}, got {_show(version)}")
    name = c.text(top, "name", "", Path(source).stem)
    description = c.text(top, "description", "", "")
    function = c.text(top, "function", "", "logistic").lower()
    if function not in FUNCTIONS:
        c.bad("function", f"unknown psychometric function {function!r}; valid values: {', '.join(FUNCTIONS)}")
        function = "logistic"

    emotions: dict[str, Psychometric | float] = {}
    for e, raw in c.table(top.get("emotions"), "emotions").items():
        key = _join("emotions", e)
        if not isinstance(raw, Mapping):
            c.bad(key, f"must be a table ([{key}] with threshold, slope, lapse or p_correct), got {_show(raw)}")
            continue
        if "p_correct" in raw:
            spec = c.table(raw, key, _FIXED)
            extra = [k for k in raw if k in _PSYCHOMETRIC]
            if extra:
                c.bad(_join(key, extra[0]), "give either p_correct or threshold/slope/lapse, not both")
            emotions[str(e)] = c.number(spec, "p_correct", key, 0.5, low=0.0, high=1.0)
            continue
        spec = c.table(raw, key, (*_PSYCHOMETRIC, *_FIXED))
        for need in ("threshold", "slope"):
            if need not in spec:
                c.bad(_join(key, need), "missing (or give p_correct for a face without intensity)")
        threshold = c.number(spec, "threshold", key, 0.5)
        slope = c.number(spec, "slope", key, 1.0, low=0.0, low_open=True)
        lapse = c.number(spec, "lapse", key, 0.0, low=0.0, high=1.0, high_open=True)
        if function == "weibull" and threshold <= 0:
            c.bad(_join(key, "threshold"), f"must be > 0 for a Weibull function, got {threshold:g}")
            threshold = 0.5
        emotions[str(e)] = Psychometric(threshold, slope, lapse)

    conf = c.table(top.get("confusions"), "confusions")
    other_weight = 1.0
    confusions: dict[str, dict[str, float]] = {}
    for e, row in conf.items():
        if e == OTHER:
            other_weight = c.number(conf, OTHER, "confusions", 1.0, low=0.0)
            continue
        key = _join("confusions", e)
        if not isinstance(row, Mapping):
            c.bad(key, f"must be a table of label = weight (or the number {OTHER} = weight), got {_show(row)}")
            continue
        confusions[str(e)] = c.weights(row, key)
        if str(e) in confusions[str(e)]:
            c.bad(_join(key, e), "a label's confusion with itself is meaningless: list only the wrong labels")

    part = c.table(top.get("participants"), "participants", _PARTICIPANTS)
    threshold_sd, log_slope_sd, logit_sd, rt_sd = (c.number(part, k, "participants", 0.0, low=0.0)
                                                   for k in _PARTICIPANTS)
    stim = c.table(top.get("stimuli"), "stimuli", _STIMULI)
    stimulus_logit_sd = c.number(stim, "logit_sd", "stimuli", 0.0, low=0.0)

    rt_t = c.table(top.get("rt"), "rt", _RT)
    dist = c.text(rt_t, "distribution", "rt", "exgaussian").lower()
    if dist not in RT_DISTRIBUTIONS:
        c.bad("rt.distribution", f"unknown distribution {dist!r}; valid values: {', '.join(RT_DISTRIBUTIONS)}")
        dist = "exgaussian"
    defaults = RTModel()
    rt = RTModel(
        distribution=dist,
        mu=c.number(rt_t, "mu", "rt", defaults.mu, low=0.0, low_open=True),
        sigma=c.number(rt_t, "sigma", "rt", defaults.sigma if dist == "exgaussian" else 0.3, low=0.0),
        tau=c.number(rt_t, "tau", "rt", defaults.tau if dist == "exgaussian" else 0.0, low=0.0),
        intensity=c.number(rt_t, "intensity", "rt", defaults.intensity),
        error=c.number(rt_t, "error", "rt", defaults.error),
        minimum=c.number(rt_t, "minimum", "rt", defaults.minimum, low=0.0),
        shift=c.weights(rt_t.get("shift"), "rt.shift", low=None))
    if dist == "lognormal" and "tau" in rt_t:
        c.bad("rt.tau", "a lognormal RT has no tau (mu is its median, sigma its log-scale sd)")

    ratings: dict[str, RatingModel] = {}
    for r_name, raw in c.table(top.get("ratings"), "ratings").items():
        key = _join("ratings", r_name)
        if not isinstance(raw, Mapping):
            c.bad(key, f"must be a table ([{key}] with intercept, slope, sd...), got {_show(raw)}")
            continue
        spec = c.table(raw, key, _RATING)
        d = RatingModel()
        ratings[str(r_name)] = RatingModel(
            intercept=c.number(spec, "intercept", key, d.intercept),
            slope=c.number(spec, "slope", key, d.slope),
            sd=c.number(spec, "sd", key, d.sd, low=0.0),
            participant_sd=c.number(spec, "participant_sd", key, d.participant_sd, low=0.0),
            rt_ms=c.number(spec, "rt_ms", key, d.rt_ms, low=0.0, low_open=True),
            rt_sigma=c.number(spec, "rt_sigma", key, d.rt_sigma, low=0.0),
            by_emotion=c.weights(spec.get("by_emotion"), _join(key, "by_emotion"), low=None))

    att = c.table(top.get("attention"), "attention", _ATTENTION)
    attention_pass = c.number(att, "pass_probability", "attention", 0.97, low=0.0, high=1.0)
    ft = c.table(top.get("free_text"), "free_text", _FREE_TEXT)
    free_text_probability = c.number(ft, "probability", "free_text", 0.9, low=0.0, high=1.0)
    dem = c.table(top.get("demographics"), "demographics", _DEMOGRAPHICS)
    demographics = {k: c.number(dem, k, "demographics", v, low=0.0) for k, v in _DEMOGRAPHIC_DEFAULTS.items()}
    if demographics["age_min"] > demographics["age_max"]:
        c.bad("demographics.age_min", f"must not exceed age_max ({demographics['age_max']:g}), got "
                                      f"{demographics['age_min']:g}")

    effects: dict[str, dict[str, float]] = {}
    for f_name, levels in c.table(top.get("effects"), "effects").items():
        key = _join("effects", f_name)
        if str(f_name).startswith("factor."):
            c.bad(key, f"name the factor without 'factor.': [effects.{str(f_name)[len('factor.'):]}]")
            continue
        if not isinstance(levels, Mapping):
            c.bad(key, f"must be a table of level = log-odds, got {_show(levels)}")
            continue
        effects[str(f_name)] = c.weights(levels, key, low=None)

    timing = None
    if "timing" in top:
        tt = c.table(top.get("timing"), "timing", _TIMING)
        d_t = Timing()
        timing = Timing(rise_logits=c.weights(tt["rise_logits"], "timing.rise_logits", low=None)
                        if "rise_logits" in tt else dict(d_t.rise_logits),
                        reference_ms=c.number(tt, "reference_ms", "timing", d_t.reference_ms, low=0.0),
                        dynamic_logit=c.number(tt, "dynamic_logit", "timing", d_t.dynamic_logit),
                        rt_wait=c.number(tt, "rt_wait", "timing", d_t.rt_wait, low=0.0, high=1.0))

    if c.problems:
        raise ObserverFileError(c.problems)
    return ObserverFile(source=source, name=name, description=description, function=function, emotions=emotions,
                        confusions=confusions, other_weight=other_weight, threshold_sd=threshold_sd,
                        log_slope_sd=log_slope_sd, logit_sd=logit_sd, rt_sd=rt_sd,
                        stimulus_logit_sd=stimulus_logit_sd, rt=rt, ratings=ratings, attention_pass=attention_pass,
                        free_text_probability=free_text_probability, demographics=demographics, effects=effects,
                        timing=timing)


def load_observer(path: "str | Path | None" = None) -> ObserverFile:
    """The observer file at ``path`` (default: :data:`DEFAULT_OBSERVER`), checked. :class:`ObserverFileError`
    for a missing or unreadable file, invalid TOML (with its line) or any problem of the format."""
    path = Path(path) if path is not None else DEFAULT_OBSERVER
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ObserverFileError([f"{source}: no such observer file"]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ObserverFileError([f"{source}: cannot read the observer file ({exc})"]) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ObserverFileError([f"{source}: not valid TOML: {exc}"]) from None
    return parse_observer(data, source)
