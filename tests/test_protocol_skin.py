"""Skin and tint as protocol factors: defaults, crossing, list items, canonical spellings, errors with their
key path and line, ids and the protocol hash."""

from __future__ import annotations

from pathlib import Path

import pytest

from stimuli.picture.options import RenderOptions
from stimuli.protocol import FACTOR_KEYS, expand, load_protocol, validate_file

ROOT = Path(__file__).resolve().parents[1]
SKIN_TINT = ROOT / "protocols" / "skin-tint.toml"
ITA = ("ita-very-light", "ita-light", "ita-intermediate", "ita-tan", "ita-brown", "ita-dark")


# -- the shipped protocol -----------------------------------------------------------------------------------------

def test_skin_tint_protocol_validates_and_expands_to_its_documented_count(protocols):
    assert validate_file(SKIN_TINT) == []
    requests = expand(load_protocol(SKIN_TINT))
    assert len(requests) == 78 == 4 * 6 * 3 + 6
    assert "78 stimuli" in SKIN_TINT.read_text().split("facsim_protocol")[0]
    assert "| `skin-tint.toml` |" in (ROOT / "protocols" / "README.md").read_text()
    assert len(set(protocols.ids(requests))) == 78
    emotions = [r for r in requests if r.factors["block"] == "emotions"]
    cells = {(r.factors["expression"], r.factors["skin"], r.factors["tints"]) for r in emotions}
    assert cells == {(e, f"preset:{s}", t) for e in ("anger", "fear", "sadness", "happiness") for s in ITA
                     for t in ("", "anger-flush:1@expression", "fear-pallor:1@expression")}
    neutral = [r for r in requests if r.factors["expression"] == "neutral"]
    assert [r.factors["skin"] for r in neutral] == [f"preset:{s}" for s in ITA]
    assert all(r.factors["tints"] == "" and r.options.tints == () for r in neutral)
    for r in requests:
        assert tuple(r.factors) == FACTOR_KEYS
        r.options.validate()
        # the default skin is None in the options (one picture, one id) and written out in the factors
        expected = None if r.factors["skin"] == "preset:ita-intermediate" else r.factors["skin"]
        assert r.options.skin == expected
        assert ";".join(r.options.tints) == r.factors["tints"]


# -- expansion ------------------------------------------------------------------------------------------------------

def test_factorial_crosses_skins_and_tint_combinations_in_order(protocols):
    requests = expand(protocols.load("""
        [stimuli]
        recipes = "emfacs"
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["anger"]
        skins = ["preset:ita-tan", "L=62,a=12,b=18"]
        tints = [[], ["anger-flush:0.8@expression", "cheeks:da=+2"]]
        views = ["frontal", "three-quarter-left"]
        """))
    got = [(r.factors["skin"], r.factors["tints"], r.factors["view"]) for r in requests]
    both = "anger-flush:0.8@expression;cheeks:da=+2"
    assert got == [(s, t, v) for s in ("preset:ita-tan", "L=62,a=12,b=18") for t in ("", both)
                   for v in ("frontal", "three-quarter-left")]
    assert requests[2].options.tints == ("anger-flush:0.8@expression", "cheeks:da=+2")
    assert requests[4].options.skin == "L=62,a=12,b=18"


def test_defaults_list_items_domain_map_and_continuum(protocols):
    requests = expand(protocols.load("""
        [stimuli]
        recipes = "emfacs"
        skin = "preset:ita-brown"
        tints = ["fear-pallor:0.5"]
        [[stimuli.blocks]]
        design = "list"
        [[stimuli.blocks.items]]
        expression = "fear"
        [[stimuli.blocks.items]]
        expression = "fear"
        skin = "preset:ita-dark"
        tints = []
        [[stimuli.blocks.items]]
        expression = "fear"
        skin = "preset:ita-intermediate"
        tints = ["anger-flush"]
        [[stimuli.blocks]]
        design = "domain-map"
        n = 2
        skins = ["preset:ita-light", "preset:ita-tan"]
        [[stimuli.blocks]]
        design = "continuum"
        pairs = [["happiness", "sadness"]]
        steps = 2
        tints = [[], ["sadness-pallor@expression"]]
        """))
    items = requests[:3]
    assert [(r.options.skin, r.options.tints) for r in items] == [
        ("preset:ita-brown", ("fear-pallor:0.5",)), ("preset:ita-dark", ()), (None, ("anger-flush:1",))]
    assert items[2].factors["skin"] == "preset:ita-intermediate"
    grid = requests[3:11]
    assert len(grid) == 8 and [r.factors["skin"] for r in grid[:2]] == ["preset:ita-light", "preset:ita-tan"]
    assert all(r.factors["tints"] == "fear-pallor:0.5" for r in grid)
    continuum = requests[11:]
    assert [r.factors["tints"] for r in continuum] == ["", "sadness-pallor:1@expression"] * 2
    assert all(r.options.skin == "preset:ita-brown" for r in continuum)


# -- canonical spellings: the hash and the ids -------------------------------------------------------------------

PLAIN = """
    [stimuli]
    recipes = "emfacs"
    skin = "{skin}"
    [[stimuli.blocks]]
    design = "factorial"
    expressions = ["anger", "neutral"]
    tints = [[{tint}]]
    """


def variant(protocols, name, skin="preset:ita-brown", tint='"anger-flush:1@expression", "cheeks:da=+8"'):
    return protocols.load(PLAIN.format(skin=skin, tint=tint), name)


@pytest.mark.parametrize("skin, tint", [
    ("  preset:ITA-Brown ", '"anger-flush:1@expression", "cheeks:da=+8"'),
    ("preset:ita-brown", '"Anger-Flush @Expression", "cheeks: dL=0, da=8.0"'),
    ("preset:ita-brown", '"anger-flush:1.0@expression", "CHEEKS:da=+8,db=0"'),
])
def test_equivalent_spellings_have_one_hash_and_one_id(protocols, skin, tint):
    base = variant(protocols, "a.toml")
    other = variant(protocols, "b.toml", skin, tint)
    assert other.hash == base.hash
    assert protocols.ids(expand(other)) == protocols.ids(expand(base))


def test_equivalent_lab_and_region_spellings(protocols):
    a = variant(protocols, "a.toml", "L=62,a=12,b=18", '"cheeks,nose:dL=-2,da=+6"')
    b = variant(protocols, "b.toml", "b=18.0, L = 62, a*=12", '"nose,cheeks,nose:da=6,dL=-2.0,db=0"')
    assert a.hash == b.hash and protocols.ids(expand(a)) == protocols.ids(expand(b))
    assert expand(a)[0].options.skin == "L=62,a=12,b=18"
    assert expand(a)[0].options.tints == ("cheeks,nose:dL=-2,da=+6",)


def test_the_default_skin_written_or_not_is_one_protocol_and_keeps_older_ids(protocols):
    bare = protocols.load("""
        [stimuli]
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["neutral", "fear"]
        """, "bare.toml")
    written = protocols.load("""
        [stimuli]
        skin = "preset:ita-intermediate"
        tints = []
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["neutral", "fear"]
        skins = ["preset:ITA-intermediate"]
        tints = [[]]
        """, "written.toml")
    assert bare.hash == written.hash
    assert protocols.ids(expand(bare)) == protocols.ids(expand(written))
    # the canonical form of a protocol without skin or tints holds no skin or tint key (older hashes hold)
    canonical = bare.model.canonical()
    assert "skin" not in canonical["stimuli"] and "tints" not in canonical["stimuli"]
    assert "skins" not in canonical["stimuli"]["blocks"][0] and "tints" not in canonical["stimuli"]["blocks"][0]
    assert "skin" not in expand(bare)[0].parameters()["options"]


@pytest.mark.parametrize("skin, tint", [
    ("preset:ita-tan", '"anger-flush:1@expression", "cheeks:da=+8"'),       # another skin
    ("L=62,a=12,b=19", '"anger-flush:1@expression", "cheeks:da=+8"'),       # another CIELAB skin
    ("preset:ita-brown", '"anger-flush:0.9@expression", "cheeks:da=+8"'),   # another strength
    ("preset:ita-brown", '"anger-flush:1", "cheeks:da=+8"'),                # not coupled
    ("preset:ita-brown", '"cheeks:da=+8", "anger-flush:1@expression"'),     # tints in another order
    ("preset:ita-brown", '"anger-flush:1@expression"'),                     # a tint fewer
])
def test_a_real_skin_or_tint_change_changes_the_hash_and_the_ids(protocols, skin, tint):
    base = variant(protocols, "a.toml")
    other = variant(protocols, "b.toml", skin, tint)
    assert other.hash != base.hash
    assert not set(protocols.ids(expand(other))) & set(protocols.ids(expand(base)))


def test_ids_differ_by_skin_and_by_tint(protocols):
    requests = expand(protocols.load("""
        [stimuli]
        recipes = "emfacs"
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]
        skins = ["preset:ita-very-light", "preset:ita-intermediate", "preset:ita-dark"]
        tints = [[], ["fear-pallor"], ["fear-pallor:0.5"], ["face:haemoglobin=-0.004"]]
        """))
    assert len(requests) == 12
    assert len(set(protocols.ids(requests))) == 12
    assert len({r.seed for r in requests}) == 12


# -- errors ---------------------------------------------------------------------------------------------------------

def test_bad_skin_and_tint_values_are_reported_with_key_path_and_line(protocols):
    path = protocols.write("""
        [stimuli]
        skin = "preset:ita-purple"
        tints = ["anger-flush:2"]

        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]
        skins = ["preset:ita-tan",
                 "L=50,a=-20,b=5"]
        tints = [[],
                 ["anger-flush", "fear-pallor", "sadness-pallor", "embarrassment-blush", "cheeks:da=+1"],
                 ["elbows:da=+3"]]

        [[stimuli.blocks]]
        design = "list"
        [[stimuli.blocks.items]]
        expression = "fear"
        skin = 3
        tints = ["anger-flush@sometimes"]
        """)
    found = protocols.by_key(validate_file(path))
    assert set(found) == {"stimuli.skin", "stimuli.tints[0]", "stimuli.blocks[0].skins[1]",
                          "stimuli.blocks[0].tints[1]", "stimuli.blocks[0].tints[2][0]",
                          "stimuli.blocks[1].items[0].skin", "stimuli.blocks[1].items[0].tints[0]"}
    lines = {k: p.line for k, p in found.items()}
    assert lines == {"stimuli.skin": 7, "stimuli.tints[0]": 8, "stimuli.blocks[0].skins[1]": 14,
                     "stimuli.blocks[0].tints[1]": 16, "stimuli.blocks[0].tints[2][0]": 17,
                     "stimuli.blocks[1].items[0].skin": 23, "stimuli.blocks[1].items[0].tints[0]": 24}
    assert "ita-purple" in found["stimuli.skin"].message and "ita-brown" in found["stimuli.skin"].message
    assert "strength must be in 0..1" in found["stimuli.tints[0]"].message
    assert "not a skin colour" in found["stimuli.blocks[0].skins[1]"].message
    assert "at most 4 tints" in found["stimuli.blocks[0].tints[1]"].message
    assert "elbows" in found["stimuli.blocks[0].tints[2][0]"].message
    assert "must be a string" in found["stimuli.blocks[1].items[0].skin"].message
    assert "@sometimes" in found["stimuli.blocks[1].items[0].tints[0]"].message
    assert all(p.file == str(path) for p in found.values())


def test_a_flat_tint_list_in_a_block_says_to_write_combinations(protocols):
    found = protocols.by_key(validate_file(protocols.write("""
        [stimuli]
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]
        tints = ["anger-flush"]
        """)))
    assert list(found) == ["stimuli.blocks[0].tints"]
    assert "list of tint combinations" in found["stimuli.blocks[0].tints"].message


def test_repeated_levels_after_canonicalisation_are_errors(protocols):
    found = protocols.by_key(validate_file(protocols.write("""
        [stimuli]
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]
        skins = ["preset:ita-tan", "preset:ITA-TAN"]
        tints = [["anger-flush"], ["anger-flush:1"]]
        """)))
    assert set(found) == {"stimuli.blocks[0].skins", "stimuli.blocks[0].tints"}
    assert all("repeats item 0" in p.message for p in found.values())


def test_coupled_tint_on_neutral_is_reported_as_the_same_picture(protocols):
    found = validate_file(protocols.write("""
        [stimuli]
        recipes = "emfacs"
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["neutral", "anger"]
        tints = [[], ["anger-flush@expression"]]
        """))
    assert len(found) == 1
    assert found[0].key == "stimuli.blocks[0].expressions[0]"
    assert "makes the same stimulus" in found[0].message and "coupled to the expression" in found[0].message
    # an uncoupled tint does change neutral: no problem
    assert validate_file(protocols.write("""
        [stimuli]
        recipes = "emfacs"
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["neutral", "anger"]
        tints = [[], ["anger-flush"]]
        """, "ok.toml")) == []


def test_render_options_accept_every_canonical_spelling():
    for skin in ("preset:ita-tan", "L=62,a=12,b=18", "melanin=0.1,haemoglobin=0.05"):
        RenderOptions(skin=skin, tints=("anger-flush:1@expression", "cheeks,nose:dL=-2,da=+6",
                                        "face:haemoglobin=-0.004")).validate()
