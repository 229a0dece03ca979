"""The analysis of a study as ``facsim analyse`` runs it, below the command line: the ``[analysis]`` table,
reading an export, the join with a real rendered stimulus set's manifest, every exclusion rule with its
counts, and the report (self-contained HTML valid under a strict CSP, every table as CSV and JSON, no silent
NaN, figures embedded and written)."""

from __future__ import annotations

import base64
import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.errors import AnalysisError
from analysis.load import (FLOW_COLUMNS, PARTICIPANT_COLUMNS, analysis_config, apply_exclusions, check_manifest,
                           default_factors, find_data_file, load_study, read_trials)
from analysis.results import from_jsonable, is_not_estimable
from analysis.run import TABLES, AnalysisConfig, AnalysisResults
from analysis.simulate import Observer, Rating
from stimuli.protocol import load_protocol
from stimuli.protocol.loader import check_text

LABELS = ["anger", "fear", "happiness", "sadness", "neutral"]

#: Tints x intensities, neutral in its own block (a coupled tint does nothing on it), a 3 x 3 domain map, a rating.
MIXED = """
facsim_protocol = 1
[study]
name = "report-test"
title = "Report test: tints, a domain map and a rating"
[stimuli]
recipes = "emfacs"
size = 32
[[stimuli.blocks]]
name = "emotions"
design = "factorial"
expressions = ["anger", "fear", "happiness", "sadness"]
intensities = [0.3, 0.6, 1.0]
tints = [[], ["anger-flush@expression"]]
[[stimuli.blocks]]
name = "neutral"
design = "factorial"
expressions = ["neutral"]
[[stimuli.blocks]]
name = "grid"
design = "domain-map"
n = 3
[[responses.ratings]]
name = "intensity"
prompt = "How intense is the expression?"
[analysis]
n_boot = 100
[analysis.exclusions]
exclude_simulated = false
"""


# ------------------------------------------------------------------------------------------------ the study
@pytest.fixture(scope="module")
def mixed(make_study, tmp_path_factory, analysis_kit):
    """A real rendered set of MIXED and 12 simulated participants' export (one stimulus shown to nobody, one
    participant's session incomplete, three responses too fast), with the report written from them."""
    from analysis.report import make_report

    root = tmp_path_factory.mktemp("report")
    protocol_path, stimuli = make_study(text=MIXED)
    protocol = load_protocol(protocol_path)
    trials = analysis_kit.manifest_trials(stimuli)
    unseen = trials["stimulus_id"].iloc[-1]  # a domain-map point
    obs = analysis_kit.observer(effects={"factor.tints": {"anger-flush:1@expression": 0.6}},
                                ratings={"intensity": Rating(20, 60, 12, participant_sd=5)})
    rows = obs.simulate(trials[trials["stimulus_id"] != unseen], 12, seed=4, study=protocol.name,
                        protocol_hash=protocol.hash)
    rows["status"] = rows["status"].mask(rows["participant"] == "sim-00011", "active")
    rows["rt_ms"] = rows["rt_ms"].astype("Float64")
    rows.loc[rows.index[[3, 10, 40]], "rt_ms"] = 100.0
    export = analysis_kit.write_export(rows, root / "export", protocol.name)
    report = make_report(protocol, export, stimuli, root / "report")
    return {"protocol": protocol, "stimuli": stimuli, "export": export, "rows": rows, "report": report,
            "unseen": unseen, "root": root}


# ------------------------------------------------------------------------------------------------ the table
def _problems(tmp_path, body: str) -> dict:
    text = "facsim_protocol = 1\n[study]\nname = 't'\n[stimuli]\n[[stimuli.blocks]]\ndesign = 'factorial'\n" \
           "expressions = ['fear', 'anger']\n" + body
    _, problems, _ = check_text(text, "p.toml")
    return {p.key: p for p in problems}


def test_a_protocol_without_the_table_gets_every_default():
    protocol = load_protocol("protocols/emfacs-basic6.toml")  # a shipped protocol without [analysis]
    section = protocol.model.analysis
    assert (section.alpha, section.n_boot, section.seed, section.criterion) == (0.05, 2000, 0, 0.5)
    assert (section.psychometric_function, section.lapse, section.effects_method) == ("logistic", "free", "gee")
    assert section.factors is None and section.split_by is None and section.tables is None
    ex = section.exclusions
    assert (ex.exclude_simulated, ex.exclude_incomplete, ex.min_attention_pass, ex.rt_min_ms, ex.rt_max_ms) == \
        (True, True, 1.0, 150.0, 30000.0)
    assert "analysis" in protocol.model.canonical()  # part of the hash, defaults written out


def test_every_key_is_read(tmp_path):
    found = _problems(tmp_path, """
[analysis]
alpha = 0.01
n_boot = 500
seed = 7
criterion = 0.6
criterion_measure = "hu"
require_above_chance = true
test = "wilcoxon"
alternative = "two-sided"
psychometric_function = "weibull"
lapse = 0.02
max_lapse = 0.2
effects_method = "bayes-mixed"
factors = ["tints", "factor.skin"]
interactions = [["tints", "skin"]]
reference = { tints = "" }
tables = ["hit_rates", "confusion"]
split_by = "condition"
[analysis.exclusions]
exclude_simulated = false
exclude_incomplete = false
min_attention_pass = 0.5
rt_min_ms = 200
rt_max_ms = 0
""")
    assert found == {}


@pytest.mark.parametrize("body, key, words", [
    ("[analysis]\nalfa = 0.1\n", "analysis.alfa", "did you mean 'alpha'"),
    ("[analysis]\ncriterion = 1.5\n", "analysis.criterion", "1"),
    ("[analysis]\npsychometric_function = 'probit'\n", "analysis.psychometric_function", "logistic"),
    ("[analysis]\nfactors = ['colour']\n", "analysis.factors[0]", "unknown effects factor 'colour'"),
    ("[analysis]\nfactors = ['tints']\ninteractions = [['tints', 'skin']]\n", "analysis",
     "which `factors` does not list"),
    ("[analysis]\ntables = ['hitrates']\n", "analysis.tables[0]", "hit_rates"),
    ("[analysis]\nlapse = 1.0\n", "analysis.lapse", "a fixed rate in 0..1 (below 1), got 1.0"),
    ("[analysis]\nlapse = 'fixed'\n", "analysis.lapse", "lapse is \"free\""),
    ("[analysis]\nsplit_by = 'participant'\n", "analysis.split_by", "condition"),
    ("[analysis]\nn_boot = 10.0\n", "analysis.n_boot", "integer"),
    ("[analysis.exclusions]\nrt_min_ms = 500\nrt_max_ms = 300\n", "analysis.exclusions",
     "rt_max_ms (300) must exceed rt_min_ms (500)"),
    ("[analysis.exclusions]\nmin_attention = 0.5\n", "analysis.exclusions.min_attention",
     "did you mean 'min_attention_pass'"),
])
def test_bad_keys_are_named_at_their_line(tmp_path, body, key, words):
    found = _problems(tmp_path, body)
    assert key in found, found
    assert words in found[key].message and found[key].line is not None


def test_the_value_sets_are_the_analysis_registries():
    from analysis.models.effects import METHODS
    from analysis.models.functions import FUNCTIONS
    from analysis.scores.stimuli import MEASURES
    from analysis.scores.unbiased import TESTS
    from stimuli.protocol import analysis as section
    from stimuli.protocol.schema import AnalysisSection

    assert section.FUNCTIONS == tuple(FUNCTIONS) and section.EFFECT_METHODS == tuple(METHODS)
    assert section.MEASURES == MEASURES and section.TESTS == TESTS and section.TABLE_NAMES == tuple(TABLES)
    keys = set(AnalysisSection.model_fields) - {"exclusions"}
    assert keys <= {f for f in AnalysisConfig.__dataclass_fields__}
    assert {f"factor.{n}" for n in section.DEFAULT_EFFECT_FACTORS} >= set(
        __import__("analysis.models.effects", fromlist=["x"]).DEFAULT_FACTORS)


def test_the_loader_still_explains_a_reserved_table(tmp_path, monkeypatch):
    from stimuli.protocol.schema import RESERVED_SECTIONS

    assert RESERVED_SECTIONS == {}
    monkeypatch.setitem(RESERVED_SECTIONS, "analysis", "a later issue")
    found = _problems(tmp_path, "[analysis]\norder = 'random'\n")
    assert "[analysis] is reserved for a later issue" in found["analysis.order"].message


def test_the_config_comes_from_the_protocol(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(Path("protocols/skin-tint.toml").read_text() + """
[[presentation.conditions]]
name = "a"
blocks = ["emotions", "neutral"]
[[presentation.conditions]]
name = "b"
blocks = ["emotions"]
[analysis]
split_by = "condition"
reference = {}
""")
    protocol = load_protocol(path)
    assert default_factors(protocol) == ["skin", "tints"]
    config = analysis_config(protocol, labels=LABELS)
    assert config.factors == ("skin", "tints") and config.split_by == "condition"
    assert config.conditions == ("a", "b") and config.labels == tuple(LABELS)
    assert default_factors(load_protocol("protocols/alkawaz2015.toml")) == []
    assert default_factors(load_protocol("protocols/emfacs-basic6.toml")) == ["view"]


# ------------------------------------------------------------------------------------------------ reading
def test_an_export_is_read_with_the_export_types(mixed):
    path = find_data_file(mixed["export"], mixed["protocol"].name)
    frame = read_trials(path)
    assert str(frame["rt_ms"].dtype) == "Float64" and str(frame["trial"].dtype) == "Int64"
    assert str(frame["simulated"].dtype) == "boolean" and str(frame["participant"].dtype) == "string"
    assert str(frame["factor.intensity"].dtype) == "Float64" and str(frame["factor.mask"].dtype) == "boolean"
    assert frame["factor.tints"].isna().sum() > 0  # the untinted faces: an empty cell


def test_a_label_none_or_na_stays_text(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("participant,stimulus_id,phase,correct_label,response_label\nNA,s1,test,fear,none\n")
    frame = read_trials(path, needed=["participant", "response_label"])
    assert frame["participant"].tolist() == ["NA"] and frame["response_label"].tolist() == ["none"]


def test_a_misnamed_column_is_named_with_the_file(mixed, tmp_path):
    path = tmp_path / "bad.csv"
    mixed["rows"].rename(columns={"response_label": "response_lable"}).to_csv(path, index=False)
    with pytest.raises(AnalysisError) as err:
        read_trials(path)
    text = str(err.value)
    assert text.startswith(str(path)) and "'response_label'" in text and "'response_lable'" in text
    assert err.value.column == "response_label" and "\n" not in text


def test_a_value_of_the_wrong_type_is_named_with_its_line(mixed, tmp_path):
    path = tmp_path / "bad.csv"
    rows = mixed["rows"].copy()
    rows["rt_ms"] = rows["rt_ms"].astype("string")
    rows.loc[5, "rt_ms"] = "fast"
    rows.to_csv(path, index=False)
    with pytest.raises(AnalysisError, match=r"column 'rt_ms' must hold numbers; line 7 holds 'fast'"):
        read_trials(path)


def test_stimulus_ids_not_in_the_manifest_are_counted(mixed):
    from stimuli.sets.manifest import read_manifest

    manifest = read_manifest(mixed["stimuli"])
    rows = mixed["rows"].copy()
    rows["stimulus_id"] = rows["stimulus_id"].mask(rows.index < 30, "s" + "0" * 16)
    rows.loc[rows.index[:3], "stimulus_id"] = ["sbad1", "sbad2", "sbad3"]
    with pytest.raises(AnalysisError, match=r"4 stimulus id\(s\) \(30 row\(s\)\) are not in the manifest of X: "
                                            r"'s0000000000000000', 'sbad1', 'sbad2', 'sbad3'"):
        check_manifest(rows, manifest, source="data.csv", manifest_source="the manifest of X")


def test_an_export_without_the_study_names_what_it_holds(mixed, tmp_path):
    with pytest.raises(AnalysisError, match="no tidy table of study 'other'.*'study-reporttest_data.csv'"):
        find_data_file(mixed["export"], "other")
    with pytest.raises(AnalysisError, match="not a folder"):
        find_data_file(tmp_path / "missing", "x")


# ------------------------------------------------------------------------------------------------ exclusions
H = "a" * 64


def study_frame() -> pd.DataFrame:
    """Eight participants of a small study, each with a practice trial, 10 test trials and 2 attention checks:
    p0-p2 fine; p3 simulated; p4 incomplete and failing a check; p5 failing one check of two; p6 of another
    protocol; p7 with two fast trials, one slow one and a time-out."""
    obs = Observer(["anger", "fear", "neutral"], {"anger": 0.8, "fear": 0.7, "neutral": 0.9})
    trials = pd.DataFrame({"stimulus_id": [f"s{i}" for i in range(5)], "block": "b",
                           "factor.expression": ["anger", "anger", "fear", "fear", "neutral"],
                           "factor.intensity": [0.5, 1.0, 0.5, 1.0, 0.0]})
    test = obs.simulate(trials, 8, seed=1, repetitions=2, protocol_hash=H)
    test["simulated"] = test["simulated"].mask(test["participant"] != "sim-00003", False)
    parts = [test]
    for p in test["participant"].unique():
        first = test[test["participant"] == p].iloc[:3].copy()
        first["phase"] = ["practice", "attention", "attention"]
        first["correct_label"] = first["response_label"]
        passed = [pd.NA, True, p not in ("sim-00004", "sim-00005")]
        first["attention_passed"] = pd.array(passed, dtype="boolean")
        parts.append(first)
    frame = pd.concat(parts, ignore_index=True)
    frame["attention_passed"] = frame["attention_passed"].astype("boolean")
    frame["status"] = frame["status"].astype("string").mask(frame["participant"] == "sim-00004", "active")
    frame["protocol_hash"] = frame["protocol_hash"].astype("string").mask(frame["participant"] == "sim-00006",
                                                                         "b" * 64)
    p7 = (frame["participant"] == "sim-00007") & (frame["phase"] == "test")
    idx = frame.index[p7]
    frame["rt_ms"] = frame["rt_ms"].astype("Float64")
    frame.loc[idx[:2], "rt_ms"] = 120.0
    frame.loc[idx[2], "rt_ms"] = 45_000.0
    frame.loc[idx[3], ["rt_ms", "response_label"]] = [pd.NA, pd.NA]
    return frame


def test_every_exclusion_is_counted_once_with_its_reason():
    ex = apply_exclusions(study_frame(), None, protocol_hash=H)
    flow = ex.flow.set_index("criterion")
    assert list(ex.flow.columns) == list(FLOW_COLUMNS)
    assert list(flow.index) == ["rows read", "another protocol", "simulated participants", "incomplete sessions",
                                "failed attention checks", "practice trials", "attention-check trials",
                                "responses too fast", "responses too slow"]
    assert flow.loc["rows read", "participants_remaining"] == 8 and flow.loc["rows read", "test_trials_remaining"] == 80
    expect = {"another protocol": (1, 10, 13), "simulated participants": (1, 10, 13),
              "incomplete sessions": (1, 10, 13), "failed attention checks": (1, 10, 13),
              "practice trials": (0, 0, 4), "attention-check trials": (0, 0, 8), "responses too fast": (0, 2, 2),
              "responses too slow": (0, 1, 1)}
    for criterion, (people, tests, rows) in expect.items():
        row = flow.loc[criterion]
        assert (row["participants_excluded"], row["test_trials_excluded"], row["rows_excluded"]) == \
            (people, tests, rows), criterion
    assert flow.loc["responses too slow", "participants_remaining"] == 4
    assert flow.loc["responses too slow", "test_trials_remaining"] == 37 == len(ex.trials)
    assert set(ex.trials["phase"]) == {"test"}
    assert "1 test trial(s) without a response time (time-outs) kept" in flow.loc["responses too fast", "note"]
    assert ex.trials["response_label"].isna().sum() == 1  # the time-out is kept for the scores to count
    assert "b" * 12 in flow.loc["another protocol", "note"]
    assert sorted(ex.excluded["reason"].unique()) == sorted(expect)
    assert len(ex.excluded) == sum(r for _, _, r in expect.values())


def test_the_participant_table_shows_every_rule_that_applies():
    p = apply_exclusions(study_frame(), None, protocol_hash=H).participants.set_index("participant")
    assert list(p.reset_index().columns) == list(PARTICIPANT_COLUMNS)
    # incomplete and failing a check: counted at the first rule, both listed
    assert p.loc["sim-00004", "excluded_by"] == "incomplete sessions"
    assert p.loc["sim-00004", "rules_met"] == "session active; attention 1/2 passed"
    assert p.loc["sim-00005", "excluded_by"] == "failed attention checks"
    assert p.loc["sim-00005", "attention_pass_proportion"] == 0.5
    assert p.loc["sim-00003", "excluded_by"] == "simulated participants" and p.loc["sim-00003", "simulated"]
    assert p.loc["sim-00006", "excluded_by"] == "another protocol"
    assert (p.loc["sim-00007", "fast_trials"], p.loc["sim-00007", "slow_trials"]) == (2, 1)
    assert p.loc["sim-00007", "test_trials_analysed"] == 7 and not p.loc["sim-00007", "excluded"]
    assert p.loc["sim-00007", "rules_met"] == "2 test trial(s) too fast; 1 test trial(s) too slow"
    assert p.loc["sim-00000", "excluded_by"] == "" and p.loc["sim-00000", "test_trials_analysed"] == 10
    assert p["excluded"].sum() == 4


def test_the_rules_can_be_relaxed():
    from stimuli.protocol.analysis import ExclusionsSection

    rules = ExclusionsSection(exclude_simulated=False, exclude_incomplete=False, min_attention_pass=0.5,
                              rt_min_ms=0, rt_max_ms=0)
    ex = apply_exclusions(study_frame(), rules, protocol_hash=H)
    flow = ex.flow.set_index("criterion")
    assert "simulated participants" not in flow.index and "incomplete sessions" not in flow.index
    # 0.5 of 2 checks passed is not below 0.5: p5 stays; p4 (1 of 2) stays too
    assert flow.loc["failed attention checks", "participants_excluded"] == 0
    assert flow.loc["responses too fast", "rule"] == "no lower limit (rt_min_ms = 0)"
    assert len(ex.trials) == 70
    everyone = apply_exclusions(study_frame(), rules, protocol_hash=None)
    assert len(everyone.trials) == 80 and "another protocol" not in set(everyone.flow["criterion"])


def test_rows_of_another_protocol_are_an_error_when_none_match():
    frame = study_frame()
    with pytest.raises(AnalysisError, match=r"none of its \d+ rows was collected with this protocol \(sha256 "
                                            r"cccccccccccc...\); it holds protocol\(s\) aaaaaaaaaaaa \(\d+ rows\), "
                                            r"bbbbbbbbbbbb \(13 rows\).*--accept-hash"):
        apply_exclusions(frame, None, protocol_hash="c" * 64, source="data.csv")
    ok = apply_exclusions(frame, None, protocol_hash="c" * 64, accept_hashes=[H])
    assert "admitted with --accept-hash: aaaaaaaaaaaa" in ok.flow.set_index("criterion").loc["another protocol",
                                                                                             "note"]


def test_no_trial_left_is_an_error_that_says_why():
    frame = study_frame()
    frame["simulated"] = True
    with pytest.raises(AnalysisError, match=r"no test trials are left after the exclusions \(another protocol: 1 "
                                            r"participant\(s\), 13 row\(s\); simulated participants: 7 "
                                            r"participant\(s\), 91 row\(s\)\); to analyse simulated participants "
                                            r"set exclude_simulated = false.*--include-simulated"):
        apply_exclusions(frame, None, protocol_hash=H)


def test_a_missing_exclusion_column_is_named():
    frame = study_frame().drop(columns=["attention_passed"])
    with pytest.raises(AnalysisError, match="data.csv: the exclusions needs the column 'attention_passed'"):
        apply_exclusions(frame, None, protocol_hash=H, source="data.csv")


# ------------------------------------------------------------------------------------------------ the report
def test_the_report_tables_write_every_float_in_full_after_colour_is_imported(mixed):
    """colour-science switches numpy to its legacy printing on import, under which pandas writes 12 significant
    digits; the report's CSV tables read back as exactly the floats of their JSON twins."""
    import sys

    assert "colour" in sys.modules  # the study's stimuli were rendered in this process
    out = mixed["report"]
    checked = 0
    for path in (out / "tables").glob("*.csv"):
        csv = pd.read_csv(path, keep_default_na=False)
        table = from_jsonable(json.loads(path.with_suffix(".json").read_text()))
        for column in table.columns:
            if pd.api.types.is_float_dtype(table[column]) and pd.api.types.is_float_dtype(csv[column]):
                assert np.array_equal(csv[column].to_numpy(), table[column].to_numpy(), equal_nan=True), \
                    (path.name, column)
                checked += 1
    assert checked > 20


def test_the_report_folder_holds_every_table_as_csv_and_json(mixed):
    out = mixed["report"]
    assert sorted(p.name for p in out.iterdir()) == ["figures", "report.html", "results.json", "tables"]
    names = {p.stem for p in (out / "tables").glob("*.csv")}
    assert names == {p.stem for p in (out / "tables").glob("*.json")}
    # the timing tables need clips (tests/test_analysis_timing.py): a study of pictures skips them
    timing = {n for n in TABLES if n.startswith("timing_") or n.endswith("_by_rise")}
    assert set(TABLES) - timing | {"settings", "exclusions", "participants", "excluded_rows", "psychometric_curves",
                                   "skipped"} == names
    for name in names:
        csv = pd.read_csv(out / "tables" / f"{name}.csv", keep_default_na=False)
        table = from_jsonable(json.loads((out / "tables" / f"{name}.json").read_text()))
        assert list(csv.columns) == list(table.columns) and len(csv) == len(table), name
        assert {"estimable", "note"} <= set(table.columns), name
    results = AnalysisResults.from_json((out / "results.json").read_text())
    assert set(results.tables) | set(results.skipped) == set(TABLES)
    prov = results.provenance
    assert prov["files"]["protocol_hash"] == mixed["protocol"].hash and prov["n_participants"] == 11
    assert prov["n_participants_recorded"] == 12 and prov["n_participants_excluded"] == 1
    assert prov["versions"]["facsim"] and prov["date"].endswith("+00:00")


def test_the_report_is_self_contained_under_a_strict_policy(mixed, analysis_kit):
    path = mixed["report"] / "report.html"
    page = analysis_kit.parse_page(path)
    tags = [t for t, _ in page.tags]
    assert "script" not in tags and "link" not in tags and "iframe" not in tags and "object" not in tags
    for tag, attrs in page.tags:
        for key in ("src", "href", "srcset", "action", "data", "poster"):
            if key in attrs:
                assert attrs[key].startswith(("data:", "#")), (tag, key, attrs[key][:60])
        assert "style" not in attrs, tag  # inline style attributes would need 'unsafe-inline'
        assert not any(k.startswith("on") for k in attrs), tag
    anchors = {a["href"][1:] for t, a in page.tags if t == "a" and a.get("href", "").startswith("#")}
    ids = {a["id"] for _, a in page.tags if "id" in a}
    assert anchors <= ids
    (policy,) = [a["content"] for t, a in page.tags if t == "meta" and a.get("http-equiv") ==
                 "Content-Security-Policy"]
    assert policy.startswith("default-src 'none'; img-src data:;") and "unsafe" not in policy
    digest = base64.b64encode(hashlib.sha256("".join(page.styles).encode()).digest()).decode()
    assert f"style-src 'sha256-{digest}'" in policy
    text = path.read_text()
    assert "url(" not in "".join(page.styles) and "@import" not in text


def test_no_cell_reads_nan_and_every_empty_cell_has_its_reason(mixed, analysis_kit):
    page = analysis_kit.parse_page(mixed["report"] / "report.html")
    assert len(page.cells) > 500
    for attrs, text in page.cells:
        assert not re.search(r"\b(nan|NaN|None|<NA>|inf)\b", text), text
        if "na" in attrs.get("class", "").split():
            assert text in ("n/e", "n/a") and attrs.get("title"), (attrs, text)
    # the tables themselves: a NaN in a result is never without its note
    for name in TABLES:
        path = mixed["report"] / "tables" / f"{name}.json"
        if not path.exists():
            continue
        table = from_jsonable(json.loads(path.read_text()))
        numeric = table.select_dtypes("number")
        numeric = numeric[[c for c in numeric.columns if not c.startswith(("factor.", "rating."))]]
        for i in numeric.index[numeric.isna().any(axis=1)]:
            assert table.loc[i, "note"], (name, i)
            if not table.loc[i, "estimable"]:
                assert is_not_estimable(table.loc[i, "note"]), (name, i)


def test_the_figures_are_embedded_and_written(mixed, analysis_kit):
    out = mixed["report"]
    files = {p.stem: p.read_bytes() for p in (out / "figures").glob("*.png")}
    assert {"confusion", "hit_rates_hu", "psychometric", "ratings", "factor_effects", "stimuli"} <= set(files)
    assert any(n.startswith("domain_") and n.endswith("_recognition") for n in files)
    assert any(n.startswith("domain_") and n.endswith("_choices") for n in files)
    page = analysis_kit.parse_page(out / "report.html")
    embedded = {base64.b64decode(a["src"].split(",", 1)[1]) for t, a in page.tags if t == "img"}
    for name, data in files.items():
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and data in embedded, name
    alts = [a.get("alt", "") for t, a in page.tags if t == "img"]
    assert all(alts)


def test_the_report_says_what_each_section_shows_and_how(mixed):
    text = (mixed["report"] / "report.html").read_text()
    plain = re.sub(r"<[^>]+>", "", text)
    for words in ("Wagner's (1993) unbiased hit rate", "Wilson's (1927) score interval", "Holm (1979) corrected",
                  "participant mean", "pooled", "arcsine", "Wichmann", "Liang", "Okabe", "cividis",
                  "Cohen's (1960) kappa", "Fleiss' (1971) kappa", "Hautus 1995",
                  "Alkawaz et al.", mixed["protocol"].hash, "11 analysed of 12 recorded under this protocol",
                  "facsim 0.1.0", "(UTC)", "incomplete sessions", "responses too fast", "in the manifest, shown to "
                  "nobody", "anger-flush:1@expression", "(none)", "Factor effects", "Domain control map"):
        assert words in plain or words in text, words
    for anchor in ("exclusions", "overall", "confusion", "hu", "detection", "psychometric", "ratings", "effects",
                   "domain", "stimuli", "files", "references"):
        assert f'<section id="{anchor}">' in text, anchor
    assert '<section id="timing">' not in text  # pictures only: no timeline factors


def test_the_stimulus_table_lists_the_unseen_stimulus_and_the_files(mixed, analysis_kit):
    table = from_jsonable(json.loads((mixed["report"] / "tables" / "stimuli.json").read_text()))
    row = table[table["stimulus_id"] == mixed["unseen"]].iloc[0]
    assert row["note"] == "not estimable: in the manifest, shown to nobody" and row["n"] == 0
    assert table["file"].str.startswith("images/").all()
    assert len(table) == len(analysis_kit.manifest_trials(mixed["stimuli"]))


def test_the_fast_trials_and_the_incomplete_session_are_in_the_flow(mixed):
    flow = pd.read_csv(mixed["report"] / "tables" / "exclusions.csv").set_index("criterion")
    assert flow.loc["incomplete sessions", "participants_excluded"] == 1
    fast = mixed["rows"].loc[[3, 10, 40]]
    expected = int((fast["participant"] != "sim-00011").sum())
    assert flow.loc["responses too fast", "test_trials_excluded"] == expected
    assert "simulated participants" not in flow.index  # exclude_simulated = false in the protocol


def test_a_report_replaces_an_earlier_one_only(mixed, tmp_path):
    from analysis.report import ReportError, make_report

    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    with pytest.raises(ReportError, match="holds files that are not an earlier report's \\(notes.txt\\)"):
        make_report(mixed["protocol"], mixed["export"], mixed["stimuli"], busy)
    assert sorted(p.name for p in busy.iterdir()) == ["notes.txt"]


def test_one_participant_gives_marked_cells_not_an_error(mixed, tmp_path, analysis_kit):
    from analysis.report import make_report

    rows = mixed["rows"][mixed["rows"]["participant"] == "sim-00000"]
    export = analysis_kit.write_export(rows, tmp_path / "export", mixed["protocol"].name)
    out = make_report(mixed["protocol"], export, mixed["stimuli"], tmp_path / "report")
    tests = pd.read_csv(out / "tables" / "unbiased_hit_rate_tests.csv")
    assert not tests["estimable"].any()
    assert tests["note"].str.contains("the test needs at least 2 participants").all()
    hu = pd.read_csv(out / "tables" / "unbiased_hit_rates.csv")
    assert hu["note"].str.contains("interval not estimable: the participant bootstrap needs at least 2").all()
    page = analysis_kit.parse_page(out / "report.html")
    assert any(text == "n/e" for _, text in page.cells)


def test_an_empty_condition_is_marked_in_every_table(mixed, tmp_path, analysis_kit):
    from analysis.report import make_report

    text = MIXED.replace("[analysis]\n", "[[presentation.conditions]]\nname = \"plain\"\nblocks = [\"emotions\", "
                                         "\"neutral\", \"grid\"]\n[[presentation.conditions]]\nname = \"other\"\n"
                                         "blocks = [\"emotions\"]\n[analysis]\nsplit_by = \"condition\"\n")
    path = tmp_path / "split.toml"
    path.write_text(text)
    protocol = load_protocol(path)
    rows = mixed["rows"].assign(protocol_hash=protocol.hash, condition="plain")
    export = analysis_kit.write_export(rows, tmp_path / "export", protocol.name)
    out = make_report(protocol, export, mixed["stimuli"], tmp_path / "report",
                      accept_hashes=[])
    hits = pd.read_csv(out / "tables" / "hit_rates.csv", keep_default_na=False)
    other = hits[hits["condition"] == "other"]
    assert len(other) == 1 and other["note"].iloc[0] == "not estimable: no test trials in condition 'other'"
    assert set(hits["condition"]) == {"plain", "other"}
    assert (out / "figures" / "confusion_plain.png").is_file()
    page = analysis_kit.parse_page(out / "report.html")
    for _, text in page.cells:
        assert not re.search(r"\b(nan|NaN|None)\b", text), text


def test_load_study_joins_and_reports_the_stimulus_set(mixed):
    study = load_study(mixed["protocol"], mixed["export"], mixed["stimuli"])
    assert study.files["data_sha256"] == hashlib.sha256(
        Path(study.files["data"]).read_bytes()).hexdigest()
    assert study.files["manifest"].endswith("manifest.parquet")
    assert study.config.labels == ("anger", "fear", "happiness", "sadness", "neutral")
    assert study.config.factors == ("tints",) and study.config.n_boot == 100
    fast_kept = int((mixed["rows"].loc[[3, 10, 40], "participant"] != "sim-00011").sum())
    assert len(study.trials) == len(mixed["rows"]) - 33 - fast_kept  # 33 trials of the incomplete session
    assert study.notes == []


#: The modules whose exported names must resolve and be documented.
PUBLIC = ["analysis.load", "analysis.report", "analysis.report.figures", "analysis.report.html", "analysis.commands",
          "stimuli.protocol.analysis"]


@pytest.mark.parametrize("module", PUBLIC)
def test_every_public_name_resolves_and_is_documented(module):
    import importlib

    mod = importlib.import_module(module)
    assert mod.__doc__
    for name in mod.__all__:
        obj = getattr(mod, name)
        if callable(obj) and not isinstance(obj, dict):
            assert obj.__doc__, f"{module}.{name} has no docstring"


def test_the_okabe_ito_colours_and_a_marker_per_series():
    from analysis.report.figures import MARKERS, OKABE_ITO, colour_of

    assert set(OKABE_ITO.values()) == {"#E69F00", "#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7",
                                       "#000000"}
    assert len({colour_of(i) for i in range(8)}) == 8 and len(set(MARKERS)) == 8


def test_an_empty_cell_says_why_it_is_empty():
    from analysis.report.html import cell, missing_word

    assert cell(float("nan"), "ci_low", "interval not estimable: one participant", True) == ("n/e", "na")
    assert cell(None, "df", "df: not applicable (Wald z)", True) == ("n/a", "na")
    assert cell(float("nan"), "ci_low", "fixed at 1/k: no interval", True) == ("n/a", "na")
    assert cell(pd.NA, "estimate", "not estimable: nothing", False) == ("n/e", "na")
    assert missing_word("sd", "sd: not applicable (see the participant-mean row)", True) == "n/a"
    assert cell(0.00042, "p", kind="p") == ("< 0.001", "num") and cell(1234.5, "n")[0] == "1,234"
    assert cell("<b>", "label") == ("&lt;b&gt;", "") and cell(True) == ("yes", "")


# --------------------------------------------------------------------------------- what a reader of the page sees
def test_a_header_only_table_is_called_empty():
    empty = study_frame().iloc[:0]
    with pytest.raises(AnalysisError, match=r"^t\.tsv: the table is empty: it has its columns but no rows") as err:
        apply_exclusions(empty, None, protocol_hash=H, source="t.tsv")
    assert "protocol(s)" not in str(err.value)


def test_the_exclusion_flow_notes_have_no_stray_separator():
    flow = apply_exclusions(study_frame(), None, protocol_hash=H).flow.set_index("criterion")
    note = flow.loc["failed attention checks", "note"]
    assert note == "an unanswered check counts as failed" or not note.startswith(";"), note
    for n in flow["note"]:
        assert not n.startswith(";") and not n.endswith(";") and "; ;" not in n, n


def test_every_row_and_column_prints(mixed):
    from analysis.report.html import STYLE

    print_css = STYLE[STYLE.index("@page"):]
    for rule in ("@page { size: A4 landscape; margin: 12mm; }", ".scroll { max-height: none; overflow: visible;",
                 "th { position: static; }", "td:not(.num) { overflow-wrap: anywhere; }"):
        assert rule in print_css, rule
    text = (mixed["report"] / "report.html").read_text()
    assert "@media print" in text  # the page carries it, under the page's own style hash


def test_no_number_is_written_in_scientific_notation(mixed):
    from analysis.report.html import cell

    assert cell(-0.00806, digits=2)[0] == "-0.01" and cell(0.0049, digits=2)[0] == "0.0049"
    assert cell(-8.06e-5, digits=3)[0] == "-0.000081"
    text = (mixed["report"] / "report.html").read_text()
    cells = re.findall(r"<td[^>]*>([^<]*)</td>", text)
    assert not [c for c in cells if re.search(r"\d[eE][-+]\d", c)]


def test_the_stimulus_order_is_stated(mixed):
    text = (mixed["report"] / "report.html").read_text()
    assert "Rows are sorted by emotion, in the label order of every table (anger, fear, happiness, sadness, " \
           "neutral), then by recognition from lowest to highest" in text


def test_the_settings_say_how_the_psychometric_functions_were_fitted(mixed):
    settings = pd.read_csv(mixed["report"] / "tables" / "settings.csv", keep_default_na=False).set_index("setting")
    assert settings.loc["psychometric_method", "value"] == "bayes"
    assert settings.loc["psychometric_method", "source"].startswith("facsim's default, not a protocol setting")
    text = (mixed["report"] / "report.html").read_text()
    assert "Fitted the Bayesian way, as psignifit 4 does (Sch&uuml;tt et al. 2016)" in text
    assert "Sch&uuml;tt, H. H., Harmeling, S., Macke, J. H., &amp; Wichmann, F. A. (2016)" in text


def test_a_label_never_shown_has_its_row_on_the_page(mixed, analysis_kit, tmp_path):
    from analysis.report import make_report

    rows = mixed["rows"][mixed["rows"]["correct_label"] != "sadness"]  # sadness is offered, never shown
    export = analysis_kit.write_export(rows, tmp_path / "export", mixed["protocol"].name)
    out = make_report(mixed["protocol"], export, mixed["stimuli"], tmp_path / "report")
    for name in ("hit_rates", "unbiased_hit_rates", "signal_detection", "unbiased_hit_rate_tests"):
        table = pd.read_csv(out / "tables" / f"{name}.csv", keep_default_na=False)
        sad = table[table["emotion"] == "sadness"]
        assert len(sad) and sad["note"].str.startswith("not estimable: never shown: no face of sadness").all(), name
    page = analysis_kit.parse_page(out / "report.html")
    cells = [c for _, c in page.cells]
    assert any(c.startswith("not estimable: never shown: no face of sadness") for c in cells)


def test_printing_hides_no_row_or_column(mixed, new_page):
    """In Chromium under print media, at the width the page's landscape A4 leaves inside its 12 mm margins
    (1032 px), no table box keeps a row or a column out of sight (on screen the long tables scroll in their box)."""
    page, _ = new_page(1032, 700)
    page.goto((mixed["report"] / "report.html").resolve().as_uri())
    hidden = "[...document.querySelectorAll('.scroll')].filter(e => e.scrollHeight > e.clientHeight + 1 " \
             "|| e.scrollWidth > e.clientWidth + 1).length"
    assert page.evaluate(hidden) > 0  # on screen the participants' and the stimuli's tables scroll
    page.emulate_media(media="print")
    assert page.evaluate(hidden) == 0
    page.pdf(path=str(mixed["root"] / "report.pdf"))  # and the page prints
    assert (mixed["root"] / "report.pdf").stat().st_size > 10_000
