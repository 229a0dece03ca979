"""The scripts that make the pictures under docs/ still fit the protocols they build on (CI does not run them:
they need minutes and a browser, so their inputs are checked here instead)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from stimuli.protocol import load_protocol

REPO = Path(__file__).resolve().parents[1]


def _module(name: str):
    spec = importlib.util.spec_from_file_location(f"docs_{name}", REPO / "docs" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_study_screens_protocol_is_the_seed_with_the_screens_study_tables(tmp_path):
    screens = _module("study_screens")
    path = tmp_path / "screens.toml"
    path.write_text(screens.protocol_text())
    protocol = load_protocol(path)
    seed = load_protocol(screens.SEED)
    m, s = protocol.model, seed.model
    assert m.stimuli.size == 256 and s.stimuli.size != 256
    assert m.recruitment.platform == "prolific" and m.presentation.image_px == 256
    assert [r.name for r in m.responses.ratings] == ["intensity", "naturalness"]
    assert m.study.name == s.study.name and m.analysis == s.analysis, "the seed's other tables are kept"


def test_the_study_screens_seed_filter_drops_only_study_tables():
    screens = _module("study_screens")
    text = '[study]\nname = "x"\n[presentation]\nimage_px = 1\n[presentation.practice]\ntrials = 1\n' \
           '[[responses.ratings]]\nname = "r"\n[recruitment]\nplatform = "lab"\n[analysis]\nalpha = 0.05\n'
    assert screens._without_study_tables(text) == '[study]\nname = "x"\n[analysis]\nalpha = 0.05\n'
