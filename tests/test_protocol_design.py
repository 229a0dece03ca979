"""Expansion of stimulus designs: counts, order, factors, seeds and stable opaque stimulus ids."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stimuli.blend import grid
from stimuli.face import FaceSpec
from stimuli.picture.options import RenderOptions
from stimuli.protocol import FACTOR_KEYS, StimulusRequest, expand, load_protocol
from stimuli.protocol.design import continuum_steps, grid_points

ROOT = Path(__file__).resolve().parents[1]
PROTOCOLS = ROOT / "protocols"


def test_factorial_count_and_order(protocols):
    proto = protocols.load("""
        [stimuli]
        repetitions = 2
        [[stimuli.blocks]]
        design = "factorial"
        recipes = ["emfacs", "alkawaz2015"]
        expressions = ["fear", "neutral", "happiness"]
        intensities = ["C", 1]
        aus = [[], ["L14A"]]
        views = ["frontal", "profile-right"]
        masks = [false, true]
        """)
    requests = expand(proto)
    # (S*E*I + 1) * A * V * M * R = (2*2*2 + 1) * 2 * 2 * 2 * 2
    assert len(requests) == 9 * 16
    assert len(set(protocols.ids(requests))) == len(requests)
    levels = [(r.factors["recipes"], r.factors["expression"], r.factors["intensity"]) for r in requests[::16]]
    assert levels == [("emfacs", "fear", 0.5), ("emfacs", "fear", 1.0), (None, "neutral", 0.0),
                      ("emfacs", "happiness", 0.5), ("emfacs", "happiness", 1.0),
                      ("alkawaz2015", "fear", 0.5), ("alkawaz2015", "fear", 1.0),
                      ("alkawaz2015", "happiness", 0.5), ("alkawaz2015", "happiness", 1.0)]
    inner = [(r.factors["aus"], r.factors["view"], r.factors["mask"], r.factors["repetition"]) for r in requests[:16]]
    assert inner[:5] == [("", "frontal", False, 0), ("", "frontal", False, 1), ("", "frontal", True, 0),
                         ("", "frontal", True, 1), ("", "profile-right", False, 0)]
    assert inner[8][0] == "L14A"
    first = requests[0]
    assert first.face == FaceSpec.parse(expression="fear:0.5", recipes="emfacs", aus=())
    assert requests[8].face.as_dict()["aus"] == ["L14A"]
    assert expand(proto) == requests  # deterministic


def test_neutral_appears_once_per_picture_condition(tmp_path):
    proto = load_protocol(PROTOCOLS / "emfacs-basic6.toml")
    neutral = [r for r in expand(proto) if r.factors["expression"] == "neutral"]
    assert [r.factors["view"] for r in neutral] == ["frontal", "three-quarter-left"]
    assert all(r.face == FaceSpec.parse(expression="neutral") and r.factors["recipes"] is None for r in neutral)


def test_list_domain_map_and_continuum_designs(protocols):
    proto = protocols.load("""
        [stimuli]
        recipes = "emfacs"
        size = 64
        [[stimuli.blocks]]
        design = "list"
        repetitions = 2
        items = [
          { expression = "surprise", intensity = "B", aus = ["26"], view = "three-quarter-right" },
          { map = [0.4, -0.7], poles = ["surprise", "disgust", "sadness", "fear"], light = "top" },
          { morph = { from = "happiness", to = "anger", t = 0.25 }, intensity = 0.8 },
          { aus = ["R12A", "R14A"], background = "transparent", size = 32, mask = true },
        ]
        [[stimuli.blocks]]
        design = "domain-map"
        recipes = "alkawaz2015"
        n = 3
        lights = ["neutral", "studio"]
        [[stimuli.blocks]]
        design = "domain-map"
        recipes = "alkawaz2015"
        points = [[0.4, -0.7], [-0.25, 1]]
        [[stimuli.blocks]]
        design = "continuum"
        pairs = [["happiness", "sadness"], ["fear", "surprise"]]
        steps = 5
        intensity = "D"
        backgrounds = ["#000000", 255]
        """)
    requests = expand(proto)
    assert len(requests) == 4 * 2 + 9 * 2 + 2 + 2 * 5 * 2
    a, b, c, d = requests[0:8:2]
    assert a.face == FaceSpec.parse(expression="surprise:0.25", recipes="emfacs", aus=("26",))
    assert a.options.view == "three-quarter-right" and a.factors["intensity"] == 0.25
    assert b.face.map_point == (0.4, -0.7) and b.face.poles == ("surprise", "disgust", "sadness", "fear")
    assert b.face.recipes == "emfacs" and b.factors["poles"] == "surprise,disgust,sadness,fear"
    assert b.options.light == "top" and b.factors["light"] == "top" and b.factors["expression"] is None
    assert c.face.as_dict()["morph"] == ["happiness:0.8", "anger:0.8", 0.25]
    assert (c.factors["morph_from"], c.factors["morph_to"], c.factors["morph_t"]) == ("happiness", "anger", 0.25)
    assert d.face == FaceSpec.parse(aus=("R12A", "R14A")) and d.factors["recipes"] is None
    assert d.options.background == (0.0, 0.0, 0.0, 0.0) and d.options.size == 32 and d.options.mask
    grid_part = requests[8:26]
    assert [(r.factors["map_x"], r.factors["map_y"]) for r in grid_part[::2]] == [
        (x, y) for y in (-1.0, 0.0, 1.0) for x in (-1.0, 0.0, 1.0)]
    assert [r.factors["light"] for r in grid_part[:2]] == ["neutral", "studio"]
    assert [r.face.map_point for r in requests[26:28]] == [(0.4, -0.7), (-0.25, 1.0)]
    continuum = requests[28:]
    assert [r.face.morph.t for r in continuum[:10:2]] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert continuum[0].face.as_dict()["morph"][:2] == ["happiness:0.8", "sadness:0.8"]
    assert [r.factors["background"] for r in continuum[:2]] == ["#000000", "#ffffff"]
    assert continuum[1].options.background == (1.0, 1.0, 1.0, 1.0)


def test_grid_points_are_the_blend_grid_and_steps_are_exact():
    for n in (2, 3, 5, 7, 11):
        assert np.allclose(np.array(grid_points(n)), grid(n), rtol=0, atol=1e-15)
    assert grid_points(3)[4] == (0.0, 0.0)
    assert continuum_steps(7) == [i / 6 for i in range(7)] and continuum_steps(2) == [0.0, 1.0]
    with pytest.raises(ValueError):
        grid_points(1)
    with pytest.raises(ValueError):
        continuum_steps(1)


def test_requests_are_complete_and_json_able():
    proto = load_protocol(PROTOCOLS / "alkawaz2015.toml")
    for r in expand(proto):
        assert isinstance(r, StimulusRequest)
        assert tuple(r.factors) == FACTOR_KEYS
        json.dumps(r.factors, allow_nan=False)
        params = r.parameters()
        assert set(params) == {"face", "options", "format", "seed"}
        json.dumps(params, allow_nan=False)
        assert isinstance(r.options, RenderOptions) and r.image_format == "png" and isinstance(r.seed, int)
        r.options.validate()
    assert hash(r) == hash(r)  # usable as a dict key


def test_ids_are_opaque(protocols):
    everything = []
    for path in sorted(PROTOCOLS.glob("*.toml")):
        everything += expand(load_protocol(path))
    words = {str(v).lower() for r in everything for v in r.factors.values() if isinstance(v, str) and len(v) >= 3}
    words |= {"neutral", "fear", "anger", "happiness", "sadness", "frontal", "profile", "block"}
    for sid in protocols.ids(everything, "06c81ded7f27b680", "0.1.0"):
        assert re.fullmatch(r"s[0-9a-f]{16}", sid)
        assert not any(w in sid for w in words)


def test_ids_are_stable_across_runs_and_pinned(protocols):
    proto = load_protocol(PROTOCOLS / "alkawaz2015.toml")
    mine = protocols.ids(expand(proto), "06c81ded7f27b680", "0.1.0")
    code = ("from stimuli.protocol import load_protocol, expand; "
            "print(' '.join(r.stimulus_id('06c81ded7f27b680', '0.1.0') for r in expand(load_protocol("
            "'protocols/alkawaz2015.toml'))))")
    for seed in ("0", "777"):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                             env=dict(os.environ, PYTHONHASHSEED=seed), cwd=ROOT)
        assert out.returncode == 0, out.stderr
        assert out.stdout.split() == mine
    # pinned: ids name files in stimulus sets already made, so a change must be deliberate
    assert mine[0] == PINNED_NEUTRAL_ID


PINNED_NEUTRAL_ID = "sd217aacd1b98b489"


def test_ids_differ_per_condition_and_with_rig_and_software(protocols):
    requests = expand(load_protocol(PROTOCOLS / "emfacs-basic6.toml"))
    all_ids = protocols.ids(requests)
    assert len(set(all_ids)) == len(all_ids) == 38
    r = requests[0]
    assert len({r.stimulus_id("a", "1"), r.stimulus_id("b", "1"), r.stimulus_id("a", "2")}) == 3


def test_one_picture_has_one_id_however_it_is_asked_for(protocols):
    a = expand(protocols.load("""
        [stimuli]
        [[stimuli.blocks]]
        name = "first"
        design = "factorial"
        expressions = ["fear"]
        intensities = ["C"]
        aus = [["L14A", "12:0.5"]]
        views = ["profile"]
        """, "a.toml"))
    b = expand(protocols.load("""
        [stimuli]
        view = "Profile-Left"
        [[stimuli.blocks]]
        name = "other-label"
        design = "list"
        items = [{ expression = "FEAR", intensity = 0.5, aus = ["12C", "l14a"], recipes = "alkawaz2015" }]
        """, "b.toml"))
    assert protocols.ids(a) == protocols.ids(b)
    assert a[0].factors["block"] != b[0].factors["block"]
    # the same picture in two shipped protocols (neutral, frontal, same options) has the same id
    alkawaz = expand(load_protocol(PROTOCOLS / "alkawaz2015.toml"))
    emfacs = expand(load_protocol(PROTOCOLS / "emfacs-basic6.toml"))
    assert alkawaz[0].factors["expression"] == emfacs[0].factors["expression"] == "neutral"
    assert protocols.ids(alkawaz[:1]) == protocols.ids(emfacs[:1])


def test_repetitions_and_seeds(protocols):
    body = """
        [stimuli]
        repetitions = 3
        seed = {seed}
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]
        """
    one = expand(protocols.load(body.format(seed=0)))
    again = expand(protocols.load(body.format(seed=0)))
    other = expand(protocols.load(body.format(seed=1)))
    assert [r.factors["repetition"] for r in one] == [0, 1, 2]
    assert len({r.seed for r in one}) == 3 and all(0 <= r.seed < 2 ** 32 for r in one)
    assert [r.seed for r in one] == [r.seed for r in again]
    assert not {r.seed for r in one} & {r.seed for r in other}
    assert len(set(protocols.ids(one))) == 3
    assert len({r.face for r in one}) == 1


def test_expand_takes_a_protocol():
    with pytest.raises(TypeError, match="load_protocol"):
        expand(str(PROTOCOLS / "alkawaz2015.toml"))
