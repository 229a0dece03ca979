"""The analysis of dynamic stimuli (issue 21): recognition, Hu, confusion, ratings and response times by motion
and rise time, psychometric functions of rise time, the simulated observer's dependence on timing recovered
from its own simulated rows, the ``[analysis]`` keys, and the report's Timing section."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
from scipy.special import logit

from analysis.errors import AnalysisError
from analysis.models.effects import factor_effects
from analysis.models.psychometric import psychometric_curve
from analysis.results import from_jsonable, is_not_estimable
from analysis.run import TABLES, AnalysisConfig, analyse
from analysis.simulate import Observer, Rating, factorial_trials
from analysis.simulate.observer import DEFAULT_RISE_LOGITS, Timing
from analysis.timing import (has_timeline, rise_points, rise_psychometric, timing_confusion, timing_ratings,
                             timing_recognition, timing_rt, timing_unbiased)

LABELS = ["anger", "disgust", "happiness", "sadness", "neutral"]
EMOTIONS = LABELS[:-1]
RISES = [200, 500, 1200]  # 1200 sorts before 200 as text: the levels must sort as numbers


def clip_trials(rises=RISES, static: bool = True, **extra) -> pd.DataFrame:
    """Every emotion as a clip at each rise time, and (``static``) as a still with an empty rise time."""
    dyn = factorial_trials(EMOTIONS, [1.0], neutral=False, factors={"motion": ["dynamic"], "rise_ms": list(rises),
                                                                      **extra})
    if not static:
        return dyn
    still = factorial_trials(EMOTIONS, [1.0], neutral=False, factors={"motion": ["static"], **extra})
    still["factor.rise_ms"] = np.nan
    return pd.concat([dyn, still[dyn.columns]], ignore_index=True)


def observer(timing: "Timing | None" = None, **kw) -> Observer:
    return Observer(LABELS, {e: 0.6 for e in EMOTIONS} | {"neutral": 0.8}, timing=timing or Timing(), **kw)


@pytest.fixture(scope="module")
def rows() -> pd.DataFrame:
    """300 typical participants answering every clip and still twice: 600 answers per emotion and level."""
    return observer().simulate(clip_trials(), 300, seed=11, repetitions=2)


def _truth(timing: Timing, emotion: str, rise_ms: float, p0: float = 0.6) -> float:
    """The log-odds of a correct label of a clip (NaN rise: a still) under ``timing``."""
    base = float(logit(p0))
    if not np.isfinite(rise_ms):
        return base
    return base + timing.dynamic_logit + timing.rise_logits.get(emotion, 0.0) * (rise_ms - timing.reference_ms) / 1000


def _by_rise(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` indexed by rise time, the stills at -1."""
    return table.set_index(table["rise_ms"].astype(float).fillna(-1.0))


# ------------------------------------------------------------------------------------------------ the observer
def test_the_simulated_rows_have_the_timeline_and_both_response_times(rows):
    assert {"factor.motion", "factor.rise_ms", "rt_ms", "rt_apex_ms"} <= set(rows.columns)
    from study.export.columns import RESPONSE  # the simulated rows keep the export's order of its columns
    shown = [c for c in rows.columns if c in RESPONSE]
    assert shown == list(RESPONSE) and shown.index("rt_apex_ms") > shown.index("rt_ms")
    dyn = rows[rows["factor.motion"] == "dynamic"]
    still = rows[rows["factor.motion"] == "static"]
    # from the apex = from the onset - the apex's onset (here the rise time: no per-AU delays)
    gap = (dyn["rt_ms"] - dyn["rt_apex_ms"]).astype(float)
    assert np.allclose(gap[dyn["rt_apex_ms"].notna()], dyn.loc[dyn["rt_apex_ms"].notna(), "factor.rise_ms"])
    assert still["rt_apex_ms"].isna().all() and still["factor.rise_ms"].isna().all()
    again = observer().simulate(clip_trials(), 300, seed=11, repetitions=2)
    pd.testing.assert_frame_equal(rows, again)


def test_the_apex_onset_of_the_manifest_is_used_and_early_answers_have_no_time_from_it():
    trials = clip_trials(rises=[3000], static=False)
    trials["clip.apex_onset_ms"] = 3150.0  # a delayed AU reaches its apex 150 ms after the rise
    out = observer(Timing(rt_wait=0.0)).simulate(trials, 20, seed=2)
    early = out["rt_ms"].astype(float) < 3150.0
    assert early.any() and out.loc[early, "rt_apex_ms"].isna().all()
    late = out[~early]
    assert np.allclose((late["rt_ms"] - late["rt_apex_ms"]).astype(float), 3150.0)
    rt = timing_rt(out)
    row = rt[rt["emotion"] == "(all)"].iloc[0]
    assert row["n_before_apex"] == early.sum() and row["n_apex"] + row["n_before_apex"] == row["n"] == len(out)


def test_a_timing_dependence_is_checked_and_needs_no_timeline_to_answer():
    with pytest.raises(AnalysisError, match="rt_wait"):
        Timing(rt_wait=1.5)
    with pytest.raises(AnalysisError, match="finite"):
        Timing(rise_logits={"sadness": float("nan")})
    with pytest.raises(AnalysisError, match="timing must be a Timing"):
        Observer(LABELS, {"anger": 0.5}, timing={"sadness": 1.0})
    pictures = factorial_trials(EMOTIONS, [1.0])  # no timeline columns: answered as without a dependence
    a = observer().simulate(pictures, 5, seed=3)
    b = Observer(LABELS, {e: 0.6 for e in EMOTIONS} | {"neutral": 0.8}).simulate(pictures, 5, seed=3)
    pd.testing.assert_frame_equal(a, b)
    assert a["rt_apex_ms"].isna().all()  # the export's column, empty for pictures


def test_the_expected_probabilities_follow_the_documented_formula():
    timing = Timing()
    trials = clip_trials()
    probs = observer(timing).response_probabilities(trials)
    for i, row in trials.iterrows():
        e = row["factor.expression"]
        expected = 1 / (1 + np.exp(-_truth(timing, e, float(row["factor.rise_ms"]))))
        assert probs[i, LABELS.index(e)] == pytest.approx(expected), (e, row["factor.rise_ms"])
    assert DEFAULT_RISE_LOGITS["sadness"] > 0 > DEFAULT_RISE_LOGITS["disgust"]


# ------------------------------------------------------------------------------------------------ recovered
def test_recognition_by_rise_recovers_the_direction_and_size(rows):
    rec = timing_recognition(rows)
    dyn = rec[rec["motion"] == "dynamic"]
    assert list(dyn[dyn["emotion"] == "sadness"]["rise_ms"]) == [200.0, 500.0, 1200.0]
    assert list(dict.fromkeys(rec["motion"])) == ["dynamic", "static"]
    timing = Timing()
    for emotion in EMOTIONS:
        mine = _by_rise(rec[rec["emotion"] == emotion])["estimate"]
        slow_fast = logit(mine[1200.0]) - logit(mine[200.0])
        truth = _truth(timing, emotion, 1200) - _truth(timing, emotion, 200)
        assert slow_fast == pytest.approx(truth, abs=0.35), emotion
        dynamic_advantage = logit(mine[500.0]) - logit(mine[-1.0])  # at the reference rise time
        assert dynamic_advantage == pytest.approx(timing.dynamic_logit, abs=0.35), emotion
    sad = rec[rec["emotion"] == "sadness"].set_index("rise_ms")["estimate"]
    dis = rec[rec["emotion"] == "disgust"].set_index("rise_ms")["estimate"]
    assert sad[1200.0] > sad[500.0] > sad[200.0] and dis[200.0] > dis[500.0] > dis[1200.0]
    still = rec[rec["motion"] == "static"]
    assert still["rise_ms"].isna().all() and still["note"].str.contains("static: the apex frame").all()
    assert not rec["note"].str.contains("timing.").any()


def test_factor_effects_of_motion_and_rise_sort_numerically(rows):
    out = factor_effects(rows, factors=["motion"])
    motion = out[(out["kind"] == "contrast") & (out["term"] == "factor.motion")].iloc[0]
    # the still is the reference; the average clip is 0.3 log-odds better (the rise slopes cancel on average)
    assert (motion["reference"], motion["level"]) == ("static", "dynamic")
    assert motion["estimate"] == pytest.approx(0.3, abs=0.15)
    both = factor_effects(rows, factors=["motion", "rise_ms"])
    rise = both[(both["term"] == "factor.rise_ms") & (both["kind"] == "contrast")]
    assert list(rise["level"]) == ["", "500", "1200"] and set(rise["reference"]) == {"200"}
    assert is_not_estimable(rise[rise["level"] == ""]["note"].iloc[0])  # the stills: confounded with motion
    default = factor_effects(rows)
    assert {"factor.motion", "factor.rise_ms"} <= set(default["term"].dropna())


def test_hu_confusion_and_ratings_per_level(rows):
    hu = timing_unbiased(rows, n_boot=50)
    assert list(hu.columns[:3]) == ["emotion", "motion", "rise_ms"]
    pooled = _by_rise(hu[(hu["level"] == "pooled") & (hu["emotion"] == "sadness")])
    assert pooled.loc[1200.0, "estimate"] > pooled.loc[200.0, "estimate"]
    conf = timing_confusion(rows)
    per_level = conf.groupby(["motion", conf["rise_ms"].fillna(-1.0)])["count"].sum()
    assert per_level.to_dict() == {("dynamic", 200.0): 2400, ("dynamic", 500.0): 2400,
                                   ("dynamic", 1200.0): 2400, ("static", -1.0): 2400}
    rated = observer(ratings={"intensity": Rating(20, 60, 5)}).simulate(clip_trials(), 10, seed=5)
    ratings = timing_ratings(rated)
    assert set(ratings["rating"]) == {"intensity"} and len(ratings) == 4 * 4
    assert ratings["estimate"].between(70, 90).all()


def test_response_times_from_onset_and_apex(rows):
    rt = timing_rt(rows)
    allrows = _by_rise(rt[rt["emotion"] == "(all)"])
    # a clip's answer waits for 60 % of the rise: from the onset it grows by 0.6 x the rise, from the apex it
    # falls by 0.4 x the rise
    onset = allrows["rt_onset_median"]
    apex = allrows["rt_apex_median"]
    assert onset[1200.0] - onset[200.0] == pytest.approx(0.6 * 1000, abs=80)
    assert apex[200.0] - apex[1200.0] == pytest.approx(0.4 * 1000, abs=80)
    assert onset[-1.0] == pytest.approx(np.exp(7.0), rel=0.06)  # a still: the base time, lognormal median
    assert allrows.loc[-1.0, "n_apex"] == 0 and np.isnan(allrows.loc[-1.0, "rt_apex_median"])
    assert (rt["n_correct"] <= rt["n"]).all()
    # at 1200 ms an answer comes before the apex when the base time is below 480 ms: about 1 %
    assert allrows.loc[200.0, "n_before_apex"] == 0 and 0 < allrows.loc[1200.0, "n_before_apex"] < 0.03 * 2400
    assert (allrows["n_apex"] + allrows["n_before_apex"]).loc[[200.0, 500.0, 1200.0]].eq(2400).all()


def test_the_response_time_columns_of_the_contract_are_read_too(rows):
    renamed = rows.rename(columns={"rt_ms": "rt", "rt_apex_ms": "rt_apex"})
    pd.testing.assert_frame_equal(timing_rt(renamed), timing_rt(rows))
    without = timing_rt(rows.drop(columns=["rt_apex_ms"]))
    assert without.loc[without["motion"] == "dynamic", "note"].str.contains("no time from the apex").all()
    with pytest.raises(AnalysisError, match="response time column"):
        timing_rt(rows.drop(columns=["rt_ms", "rt_apex_ms"]))


# ------------------------------------------------------------------------------------------------ psychometric
@pytest.fixture(scope="module")
def strong() -> pd.DataFrame:
    """A strong dependence over a wide range of rise times, so that each emotion's function is identified."""
    timing = Timing(rise_logits={"sadness": 5.0, "disgust": -5.0}, reference_ms=800, dynamic_logit=0.0)
    trials = clip_trials(rises=[100, 400, 800, 1200, 1600], static=True)
    obs = Observer(LABELS, {e: 0.55 for e in EMOTIONS} | {"neutral": 0.8}, timing=timing)
    return obs.simulate(trials[trials["factor.expression"].isin(["sadness", "disgust", "anger"])], 150, seed=8,
                        repetitions=2)


def test_psychometric_functions_of_rise_rise_and_fall(strong):
    fits = rise_psychometric(strong, n_boot=0).set_index(["emotion", "parameter"])
    assert fits.loc[("sadness", "threshold"), "direction"] == "rising"
    assert fits.loc[("disgust", "threshold"), "direction"] == "falling"
    sad_t, dis_t = fits.loc[("sadness", "threshold")], fits.loc[("disgust", "threshold")]
    assert sad_t["estimable"] and dis_t["estimable"], (sad_t["note"], dis_t["note"])
    # F = 0.5 where psi is halfway between 1/k and 1 - lapse: a little past the reference rise time of 0.8 s
    for row in (sad_t, dis_t):
        assert 0.6 < row["estimate"] < 1.2 and row["ci_low"] <= row["estimate"] <= row["ci_high"]
        assert (row["x_min"], row["x_max"]) == (0.1, 1.6)
    assert fits.loc[("sadness", "slope"), "estimate"] > 0 > fits.loc[("disgust", "slope"), "estimate"]
    assert fits.loc[("disgust", "slope"), "ci_high"] < 0
    curve = psychometric_curve(rise_psychometric(strong, n_boot=0))
    dis = curve[curve["emotion"] == "disgust"]["p"].to_numpy()
    assert dis[0] > dis[-1] and np.all(np.diff(dis) <= 1e-12)
    points = rise_points(strong)
    assert set(points["rise_ms"]) == {100.0, 400.0, 800.0, 1200.0, 1600.0}
    assert np.allclose(points["intensity"] * 1000, points["rise_ms"])


def test_a_weibull_cannot_fall_and_says_so(strong):
    fits = rise_psychometric(strong, function="weibull", n_boot=0)
    dis = fits[(fits["emotion"] == "disgust") & (fits["parameter"] != "guess")]
    assert not dis["estimable"].any() and dis["note"].str.contains("cannot fall").all()


def test_analyse_runs_the_timing_tables_and_psychometric_over(rows):
    res = analyse(rows, n_boot=20, tables=["timing_recognition", "timing_rt", "psychometric_fits_by_rise",
                                           "psychometric_fits", "psychometric_points"])
    assert {"timing_recognition", "timing_rt", "psychometric_fits_by_rise"} <= set(res.tables)
    assert res.skipped["psychometric_fits"] == "no emotion was shown at two or more intensities"
    only = analyse(rows, n_boot=20, psychometric_over=["rise"], tables=["psychometric_points",
                                                                        "psychometric_points_by_rise"])
    assert only.skipped == {"psychometric_points": "[analysis] psychometric_over does not list intensity"}
    assert AnalysisConfig(psychometric_over=["factor.rise_ms"]).psychometric_over == ("rise_ms",)
    with pytest.raises(AnalysisError, match="psychometric_over"):
        AnalysisConfig(psychometric_over=["speed"])
    pictures = Observer(LABELS, {e: 0.6 for e in EMOTIONS} | {"neutral": 0.8}).simulate(
        factorial_trials(EMOTIONS, [0.5, 1.0]), 4, seed=1)
    res = analyse(pictures, n_boot=0, tables=[n for n in TABLES if n.startswith("timing_")])
    assert not res.tables and set(res.skipped.values()) == {
        "the trial table has no timeline factors (factor.motion, factor.rise_ms)"}
    assert has_timeline(rows) and not has_timeline(pictures)


def test_a_bad_motion_level_and_a_clip_without_a_rise_are_named(rows):
    bad = rows.assign(**{"factor.motion": rows["factor.motion"].astype(str).replace("static", "still")})
    with pytest.raises(AnalysisError, match="factor.motion.*'still'"):
        timing_recognition(bad)
    odd = rows.copy()
    odd["factor.rise_ms"] = odd["factor.rise_ms"].mask(odd["factor.rise_ms"] == 1200)
    rec = timing_recognition(odd)
    loose = rec[(rec["motion"] == "dynamic") & rec["rise_ms"].isna()]
    assert len(loose) and loose["note"].str.contains("without a rise time").all()


def test_the_protocol_names_the_timeline_factors(tmp_path):
    from stimuli.protocol.loader import check_text

    text = ("facsim_protocol = 1\n[study]\nname = 't'\n[stimuli]\n[[stimuli.blocks]]\ndesign = 'factorial'\n"
            "expressions = ['fear', 'anger']\n[analysis]\nfactors = ['motion', 'rise', 'factor.easing']\n"
            "psychometric_over = ['rise']\nsplit_by = 'rise'\n")
    protocol, problems, _ = check_text(text, "p.toml")
    assert not problems, problems
    model = protocol.model
    assert model.analysis.factors == ["motion", "rise_ms", "easing"]
    assert model.analysis.psychometric_over == ["rise_ms"] and model.analysis.split_by == "rise_ms"
    assert "psychometric_over" in model.canonical()["analysis"]
    _, problems, _ = check_text(text.replace("['rise']\n", "['speed']\n"), "p.toml")
    assert any("psychometric_over" in p.key and "speed" in p.message for p in problems), problems
    default = check_text(text.replace("psychometric_over = ['rise']\n", ""), "p.toml")[0].model
    assert default.analysis.psychometric_over == ["intensity", "rise_ms"]
    assert "psychometric_over" not in default.canonical()["analysis"]  # the hash of older protocols is kept


# ------------------------------------------------------------------------------------------------ the report
TIMED = """
facsim_protocol = 1
[study]
name = "timing-test"
title = "Timing test: stills and clips of four emotions"
[stimuli]
recipes = "emfacs"
size = 32
[[stimuli.blocks]]
name = "emotions"
design = "factorial"
expressions = ["anger", "disgust", "happiness", "sadness"]
motion = ["static", "dynamic"]
rise = [200, 500, 1200]
apex = [300]
offset = [0]
fps = 10
[analysis]
n_boot = 50
factors = ["motion", "rise"]
[analysis.exclusions]
exclude_simulated = false
rt_max_ms = 0
"""


@pytest.fixture(scope="module")
def report(make_study, tmp_path_factory, analysis_kit):
    """A real rendered set of stills and clips (``facsim stimuli`` of a protocol crossing motion with three rise
    times) and 40 simulated participants' export."""
    from analysis.report import make_report

    root = tmp_path_factory.mktemp("timing")
    protocol_path, stimuli = make_study(text=TIMED)
    from stimuli.protocol import load_protocol

    protocol = load_protocol(protocol_path)
    trials = analysis_kit.manifest_trials(stimuli)
    assert sorted(trials["factor.motion"].unique()) == ["dynamic", "static"]
    assert sorted(trials["factor.rise_ms"].dropna().unique()) == RISES
    obs = Observer(["anger", "disgust", "happiness", "sadness"], {e: 0.7 for e in EMOTIONS}, timing=Timing(),
                   participant_logit_sd=0.2)
    rows = obs.simulate(trials, 40, seed=6, study=protocol.name, protocol_hash=protocol.hash, repetitions=2)
    export = analysis_kit.write_export(rows, root / "export", protocol.name)
    return make_report(protocol, export, stimuli, root / "report")


def test_the_report_has_a_timing_section_with_its_figures(report, analysis_kit):
    text = (report / "report.html").read_text()
    assert '<section id="timing">' in text and text.index('id="psychometric"') < text.index('id="timing"')
    figures = {p.stem for p in (report / "figures").glob("*.png")}
    assert {"timing_recognition", "timing_motion", "timing_rt", "psychometric_rise"} <= figures
    for name in ("timing_recognition", "timing_unbiased", "timing_confusion", "timing_rt",
                 "psychometric_fits_by_rise", "psychometric_points_by_rise", "psychometric_curves_by_rise"):
        assert (report / "tables" / f"{name}.csv").is_file(), name
    plain = re.sub(r"<[^>]+>", "", text)
    for words in ("from the onset", "from the apex", "static", "Psychometric functions of rise time",
                  "answered before the apex"):
        assert words in plain, words
    page = analysis_kit.parse_page(report / "report.html")
    for attrs, cell in page.cells:
        assert not re.search(r"\b(nan|NaN|None|<NA>|inf)\b", cell), cell
        if "na" in attrs.get("class", "").split():
            assert cell in ("n/e", "n/a") and attrs.get("title"), (attrs, cell)
    for name in ("timing_recognition", "timing_rt", "psychometric_fits_by_rise"):
        table = from_jsonable(json.loads((report / "tables" / f"{name}.json").read_text()))
        numeric = table.select_dtypes("number").drop(columns=["rise_ms"], errors="ignore")
        for i in numeric.index[numeric.isna().any(axis=1)]:
            assert table.loc[i, "note"], (name, i)
    effects = from_jsonable(json.loads((report / "tables" / "factor_effects.json").read_text()))
    assert {"factor.motion", "factor.rise_ms"} <= set(effects["term"].dropna())


def test_an_observer_file_configures_the_timing():
    from analysis.simulate.observer_file import ObserverFileError, parse_observer

    spec = parse_observer({"facsim_observer": 1, "emotions": {e: {"p_correct": 0.6} for e in LABELS},
                           "timing": {"dynamic_logit": 0.5, "rt_wait": 0.2, "rise_logits": {"sadness": 2.0}}})
    obs = spec.observer(LABELS)
    assert obs.timing == Timing(rise_logits={"sadness": 2.0}, dynamic_logit=0.5, rt_wait=0.2)
    assert parse_observer({"facsim_observer": 1}).timing is None
    with pytest.raises(ObserverFileError, match=r"timing\.rt_wait.*<= 1") as err:
        parse_observer({"facsim_observer": 1, "timing": {"rt_wait": 2, "speed": 1}})
    assert "timing.speed" in str(err.value)
