"""The shipped protocols: each validates, expands to its documented count, and every face resolves on the
default head (no rendering here: the stimulus-set tests render them)."""

from __future__ import annotations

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
          "skin-tint.toml": 78, "dynamic-rise.toml": 24}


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
