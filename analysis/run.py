"""One entry point: :func:`analyse` runs every table that applies to a trial table, from one checked config.

:class:`AnalysisConfig` holds every setting (alpha, bootstrap size and seed, the screening criterion, the
psychometric function, the effects model...) and validates itself on creation, naming a bad key or value and
the valid ones; :meth:`AnalysisConfig.from_mapping` reads it from a protocol's ``[analysis]`` table.
:data:`TABLES` lists the tables by name, each with what it needs; :func:`analyse` runs those that apply
(a study without ratings has no rating tables: they are listed in ``skipped`` with the reason) and returns
an :class:`AnalysisResults`, which round-trips through JSON (:meth:`AnalysisResults.to_json`,
:meth:`AnalysisResults.from_json`) with every table exactly as it was.

``split_by`` (e.g. ``"condition"``) runs every table once per level and stacks the results under a leading
column of that name; a level listed in ``conditions`` without any test trial gets one row per table marked
not estimable.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
import pandas as pd

from stimuli.versions import facsim_version

from ._stats import choose
from .domain import domain_choices, domain_recognition
from .errors import AnalysisError
from .models.effects import METHODS as EFFECT_METHODS
from .models.effects import factor_effects
from .models.functions import FUNCTIONS
from .models.psychometric import METHODS as PSYCHOMETRIC_METHODS
from .models.psychometric import psychometric_fits, psychometric_points
from .results import from_jsonable, not_estimable, to_jsonable
from .scores.agreement import cohen_kappa, cohen_kappa_participants, fleiss_kappa
from .scores.confusion import confusion_matrix
from .scores.detection import signal_detection
from .scores.hits import hit_rates
from .scores.ratings import rating_means
from .scores.stimuli import MEASURES, stimulus_table
from .scores.unbiased import TESTS, unbiased_hit_rate_tests, unbiased_hit_rates
from .timing import (rise_points, rise_psychometric, rise_reason, timeline_reason, timing_confusion, timing_ratings,
                     timing_recognition, timing_rt, timing_unbiased)
from .trials import Trials, numeric_column, prepare_trials, rating_names, require_columns

__all__ = ["AnalysisConfig", "AnalysisResults", "Table", "TABLES", "PSYCHOMETRIC_OVER", "analyse"]

#: The factors a psychometric function may run over (``psychometric_over``) -> the tables it makes.
PSYCHOMETRIC_OVER = {"intensity": ("psychometric_fits", "psychometric_points"),
                     "rise_ms": ("psychometric_fits_by_rise", "psychometric_points_by_rise")}
_OVER_ALIASES = {"rise": "rise_ms", "factor.rise_ms": "rise_ms", "factor.intensity": "intensity"}


@dataclass(frozen=True)
class AnalysisConfig:
    """Every setting of an analysis, checked on creation (:class:`~analysis.errors.AnalysisError` names the
    bad one). Defaults: 95 % intervals, 2,000 participant resamples from seed 0, screening at recognition
    0.5, a logistic psychometric function fitted the Bayesian way (psignifit 4's priors) with a free lapse
    rate up to 0.1, over intensity and over rise time (``psychometric_over``: each where the data cross it),
    GEE factor effects."""

    alpha: float = 0.05
    n_boot: int = 2000
    seed: "int | None" = 0
    labels: "tuple[str, ...] | None" = None
    criterion: float = 0.5
    criterion_measure: str = "recognition"
    require_above_chance: bool = False
    test: str = "t"
    alternative: str = "greater"
    psychometric_function: str = "logistic"
    psychometric_method: str = "bayes"
    psychometric_over: "tuple[str, ...]" = tuple(PSYCHOMETRIC_OVER)
    lapse: "str | float" = "free"
    max_lapse: float = 0.1
    effects_method: str = "gee"
    factors: "tuple[str, ...] | None" = None
    interactions: tuple = ()
    reference: "Mapping[str, str] | None" = None
    tables: "tuple[str, ...] | None" = None
    split_by: "str | None" = None
    conditions: "tuple[str, ...] | None" = None

    def __post_init__(self):
        if not 0 < float(self.alpha) < 1:
            raise AnalysisError(f"alpha must lie in (0, 1), got {self.alpha}")
        if isinstance(self.n_boot, bool) or int(self.n_boot) != self.n_boot or self.n_boot < 0:
            raise AnalysisError(f"n_boot must be a whole number >= 0, got {self.n_boot}")
        if not 0 <= float(self.criterion) <= 1:
            raise AnalysisError(f"criterion must lie in 0..1, got {self.criterion}")
        set_ = object.__setattr__
        set_(self, "criterion_measure", choose("criterion_measure", self.criterion_measure, MEASURES))
        set_(self, "test", choose("test", self.test, TESTS))
        set_(self, "alternative", choose("alternative", self.alternative, ("greater", "two-sided", "less")))
        set_(self, "psychometric_function", choose("psychometric_function", self.psychometric_function,
                                                   tuple(FUNCTIONS)))
        set_(self, "psychometric_method", choose("psychometric_method", self.psychometric_method,
                                                 tuple(PSYCHOMETRIC_METHODS)))
        set_(self, "effects_method", choose("effects_method", self.effects_method, tuple(EFFECT_METHODS)))
        if self.lapse != "free" and not (isinstance(self.lapse, (int, float)) and 0 <= self.lapse < 1):
            raise AnalysisError(f"lapse must be 'free' or a rate in 0..1, got {self.lapse!r}")
        for name in ("labels", "factors", "tables", "conditions"):
            value = getattr(self, name)
            if value is not None:
                if isinstance(value, str):
                    raise AnalysisError(f"{name} must be a list of names, got the string {value!r}")
                set_(self, name, tuple(str(v) for v in value))
        if isinstance(self.psychometric_over, str):
            raise AnalysisError(f"psychometric_over must be a list of factors, got the string "
                                f"{self.psychometric_over!r}")
        set_(self, "psychometric_over", tuple(
            choose("psychometric_over", _OVER_ALIASES.get(str(v).lower(), str(v)), tuple(PSYCHOMETRIC_OVER))
            for v in self.psychometric_over))
        set_(self, "interactions", tuple(tuple(p) for p in self.interactions))
        for pair in self.interactions:
            if len(pair) != 2:
                raise AnalysisError(f"an interaction is a pair of factors, got {list(pair)}")
        if self.tables is not None:
            for name in self.tables:
                choose("table", name, tuple(TABLES))

    @classmethod
    def from_mapping(cls, settings: "Mapping[str, Any] | None") -> "AnalysisConfig":
        """A config from a mapping (e.g. a protocol's ``[analysis]`` table); an unknown key is an error that
        lists the valid ones."""
        settings = dict(settings or {})
        valid = [f.name for f in fields(cls)]
        for key in settings:
            if key not in valid:
                raise AnalysisError(f"unknown analysis setting {key!r}; valid settings: {', '.join(valid)}")
        return cls(**settings)

    def to_dict(self) -> dict:
        """The settings as JSON-able values."""
        out = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in out.items()}


@dataclass(frozen=True)
class Table:
    """One table of :data:`TABLES`: ``run(trials, config)`` makes it; ``applies(trials)`` says why it does
    not apply (a reason) or ``""``."""

    run: Callable[[Trials, AnalysisConfig], pd.DataFrame]
    applies: Callable[[Trials], str]
    description: str


def _always(t: Trials) -> str:
    return ""


def _scored(t: Trials) -> str:
    return "" if t.scored.any() else "no answered face has a correct label"


def _has_intensity(t: Trials) -> str:
    if "factor.intensity" not in t.frame.columns:
        return "the trial table has no factor.intensity column"
    x = numeric_column(t.frame, "factor.intensity", "the psychometric tables")
    return "" if (np.isfinite(x) & t.scored).any() else "no scored face has an intensity"


def _several_levels(t: Trials) -> str:
    reason = _has_intensity(t)
    if reason:
        return reason
    x = numeric_column(t.frame, "factor.intensity", "the psychometric tables")
    emo = t.intended[t.scored & np.isfinite(x)]
    xs = x[t.scored & np.isfinite(x)]
    levels = pd.DataFrame({"e": emo, "x": xs}).groupby("e")["x"].nunique()
    return "" if (levels >= 2).any() else "no emotion was shown at two or more intensities"


def _has_ratings(t: Trials) -> str:
    return "" if rating_names(t.frame) else "the trial table has no rating.<name> columns"


def _has_rt(t: Trials) -> str:
    return "" if "rt_ms" in t.frame.columns or "rt" in t.frame.columns else "the trial table has no rt_ms column"


def _has_map(t: Trials) -> str:
    if "factor.map_x" not in t.frame.columns or "factor.map_y" not in t.frame.columns:
        return "the trial table has no factor.map_x / factor.map_y columns"
    x = numeric_column(t.frame, "factor.map_x", "the domain-map tables")
    return "" if np.isfinite(x).any() else "no domain-map face was shown"


TABLES: dict[str, Table] = {
    "hit_rates": Table(lambda t, c: hit_rates(t, alpha=c.alpha), _scored, "raw hit rate per emotion (Wilson)"),
    "hit_rates_by_intensity": Table(lambda t, c: hit_rates(t, by="factor.intensity", alpha=c.alpha),
                                    lambda t: _scored(t) or _has_intensity(t), "raw hit rate per emotion and level"),
    "confusion": Table(lambda t, c: confusion_matrix(t), _scored, "confusion matrix, counts and row proportions"),
    "unbiased_hit_rates": Table(lambda t, c: unbiased_hit_rates(t, alpha=c.alpha, n_boot=c.n_boot, seed=c.seed),
                                _scored, "Wagner's Hu, participant mean and pooled"),
    "unbiased_hit_rate_tests": Table(lambda t, c: unbiased_hit_rate_tests(t, test=c.test, alternative=c.alternative,
                                                                          alpha=c.alpha),
                                     _scored, "Hu against chance, arcsine, Holm"),
    "signal_detection": Table(lambda t, c: signal_detection(t, alpha=c.alpha, n_boot=c.n_boot, seed=c.seed),
                              _scored, "d' and c, log-linear"),
    "cohen_kappa": Table(lambda t, c: cohen_kappa(t, alpha=c.alpha, n_boot=c.n_boot, seed=c.seed), _scored,
                         "Cohen's kappa, participants vs intended labels"),
    "cohen_kappa_participants": Table(lambda t, c: cohen_kappa_participants(t), _scored,
                                      "Cohen's kappa of each participant"),
    "fleiss_kappa": Table(lambda t, c: fleiss_kappa(t, alpha=c.alpha, n_boot=c.n_boot, seed=c.seed), _always,
                          "Fleiss' kappa across participants over stimuli"),
    "ratings_by_emotion": Table(lambda t, c: rating_means(t, by=("emotion",), alpha=c.alpha), _has_ratings,
                                "mean ratings per emotion"),
    "ratings_by_level": Table(lambda t, c: rating_means(t, by=("emotion", "factor.intensity"), alpha=c.alpha),
                              lambda t: _has_ratings(t) or ("" if "factor.intensity" in t.frame.columns else
                                                            "the trial table has no factor.intensity column"),
                              "mean ratings per emotion and intensity level"),
    "stimuli": Table(lambda t, c: stimulus_table(t, criterion=c.criterion, measure=c.criterion_measure,
                                                 require_above_chance=c.require_above_chance, alpha=c.alpha),
                     _always, "per-stimulus recognition, Hu, ratings, flags"),
    "psychometric_fits": Table(lambda t, c: psychometric_fits(t, method=c.psychometric_method,
                                                              function=c.psychometric_function, lapse=c.lapse,
                                                              max_lapse=c.max_lapse, alpha=c.alpha,
                                                              n_boot=c.n_boot, seed=c.seed),
                               _several_levels, "psychometric functions, threshold and slope"),
    "psychometric_points": Table(lambda t, c: psychometric_points(t, alpha=c.alpha), _has_intensity,
                                 "observed recognition per emotion and intensity"),
    "factor_effects": Table(lambda t, c: factor_effects(t, factors=c.factors, interactions=c.interactions,
                                                        reference=c.reference, method=c.effects_method,
                                                        alpha=c.alpha), _scored, "factor effects on recognition"),
    "domain_choices": Table(lambda t, c: domain_choices(t, alpha=c.alpha), _has_map,
                            "choice proportions per domain-map point"),
    "domain_recognition": Table(lambda t, c: domain_recognition(t, alpha=c.alpha), _has_map,
                                "dominant-pole recognition per domain-map point"),
    "timing_recognition": Table(lambda t, c: timing_recognition(t, alpha=c.alpha), timeline_reason,
                                "raw hit rate per emotion, motion and rise time"),
    "timing_unbiased": Table(lambda t, c: timing_unbiased(t, alpha=c.alpha, n_boot=c.n_boot, seed=c.seed),
                             timeline_reason, "Wagner's Hu per motion and rise time"),
    "timing_confusion": Table(lambda t, c: timing_confusion(t), timeline_reason,
                              "confusion matrix per motion and rise time"),
    "timing_ratings": Table(lambda t, c: timing_ratings(t, alpha=c.alpha),
                            lambda t: timeline_reason(t) or _has_ratings(t),
                            "mean ratings per emotion, motion and rise time"),
    "timing_rt": Table(lambda t, c: timing_rt(t), lambda t: timeline_reason(t) or _has_rt(t),
                       "response times from onset and from apex per emotion, motion and rise time"),
    "psychometric_fits_by_rise": Table(lambda t, c: rise_psychometric(t, method=c.psychometric_method,
                                                                      function=c.psychometric_function, lapse=c.lapse,
                                                                      max_lapse=c.max_lapse, alpha=c.alpha,
                                                                      n_boot=c.n_boot, seed=c.seed),
                                       rise_reason, "psychometric functions of rise time"),
    "psychometric_points_by_rise": Table(lambda t, c: rise_points(t, alpha=c.alpha), rise_reason,
                                         "observed recognition per emotion and rise time"),
}


def _over_reason(name: str, config: "AnalysisConfig") -> str:
    """Why a psychometric table is not made under ``config.psychometric_over`` (``""`` when it may be)."""
    for factor, names in PSYCHOMETRIC_OVER.items():
        if name in names and factor not in config.psychometric_over:
            return f"[analysis] psychometric_over does not list {factor}"
    return ""


@dataclass
class AnalysisResults:
    """The tables of one analysis (name -> DataFrame), the config, what was skipped and why, and the
    provenance (protocol hashes, software version, counts)."""

    tables: dict[str, pd.DataFrame]
    config: dict
    skipped: dict[str, str] = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> pd.DataFrame:
        return self.tables[name]

    def to_json(self) -> str:
        """Everything as a JSON text (tables via :func:`analysis.results.to_jsonable`)."""
        return json.dumps({"config": self.config, "skipped": self.skipped, "provenance": self.provenance,
                           "tables": {k: to_jsonable(v) for k, v in self.tables.items()}}, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> "AnalysisResults":
        obj = json.loads(text)
        return cls(tables={k: from_jsonable(v) for k, v in obj["tables"].items()}, config=obj["config"],
                   skipped=obj.get("skipped", {}), provenance=obj.get("provenance", {}))


def analyse(trials: pd.DataFrame, *, manifest=None, config: "AnalysisConfig | Mapping | None" = None,
            **settings) -> AnalysisResults:
    """Run every table of :data:`TABLES` that applies (or those of ``config.tables``) on the test rows of
    ``trials`` (the tidy trial table after exclusions). ``manifest``: a manifest DataFrame or ids; every
    stimulus id must be in it. ``config`` (or keyword settings) as :class:`AnalysisConfig`.
    Raises :class:`~analysis.errors.AnalysisError` for a table the analysis cannot read."""
    if config is None:
        config = AnalysisConfig.from_mapping(settings)
    elif isinstance(config, Mapping):
        config = AnalysisConfig.from_mapping({**config, **settings})
    elif settings:
        config = AnalysisConfig.from_mapping({**config.to_dict(), **settings})
    t = prepare_trials(trials, labels=config.labels, manifest=manifest)
    names = list(config.tables or TABLES)
    tables: dict[str, pd.DataFrame] = {}
    skipped: dict[str, str] = {}
    if config.split_by is None:
        for name in names:
            reason = _over_reason(name, config) or TABLES[name].applies(t)
            if reason:
                skipped[name] = reason
            else:
                tables[name] = TABLES[name].run(t, config)
    else:
        tables, skipped = _split(t, config, names)
    hashes = sorted(map(str, t.frame["protocol_hash"].dropna().unique())) if "protocol_hash" in t.frame else []
    studies = sorted(map(str, t.frame["study"].dropna().unique())) if "study" in t.frame else []
    provenance = {"facsim_version": facsim_version(), "protocol_hashes": hashes, "studies": studies,
                  "n_rows": int(len(trials)), "n_test_rows": int(len(t.frame)),
                  "n_participants": t.n_participants, "n_stimuli": len(t.stimuli), "labels": list(t.labels),
                  "n_no_response": t.n_no_response}
    return AnalysisResults(tables=tables, config=config.to_dict(), skipped=skipped, provenance=provenance)


def _split(t: Trials, config: AnalysisConfig, names: Sequence[str]):
    column = config.split_by
    if column not in t.frame.columns:
            require_columns(t.frame, [column], "split_by")
    values = t.frame[column].astype("string").fillna("")
    levels = list(config.conditions) if config.conditions is not None else sorted(values.unique())
    parts: dict[str, list[pd.DataFrame]] = {n: [] for n in names}
    skipped: dict[str, str] = {}
    for level in levels:
        rows = (values == level).to_numpy()
        for name in names:
            if not rows.any():
                part = pd.DataFrame([{"estimable": False, "note": not_estimable(
                    f"no test trials in {column} {level!r}")}])
            else:
                sub = prepare_trials(t.frame[rows], labels=t.labels)
                reason = _over_reason(name, config) or TABLES[name].applies(sub)
                if reason:
                    skipped[f"{name} [{column}={level}]"] = reason
                    continue
                part = TABLES[name].run(sub, config)
            if column in part.columns:  # a table that lists the factors (the per-stimulus table) has it already
                part = part.drop(columns=column)
            part.insert(0, column, level)
            parts[name].append(part)
    tables = {}
    for name, frames in parts.items():
        if frames:
            tables[name] = pd.concat(frames, ignore_index=True)
    return tables, skipped
