"""``facsim analyse`` end to end, as a subprocess: a real export (sessions planned by ``study.plan.build_plan``
for a real rendered set, stored in a real SQLite study store, written by ``study.export.write_dataset``) with
every exclusion reason, a realistic simulated replication of Alkawaz et al. (2015) (4 emotions x 5 intensities +
neutral, 30 participants, default settings), and bad input: one line, exit status 2, nothing written."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stimuli.protocol import load_protocol

REPO = Path(__file__).resolve().parents[1]

#: Nine faces (neutral, four emotions at two intensities), a practice trial, two attention checks, a slider.
STORED = """
facsim_protocol = 1
[study]
name = "analyse-cli"
title = "facsim analyse on a real export"
[stimuli]
size = 32
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["neutral", "anger", "happiness", "sadness", "fear"]
intensities = [0.5, 1.0]
[presentation]
fixation_ms = 0
fullscreen = false
[presentation.practice]
trials = 1
[presentation.attention]
checks = 2
[[responses.ratings]]
name = "intensity"
prompt = "How intense is the expression?"
[analysis]
n_boot = 50
"""

CHECK = {"width": 1280, "height": 720, "browser": "chrome", "browser_version": "126.0", "mobile": False,
         "os": "Linux", "fullscreen": True, "vsync_rate": 60.0, "passed": True}
CLIENT = {"user_agent": "Mozilla/5.0", "screen_width": 1920, "screen_height": 1080, "window_width": 1200,
          "window_height": 700, "device_pixel_ratio": 1, "language": "en", "timezone": "UTC"}


def run_cli(*args, timeout=300, umask=-1) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "facsim", "analyse", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout, umask=umask)


def one_line_error(result) -> str:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    text = result.stderr.strip()
    assert "\n" not in text and text.startswith("facsim: error: "), text
    assert "Traceback" not in result.stderr
    return text


# ------------------------------------------------------------------------------------------------ a real export
def _session(store, protocol, catalogue, participant: str, seed: int, *, protocol_hash=None, fail_checks=0,
             simulated=False, complete=True, fast=0, slow=0, timeout=0) -> int:
    """One participant through a plan from ``build_plan``: every node answered (the correct label three times
    in four), then the session set complete; returns the number of trial records stored."""
    from study.plan import build_plan, conditions
    from study.store import RecordIn

    plan = build_plan(protocol, catalogue, seed=seed, condition=conditions(protocol)[0])
    row, _key, created = store.open_session_sync(
        study=protocol.name, protocol_hash=protocol_hash or protocol.hash, participant=participant, platform="link",
        params={"participant": participant}, client=dict(CLIENT),
        choose=lambda counts: (plan.condition, seed, plan.to_json()))
    assert created
    rng = np.random.default_rng(seed)
    records, n_trials, n_test = [], 0, 0
    failed = 0
    for node in plan.nodes:
        if not node["record"]:
            continue
        kind = node["kind"]
        if kind != "trial":
            payload = {"consent": True} if kind == "consent" else dict(CHECK) if kind == "browser-check" else \
                {"rt": 100}
            records.append(RecordIn(node["index"], kind, None, payload, 1.7e12))
            continue
        labels = [c["label"] for c in node["choices"]]
        target = node["private"].get("instructed") or node["private"]["correct"]
        if node["phase"] == "attention" and failed < fail_checks:
            answer = next(lab for lab in labels if lab != target)
            failed += 1
        elif node["phase"] == "attention" or rng.random() < 0.75:
            answer = target
        else:
            answer = labels[int(rng.integers(len(labels)))]
        rt = float(rng.lognormal(6.9, 0.3))
        choice = labels.index(answer)
        if node["phase"] == "test":
            if n_test < fast:
                rt = 90.0
            elif n_test < fast + slow:
                rt = 45_000.0
            elif n_test < fast + slow + timeout:
                rt, choice = None, None
            n_test += 1
        ratings = {r["name"]: {"value": int(rng.integers(0, 101)), "start": r["start"], "moved": True, "rt": 700.0}
                   for r in node["ratings"]}
        payload = {"choice": choice, "rt": rt, "onset": 1000.0, "offset": 1000.0 + (rt or 0), "duration": rt,
                   "frame_interval": 16.7, "ratings": ratings, "free_text": None, "fullscreen_exits": 0,
                   "simulated": simulated}
        records.append(RecordIn(node["index"], "trial", node["phase"], payload, 1.7e12 + n_trials))
        n_trials += 1
    if not complete:
        records = records[: len(records) // 2]
        n_trials = sum(r.kind == "trial" for r in records)
    store.submit_sync(row.id, records, protocol_hash=row.protocol_hash)
    if complete:
        store.set_status_sync(row.id, "complete")
    return n_trials


@pytest.fixture(scope="module")
def stored(make_study, make_clock, tmp_path_factory):
    """A real export of STORED: p01-p06 fine; p07 fails one of two attention checks; p08 leaves halfway; p09
    is simulated; p10 has two responses too fast, one too slow and a time-out; p11 took part under another
    version of the protocol (another hash)."""
    from study.catalogue import Catalogue
    from study.export import write_dataset
    from study.store import Store

    root = tmp_path_factory.mktemp("analyse-cli")
    protocol_path, stimuli = make_study(text=STORED)
    protocol = load_protocol(protocol_path)
    catalogue = Catalogue.build(stimuli, root / "cache")
    counts = {}
    with Store(f"sqlite:///{root / 'study.db'}", clock=make_clock(tick=0.001)) as store:  # distinct times
        for i in range(1, 7):
            counts[f"p0{i}"] = _session(store, protocol, catalogue, f"p0{i}", 100 + i)
        counts["p07"] = _session(store, protocol, catalogue, "p07", 107, fail_checks=1)
        counts["p08"] = _session(store, protocol, catalogue, "p08", 108, complete=False)
        counts["p09"] = _session(store, protocol, catalogue, "p09", 109, simulated=True)
        counts["p10"] = _session(store, protocol, catalogue, "p10", 110, fast=2, slow=1, timeout=1)
        counts["p11"] = _session(store, protocol, catalogue, "p11", 111, protocol_hash="b" * 64)
        export = write_dataset(store, root / "export")
    return {"protocol": protocol_path, "stimuli": stimuli, "export": export, "counts": counts, "root": root,
            "hash": protocol.hash}


@pytest.fixture(scope="module")
def stored_report(stored):
    out = stored["root"] / "report"
    result = run_cli(stored["protocol"], "--data", stored["export"], "--stimuli", stored["stimuli"], "-o", out)
    assert result.returncode == 0, result.stderr
    return out, result


def test_the_command_writes_the_report_and_says_where(stored_report):
    out, result = stored_report
    assert result.stdout.strip() == str(out / "report.html")
    assert result.stderr.strip() == ("facsim analyse: 7 participant(s) analysed of 10 (3 excluded), 60 test trials, "
                                     "14 tables, 10 not applicable")  # 7 of them: the timing tables of a study of stills
    assert (out / "report.html").is_file() and (out / "results.json").is_file()
    for name in ("exclusions", "participants", "hit_rates", "psychometric_fits", "ratings_by_emotion", "stimuli"):
        assert (out / "tables" / f"{name}.csv").is_file() and (out / "tables" / f"{name}.json").is_file()


def test_every_exclusion_of_the_real_export_is_counted(stored, stored_report):
    out, _ = stored_report
    flow = pd.read_csv(out / "tables" / "exclusions.csv", keep_default_na=False).set_index("criterion")
    counts = stored["counts"]
    assert flow.loc["rows read", "rows_excluded"] == 0
    assert flow.loc["rows read", "note"] == f"{sum(counts.values())} rows, 11 participant(s)"
    expect = {"another protocol": (1, 9, 12), "simulated participants": (1, 9, 12),
              "incomplete sessions": (1, None, counts["p08"]), "failed attention checks": (1, 9, 12),
              "practice trials": (0, 0, 7), "attention-check trials": (0, 0, 14), "responses too fast": (0, 2, 2),
              "responses too slow": (0, 1, 1)}
    for criterion, (people, tests, rows) in expect.items():
        row = flow.loc[criterion]
        assert row["participants_excluded"] == people and row["rows_excluded"] == rows, criterion
        if tests is not None:
            assert row["test_trials_excluded"] == tests, criterion
    assert flow.loc["responses too slow", "participants_remaining"] == 7
    assert flow.loc["responses too slow", "test_trials_remaining"] == 7 * 9 - 3
    assert flow.loc["another protocol", "note"] == "bbbbbbbbbbbb: 12 rows, 1 participant(s)"
    assert "1 test trial(s) without a response time (time-outs) kept" in flow.loc["responses too fast", "note"]
    people = pd.read_csv(out / "tables" / "participants.csv", keep_default_na=False).set_index("participant")
    assert people.loc["p07", "excluded_by"] == "failed attention checks"
    assert people.loc["p07", "rules_met"] == "attention 1/2 passed"
    assert people.loc["p08", "excluded_by"] == "incomplete sessions" and people.loc["p08", "status"] == "active"
    assert people.loc["p09", "excluded_by"] == "simulated participants"
    assert people.loc["p11", "excluded_by"] == "another protocol"
    assert people.loc["p10", "rules_met"] == "2 test trial(s) too fast; 1 test trial(s) too slow"
    assert people.loc["p10", "test_trials_analysed"] == 6
    results = json.loads((out / "results.json").read_text())
    assert results["provenance"]["n_no_response"] == 1  # the time-out, kept and counted


def test_the_report_of_the_real_export_reads_like_one(stored, stored_report, analysis_kit):
    out, _ = stored_report
    text = (out / "report.html").read_text()
    assert stored["hash"] in text and "7 analysed of 10 recorded under this protocol" in text
    page = analysis_kit.parse_page(out / "report.html")
    for tag, attrs in page.tags:
        for key in ("src", "href"):
            if key in attrs:
                assert attrs[key].startswith(("data:", "#")), (tag, attrs[key][:40])
    for _, cell in page.cells:
        assert "nan" not in cell.lower().split()


def test_simulated_participants_can_be_included(stored, tmp_path):
    result = run_cli(stored["protocol"], "--data", stored["export"], "--stimuli", stored["stimuli"], "-o",
                     tmp_path / "r", "--include-simulated")
    assert result.returncode == 0, result.stderr
    assert "8 participant(s) analysed of 10" in result.stderr
    text = (tmp_path / "r" / "report.html").read_text()
    assert "simulated participants are included (--include-simulated)" in text


def test_the_report_names_who_kept_the_simulated_participants(stored, tmp_path):
    from analysis.report import make_report

    who = "the demo, whose participants are all simulated"
    make_report(stored["protocol"], stored["export"], stored["stimuli"], tmp_path / "r", include_simulated=who)
    text = (tmp_path / "r" / "report.html").read_text()
    assert f"simulated participants are included ({who})" in text
    assert f"simulated participants are <b>kept</b> ({who}, although" in text
    assert "--include-simulated" not in text  # nobody typed it


def test_an_earlier_protocol_version_can_be_admitted(stored, tmp_path):
    result = run_cli(stored["protocol"], "--data", stored["export"], "--stimuli", stored["stimuli"], "-o",
                     tmp_path / "r", "--accept-hash", "b" * 64)
    assert result.returncode == 0, result.stderr
    assert "8 participant(s) analysed of 11" in result.stderr
    flow = pd.read_csv(tmp_path / "r" / "tables" / "exclusions.csv", keep_default_na=False).set_index("criterion")
    assert flow.loc["another protocol", "rows_excluded"] == 0
    assert "admitted with --accept-hash: bbbbbbbbbbbb (12 rows)" in flow.loc["another protocol", "note"]


# ------------------------------------------------------------------------------------------------ realistic
ALKAWAZ_THRESHOLDS = {"anger": 0.45, "fear": 0.6, "happiness": 0.3, "sadness": 0.5}


@pytest.fixture(scope="module")
def alkawaz(make_study, analysis_kit, tmp_path_factory):
    """The seed paper's replication protocol (21 faces, default [analysis]) rendered at 32 px, and 30 simulated
    participants who see every face twice."""
    root = tmp_path_factory.mktemp("alkawaz")
    text = (REPO / "protocols" / "alkawaz2015.toml").read_text().replace("size = 512", "size = 32")
    protocol_path, stimuli = make_study(text=text)
    protocol = load_protocol(protocol_path)
    obs = analysis_kit.observer(errors={"fear": {"sadness": 1, "anger": 0.3, "happiness": 0.1, "neutral": 1},
                                        "anger": {"sadness": 0.5, "fear": 0.5, "happiness": 0.1, "neutral": 1}})
    rows = obs.simulate(analysis_kit.manifest_trials(stimuli), 30, seed=11, repetitions=2, study=protocol.name,
                        protocol_hash=protocol.hash)
    export = analysis_kit.write_export(rows, root / "export", protocol.name)
    out = root / "report"
    result = run_cli(protocol_path, "--data", export, "--stimuli", stimuli, "-o", out, "--include-simulated")
    assert result.returncode == 0, result.stderr
    return {"out": out, "result": result, "rows": rows, "observer": obs}


def test_a_realistic_study_recovers_what_was_simulated(alkawaz):
    out = alkawaz["out"]
    assert "30 participant(s) analysed of 30 (0 excluded), 1260 test trials" in alkawaz["result"].stderr
    fits = pd.read_csv(out / "tables" / "psychometric_fits.csv")
    for emotion, threshold in ALKAWAZ_THRESHOLDS.items():
        row = fits[(fits["emotion"] == emotion) & (fits["parameter"] == "threshold")].iloc[0]
        assert abs(row["estimate"] - threshold) < 0.12, (emotion, row["estimate"])
        assert row["ci_low"] < row["estimate"] < row["ci_high"] and row["identified"] == "yes"
        assert row["n_boot"] == 0 and "credible interval" in row["ci_method"]  # the Bayesian fit: no resamples
    hu = pd.read_csv(out / "tables" / "unbiased_hit_rates.csv")
    assert set(hu["level"]) == {"participant mean", "pooled"} and hu["estimable"].all()
    tests = pd.read_csv(out / "tables" / "unbiased_hit_rate_tests.csv")
    assert tests["reject"].all()  # every emotion well above chance
    skipped = pd.read_csv(out / "tables" / "skipped.csv", keep_default_na=False)
    timing = {n for n in skipped["table"] if n.startswith("timing_") or n.endswith("_by_rise")}  # no clips
    assert set(skipped["table"]) - timing == {"ratings_by_emotion", "ratings_by_level", "domain_choices",
                                              "domain_recognition", "factor_effects"}
    stimuli = pd.read_csv(out / "tables" / "stimuli.csv", keep_default_na=False)
    low = stimuli[(stimuli["factor.intensity"] == 0.2) & (stimuli["emotion"] != "neutral")]
    assert low["flagged"].astype(str).eq("True").all()  # the weakest faces fall under the criterion 0.5
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figures == ["confusion.png", "hit_rates_hu.png", "psychometric.png", "stimuli.png"]


# ------------------------------------------------------------------------------------------------ bad input
@pytest.fixture()
def bad(stored, tmp_path, analysis_kit):
    """A copy of the stored export's table to spoil, in a new export folder."""
    from analysis.load import read_trials

    rows = read_trials(next((stored["export"] / "data").glob("*_data.csv")))
    name = load_protocol(stored["protocol"]).name

    def write(frame):
        return analysis_kit.write_export(frame, tmp_path / "export", name)

    return rows, write


def test_a_misnamed_column_is_one_line_naming_file_and_column(stored, bad, tmp_path):
    rows, write = bad
    export = write(rows.rename(columns={"response_label": "response_lable"}))
    text = one_line_error(run_cli(stored["protocol"], "--data", export, "--stimuli", stored["stimuli"], "-o",
                                  tmp_path / "r"))
    assert "study-analysecli_data.csv: the analysis needs the column 'response_label'" in text
    assert "did you mean 'response_lable'" in text
    assert not (tmp_path / "r").exists()


def test_bad_input_is_one_line_and_nothing_is_written(stored, bad, tmp_path, capsys):
    from facsim.cli import main

    rows, write = bad
    protocol, stimuli = stored["protocol"], stored["stimuli"]

    def fails(data, out, *extra, stimuli_dir=stimuli) -> str:
        status = main(["analyse", str(protocol), "--data", str(data), "--stimuli", str(stimuli_dir), "-o", str(out),
                       *extra])
        err = capsys.readouterr().err.strip()
        assert status == 2 and "\n" not in err and err.startswith("facsim: error: "), err
        return err

    unknown = rows.copy()
    unknown["stimulus_id"] = unknown["stimulus_id"].mask(unknown.index < 5, "s" + "f" * 16)
    export = write(unknown)
    assert "1 stimulus id(s) (5 row(s)) are not in the manifest of" in fails(export, tmp_path / "r1")
    assert "'sffffffffffffffff'" in fails(export, tmp_path / "r1")

    other = rows.assign(protocol_hash="c" * 64)
    assert "none of its" in fails(write(other), tmp_path / "r2") and "--accept-hash" in fails(write(other),
                                                                                              tmp_path / "r2")
    typed = rows.astype({"rt_ms": "string"})
    typed.loc[3, "rt_ms"] = "slow"
    assert "column 'rt_ms' must hold numbers; line 5 holds 'slow'" in fails(write(typed), tmp_path / "r3")

    empty = tmp_path / "empty-export"
    empty.mkdir()
    assert "no tidy table of study 'analyse-cli'" in fails(empty, tmp_path / "r4")
    assert "no manifest at" in fails(stored["export"], tmp_path / "r5", stimuli_dir=tmp_path)

    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "keep.txt").write_text("mine")
    assert "holds files that are not an earlier report's (keep.txt)" in fails(stored["export"], busy)

    everyone_simulated = rows.assign(simulated=True)
    msg = fails(write(everyone_simulated), tmp_path / "r6")
    assert "no test trials are left after the exclusions" in msg and "--include-simulated" in msg
    for name in ("r1", "r2", "r3", "r4", "r5", "r6"):
        assert not (tmp_path / name).exists(), name
    assert sorted(p.name for p in busy.iterdir()) == ["keep.txt"]


def test_a_report_folder_that_cannot_be_made_is_one_line(stored, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    text = one_line_error(run_cli(stored["protocol"], "--data", stored["export"], "--stimuli", stored["stimuli"],
                                  "-o", blocker / "report"))
    assert f"cannot write the report to '{blocker / 'report'}'" in text and f"'{blocker}' is not a folder" in text
    if os.geteuid() != 0:  # root writes into a read-only folder
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o555)
        try:
            text = one_line_error(run_cli(stored["protocol"], "--data", stored["export"], "--stimuli",
                                          stored["stimuli"], "-o", locked / "report"))
        finally:
            locked.chmod(0o755)
        assert "Permission denied" in text and not list(locked.iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"] + (["locked"] if os.geteuid() else [])


def test_the_report_folders_follow_the_umask(stored, tmp_path):
    out = tmp_path / "report"
    result = run_cli(stored["protocol"], "--data", stored["export"], "--stimuli", stored["stimuli"], "-o", out,
                     umask=0o027)
    assert result.returncode == 0, result.stderr
    for folder in (out, out / "tables", out / "figures"):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o750, folder


def test_the_command_is_listed_with_its_options():
    result = subprocess.run([sys.executable, "-m", "facsim", "analyse", "--help"], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0
    for option in ("--data", "--stimuli", "--output", "--include-simulated", "--accept-hash"):
        assert option in result.stdout
