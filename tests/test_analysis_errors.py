"""Bad input: clear errors naming the column, id or setting at fault; data that are fine but too thin give
cells marked not estimable, with the reason."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.domain import domain_choices
from analysis.errors import AnalysisError
from analysis.models import factor_effects
from analysis.run import TABLES, AnalysisConfig, analyse
from analysis.scores import (cohen_kappa, fleiss_kappa, hit_rates, rating_means, signal_detection, stimulus_table,
                             unbiased_hit_rate_tests, unbiased_hit_rates)
from analysis.simulate import Observer, Psychometric, factorial_trials
from analysis.trials import prepare_trials
from stimuli.errors import FacsimError

LABELS = ["anger", "fear", "happiness", "neutral"]


@pytest.fixture(scope="module")
def frame():
    obs = Observer(LABELS, {"anger": Psychometric(0.4, 2.0, 0.02), "fear": 0.7, "happiness": 0.9, "neutral": 0.8})
    tr = factorial_trials(["anger", "fear", "happiness"], [0.3, 0.6, 1.0], factors={"tints": ["", "flush"]})
    return obs.simulate(tr, 6, seed=0)


def test_the_error_is_a_facsim_error():
    assert issubclass(AnalysisError, FacsimError) and issubclass(AnalysisError, ValueError)


@pytest.mark.parametrize("column", ["participant", "stimulus_id", "phase", "correct_label", "response_label"])
def test_a_missing_column_is_named(frame, column):
    with pytest.raises(AnalysisError, match=f"needs the column '{column}'") as info:
        hit_rates(frame.drop(columns=column))
    assert info.value.column == column


def test_a_misnamed_column_gets_a_suggestion(frame):
    with pytest.raises(AnalysisError, match="did you mean 'response'"):
        hit_rates(frame.rename(columns={"response_label": "response"}))
    with pytest.raises(AnalysisError, match="'factor.intensity'.*did you mean 'factor.intensty'"):
        from analysis.models import psychometric_fits
        psychometric_fits(frame.rename(columns={"factor.intensity": "factor.intensty"}))


def test_stimulus_ids_not_in_the_manifest(frame):
    manifest = pd.DataFrame({"id": frame["stimulus_id"].unique()[:-2]})
    with pytest.raises(AnalysisError, match=r"2 stimulus id\(s\) of the trial table are not in the manifest") as info:
        prepare_trials(frame, manifest=manifest)
    assert info.value.column == "stimulus_id"
    with pytest.raises(AnalysisError, match="not in the manifest"):
        analyse(frame, manifest=list(manifest["id"]))
    with pytest.raises(AnalysisError, match="no 'id' column"):
        prepare_trials(frame, manifest=pd.DataFrame({"stimulus": ["x"]}))
    prepare_trials(frame, manifest=pd.DataFrame({"id": frame["stimulus_id"].unique()}))  # fine


def test_labels_outside_the_label_set(frame):
    bad = frame.copy()
    bad.loc[3, "response_label"] = "contempt"
    with pytest.raises(AnalysisError, match="'response_label' holds label.*'contempt'"):
        hit_rates(bad)
    with pytest.raises(AnalysisError, match="'correct_label' holds label"):
        hit_rates(frame, labels=["anger", "fear"])
    with pytest.raises(AnalysisError, match="button_order"):
        hit_rates(frame.drop(columns="button_order"))
    assert len(hit_rates(frame.drop(columns="button_order"), labels=LABELS))


def test_no_test_rows_and_empty_ids(frame):
    with pytest.raises(AnalysisError, match="no test rows.*phases present: practice"):
        hit_rates(frame.assign(phase="practice"))
    with pytest.raises(AnalysisError, match="'participant' is empty in 1 test row"):
        bad = frame.copy()
        bad.loc[0, "participant"] = pd.NA
        hit_rates(bad)
    with pytest.raises(AnalysisError, match="must be a pandas DataFrame"):
        hit_rates([{"participant": "a"}])


def test_practice_and_attention_rows_are_not_scored(frame):
    extra = frame.iloc[:10].assign(phase="practice", response_label="neutral")
    attention = frame.iloc[:5].assign(phase="attention")
    both = pd.concat([frame, extra, attention], ignore_index=True)
    pd.testing.assert_frame_equal(hit_rates(both), hit_rates(frame))


def test_time_outs_are_left_out_and_said(frame):
    bad = frame.copy()
    bad.loc[:4, "response_label"] = pd.NA
    out = hit_rates(bad)
    assert out["n"].iloc[-1] == len(frame) - 5
    assert out["note"].str.contains("5 trial").all()


def test_one_participant_marks_what_needs_several(frame):
    one = frame[frame["participant"] == frame["participant"].iloc[0]]
    hu = unbiased_hit_rates(one, n_boot=100)
    assert hu["estimate"].notna().all() and hu["ci_low"].isna().all()
    assert hu["note"].str.contains("interval not estimable: the participant bootstrap needs at least 2").all()
    tests = unbiased_hit_rate_tests(one)
    assert not tests["estimable"].any() and tests["p"].isna().all()
    assert tests["note"].str.startswith("not estimable: the test needs at least 2 participants").all()
    assert tests["p_holm"].isna().all() and not tests["reject"].any()
    kappa = cohen_kappa(one, n_boot=50)
    assert kappa["ci_low"].isna().all() and kappa["note"].str.contains("interval not estimable").all()
    assert fleiss_kappa(one, n_boot=50)["note"].iloc[0] != ""
    sd = signal_detection(one, n_boot=50)
    assert sd["ci_low"].isna().all() and sd["note"].str.contains("interval not estimable").all()


def test_one_emotion_only_has_no_noise_trials():
    obs = Observer(LABELS, {e: 0.8 for e in LABELS})
    frame = obs.simulate(factorial_trials(["anger"], [1.0], neutral=False), 5, seed=0)
    out = signal_detection(frame, n_boot=20)
    assert not out["estimable"].any()
    anger = out["emotion"] == "anger"
    assert out.loc[anger, "note"].str.contains("no noise trials").all() and anger.sum() == 4
    assert out.loc[~anger, "note"].str.startswith("not estimable: never shown").all()  # the labels offered only


def test_a_factor_with_one_level_and_a_level_without_errors():
    obs = Observer(LABELS, {"anger": 0.7, "fear": 0.7, "happiness": 0.7, "neutral": 0.8})
    frame = obs.simulate(factorial_trials(["anger", "fear"], [1.0], neutral=False, factors={"view": ["frontal"]}),
                         10, seed=0)
    out = factor_effects(frame, factors=["view"])
    assert not out["estimable"].any() and out["note"].str.contains("one level only").all()
    none = factor_effects(frame)
    assert not none["estimable"].any() and "no factor with two or more levels" in none["note"].iloc[0]
    obs = Observer(LABELS, {"anger": 0.7, "fear": 0.7, "happiness": 0.7, "neutral": 0.8},
                   effects={"factor.tints": {"flush": 40.0}})
    frame = obs.simulate(factorial_trials(["anger", "fear"], [1.0], neutral=False,
                                          factors={"tints": ["", "flush", "pale"]}), 20, seed=0)
    out = factor_effects(frame).set_index("level")
    assert not out.loc["flush", "estimable"] and "every answer at factor.tints = 'flush' is correct" in \
        out.loc["flush", "note"]
    assert out.loc["pale", "estimable"]
    with pytest.raises(AnalysisError, match="reference level 'purple'"):
        factor_effects(frame, reference={"tints": "purple"})
    with pytest.raises(AnalysisError, match="valid values: gee, bayes-mixed"):
        factor_effects(frame, method="lme4")


def test_confounded_factors_are_not_estimable():
    obs = Observer(LABELS, {"anger": 0.6, "fear": 0.7, "happiness": 0.7, "neutral": 0.8})
    tr = factorial_trials(["anger", "fear"], [1.0], neutral=False, factors={"tints": ["", "flush"]})
    tr["factor.identity"] = np.where(tr["factor.tints"] == "", "A", "B")  # identity stands in for tint
    out = factor_effects(obs.simulate(tr, 30, seed=1), factors=["tints", "identity"])
    contrasts = out[out.kind == "contrast"].set_index("term")
    assert contrasts.loc["factor.tints", "estimable"]
    assert not contrasts.loc["factor.identity", "estimable"]
    assert "factor.identity = 'B' is confounded" in contrasts.loc["factor.identity", "note"]
    assert out["note"].str.contains("1 confounded level").any()


def test_rating_and_domain_tables_without_their_columns(frame):
    with pytest.raises(AnalysisError, match="no column 'rating.valence'"):
        rating_means(frame, ratings=["valence"])
    out = rating_means(frame)
    assert not out["estimable"].any() and "no rating.<name> columns" in out["note"].iloc[0]
    with pytest.raises(AnalysisError, match="factor.map_x"):
        domain_choices(frame.drop(columns=[c for c in frame.columns if c.startswith("factor.map")], errors="ignore"))


def test_settings_are_checked():
    with pytest.raises(AnalysisError, match="unknown analysis setting 'n_bootstrap'; valid settings: alpha"):
        AnalysisConfig.from_mapping({"n_bootstrap": 10})
    with pytest.raises(AnalysisError, match="alpha"):
        AnalysisConfig(alpha=1.5)
    with pytest.raises(AnalysisError, match="valid values: t, wilcoxon"):
        AnalysisConfig(test="anova")
    with pytest.raises(AnalysisError, match="n_boot"):
        AnalysisConfig(n_boot=-1)
    with pytest.raises(AnalysisError, match="unknown table 'hits'"):
        AnalysisConfig(tables=["hits"])
    assert AnalysisConfig(effects_method="GEE").effects_method == "gee"
    with pytest.raises(AnalysisError, match="criterion"):
        stimulus_table(pd.DataFrame(), criterion=50)


def test_an_empty_condition_is_marked(frame):
    two = pd.concat([frame.assign(condition="a"), frame.assign(condition="b")], ignore_index=True)
    res = analyse(two, n_boot=20, split_by="condition", conditions=["a", "b", "c"],
                  tables=["hit_rates", "unbiased_hit_rates"])
    for name in ("hit_rates", "unbiased_hit_rates"):
        table = res[name]
        assert set(table["condition"]) == {"a", "b", "c"}
        empty = table[table["condition"] == "c"]
        assert len(empty) == 1 and not empty["estimable"].iloc[0]
        assert "no test trials in condition 'c'" in empty["note"].iloc[0]
    a = res["hit_rates"][res["hit_rates"]["condition"] == "a"].drop(columns="condition").reset_index(drop=True)
    pd.testing.assert_frame_equal(a, hit_rates(frame), check_dtype=False)


def test_every_table_is_listed_with_a_description():
    assert all(t.description for t in TABLES.values())
