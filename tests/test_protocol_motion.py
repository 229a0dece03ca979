"""Timeline factors in protocols: how motion, rise, apex, offset and easing cross a design, the ids of static
and dynamic stimuli, the timeline a request makes, and the line-numbered problems of bad timeline keys."""

from __future__ import annotations

from fractions import Fraction

import pytest

from stimuli.face import resolve
from stimuli.protocol import expand, load_protocol, validate_file
from stimuli.protocol.design import FACTOR_KEYS, MotionSpec
from stimuli.rig import FaceRig

HEAD = """facsim_protocol = 1
[study]
name = "motion"
[stimuli]
size = 64
"""

STATIC = HEAD + """
[[stimuli.blocks]]
design = "factorial"
expressions = ["neutral", "happiness", "sadness"]
intensities = [0.5, 1.0]
"""

CROSSED = STATIC + """motion = ["static", "dynamic"]
rise = [100, 300]
apex = [200]
offset = [0, 100]
easing = ["natural", "sigmoid"]
fps = 10
"""


def load(tmp_path, text, name="p.toml"):
    path = tmp_path / name
    path.write_text(text)
    return load_protocol(path)


def ids(requests):
    return [r.stimulus_id("rig", "sw") for r in requests]


def test_motion_crosses_every_face_and_keeps_the_still_ids(tmp_path):
    still = load(tmp_path, STATIC, "a.toml")
    both = load(tmp_path, CROSSED, "b.toml")
    stills, requests = expand(still), expand(both)
    # neutral (static only) + 4 moving faces x (1 static + 2 rises x 1 apex x 2 offsets x 2 easings)
    assert len(stills) == 5 and len(requests) == 1 + 4 * (1 + 8)
    assert still.hash != both.hash
    static = [r for r in requests if r.factors["motion"] == "static"]
    assert ids(static) == ids(stills)              # the static level is the still it always was
    assert all(r.motion is None and "motion" not in r.parameters() for r in static)
    assert all(r.factors[k] is None for r in static for k in ("rise_ms", "apex_ms", "offset_ms", "easing"))
    dynamic = [r for r in requests if r.factors["motion"] == "dynamic"]
    assert len(set(ids(dynamic))) == 32 and not set(ids(dynamic)) & set(ids(stills))
    assert {r.parameters()["format"] for r in dynamic} == {"webm"}
    # order: each face's static level, then rise x apex x offset x easing, the last fastest
    first = [(r.factors["motion"], r.factors["rise_ms"], r.factors["offset_ms"], r.factors["easing"])
             for r in requests[1:10]]
    assert first[:3] == [("static", None, None, None), ("dynamic", 100, 0, "natural"),
                         ("dynamic", 100, 0, "sigmoid:10")]
    assert first[-1] == ("dynamic", 300, 100, "sigmoid:10")
    assert set(FACTOR_KEYS[-5:]) == {"motion", "rise_ms", "apex_ms", "offset_ms", "easing"}
    assert all(set(r.factors) == set(FACTOR_KEYS) for r in requests)


def test_a_protocol_without_timeline_keys_keeps_its_hash(tmp_path):
    plain = load(tmp_path, STATIC, "a.toml")
    explicit = load(tmp_path, STATIC + 'motion = ["static"]\n', "b.toml")
    webm = load(tmp_path, STATIC.replace("size = 64", 'size = 64\nclip_format = "webm"'), "c.toml")
    assert plain.hash == explicit.hash == webm.hash
    assert [r.factors["motion"] for r in expand(plain)] == ["static"] * 5


def test_a_timeline_key_makes_a_block_dynamic_and_defaults_fill_the_rest(tmp_path):
    proto = load(tmp_path, HEAD + """rise = [250]
[[stimuli.blocks]]
design = "factorial"
expressions = ["happiness"]
""")
    (request,) = expand(proto)
    assert request.factors["motion"] == "dynamic"
    assert request.motion == MotionSpec(250, 1000, 500, "natural", 30, (), "webm")
    again = load(tmp_path, HEAD + """[[stimuli.blocks]]
design = "factorial"
expressions = ["happiness"]
rise = [250]
motion = ["dynamic"]
offset = [500]
""", "q.toml")
    assert ids(expand(again)) == ids([request]) and again.hash == proto.hash


def test_delays_reach_the_faces_that_have_the_au(tmp_path):
    proto = load(tmp_path, HEAD + """clip_format = "mkv"
[[stimuli.blocks]]
design = "factorial"
expressions = ["happiness", "sadness"]
rise = [100]
apex = [200]
offset = [0]
fps = 10
delays = { "6" = 150 }
""")
    happy, sad = expand(proto)
    assert happy.motion.delays == ((6, 150),) and sad.motion.delays == ()
    assert (happy.motion.apex_onset_ms, happy.motion.apex_end_ms) == (250.0, 450.0)
    assert (sad.motion.apex_onset_ms, sad.motion.apex_end_ms) == (100.0, 300.0)
    assert happy.parameters()["motion"]["delays"] == {"6": 150} and happy.file_format == "mkv"
    timeline = happy.timeline()
    rig = FaceRig.default()
    assert timeline.end_ms == Fraction(450)
    start, late = (dict((a.code, a.weight) for a in timeline.spec_at(t).aus) for t in (100, 450))
    assert start[6] == 0.0 and start[12] > 0  # AU6 waits while AU12 has risen
    assert late[6] > 0 and all(w > 0 for w in late.values())
    # at its apex the clip's face is the still's
    assert (timeline.face_at(450, rig).shape_weights == resolve(happy.face, rig).shape_weights).all()


def test_list_items_move_too(tmp_path):
    proto = load(tmp_path, HEAD + """[[stimuli.blocks]]
design = "list"
motion = ["static", "dynamic"]
rise = [100]
[[stimuli.blocks.items]]
expression = "fear"
[[stimuli.blocks.items]]
aus = ["12D"]
[[stimuli.blocks.items]]
expression = "neutral"
""")
    got = [(r.factors["expression"], r.factors["aus"], r.factors["motion"]) for r in expand(proto)]
    assert got == [("fear", "", "static"), ("fear", "", "dynamic"), (None, "12D", "static"),
                   (None, "12D", "dynamic"), ("neutral", "", "static")]


BAD = HEAD + """clip_format = "avi"

[[stimuli.blocks]]
design = "factorial"
expressions = ["happiness"]
rise = [-100, 200.5]
easing = ["bouncy"]
fps = 500

[[stimuli.blocks]]
design = "factorial"
expressions = ["sadness"]
motion = ["static"]
apex = [100]

[[stimuli.blocks]]
design = "domain-map"
n = 3
rise = [100]
"""


def test_bad_timeline_keys_are_reported_at_their_lines(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD)
    problems = {(p.key, p.line): p.message for p in validate_file(path)}
    assert "must be one of 'webm', 'mp4' or 'mkv'" in problems[("stimuli.clip_format", 6)]
    assert "0..600000" in problems[("stimuli.blocks[0].rise[0]", 11)]
    assert "whole number of milliseconds" in problems[("stimuli.blocks[0].rise[1]", 11)]
    assert "unknown easing 'bouncy'" in problems[("stimuli.blocks[0].easing[0]", 12)]
    assert "1..120" in problems[("stimuli.blocks[0].fps", 13)]
    assert "applies to dynamic stimuli" in problems[("stimuli.blocks[1].apex", 19)]
    assert "cannot make dynamic stimuli" in problems[("stimuli.blocks[2].rise", 24)]
    assert len(problems) == 7


@pytest.mark.parametrize("block, key, line, words", [
    ('expressions = ["sadness"]\ndelays = { "12" = 100 }', "stimuli.blocks[0].delays.12", 10,
     "no dynamic face of this block has it"),
    ('expressions = ["sadness"]\ndelays = { "99" = 100 }', "stimuli.blocks[0].delays", 10, "not an AU code"),
    ('expressions = ["sadness"]\ndelays = { "6" = -5 }', "stimuli.blocks[0].delays", 10, "0..600000"),
    ('expressions = ["neutral", "sadness"]\nmotion = ["dynamic"]', "stimuli.blocks[0].expressions[0]", 9,
     "neutral does not move"),
    ('expressions = ["sadness"]\nrise = [100]\nsizes = [63]', "stimuli.blocks[0].sizes", 11, "even size"),
    ('expressions = ["sadness"]\nmotion = ["static"]\napex = [100]', "stimuli.blocks[0].apex", 11,
     "applies to dynamic stimuli"),
    ('expressions = ["sadness"]\nrise = [100]\nmasks = [true]', "stimuli.blocks[0].rise", 10,
     "cannot hold transparency"),
])
def test_timeline_checks_name_the_key(tmp_path, block, key, line, words):
    path = tmp_path / "p.toml"
    path.write_text(HEAD + '\n[[stimuli.blocks]]\ndesign = "factorial"\n' + block + "\n")
    problems = validate_file(path)
    assert [(p.key, p.line) for p in problems] == [(key, line)], [str(p) for p in problems]
    assert words in problems[0].message


def test_map_items_and_float_samples_are_refused_for_clips(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(HEAD.replace("size = 64", 'size = 64\nformat = "tif"\ndtype = "float"') + """
[[stimuli.blocks]]
design = "list"
rise = [100]
[[stimuli.blocks.items]]
map = [0.5, 0.5]
""")
    problems = {p.key: p.message for p in validate_file(path)}
    assert "does not move" in problems["stimuli.blocks[0].items[0].map"]
    assert "uint8" in problems["stimuli.dtype"]
