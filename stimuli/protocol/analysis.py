"""The analysis table of a protocol: ``[analysis]`` and ``[analysis.exclusions]``.

They say, before any data exist, how the study's records are to be scored: who and which trials are left out
(``[analysis.exclusions]``) and the settings of every score and model (``[analysis]``: interval level,
bootstrap size and seed, the stimulus-screening criterion, the psychometric function, the factor-effects
model...). Every key has a default, so a protocol without the table is analysed in one documented way; being
part of the protocol, the table is part of the protocol hash, so the analysis is preregistered with the
study (changing it after the data were collected makes a new protocol: ``facsim analyse --accept-hash``
admits the data of the earlier one, and the report says so).

``facsim analyse PROTOCOL --data EXPORT --stimuli DIR -o REPORT`` applies the exclusions
(:mod:`analysis.load`) and runs :func:`analysis.run.analyse` with these settings
(:class:`analysis.run.AnalysisConfig`; the names here are its field names). The value sets below are those
of the analysis's registries (:data:`analysis.models.functions.FUNCTIONS` and so on: a test keeps them
equal); this module imports nothing of the analysis, so validating a protocol does not load scipy.
"""

from __future__ import annotations

from typing import Annotated, Literal, Optional, Union

from pydantic import AfterValidator, Field, PlainValidator, model_validator

from ._base import Model, did_you_mean, name_text

__all__ = ["AnalysisSection", "ExclusionsSection", "SESSION_FLAGS", "EFFECT_FACTORS", "DEFAULT_EFFECT_FACTORS",
           "SPLITS", "TABLE_NAMES", "PSYCHOMETRIC_FACTORS", "FACTOR_ALIASES", "FUNCTIONS", "EFFECT_METHODS",
           "MEASURES", "TESTS", "ALTERNATIVES"]

#: Psychometric function shapes (:data:`analysis.models.functions.FUNCTIONS`).
FUNCTIONS = ("logistic", "weibull")
#: Factor-effects models (:data:`analysis.models.effects.METHODS`).
EFFECT_METHODS = ("gee", "bayes-mixed")
#: What the screening criterion applies to (:data:`analysis.scores.stimuli.MEASURES`).
MEASURES = ("recognition", "hu")
#: Tests of Hu against chance (:data:`analysis.scores.unbiased.TESTS`).
TESTS = ("t", "wilcoxon")
#: Their alternatives.
ALTERNATIVES = ("greater", "two-sided", "less")
#: The tables :func:`analysis.run.analyse` can make (:data:`analysis.run.TABLES`), in its order.
TABLE_NAMES = ("hit_rates", "hit_rates_by_intensity", "confusion", "unbiased_hit_rates", "unbiased_hit_rate_tests",
               "signal_detection", "cohen_kappa", "cohen_kappa_participants", "fleiss_kappa", "ratings_by_emotion",
               "ratings_by_level", "stimuli", "psychometric_fits", "psychometric_points", "factor_effects",
               "domain_choices", "domain_recognition", "timing_recognition", "timing_unbiased", "timing_confusion",
               "timing_ratings", "timing_rt", "psychometric_fits_by_rise", "psychometric_points_by_rise")
#: Stimulus factors a factor-effects model may take (the design's factor keys that are not the emotion x
#: intensity cells the model adjusts for).
EFFECT_FACTORS = ("skin", "tints", "recipes", "view", "light", "size", "background", "mask", "aus", "block",
                  "repetition", "identity", "motion", "rise_ms", "apex_ms", "offset_ms", "easing")
#: The factors modelled by default, where the design crosses two or more levels of them.
DEFAULT_EFFECT_FACTORS = ("skin", "tints", "recipes", "view", "identity", "motion", "rise_ms")
#: The timeline factors' names as a block spells them (``rise = [200, 500]``) -> the trial table's column name
#: after ``factor.`` (the column holds milliseconds): either spelling is accepted.
FACTOR_ALIASES = {"rise": "rise_ms", "apex": "apex_ms", "offset": "offset_ms"}
#: The factors a psychometric function may run over (``psychometric_over``): the expression's intensity (the
#: recipe's blend weight) and the clip's rise time (ms from neutral to apex).
PSYCHOMETRIC_FACTORS = ("intensity", "rise_ms")
#: What ``split_by`` can name besides a factor: the between-participant condition.
SPLITS = ("condition",)
#: The plausibility flags the study server sets on a session (:mod:`study.server.plausibility`), name ->
#: what it says; the export writes each as a ``flag_<name>`` column, and ``[analysis.exclusions] flags`` names
#: them. Here, below the study app, so that a protocol's exclusions are checked without loading it.
SESSION_FLAGS = {
    "too_fast_session": "the session was completed sooner after it opened than the plan's fixed durations "
                        "(fixation, masked faces, feedback) allow",
    "burst_submit": "a record reached the server sooner after the session opened than the fixed durations of "
                    "the plan up to its node allow (records posted all at once)",
    "clock_mismatch": "the client's record times cannot be right: records sent together span more time than "
                      "the session had existed on the server, or are closer together than the plan's fixed "
                      "durations between them",
    "rt_too_short": "response times no person produces: a masked trial answered before its buttons were "
                    "shown, or at least 10% of the trials answered within 100 ms of the face's onset",
    "display_mismatch": "at least 10% of the trials shown for a set time have no measured duration, or one "
                        "that does not match the time the plan asked for",
    "duplicate_fingerprint": "another session of the study, with another participant id, came from a browser "
                             "with the same fingerprint (user agent, screen, pixel ratio, time zone, language)",
}


def _effect_factor(value: object) -> str:
    name = name_text(value, "a factor name").lower()
    if name.startswith("factor."):
        name = name[len("factor."):]
    name = FACTOR_ALIASES.get(name, name)
    if name not in EFFECT_FACTORS:
        raise ValueError(f"unknown effects factor {name!r}; {did_you_mean(name, EFFECT_FACTORS)}valid values: "
                         f"{', '.join(EFFECT_FACTORS)}")
    return name


def _split(value: object) -> str:
    name = name_text(value, "split_by").lower()
    if name.startswith("factor."):
        name = name[len("factor."):]
    name = FACTOR_ALIASES.get(name, name)
    valid = (*SPLITS, "block", *EFFECT_FACTORS)
    if name not in valid:
        raise ValueError(f"unknown split_by {name!r}; {did_you_mean(name, valid)}valid values: {', '.join(valid)}")
    return name


def _unique(values: list) -> list:
    seen = set()
    for v in values:
        key = tuple(v) if isinstance(v, list) else v
        if key in seen:
            raise ValueError(f"{v!r} is listed twice")
        seen.add(key)
    return values


def _lapse(value: object) -> "str | float":
    if value == "free":
        return "free"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) < 1.0:
        raise ValueError(f"lapse is \"free\" (fitted in 0..max_lapse) or a fixed rate in 0..1 (below 1), got "
                         f"{value!r}")
    return float(value)


def _pair(values: list) -> list:
    if values[0] == values[1]:
        raise ValueError(f"an interaction is a pair of two different factors, got {values!r}")
    return values


def _flag_name(value: object) -> str:
    name = name_text(value, "a flag name").lower()
    if name.startswith("flag_"):
        name = name[len("flag_"):]
    if name not in SESSION_FLAGS:
        raise ValueError(f"unknown flag {name!r}; {did_you_mean(name, SESSION_FLAGS)}valid values: "
                         f"{', '.join(SESSION_FLAGS)}")
    return name


def _psychometric_factor(value: object) -> str:
    name = name_text(value, "psychometric_over").lower()
    if name.startswith("factor."):
        name = name[len("factor."):]
    name = FACTOR_ALIASES.get(name, name)
    if name not in PSYCHOMETRIC_FACTORS:
        raise ValueError(f"a psychometric function cannot run over {name!r}; "
                         f"{did_you_mean(name, PSYCHOMETRIC_FACTORS)}valid values: {', '.join(PSYCHOMETRIC_FACTORS)}")
    return name


FactorName = Annotated[str, AfterValidator(_effect_factor)]
TableName = Literal[TABLE_NAMES]


class ExclusionsSection(Model):
    """``[analysis.exclusions]``: who and which trials are left out before scoring, each reported with its
    reason and count (participants and trials) in the report.

    ===================== ============================================================== ==========
    key                   meaning                                                        default
    ===================== ============================================================== ==========
    exclude_simulated     leave out rows made by simulated participants                  true
                          (``simulated`` true: jsPsych's simulation mode, test runs)
    exclude_incomplete    leave out participants whose session is not ``complete``       true
    min_attention_pass    leave out participants who passed fewer than this share of     1.0
                          their attention checks (0..1; 1 = every check must be passed,
                          0 = none left out); participants without checks are kept
    rt_min_ms             leave out test trials answered faster than this (ms; 0: none)  150
    rt_max_ms             leave out test trials answered slower than this (ms; 0: no     30000
                          upper limit)
    flagged               leave out participants whose session has any plausibility      false
                          flag (a ``flag_<name>`` column true; :data:`SESSION_FLAGS`)
    flags                 leave out participants whose session has one of these flags,   ``[]``
                          e.g. ``["too_fast_session", "burst_submit"]``
    ===================== ============================================================== ==========

    Practice trials are never scored, nor are attention-check trials scored as recognition; the report counts
    them too. Participant exclusions are applied before trial exclusions, in the order of the table, and each
    participant or trial is counted once, at the first rule that leaves it out (the per-participant table of
    the report shows every rule that applies to each).
    """

    exclude_simulated: bool = True
    exclude_incomplete: bool = True
    min_attention_pass: Annotated[float, Field(ge=0.0, le=1.0)] = 1.0
    rt_min_ms: Annotated[float, Field(ge=0.0, le=60_000.0)] = 150.0
    rt_max_ms: Annotated[float, Field(ge=0.0, le=3_600_000.0)] = 30_000.0
    flagged: bool = False
    flags: Annotated[list[Annotated[str, AfterValidator(_flag_name)]], AfterValidator(_unique)] = Field(
        default_factory=list)

    @model_validator(mode="after")
    def _limits(self) -> "ExclusionsSection":
        if self.rt_max_ms and self.rt_max_ms <= self.rt_min_ms:
            raise ValueError(f"rt_max_ms ({self.rt_max_ms:g}) must exceed rt_min_ms ({self.rt_min_ms:g}), or be 0 "
                             "(no upper limit)")
        return self


class AnalysisSection(Model):
    """``[analysis]``: the settings of the scores and models (:class:`analysis.run.AnalysisConfig`) and the
    exclusions (:class:`ExclusionsSection`).

    ===================== ================================================================= ===============
    key                   meaning                                                           default
    ===================== ================================================================= ===============
    alpha                 1 - the interval level, and the level of every test                0.05
    n_boot                participant-bootstrap resamples (Hu, d', kappa, psychometric       2000
                          intervals; 0: no bootstrap intervals)
    seed                  the bootstrap's seed (an integer >= 0)                             0
    criterion             stimulus screening: flag a stimulus whose measure is below this    0.5
    criterion_measure     ``recognition`` (its hit rate) or ``hu`` (its share of Hu)         ``recognition``
    require_above_chance  also flag a stimulus not recognised above chance (binomial test)   false
    test                  test of Hu against chance: ``t`` (paired) or ``wilcoxon``          ``t``
    alternative           ``greater``, ``two-sided`` or ``less``                             ``greater``
    psychometric_function ``logistic`` or ``weibull``                                        ``logistic``
    psychometric_over     the factors psychometric functions run over, each where the data   both
                          cross it: ``intensity`` (``psychometric_fits``) and ``rise_ms``
                          (or ``rise``: the clip's rise time, ``psychometric_fits_by_rise``)
    lapse                 ``"free"`` (fitted in 0..max_lapse) or a fixed rate in 0..1        ``"free"``
    max_lapse             the largest lapse rate fitted                                      0.1
    effects_method        ``gee`` or ``bayes-mixed`` (factor effects on recognition)         ``gee``
    factors               factors of the effects model, e.g. ``["tints", "skin"]``           see below
    interactions          pairs of them, e.g. ``[["skin", "tints"]]``                        ``[]``
    reference             factor -> reference level, e.g. ``{ tints = "" }``                 first level
    tables                only these tables (names of :data:`TABLE_NAMES`)                   all that apply
    split_by              every table per level of ``condition`` or a factor                 none
    exclusions            :class:`ExclusionsSection`
    ===================== ================================================================= ===============

    ``factors`` absent: the factors among :data:`DEFAULT_EFFECT_FACTORS` (skin, tints, recipes, view, identity,
    motion, rise_ms) that the protocol's blocks cross at two or more levels; ``[]`` fits no effects model. The
    timeline factors are named as the trial table's columns (``rise_ms``, ``apex_ms``, ``offset_ms``) or as a
    block spells them (``rise``, ``apex``, ``offset``).
    """

    alpha: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.05
    n_boot: Annotated[int, Field(ge=0, le=100_000)] = 2000
    seed: Annotated[int, Field(ge=0, le=2 ** 63 - 1)] = 0
    criterion: Annotated[float, Field(ge=0.0, le=1.0)] = 0.5
    criterion_measure: Literal[MEASURES] = "recognition"
    require_above_chance: bool = False
    test: Literal[TESTS] = "t"
    alternative: Literal[ALTERNATIVES] = "greater"
    psychometric_function: Literal[FUNCTIONS] = "logistic"
    psychometric_over: Annotated[list[Annotated[str, AfterValidator(_psychometric_factor)]],
                                 AfterValidator(_unique)] = Field(default_factory=lambda: list(PSYCHOMETRIC_FACTORS))
    lapse: Annotated[Union[Literal["free"], float], PlainValidator(_lapse)] = "free"
    max_lapse: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.1
    effects_method: Literal[EFFECT_METHODS] = "gee"
    factors: Optional[Annotated[list[FactorName], AfterValidator(_unique)]] = None
    interactions: Annotated[list[Annotated[list[FactorName], Field(min_length=2, max_length=2),
                                           AfterValidator(_pair)]], AfterValidator(_unique)] = Field(
        default_factory=list)
    reference: dict[FactorName, Annotated[str, Field(max_length=200)]] = Field(default_factory=dict)
    tables: Optional[Annotated[list[TableName], Field(min_length=1), AfterValidator(_unique)]] = None
    split_by: Optional[Annotated[str, AfterValidator(_split)]] = None
    exclusions: ExclusionsSection = Field(default_factory=ExclusionsSection)

    @model_validator(mode="after")
    def _factors_known(self) -> "AnalysisSection":
        if self.factors is not None:
            for pair in self.interactions:
                for name in pair:
                    if name not in self.factors:
                        raise ValueError(f"interaction {pair!r} names {name!r}, which `factors` does not list")
            for name in self.reference:
                if name not in self.factors:
                    raise ValueError(f"`reference` names {name!r}, which `factors` does not list")
        return self
