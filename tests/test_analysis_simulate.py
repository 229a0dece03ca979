"""``facsim simulate``: observer files, per-participant answers, and simulated participants through the real
server and Chromium (``--via browser``) or straight into the store (``--via direct``).

The real parts: a stimulus set rendered by the real renderer (32 px), the real ``facsim serve`` subprocess,
Debian's Chromium through Playwright running the real client under jsPsych's simulation, a real SQLite store and
the real export. The answers stored must be exactly the observer's, the two ways must give the same tidy table
(but for ids, clocks and the browser's own description), and the analysis of a large direct run must recover
the observer's known unbiased hit rates and psychometric thresholds.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.models.functions import psi
from analysis.simulate import Observer, Psychometric, factorial_trials
from analysis.simulate.observer_file import DEFAULT_OBSERVER, ObserverFileError, load_observer, parse_observer
from analysis.simulate.respond import Respondent, trial_frame
from facsim.simulation import SimulationSetup, simulate_study

REPO = Path(__file__).resolve().parents[1]

SIX = ["anger", "disgust", "fear", "happiness", "sadness", "surprise"]

#: The columns that may differ between --via browser and --via direct: ids and clocks, and what the browser
#: says about itself (the browser check's measurements).
MAY_DIFFER = {"session", "client_time_us", "server_time_us", "browser", "browser_version", "os", "mobile",
              "screen_width", "screen_height", "window_width", "window_height",
              # the browser run's participants all come from one browser, so the server flags them as one
              # fingerprint with several participant ids; the direct run has no server to flag anything
              "flag_duplicate_fingerprint", "flag_reasons"}

#: The recovery study: neutral + four expressions at five intensities, each face shown twice.
RECOVERY_PROTOCOL = """
facsim_protocol = 1
[study]
name = "simulate-recovery"
[stimuli]
size = 32
[[stimuli.blocks]]
name = "series"
design = "factorial"
expressions = ["neutral", "anger", "fear", "happiness", "sadness"]
intensities = [0.2, 0.4, 0.6, 0.8, 1.0]
[presentation]
fixation_ms = 0
fullscreen = false
min_width = 0
min_height = 0
repetitions = 2
"""

#: An observer without variation between participants (so the typical participant's truth is the population's).
RECOVERY_OBSERVER = """
facsim_observer = 1
name = "recovery"
[emotions.anger]
threshold = 0.35
slope = 2.0
lapse = 0.04
[emotions.fear]
threshold = 0.55
slope = 1.5
lapse = 0.06
[emotions.happiness]
threshold = 0.25
slope = 3.0
lapse = 0.02
[emotions.sadness]
threshold = 0.45
slope = 1.8
lapse = 0.05
[emotions.neutral]
p_correct = 0.8
[confusions.fear]
sadness = 6.0
[confusions.anger]
sadness = 3.0
[participants]
threshold_sd = 0.0
"""


def write(tmp_path, text: str, name: str = "observer.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------------------------- observer files

def test_default_observer_matches_the_published_rates():
    """ADFES-BIV: 56 / 68 / 75 % at low / intermediate / high intensity (blend weights 0.3 / 0.6 / 1.0 here),
    over the six basic emotions in a seven-label task; happiness best."""
    spec = load_observer()
    assert spec.name == "default" and spec.source == str(DEFAULT_OBSERVER)
    obs = spec.observer(SIX + ["neutral"], shown=SIX + ["neutral"])
    rates = np.array([[float(obs.p_correct(e, x)) for x in (0.3, 0.6, 1.0)] for e in SIX])
    np.testing.assert_allclose(rates.mean(0), [0.56, 0.68, 0.75], atol=0.01)
    assert SIX[int(np.argmax(rates[:, 2]))] == "happiness"
    # the confusion structure: fear's errors go mostly to surprise, anger's to disgust
    e = obs.errors
    assert e[SIX.index("fear")].argmax() == SIX.index("surprise")
    assert e[SIX.index("anger")].argmax() == SIX.index("disgust")
    assert e[SIX.index("disgust")].argmax() == SIX.index("anger")


@pytest.mark.parametrize("text, key, words", [
    ("name = 'x'", "facsim_observer", "missing"),
    ("facsim_observer = 2", "facsim_observer", "version 1"),
    ("facsim_observer = 1\n[emotions.fear]\nthreshold = 0.5\nslop = 2", "emotions.fear.slop", "did you mean 'slope'"),
    ("facsim_observer = 1\n[emotions.fear]\nthreshold = 0.5\nslope = -1", "emotions.fear.slope", "> 0"),
    ("facsim_observer = 1\n[emotions.fear]\nthreshold = 0.5\nslope = 1\nlapse = 1.2", "emotions.fear.lapse", "< 1"),
    ("facsim_observer = 1\n[emotions.fear]\nslope = 1", "emotions.fear.threshold", "missing"),
    ("facsim_observer = 1\n[emotions.fear]\nthreshold = 'low'\nslope = 1", "emotions.fear.threshold",
     "finite number"),
    ("facsim_observer = 1\n[emotions.neutral]\np_correct = 1.5", "emotions.neutral.p_correct", "<= 1"),
    ("facsim_observer = 1\n[confusions.fear]\nsurprise = -2", "confusions.fear.surprise", ">= 0"),
    ("facsim_observer = 1\n[confusions.fear]\nfear = 2", "confusions.fear.fear", "itself"),
    ("facsim_observer = 1\n[rt]\ndistribution = 'gamma'", "rt.distribution", "exgaussian, lognormal"),
    ("facsim_observer = 1\n[rt]\nmu = 0", "rt.mu", "> 0"),
    ("facsim_observer = 1\n[participants]\nthreshold_sd = -0.1", "participants.threshold_sd", ">= 0"),
    ("facsim_observer = 1\n[ratings.intensity]\nsd = 'big'", "ratings.intensity.sd", "finite number"),
    ("facsim_observer = 1\n[attention]\npass_probability = 2", "attention.pass_probability", "<= 1"),
    ("facsim_observer = 1\nfunction = 'probit'", "function", "logistic, weibull"),
    ("facsim_observer = 1\n[effects.'factor.tints']\nx = 1", "effects", "without 'factor.'"),
    ("facsim_observer = 1\ncolour = 1", "colour", "unknown key"),
])
def test_observer_file_errors_name_the_key(tmp_path, text, key, words):
    path = write(tmp_path, text)
    with pytest.raises(ObserverFileError) as err:
        load_observer(path)
    message = str(err.value)
    assert f"{path}: {key}" in message and words in message, message


def test_observer_file_reports_every_problem_at_once_and_bad_toml_and_missing_files(tmp_path):
    path = write(tmp_path, "facsim_observer = 1\n[rt]\nmu = -1\nsigm = 3\n[attention]\npass_probability = -1")
    with pytest.raises(ObserverFileError) as err:
        load_observer(path)
    assert len(err.value.problems) == 3 and "3 problems" in str(err.value)
    with pytest.raises(ObserverFileError, match="not valid TOML"):
        load_observer(write(tmp_path, "facsim_observer = = 1", "bad.toml"))
    with pytest.raises(ObserverFileError, match="no such observer file"):
        load_observer(tmp_path / "nope.toml")


def test_an_emotion_the_study_shows_needs_its_table_and_lapses_must_fit_the_labels():
    spec = parse_observer({"facsim_observer": 1, "emotions": {"fear": {"threshold": 0.5, "slope": 1, "lapse": 0.8}}},
                          "obs.toml")
    with pytest.raises(ObserverFileError, match=r"obs.toml: emotions.anger: the study shows anger faces"):
        spec.observer(["anger", "fear"], shown=["anger", "fear"])
    with pytest.raises(ObserverFileError, match=r"emotions.fear.lapse: 0.8 leaves no room above the guess rate 1/4"):
        spec.observer(["anger", "fear", "happiness", "sadness"], shown=["fear"])


# ---------------------------------------------------------------------------------------------- answers

def test_sampled_answers_follow_the_response_probabilities():
    labels = ["anger", "disgust", "fear", "neutral"]
    obs = Observer(labels, {"anger": Psychometric(0.4, 2.0, 0.05), "disgust": Psychometric(0.5, 1.5, 0.05),
                            "fear": Psychometric(0.6, 1.2, 0.1), "neutral": 0.7},
                   errors={"anger": {"disgust": 5, "fear": 1, "neutral": 1}})
    trials = factorial_trials(labels[:3], [0.3, 0.9])
    rng = np.random.default_rng(4)
    reps = 4000
    big = pd.concat([trials] * reps, ignore_index=True)
    drawn = obs.sample(big, rng)
    counts = np.zeros((len(trials), len(labels)))
    np.add.at(counts, (np.tile(np.arange(len(trials)), reps), drawn.response), 1)
    np.testing.assert_allclose(counts / reps, obs.response_probabilities(trials), atol=0.025)


def test_respondent_answers_are_a_function_of_seed_and_participant():
    spec = load_observer()
    labels = ["anger", "fear", "happiness", "neutral"]
    nodes = [{"index": i, "kind": "trial", "phase": "test", "after_stimulus": "blank", "mask": None,
              "stimulus_ms": 0, "free_text": "Say it", "choices": [{"label": lab, "text": lab.title()} for lab in labels],
              "ratings": [{"name": "intensity", "scale": "slider", "min": 0, "max": 100, "start": 50, "points": 7}],
              "private": {"stimulus": f"s{i}", "factors": {"expression": labels[i % 4], "intensity": 0.5}}}
             for i in range(12)]
    nodes.append({"index": 12, "kind": "trial", "phase": "test", "choices": nodes[0]["choices"], "ratings": [],
                  "private": {"stimulus": "map", "factors": {"map_x": -0.5, "map_y": 0.5,
                                                             "poles": "happiness,anger,neutral,fear"}}})
    one = Respondent(spec, labels, seed=3, shown=labels).trial_answers(nodes, 1)
    assert one == Respondent(spec, labels, seed=3, shown=labels).trial_answers(nodes, 1)
    assert one != Respondent(spec, labels, seed=3, shown=labels).trial_answers(nodes, 2)
    assert one != Respondent(spec, labels, seed=4, shown=labels).trial_answers(nodes, 1)
    for i, a in one.items():
        assert nodes[i]["choices"][a.choice]["label"] == a.label and a.rt >= spec.rt.minimum
        assert all(0 <= v <= 100 for v in a.ratings.values())
        assert a.free_text in (None, a.label)
    assert one[12].emotion in ("happiness", "fear")  # the map point is seen as one of its two poles


# ---------------------------------------------------------------------------------------------- the real runs

@pytest.fixture(scope="module")
def small(make_study):
    """The study-app tests' small study (practice, an attention check, a slider, a break), rendered once."""
    return make_study()


@pytest.fixture(scope="module")
def browser_run(small, chromium, web_client, tmp_path_factory):
    protocol, stimuli = small
    out = tmp_path_factory.mktemp("simulate-browser") / "export"
    db = out.parent / "keep.db"
    t0 = time.perf_counter()
    report = simulate_study(protocol, stimuli, 3, out, via="browser", seed=7, db=f"sqlite:///{db}", jobs=2)
    return report, time.perf_counter() - t0, db


def jsonl(report, kind: str) -> list[dict]:
    (path,) = (report.out / "raw_data").glob(f"*_{kind}.jsonl")
    return [json.loads(line) for line in path.read_text().splitlines()]


def tidy(report) -> pd.DataFrame:
    (csv,) = (report.out / "data").glob("*.csv")
    return pd.read_csv(csv)


def test_browser_run_stores_exactly_the_observers_answers(small, browser_run):
    report, seconds, db = browser_run
    protocol, stimuli = small
    table = tidy(report)
    setup = SimulationSetup.make(protocol, stimuli, 3, seed=7)
    sessions = jsonl(report, "sessions")
    assert [s["participant"] for s in sessions] == ["sim-0001", "sim-0002", "sim-0003"]
    assert all(s["status"] == "complete" for s in sessions)
    checked = 0
    for (number, pid, seed, _), session in zip(setup.participants, sessions):
        assert session["seed"] == seed  # the plan the server served is the one made from the run's seed
        answers = setup.respondent.trial_answers(session["plan"], number)
        rows = table[table.participant == pid].set_index("node_index")
        assert sorted(rows.index) == sorted(answers)
        for i, a in answers.items():
            row = rows.loc[i]
            assert row.response_label == a.label and row.rt_ms == a.rt and row["rating.intensity"] == a.ratings["intensity"]
            assert row["rating.intensity.rt_ms"] == a.rating_rts["intensity"]
            checked += 1
    assert checked == len(table) == 3 * 7  # 5 test faces, 1 practice trial, 1 attention check each
    assert set(table.phase) == {"practice", "test", "attention"} and table.simulated.all()
    assert db.exists()  # --db keeps the database
    assert seconds < 60


def test_direct_and_browser_give_the_same_tidy_table(small, browser_run, tmp_path):
    report, _, _ = browser_run
    protocol, stimuli = small
    direct = simulate_study(protocol, stimuli, 3, tmp_path / "direct", via="direct", seed=7)
    a, b = tidy(direct), tidy(report)
    assert list(a.columns) == list(b.columns) and len(a) == len(b) == 21
    same = [c for c in a.columns if c not in MAY_DIFFER]
    pd.testing.assert_frame_equal(a[same], b[same])
    assert (a.session != b.session).all()
    assert not a.flag_duplicate_fingerprint.any() and b.flag_duplicate_fingerprint.all()
    assert b.flag_reasons.str.startswith("duplicate_fingerprint: the same browser fingerprint").all()
    raw = {p: jsonl(r, "records") for p, r in (("a", direct), ("b", report))}
    trials = {p: [(r["node_index"], r["payload"]) for r in recs if r["kind"] == "trial"] for p, recs in raw.items()}
    assert trials["a"] == trials["b"]  # the raw trial records too, byte for byte


def test_a_malformed_observer_answer_stops_the_page(small, web_client, serve, new_page):
    """The hook checks what it gets: a choice that is not a button of the node is an error, not a record."""
    with serve.study(small) as server:
        page, _ = new_page()
        page.expose_function("facsimObserver", lambda nodes: {
            str(next(n["index"] for n in nodes if n["kind"] == "trial")): {"choice": 99, "rt": 500, "ratings": {}}})
        page.goto(f"{server.url}/study?participant=bad-hook&simulate=data-only")
        page.wait_for_function("() => window.facsim && window.facsim.state === 'error'", timeout=20000)
        error = page.evaluate("() => window.facsim.error")
        recorded = page.evaluate("() => window.facsim.recorded")
    assert "window.facsimObserver" in error and "choice 99" in error
    assert recorded == []


def test_command_line_direct_and_its_errors(small, tmp_path, capsys):
    from facsim.cli import main

    protocol, stimuli = small
    out = tmp_path / "cli"
    assert main(["simulate", str(protocol), "--stimuli", str(stimuli), "--participants", "2", "--via", "direct",
                 "-o", str(out), "--seed", "1", "-q"]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert (out / "dataset_description.json").exists() and not list(tmp_path.glob(".facsim-simulate-*"))
    bad = write(tmp_path, "facsim_observer = 1\n[emotions.fear]\nthreshold = 0.5\nslope = 0")
    assert main(["simulate", str(protocol), "--stimuli", str(stimuli), "-n", "2", "--via", "direct",
                 "-o", str(tmp_path / "x"), "--observer", str(bad)]) == 2
    assert "emotions.fear.slope: must be > 0" in capsys.readouterr().err
    assert main(["simulate", str(protocol), "--stimuli", str(stimuli), "-n", "0", "--via", "direct",
                 "-o", str(tmp_path / "y")]) == 2
    assert "--participants must be a whole number >= 1" in capsys.readouterr().err
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    assert main(["simulate", str(protocol), "--stimuli", str(stimuli), "-n", "1", "--via", "direct",
                 "-o", str(tmp_path / "busy")]) == 2
    assert "holds other files than an earlier export" in capsys.readouterr().err
    assert main(["simulate", str(protocol), "--stimuli", str(stimuli), "-n", "1", "--via", "direct", "-q",
                 "-o", str(out)]) == 0  # an earlier export is replaced
    db = f"sqlite:///{tmp_path / 'kept.db'}"
    args = ["simulate", str(protocol), "--stimuli", str(stimuli), "-n", "1", "--via", "direct", "--db", db, "-q"]
    assert main([*args, "-o", str(tmp_path / "z1")]) == 0
    assert main([*args, "-o", str(tmp_path / "z2")]) == 2  # the same participant again: refused
    assert "already has a session of participant sim-0001" in capsys.readouterr().err
    assert not any((tmp_path / name).exists() for name in ("x", "y", "z2"))
    assert not list(tmp_path.glob(".facsim-simulate-*"))  # no working folder left behind


def test_command_line_output_folder_faults_and_the_umask(small, tmp_path):
    protocol, stimuli = small
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")

    def simulate(out, umask=-1):
        return subprocess.run([sys.executable, "-m", "facsim", "simulate", str(protocol), "--stimuli", str(stimuli),
                               "-n", "1", "--via", "direct", "-q", "-o", str(out)], capture_output=True, text=True,
                              timeout=300, umask=umask, cwd=REPO)

    result = simulate(blocker / "export")
    err = result.stderr.strip()
    assert result.returncode == 2 and "\n" not in err and err.startswith("facsim: error: "), err
    assert f"cannot write the export to '{blocker / 'export'}'" in err and f"'{blocker}' is not a folder" in err
    if os.geteuid() != 0:  # root writes into a read-only folder
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o555)
        try:
            result = simulate(locked / "export")
        finally:
            locked.chmod(0o755)
        assert result.returncode == 2 and "Permission denied" in result.stderr, result.stderr
        assert "Traceback" not in result.stderr and not list(locked.iterdir())
    out = tmp_path / "export"
    result = simulate(out, umask=0o022)
    assert result.returncode == 0, result.stderr
    for folder in (out, out / "data", out / "raw_data"):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o755, folder


@pytest.mark.slow
def test_parameter_recovery_through_the_direct_path(make_study, tmp_path_factory):
    """150 participants x 42 faces via --via direct: the analysis of the export gets back the observer's Hu
    per emotion (its analytic truth) and each psychometric threshold lies in its bootstrap interval. (Over seeds
    0-5 the fear threshold's estimates average 0.553 for a true 0.55: no bias.)"""
    from analysis.run import analyse

    protocol, stimuli = make_study(text=RECOVERY_PROTOCOL)
    folder = tmp_path_factory.mktemp("simulate-recovery-out")
    spec_path = write(folder, RECOVERY_OBSERVER)
    report = simulate_study(protocol, stimuli, 150, folder / "export", via="direct", seed=11, observer=spec_path)
    table = tidy(report)
    assert len(table) == 150 * 42

    setup = SimulationSetup.make(protocol, stimuli, 1, seed=11, observer=spec_path)
    from study.plan import build_plan

    plan = build_plan(setup.protocol, setup.catalogue, seed=1, condition="main").to_json()
    design = trial_frame([n for n in plan if n.get("phase") == "test"])
    obs = setup.respondent.observer
    truth = obs.true_unbiased_hit_rates(design)

    # 99 % intervals: four thresholds are checked at once (95 % each would miss one in five runs)
    results = analyse(table, tables=["unbiased_hit_rates", "psychometric_fits"], n_boot=400, seed=1, alpha=0.01)
    hu = results["unbiased_hit_rates"]
    pooled = hu[hu.level == "pooled"].set_index("emotion")
    for e, value in truth.items():
        assert pooled.loc[e, "estimate"] == pytest.approx(value, abs=0.03), e
        assert pooled.loc[e, "ci_low"] - 0.01 <= value <= pooled.loc[e, "ci_high"] + 0.01, e
    fits = results["psychometric_fits"]
    thresholds = fits[fits.parameter == "threshold"].set_index("emotion")
    for e in ("anger", "fear", "happiness", "sadness"):
        true_threshold = setup.spec.emotions[e].threshold
        row = thresholds.loc[e]
        assert row.ci_low <= true_threshold <= row.ci_high, (e, row.estimate, row.ci_low, row.ci_high)
    # the rates the observer promises at each intensity are what the export shows
    fear = table[(table.correct_label == "fear") & (table.phase == "test")]
    observed = fear.groupby("factor.intensity")["correct"].mean()
    expected = psi(observed.index.to_numpy(), 0.55, 1.5, 0.06, 1 / 5)
    np.testing.assert_allclose(observed.to_numpy(), expected, atol=0.06)
