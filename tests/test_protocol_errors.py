"""Bad protocols: every problem is reported at once, each with the file, the key path and the line."""

from __future__ import annotations

import pytest

from stimuli.errors import FacsimError
from stimuli.protocol import ProtocolError, load_protocol, validate_file


def test_three_mistakes_are_all_reported_with_their_lines(protocols):
    path = protocols.write("""
        [stimuli]
        size = 8

        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["neutral", "fear"]
        intensty = [0.5]

        [[stimuli.blocks]]
        design = "list"
        [[stimuli.blocks.items]]
        expression = "happiness"
        aus = ["12C", "99"]
        """)
    problems = validate_file(path)
    assert [(p.key, p.line) for p in problems] == [
        ("stimuli.size", 7),
        ("stimuli.blocks[0].intensty", 12),
        ("stimuli.blocks[1].items[0].aus[1]", 18),
    ]
    assert all(p.file == str(path) for p in problems)
    assert "at least 16" in problems[0].message
    assert "did you mean 'intensities'?" in problems[1].message
    assert "unknown AU code 99" in problems[2].message
    assert str(problems[0]) == f"{path}:7: stimuli.size: must be at least 16, got 8"


def test_load_protocol_raises_with_every_problem(protocols):
    path = protocols.write("""
        [stimuli]
        recipes = "nope"

        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]
        aus = [["99"]]
        """)
    with pytest.raises(ProtocolError) as info:
        load_protocol(path)
    exc = info.value
    assert isinstance(exc, FacsimError)
    found = protocols.by_key(exc.problems)
    assert set(found) == {"stimuli.recipes", "stimuli.blocks[0].aus[0][0]"}
    assert "unknown recipe set 'nope'" in found["stimuli.recipes"].message
    assert "alkawaz2015, emfacs" in found["stimuli.recipes"].message
    assert found["stimuli.recipes"].line == 7
    assert "unknown AU code 99" in found["stimuli.blocks[0].aus[0][0]"].message
    assert found["stimuli.blocks[0].aus[0][0]"].line == 12
    assert str(exc).splitlines()[0] == f"2 problems in protocol {path}:"
    assert validate_file(path) == exc.problems


def test_unknown_keys_get_suggestions_everywhere(protocols):
    path = protocols.write("""
        [stimulus]
        size = 64

        [stimuli]
        backgroud = "#000000"

        [[stimuli.blocks]]
        design = "list"
        items = [
          { expresion = "fear" },
          { morph = { from = "fear", too = "anger", t = 0.5 } },
        ]
        """)
    found = protocols.by_key(validate_file(path))
    assert "did you mean 'stimuli'?" in found["stimulus"].message and found["stimulus"].line == 6
    assert "did you mean 'background'?" in found["stimuli.backgroud"].message
    assert found["stimuli.backgroud"].line == 10
    assert "did you mean 'expression'?" in found["stimuli.blocks[0].items[0].expresion"].message
    assert found["stimuli.blocks[0].items[0].expresion"].line == 15
    assert "did you mean 'to'?" in found["stimuli.blocks[0].items[1].morph.too"].message
    assert found["stimuli.blocks[0].items[1].morph.too"].line == 16


def test_unknown_key_without_close_match_lists_the_valid_keys(protocols):
    found = protocols.by_key(validate_file(protocols.write("""
        [stimuli]
        zzzz = 1
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]
        """)))
    assert "valid keys: recipes, size, samples" in found["stimuli.zzzz"].message


def test_the_study_tables_may_be_empty_and_unknown_analysis_keys_are_named(protocols):
    # [analysis] was reserved (no keys) until the analysis defined its keys (stimuli/protocol/analysis.py)
    body = """
        [stimuli]
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]

        [presentation]
        [responses]
        [recruitment]
        [analysis]
        """
    assert validate_file(protocols.write(body)) == []
    found = protocols.by_key(validate_file(protocols.write(body + "order = 'random'\n")))
    assert "unknown key `order`; valid keys: alpha, n_boot" in found["analysis.order"].message


def test_misspelt_skin_keys_suggest_the_defined_ones(protocols):
    # skin and tint keys are defined now (tests/test_protocol_skin.py): a singular/plural slip is an unknown
    # key with a suggestion, and the refusal "not defined yet" is gone
    found = protocols.by_key(validate_file(protocols.write("""
        [stimuli]
        tint = "warm"
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]
        skin = ["light"]
        """)))
    assert set(found) == {"stimuli.tint", "stimuli.blocks[0].skin"}
    assert found["stimuli.tint"].message == "unknown key `tint`; did you mean 'tints'?"
    assert found["stimuli.blocks[0].skin"].message == "unknown key `skin`; did you mean 'skins'?"
    assert found["stimuli.tint"].line == 7 and found["stimuli.blocks[0].skin"].line == 11
    assert not any("not defined yet" in p.message for p in found.values())


@pytest.mark.parametrize("head, key, words", [
    ("[study]\nname = 't'\n", "facsim_protocol", "write `facsim_protocol = 1`"),
    ("facsim_protocol = 2\n[study]\nname = 't'\n", "facsim_protocol", "unsupported protocol schema version 2"),
    ("facsim_protocol = 1\n", "study", "missing required table `[study]`"),
    ("facsim_protocol = 1\n[study]\nname = 'has space'\n", "study.name", "a study name is 1-64 characters"),
])
def test_schema_version_and_study(protocols, head, key, words):
    path = protocols.write("[stimuli]\n[[stimuli.blocks]]\ndesign = 'factorial'\nexpressions = ['fear']\n", head=head)
    found = protocols.by_key(validate_file(path))
    assert words in found[key].message, found


@pytest.mark.parametrize("line, key, words", [
    ('size = "512"', "stimuli.size", "must be an integer, got a string"),
    ("size = 512.0", "stimuli.size", "must be an integer, got a float"),
    ("samples = 3", "stimuli.samples", "must be one of 0, 1, 2, 4, 8 or 16"),
    ('view = "frontl"', "stimuli.view", "did you mean 'frontal'?"),
    ('light = "sun"', "stimuli.light", "unknown light preset 'sun'"),
    ('background = "grey"', "stimuli.background", "'transparent', '#RRGGBB' or a grey level"),
    ("background = 300", "stimuli.background", "0..255"),
    ('format = "jpg"', "stimuli.format", "must be one of 'png', 'tif' or 'exr'"),
    ("mask = 1", "stimuli.mask", "must be true or false, got an integer"),
    ("repetitions = 0", "stimuli.repetitions", "must be at least 1"),
    ("seed = -1", "stimuli.seed", "must be at least 0"),
    ("size = nan", "stimuli.size", "must be an integer"),
])
def test_bad_default_values(protocols, line, key, words):
    path = protocols.write(f"[stimuli]\n{line}\n[[stimuli.blocks]]\ndesign = 'factorial'\nexpressions = ['fear']\n")
    problems = validate_file(path)
    assert [p.key for p in problems] == [key]
    assert words in problems[0].message
    assert problems[0].line == 6


def test_format_must_hold_the_dtype(protocols):
    problems = validate_file(protocols.write("""
        [stimuli]
        format = "png"
        dtype = "float"
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["fear"]
        """))
    assert [(p.key, p.line) for p in problems] == [("stimuli.dtype", 8)]
    assert "png files cannot hold 'float' samples" in problems[0].message


@pytest.mark.parametrize("block, key, words", [
    ('expressions = ["joy"]', "expressions[0]", "unknown expression 'joy'"),
    ('expressions = ["fear"]\nintensities = [0]', "intensities[0]", "list the expression 'neutral' instead"),
    ('expressions = ["fear"]\nintensities = [1.5]', "intensities[0]", "outside (0, 1]"),
    ('expressions = ["fear"]\nintensities = ["F"]', "intensities[0]", "nor a FACS letter A-E"),
    ('expressions = ["fear"]\nintensities = [true]', "intensities[0]", "got a boolean"),
    ('expressions = ["fear"]\nintensities = [0.5, "C"]', "intensities", "item 1 repeats item 0"),
    ('expressions = ["fear", "Fear"]', "expressions", "item 1 repeats item 0"),
    ('expressions = ["fear"]\naus = [["12", "6"], ["6", "12"]]', "aus", "item 1 repeats item 0"),
    ('expressions = ["fear"]\naus = [["31"]]', "aus[0][0]", "cannot be shown on this rig"),
    ('expressions = ["fear"]\naus = [["12X"]]', "aus[0][0]", "unknown intensity letter"),
    ('expressions = ["fear"]\nviews = []', "views", "needs at least 1 item(s), got 0"),
    ('expressions = []', "expressions", "needs at least 1 item(s)"),
    ('intensities = [1]', "expressions", "missing required key `expressions`"),
    ('expressions = ["surprise"]', "expressions[0]", "not in recipe set 'alkawaz2015'"),
    ('expressions = ["fear"]\nrecipes = ["emfacs", "emfacs"]', "recipes", "item 1 repeats item 0"),
])
def test_bad_factorial_blocks(protocols, block, key, words):
    path = protocols.write(f"[stimuli]\n[[stimuli.blocks]]\ndesign = 'factorial'\n{block}\n")
    found = protocols.by_key(validate_file(path))
    full = f"stimuli.blocks[0].{key}"
    assert full in found, found
    assert words in found[full].message, found[full].message


def test_bad_designs(protocols):
    found = protocols.by_key(validate_file(protocols.write("""
        [stimuli]
        [[stimuli.blocks]]
        design = "factorail"
        [[stimuli.blocks]]
        expressions = ["fear"]
        [[stimuli.blocks]]
        design = "domain-map"
        [[stimuli.blocks]]
        design = "domain-map"
        n = 3
        points = [[0, 0]]
        [[stimuli.blocks]]
        design = "domain-map"
        points = [[0, 2], [0.5]]
        poles = ["happiness", "anger", "sadness", "surprise"]
        [[stimuli.blocks]]
        design = "continuum"
        pairs = [["fear", "fear"], ["happiness", "disgust"]]
        steps = 5
        """)))
    assert "did you mean 'factorial'?" in found["stimuli.blocks[0].design"].message
    assert "missing required key `design`" in found["stimuli.blocks[1].design"].message
    assert "(got neither)" in found["stimuli.blocks[2]"].message
    assert "(got both)" in found["stimuli.blocks[3]"].message
    assert "domain-map y must lie in [-1, 1]" in found["stimuli.blocks[4].points[0]"].message
    assert "[x, y]" in found["stimuli.blocks[4].points[1]"].message
    assert "'surprise' is not in recipe set 'alkawaz2015'" in found["stimuli.blocks[4].poles[3]"].message
    assert "must differ" in found["stimuli.blocks[5].pairs[0]"].message
    assert "'disgust' is not in recipe set" in found["stimuli.blocks[5].pairs[1][1]"].message
    assert found["stimuli.blocks[5].pairs[1][1]"].line == 23


def test_bad_list_items(protocols):
    found = protocols.by_key(validate_file(protocols.write("""
        [stimuli]
        [[stimuli.blocks]]
        design = "list"
        [[stimuli.blocks.items]]
        expression = "fear"
        map = [0, 0]
        [[stimuli.blocks.items]]
        view = "profile"
        [[stimuli.blocks.items]]
        aus = ["12"]
        intensity = 0.5
        [[stimuli.blocks.items]]
        expression = "neutral"
        intensity = 0.5
        poles = ["happiness", "anger", "sadness", "fear"]
        [[stimuli.blocks.items]]
        morph = { from = "fear", to = "fear", t = 0.5 }
        [[stimuli.blocks.items]]
        morph = { from = "fear", to = "anger", t = 1.5 }
        [[stimuli.blocks.items]]
        expression = "contempt"
        """)))
    items = "stimuli.blocks[0].items"
    assert "at most one of expression, map and morph" in found[f"{items}[0]"].message
    assert found[f"{items}[0]"].line == 9
    assert "needs a face" in found[f"{items}[1]"].message
    assert "intensity applies to an expression or a morph" in found[f"{items}[2].intensity"].message
    assert "neutral has no intensity" in found[f"{items}[3].intensity"].message
    assert "poles apply to a domain-map point only" in found[f"{items}[3].poles"].message
    assert "must differ" in found[f"{items}[4].morph"].message
    assert "must be at most 1" in found[f"{items}[5].morph.t"].message
    assert "not in recipe set 'alkawaz2015'" in found[f"{items}[6].expression"].message
    assert found[f"{items}[6].expression"].line == 26


def test_duplicate_stimuli_and_block_names(protocols):
    problems = validate_file(protocols.write("""
        [stimuli]
        [[stimuli.blocks]]
        name = "a"
        design = "factorial"
        expressions = ["neutral", "fear"]
        intensities = ["C"]
        [[stimuli.blocks]]
        name = "a"
        design = "list"
        items = [{ expression = "fear", intensity = 0.5 }]
        """))
    found = protocols.by_key(problems)
    assert "block name 'a' is already used by stimuli.blocks[0]" in found["stimuli.blocks[1].name"].message
    assert found["stimuli.blocks[1].name"].line == 13
    problems = validate_file(protocols.write("""
        [stimuli]
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["neutral", "fear"]
        intensities = ["C"]
        [[stimuli.blocks]]
        design = "list"
        items = [{ expression = "FEAR", intensity = 0.5 }, { expression = "neutral" }]
        """))
    assert [p.key for p in problems] == ["stimuli.blocks[1].items[0]", "stimuli.blocks[1].items[1]"]
    assert "the same stimulus as stimuli.blocks[0].expressions[1]" in problems[0].message
    assert "the same stimulus as stimuli.blocks[0].expressions[0]" in problems[1].message


def test_problems_in_a_failing_protocol_still_include_the_recipe_checks(protocols):
    problems = validate_file(protocols.write("""
        [stimuli]
        size = 1
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["surprise", "fear"]
        intensities = [2]
        [[stimuli.blocks]]
        design = "list"
        items = [{ expression = "contempt", view = "sideways" }, { expression = "disgust" }]
        """))
    assert [p.key for p in problems] == [
        "stimuli.size", "stimuli.blocks[0].expressions[0]", "stimuli.blocks[0].intensities[0]",
        "stimuli.blocks[1].items[0].view", "stimuli.blocks[1].items[0].expression",
        "stimuli.blocks[1].items[1].expression"]


def test_a_bad_recipe_set_is_not_guessed(protocols):
    # with an unknown set, "surprise" cannot be checked against it: only the set itself is reported
    problems = validate_file(protocols.write("""
        [stimuli]
        recipes = "emfac"
        [[stimuli.blocks]]
        design = "factorial"
        expressions = ["surprise"]
        """))
    assert [p.key for p in problems] == ["stimuli.recipes"]
    assert "did you mean 'emfacs'?" in problems[0].message


def test_syntax_errors_and_unreadable_files(tmp_path, protocols):
    problems = validate_file(protocols.write("[stimuli]\nsize = = 3\n"))
    assert len(problems) == 1 and problems[0].line == 6 and problems[0].key == ""
    assert problems[0].message.startswith("TOML syntax:")
    assert str(problems[0]).startswith(f"{tmp_path / 'p.toml'}:6: TOML syntax:")
    missing = tmp_path / "absent.toml"
    (problem,) = validate_file(missing)
    assert problem.line is None and "cannot read the protocol" in problem.message
    assert str(problem).startswith(f"{missing}: cannot read")
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(protocols.HEAD.encode() + b"# caf\xe9\n")
    (problem,) = validate_file(bad)
    assert problem.line == 5 and "not UTF-8" in problem.message
