"""The protocol hash: the same meaning gives the same hash, whatever the file looks like or where it lies."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import stimuli.protocol.hashing as hashing
from stimuli.protocol import load_protocol
from stimuli.protocol.hashing import canonical_json, sha256_hex

BASE = """\
# a protocol for the hash tests
facsim_protocol = 1

[study]
name = "hash-test"
title = "Hash"

[stimuli]
recipes = "emfacs"
size = 128
background = "#BCBCBC"

[[stimuli.blocks]]
design = "factorial"
expressions = ["neutral", "fear", "happiness"]
intensities = [0.5, 1]
aus = [["12C", "L14A"]]
views = ["frontal", "three-quarter-left"]

[[stimuli.blocks]]
design = "list"
[[stimuli.blocks.items]]
morph = { from = "happiness", to = "sadness", t = 0.25 }
[[stimuli.blocks.items]]
map = [0.4, -0.7]
"""

# the same protocol: other key and table order, inline tables, no comments, other spellings of numbers and
# names, letters for weights, AUs in another order and form, defaults written out, values inherited written out
SAME = """\
facsim_protocol = 1

[stimuli]
seed = 0
blocks = [
  { views = ["FRONTAL", "three-quarter-left"], design = "factorial", recipes = ["emfacs"], lights = ["neutral"], expressions = [ "neutral", "Fear", "happiness" ], intensities = [ "C", 1.0 ], aus = [["L14A", "AU12:0.50"]], name = "block1", masks = [false], repetitions = 1 },
  { design = "list", items = [
      { morph = { t = 2.5e-1, to = "sadness", from = "happiness" } },
      { map = [4e-1, -0.70] },
  ] },
]
background = 188            # the same grey as #bcbcbc
samples = 4
size = 128
recipes = "EMFACS"
light = "Neutral"

[presentation]

[study]
title = "Hash"
authors = []
name = "hash-test"
"""

# pinned: a change of the canonical form changes every hash and must be deliberate (last change: the
# [analysis] table's keys and defaults, which every protocol's canonical form now holds)
BASE_HASH = "82946f68d4c6e7d5e5a0464c3e9c55c15723af6efe4db429728ea198f6c5b21e"


def write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def test_reformatted_reordered_recommented_and_moved_files_have_one_hash(tmp_path):
    a = load_protocol(write(tmp_path / "one", "study.toml", BASE))
    b = load_protocol(write(tmp_path / "two" / "deeper", "renamed.toml", SAME))
    assert a.hash == b.hash
    assert a.model.canonical() == b.model.canonical()
    assert len(a.hash) == 64 and int(a.hash, 16) >= 0
    assert a.path != b.path


def test_the_hash_is_pinned_and_does_not_depend_on_the_interpreter_hash_seed(tmp_path):
    path = write(tmp_path, "p.toml", BASE)
    code = "import sys; from stimuli.protocol import load_protocol; print(load_protocol(sys.argv[1]).hash)"
    seen = set()
    for seed in ("0", "1", "12345"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, env=env,
                             timeout=120)
        assert out.returncode == 0, out.stderr
        seen.add(out.stdout.strip())
    assert seen == {load_protocol(path).hash} == {BASE_HASH}


@pytest.mark.parametrize("old, new", [
    ("intensities = [0.5, 1]", "intensities = [0.6, 1]"),
    ("intensities = [0.5, 1]", "intensities = [1, 0.5]"),  # order of levels is the order of the stimuli
    ('views = ["frontal", "three-quarter-left"]', 'views = ["frontal"]'),
    ('name = "hash-test"', 'name = "hash-test-2"'),
    ('title = "Hash"', 'title = "Hash!"'),
    ("size = 128", "size = 256"),
    ('"L14A"', '"R14A"'),
    ("t = 0.25", "t = 0.26"),
    ('recipes = "emfacs"', 'recipes = "emfacs"\nseed = 1'),
    ('recipes = "emfacs"', 'recipes = "emfacs"\nmask = true'),
    ('background = "#BCBCBC"', 'background = "#BCBCBD"'),
    ("[[stimuli.blocks.items]]\nmorph", "[[stimuli.blocks.items]]\nview = 'profile-left'\nmorph"),
])
def test_a_real_change_changes_the_hash(tmp_path, old, new):
    assert old in BASE
    a = load_protocol(write(tmp_path, "a.toml", BASE))
    b = load_protocol(write(tmp_path, "b.toml", BASE.replace(old, new, 1)))
    assert a.hash != b.hash


def test_canonical_json_rules():
    assert canonical_json({"b": 1.0, "a": {"d": -0.0, "c": 0.1}}) == '{"a":{"c":0.1,"d":0},"b":1}'
    assert canonical_json([1, 1.0, 1e0, True, None, "x"]) == '[1,1,1,true,null,"x"]'
    assert canonical_json((0.5, 2 ** 60)) == f"[0.5,{2 ** 60}]"
    assert canonical_json({"e": "e\u0301"}) == canonical_json({"e": "\u00e9"})  # Unicode NFC
    assert sha256_hex({"x": 1}) == sha256_hex({"x": 1.0})
    with pytest.raises(ValueError):
        canonical_json(float("nan"))
    with pytest.raises(TypeError):
        canonical_json({1: "a"})
    with pytest.raises(TypeError):
        canonical_json(object())


def test_docstring_examples(doctests):
    doctests(hashing.__name__, optionflags=0)
