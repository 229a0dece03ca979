"""The main job, ``facsim demo``, end to end with real parts: the seed paper's protocol rendered, simulated
participants through the real server and headless Chromium, the export, the analysis and its report."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from stimuli.protocol import load_protocol

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_demo_runs_the_whole_pipeline(chromium, web_client, tmp_path):
    out = tmp_path / "demo"
    p = subprocess.run([sys.executable, "-m", "facsim", "demo", "-o", str(out), "--participants", "4"],
                       cwd=REPO, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    report = Path(p.stdout.strip().splitlines()[-1])
    assert report == (out / "report" / "report.html").resolve() and report.is_file()
    protocol = load_protocol(REPO / "protocols" / "alkawaz2015.toml")
    html = report.read_text()
    assert protocol.hash in html and "Traceback" not in html
    # the stimuli, the records (through the browser: every session complete), the export and the tables
    manifest = pd.read_csv(out / "stimuli" / "manifest.csv")
    assert len(manifest) == 21 and set(manifest["protocol_hash"]) == {protocol.hash}
    trials = pd.read_csv(next((out / "export" / "data").glob("*_data.csv")))
    test = trials[trials["phase"] == "test"]
    assert test["participant"].nunique() == 4 and set(trials["status"]) == {"complete"}
    assert len(test) == 4 * 21 * 2 and test["stimulus_id"].isin(manifest["id"]).all()
    assert test["response_label"].notna().all() and test["simulated"].all()
    description = json.loads((out / "export" / "dataset_description.json").read_text())
    assert {v["name"] for v in description["variableMeasured"]} == set(trials.columns)
    hits = pd.read_csv(out / "report" / "tables" / "hit_rates.csv")
    assert {"anger", "fear", "happiness", "sadness", "neutral"} <= set(hits["emotion"])
    assert "headless Chromium" in p.stderr


def test_every_step_says_when_it_starts_and_the_long_ones_have_a_progress_bar(tmp_path, capsys):
    from facsim.demo import run_demo

    html = run_demo(tmp_path / "demo", participants=3, via="direct", protocol=REPO / "tests" / "studies" / "basic.toml")
    assert html.is_file()
    err = capsys.readouterr().err.splitlines()
    expected = [r"facsim demo: 1/4 stimuli: rendering the 5 images of basic\.toml",
                r"stimuli 5/5  [\d.]+ img/s  5 rendered in \d+:\d\d$",  # facsim stimuli's bar
                r"facsim demo: 1/4 stimuli: 5 images",
                r"facsim demo: 2/4 participants: 3 simulated participants straight into the store$",
                r"facsim demo: 2/4 participants 3/3  [\d.]+ participants/s  3 finished in \d+:\d\d$",
                r"facsim demo: 2/4 participants: 3 simulated participants answered",
                r"facsim demo: 3/4 export:",
                r"facsim demo: 4/4 analysis: scoring the export",
                r"facsim demo: 4/4 analysis: report",
                r"facsim demo: done in"]
    found = iter(err)
    for pattern in expected:  # in this order, each on a line of its own
        assert any(re.match(pattern, line) for line in found), (pattern, err)
