"""Line numbers for key paths: the TOML scanner against every construct a protocol can use."""

from __future__ import annotations

import tomllib

from stimuli.protocol.loader import key_lines

TEXT = '''\
# comment with [brackets] and = signs
top = 1
"quoted.key" = 'a # not a comment'

[a]
b = """multi
line = [not, a, key]
"""
c.d = 2                       # dotted key
e = [
  1,   # first
  [2, 3],
  { f = "}", g = [4] },
]
h = \'\'\'
literal \'\'\'
"i" = "esc \\" quote"

[[arr]]
x = 1
[[arr.sub]]
y = 2
[[arr.sub]]
y = 3

[[arr]]
x = 4
[[arr.sub]]
y = 5

[a.z]
w = 6
'''


def test_every_key_path_has_its_line():
    tomllib.loads(TEXT)  # the text is TOML, as the loader reads it
    lines = key_lines(TEXT)
    expect = {
        ("top",): 2, ("quoted.key",): 3,
        ("a",): 5, ("a", "b"): 6, ("a", "c"): 9, ("a", "c", "d"): 9, ("a", "e"): 10,
        ("a", "e", 0): 11, ("a", "e", 1): 12, ("a", "e", 1, 1): 12, ("a", "e", 2): 13, ("a", "e", 2, "f"): 13,
        ("a", "e", 2, "g", 0): 13, ("a", "h"): 15, ("a", "i"): 17,
        ("arr",): 19, ("arr", 0): 19, ("arr", 0, "x"): 20, ("arr", 0, "sub", 0): 21, ("arr", 0, "sub", 0, "y"): 22,
        ("arr", 0, "sub", 1): 23, ("arr", 0, "sub", 1, "y"): 24,
        ("arr", 1): 26, ("arr", 1, "x"): 27, ("arr", 1, "sub", 0): 28, ("arr", 1, "sub", 0, "y"): 29,
        ("a", "z"): 31, ("a", "z", "w"): 32,
    }
    assert {k: lines.get(k) for k in expect} == expect


def test_text_the_scanner_cannot_follow_gives_what_it_found():
    assert key_lines("a = 1\n= broken") == {("a",): 1}
