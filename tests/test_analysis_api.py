"""The analysis as a whole: its public names, one entry point over every table, results that round-trip
through JSON, no silent NaN, and the same answers from the Psych-DS CSV as from the DataFrame."""

from __future__ import annotations

import importlib
import json

import numpy as np
import pandas as pd
import pytest

from analysis.results import NOT_ESTIMABLE, from_jsonable, is_not_estimable, to_jsonable
from analysis.run import TABLES, AnalysisConfig, AnalysisResults, analyse
from analysis.simulate import Observer, Psychometric, Rating, factorial_trials, map_trials

LABELS = ["anger", "disgust", "fear", "happiness", "sadness", "surprise", "neutral"]

#: The modules whose exported names must resolve and be documented.
PUBLIC = ["analysis.scores", "analysis.models", "analysis.simulate", "analysis.trials", "analysis.results",
          "analysis.errors", "analysis.scores.hits", "analysis.scores.confusion", "analysis.scores.unbiased",
          "analysis.scores.detection", "analysis.scores.agreement", "analysis.scores.ratings",
          "analysis.scores.stimuli", "analysis.models.functions", "analysis.models.psychometric",
          "analysis.models.effects", "analysis.models.schutt2016", "analysis.models.wichmann2001", "analysis.domain",
          "analysis.run", "analysis.simulate.observer"]


def test_the_package_is_documented_and_imports_nothing_itself():
    import analysis

    assert "where rows become a score" in analysis.__doc__
    assert not hasattr(analysis, "__all__")


@pytest.mark.parametrize("module", PUBLIC)
def test_every_public_name_resolves_and_is_documented(module):
    mod = importlib.import_module(module)
    assert set(n for n in dir(mod) if not n.startswith("_")) >= set(mod.__all__)
    for name in mod.__all__:
        obj = getattr(mod, name)
        if callable(obj) and not isinstance(obj, dict):
            assert obj.__doc__, f"{module}.{name} has no docstring"
    assert mod.__doc__


@pytest.mark.parametrize("module", ["analysis", "analysis.scores.unbiased", "analysis.domain"])
def test_docstring_examples(module, doctests):
    doctests(module)


@pytest.fixture(scope="module")
def study():
    emotions = LABELS[:6]
    obs = Observer(LABELS, {**{e: Psychometric(0.3 + 0.03 * i, 2.0, 0.03) for i, e in enumerate(emotions)},
                            "neutral": 0.8},
                   effects={"factor.tints": {"flush": 0.4}}, participant_logit_sd=0.2,
                   ratings={"intensity": Rating(), "naturalness": Rating(50, 5, 15)})
    tr = pd.concat([factorial_trials(emotions, [0.2, 0.5, 1.0], factors={"tints": ["", "flush"]}), map_trials(3)],
                   ignore_index=True)
    return obs.simulate(tr, 12, seed=5)


@pytest.fixture(scope="module")
def results(study):
    return analyse(study, n_boot=200)


def test_every_table_runs_on_a_full_study(results):
    # a study of stills: every table but the timing ones, which say why they do not apply
    timing = {name for name in TABLES if name.startswith("timing_") or name.endswith("_by_rise")}
    assert set(results.tables) == set(TABLES) - timing and set(results.skipped) == timing
    assert all("no timeline factors" in reason for reason in results.skipped.values()), results.skipped
    assert results.provenance["protocol_hashes"] == ["0" * 64]
    assert results.provenance["n_participants"] == 12 and results.provenance["labels"] == LABELS
    for name, table in results.tables.items():
        assert {"estimable", "note"} <= set(table.columns), name
        assert table["estimable"].dtype == bool, name
        assert len(table), name


def test_no_nan_is_silent(results):
    for name, table in results.tables.items():
        numeric = table.select_dtypes("number")
        numeric = numeric[[c for c in numeric.columns if not c.startswith("factor.")]]  # input descriptors
        for i, row in numeric.iterrows():
            nan_cells = [c for c in numeric.columns if pd.isna(row[c])]
            if not nan_cells:
                continue
            note = table.loc[i, "note"]
            assert note, f"{name} row {i}: NaN in {nan_cells} without a note"
            if not table.loc[i, "estimable"]:
                assert is_not_estimable(note), (name, i, note)
                continue
            for c in nan_cells:  # a key column said to be empty, or a cell said to be not estimable
                assert f"{c} empty" in note or NOT_ESTIMABLE in note or "not applicable" in note or \
                    "fixed at" in note, (name, i, c, note)


def test_results_round_trip_through_json(results):
    text = results.to_json()
    json.loads(text)  # strict JSON: no NaN tokens
    back = AnalysisResults.from_json(text)
    assert back.config == results.config and back.provenance == results.provenance
    for name, table in results.tables.items():
        pd.testing.assert_frame_equal(back.tables[name], table, obj=name)


def test_a_table_round_trips_with_nan_inf_and_empty_text():
    table = pd.DataFrame({"a": [1.0, np.nan, np.inf], "b": [1, 2, 3], "c": ["x", "", "z"], "d": [True, False, True]})
    back = from_jsonable(json.loads(json.dumps(to_jsonable(table))))
    pd.testing.assert_frame_equal(back, table)


def test_tables_skip_with_a_reason_when_they_do_not_apply():
    obs = Observer(LABELS, {e: 0.7 for e in LABELS})
    frame = obs.simulate(factorial_trials(LABELS[:6], [1.0]), 4, seed=0)
    res = analyse(frame, n_boot=20)
    assert "domain_choices" in res.skipped and "factor.map_x" in res.skipped["domain_choices"]
    assert "ratings_by_emotion" in res.skipped
    assert "psychometric_fits" in res.skipped and "two or more intensities" in res.skipped["psychometric_fits"]
    assert "hit_rates" in res.tables


def test_config_from_a_protocol_table_and_overrides(study):
    cfg = AnalysisConfig.from_mapping({"criterion": 0.7, "n_boot": 50, "tables": ["stimuli"]})
    res = analyse(study, config=cfg)
    assert list(res.tables) == ["stimuli"]
    assert (res["stimuli"]["flagged"] == (res["stimuli"]["recognition"] < 0.7)).all()
    assert res.config["criterion"] == 0.7
    res = analyse(study, config=cfg, criterion=0.2)
    assert res.config["criterion"] == 0.2


def test_the_same_answers_from_the_exported_csv(study, tmp_path):
    path = tmp_path / "trials.csv"
    study.to_csv(path, index=False)
    again = pd.read_csv(path)
    a = analyse(study, n_boot=100, tables=["hit_rates", "unbiased_hit_rates", "fleiss_kappa", "ratings_by_level",
                                          "psychometric_fits", "factor_effects", "domain_recognition"])
    b = analyse(again, n_boot=100, tables=list(a.tables))
    for name in a.tables:
        assert list(a[name].columns) == list(b[name].columns), name
        for c in a[name].columns:
            x, y = a[name][c], b[name][c]
            assert (x.isna().to_numpy() == y.isna().to_numpy()).all(), (name, c)
            x, y = x[x.notna()], y[y.notna()]
            if pd.api.types.is_numeric_dtype(x) and not pd.api.types.is_bool_dtype(x):
                assert np.allclose(x.to_numpy(float), y.to_numpy(float), rtol=1e-9, atol=1e-12), (name, c)
            else:
                assert list(x.astype(str)) == list(y.astype(str)), (name, c)


def test_reproducible_from_the_seed(study):
    a = analyse(study, n_boot=100, seed=3, tables=["unbiased_hit_rates", "psychometric_fits"])
    b = analyse(study, n_boot=100, seed=3, tables=["unbiased_hit_rates", "psychometric_fits"])
    c = analyse(study, n_boot=100, seed=4, tables=["unbiased_hit_rates"])
    pd.testing.assert_frame_equal(a["unbiased_hit_rates"], b["unbiased_hit_rates"])
    pd.testing.assert_frame_equal(a["psychometric_fits"], b["psychometric_fits"])
    assert not a["unbiased_hit_rates"]["ci_low"].equals(c["unbiased_hit_rates"]["ci_low"])
