"""The shipped protocols: each validates, expands to its documented count, and every face resolves on the
default head (no rendering here: the stimulus-set tests render them)."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

from stimuli.face import resolve
from stimuli.protocol import expand, load_protocol, validate_file
from stimuli.rig import FaceRig

ROOT = Path(__file__).resolve().parents[1]
PROTOCOLS = ROOT / "protocols"

# the counts that each file's header comment and protocols/README.md state
COUNTS = {"alkawaz2015.toml": 21, "emfacs-basic6.toml": 38, "continua.toml": 28, "domain-map.toml": 25,
          "skin-tint.toml": 78, "prolific-basic6.toml": 38, "dynamic-rise.toml": 24}


def test_the_shipped_protocols_are_these():
    shipped = {p.name for p in PROTOCOLS.glob("*.toml")}
    assert set(COUNTS) <= shipped
    readme = (PROTOCOLS / "README.md").read_text()
    for name in shipped:
        assert f"`{name}`" in readme, f"protocols/README.md does not list {name}"


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_shipped_protocol_validates_and_expands_to_its_count(name):
    path = PROTOCOLS / name
    assert validate_file(path) == []
    proto = load_protocol(path)
    requests = expand(proto)
    assert len(requests) == COUNTS[name]
    assert len({r.stimulus_id("rig", "sw") for r in requests}) == COUNTS[name]
    text = path.read_text()
    header = text.split("facsim_protocol")[0]
    assert header.startswith("# ") and "\n# The study: " in header, f"{name} needs a header comment on its study"
    assert re.search(rf"\b{COUNTS[name]} stimuli\b", header), f"{name}'s header must state its count"
    assert proto.name == tomllib.loads(text)["study"]["name"]


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_every_request_resolves_on_the_default_head(name):
    rig = FaceRig.default()
    for request in expand(load_protocol(PROTOCOLS / name)):
        face = resolve(request.face, rig)
        assert face.shape_weights.shape == (rig.n_targets,)
        request.options.validate()


def test_the_seed_replication_holds_table2_at_full_intensity_and_a_series():
    requests = expand(load_protocol(PROTOCOLS / "alkawaz2015.toml"))
    levels = {(r.factors["expression"], r.factors["intensity"]) for r in requests}
    for expression in ("anger", "fear", "happiness", "sadness"):
        assert {(expression, i) for i in (0.2, 0.4, 0.6, 0.8, 1.0)} <= levels
    assert ("neutral", 0.0) in levels
    assert {r.factors["recipes"] for r in requests} == {"alkawaz2015", None}


def test_the_readme_example_is_a_valid_protocol(tmp_path):
    readme = (PROTOCOLS / "README.md").read_text()
    example = re.search(r"```toml\n(.*?)```", readme, re.S).group(1)
    path = tmp_path / "example.toml"
    path.write_text(example)
    assert validate_file(path) == []
    # the factorial block: 20 faces x 2 skins x 2 tint combinations
    assert len(expand(load_protocol(path))) == 20 * 2 * 2 + 4 + 25 + 14


def test_the_example_in_the_protocols_readme_validates(tmp_path):
    """protocols/README.md's annotated example (every table, the study app's included) is a valid protocol."""
    (example,) = re.findall(r"```toml\n(.*?)```", (PROTOCOLS / "README.md").read_text(), re.S)
    path = tmp_path / "example.toml"
    path.write_text(example)
    assert validate_file(path) == []
    model = load_protocol(path).model
    assert model.presentation.conditions[0].blocks == ["faces", "block2"]
    assert model.responses.ratings[0].name == "intensity" and model.recruitment.platform == "none"


# ------------------------------------------------------------------------------- the Prolific protocol
def test_the_prolific_protocol_is_emfacs_basic6_recruited_through_prolific():
    prolific, basic6 = (load_protocol(PROTOCOLS / n) for n in ("prolific-basic6.toml", "emfacs-basic6.toml"))
    recr = prolific.model.recruitment
    assert (recr.platform, recr.code_on_withdrawal) == ("prolific", True) and recr.completion_code
    assert recr.redirect == "https://app.prolific.com/submissions/complete?cc={code}"
    assert prolific.model.stimuli == basic6.model.stimuli  # the same faces
    assert "PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}" in \
        (PROTOCOLS / "prolific-basic6.toml").read_text()


@pytest.fixture(scope="module")
def prolific_study(make_study):
    """The shipped Prolific protocol with 32 px pictures (the same study otherwise), rendered."""
    text = (PROTOCOLS / "prolific-basic6.toml").read_text()
    assert "\nsize = 512\n" in text
    return make_study(text=text.replace("\nsize = 512\n", "\nsize = 32\n"))


def test_a_prolific_participant_gets_the_code_and_the_redirect_at_the_end(prolific_study, chromium, web_client,
                                                                          serve, new_page, hooks):
    server = serve.study(prolific_study)
    page, console = new_page()
    page.goto(f"{server.url}/study?PROLIFIC_PID=5f0c0ffee0000000000000a1&STUDY_ID=65aa11&SESSION_ID=s77&"
              "simulate=data-only")
    h = hooks.wait_done(page, timeout=120)
    assert h["state"] == "complete" and h["code"] == "C1FACSIM"
    assert page.evaluate("() => window.facsim.redirect") == \
        "https://app.prolific.com/submissions/complete?cc=C1FACSIM"
    assert page.text_content("#facsim-code") == "C1FACSIM"
    assert "Taking you back" in page.text_content("#facsim-screen")
    assert server.session_row(h["session"])["status"] == "complete"
    con = server._connect()
    try:
        participant, params = con.execute("SELECT participant, params FROM sessions WHERE id = ?",
                                          (h["session"],)).fetchone()
    finally:
        con.close()
    assert participant == "5f0c0ffee0000000000000a1"
    assert json.loads(params) == {"PROLIFIC_PID": "5f0c0ffee0000000000000a1", "STUDY_ID": "65aa11",
                                  "SESSION_ID": "s77"}
    # the end screen has the withdrawal link too; withdrawing after the end still gives the code (the protocol's
    # code_on_withdrawal) and deletes every record
    page.click("#facsim-withdraw")
    page.click("#facsim-withdraw-yes")
    h = hooks.wait_state(page, "withdrawn")
    assert h["code"] == "C1FACSIM" and page.text_content("#facsim-code") == "C1FACSIM"
    assert server.stored(h["session"]) == [] and server.session_row(h["session"])["status"] == "withdrawn"
    assert console.errors == []
