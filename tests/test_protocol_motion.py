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
    # n = 3 has the map's centre, the neutral face: a still only, so a dynamic-only block cannot make it
    assert "the map's centre (0, 0) is the neutral face" in problems[("stimuli.blocks[2].n", 23)]
    assert "an even n has no centre" in problems[("stimuli.blocks[2].n", 23)]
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


def test_a_map_centre_item_and_float_samples_are_refused_for_clips(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(HEAD.replace("size = 64", 'size = 64\nformat = "tif"\ndtype = "float"') + """
[[stimuli.blocks]]
design = "list"
rise = [100]
[[stimuli.blocks.items]]
map = [0.0, 0.0]
[[stimuli.blocks.items]]
map = [0.5, 0.5]
""")
    problems = {p.key: p.message for p in validate_file(path)}
    assert "the map's centre (0, 0) is the neutral face and does not move" in problems["stimuli.blocks[0].items[0].map"]
    assert "uint8" in problems["stimuli.dtype"] and len(problems) == 2  # the other map point moves


DESIGNER_ITEM = HEAD + """
[[stimuli.blocks]]
name = "saved"
design = "list"
[[stimuli.blocks.items]]
expression = "happiness"
intensity = 0.80
aus = ["4:0.3"]
recipes = "alkawaz2015"
view = "frontal"
size = 64
motion = "dynamic"
rise = 600
apex = 300
offset = 300
easing = "natural"
fps = 30
delays = { "4" = 100 }
"""


def test_a_list_item_with_its_own_timeline_is_one_clip(tmp_path):
    (request,) = expand(load(tmp_path, DESIGNER_ITEM))
    assert request.motion == MotionSpec(600, 300, 300, "natural", 30, ((4, 100),), "webm")
    assert (request.factors["motion"], request.factors["rise_ms"], request.factors["apex_ms"],
            request.factors["offset_ms"], request.factors["easing"]) == ("dynamic", 600, 300, 300, "natural")
    assert request.factors["expression"] == "happiness" and request.factors["aus"] == "4:0.3"
    # the same clip as a block-level timeline: the same id
    text = DESIGNER_ITEM.replace('name = "saved"', 'name = "saved"\nrise = [600]\napex = [300]\noffset = [300]\n'
                                                   'fps = 30\ndelays = { "4" = 100 }')
    block = load(tmp_path, text[:text.index('motion = "dynamic"')], "b.toml")
    assert ids(expand(block)) == ids([request])
    # a block's delays that every moving item replaces apply to no face
    path = tmp_path / "c.toml"
    path.write_text(text)
    (problem,) = validate_file(path)
    assert problem.key == "stimuli.blocks[0].delays" and "each dynamic item of the block gives its own" in problem.message


def test_an_items_timeline_keys_replace_the_blocks_levels_of_those_keys_only(tmp_path):
    still_block = load(tmp_path, HEAD + """[[stimuli.blocks]]
design = "list"
[[stimuli.blocks.items]]
expression = "fear"
[[stimuli.blocks.items]]
expression = "anger"
rise = 400
""")
    fear, anger = expand(still_block)
    assert fear.motion is None and fear.factors["motion"] == "static"
    assert anger.motion == MotionSpec(400, 1000, 500, "natural", 30, (), "webm")  # the rest: the defaults
    plain = load(tmp_path, HEAD + '[[stimuli.blocks]]\ndesign = "list"\n[[stimuli.blocks.items]]\n'
                                  'expression = "fear"\n', "plain.toml")
    assert ids([fear]) == ids(expand(plain))  # the still item keeps its id
    crossed = load(tmp_path, HEAD + """[[stimuli.blocks]]
design = "list"
motion = ["static", "dynamic"]
rise = [100, 200]
easing = ["linear", "smoothstep"]
fps = 10
[[stimuli.blocks.items]]
expression = "fear"
[[stimuli.blocks.items]]
expression = "anger"
rise = 800
[[stimuli.blocks.items]]
expression = "sadness"
motion = "static"
""", "crossed.toml")
    got = [(r.factors["expression"], r.factors["motion"], r.factors["rise_ms"], r.factors["easing"],
            r.motion and r.motion.fps) for r in expand(crossed)]
    assert got == [("fear", "static", None, None, None)] + [
        ("fear", "dynamic", r, e, 10) for r in (100, 200) for e in ("linear", "smoothstep")] + [
        ("anger", "dynamic", 800, e, 10) for e in ("linear", "smoothstep")] + [("sadness", "static", None, None, None)]


def test_an_items_timeline_enters_the_hash_and_unset_keys_leave_it_alone(tmp_path):
    text = HEAD + '[[stimuli.blocks]]\ndesign = "list"\n[[stimuli.blocks.items]]\nexpression = "fear"\n'
    plain, moving = load(tmp_path, text, "a.toml"), load(tmp_path, text + "rise = 400\n", "b.toml")
    assert "rise" not in plain.model.canonical()["stimuli"]["blocks"][0]["items"][0]
    assert plain.hash != moving.hash
    # a still block whose item moves holds the inherited values the item takes for the keys it omits
    assert moving.model.canonical()["stimuli"]["blocks"][0]["apex"] == [1000]


BAD_ITEMS = HEAD + """
[[stimuli.blocks]]
design = "list"
[[stimuli.blocks.items]]
expression = "happiness"
rise = -5
apex = 1.5
easing = "bouncy"
fps = 500
motion = "sometimes"
[[stimuli.blocks.items]]
expression = "sadness"
offset = [0, 100]
delays = { "99" = 10 }
"""


def test_bad_item_timeline_values_are_reported_at_their_lines(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_ITEMS)
    problems = {(p.key, p.line): p.message for p in validate_file(path)}
    at = "stimuli.blocks[0].items"
    assert "0..600000" in problems[(f"{at}[0].rise", 11)]
    assert "whole number of milliseconds" in problems[(f"{at}[0].apex", 12)]
    assert "unknown easing 'bouncy'" in problems[(f"{at}[0].easing", 13)]
    assert "1..120" in problems[(f"{at}[0].fps", 14)]
    assert "'static' or 'dynamic'" in problems[(f"{at}[0].motion", 15)]
    assert "one value, not a list of levels: write offset = 500" in problems[(f"{at}[1].offset", 18)]
    assert "not an AU code" in problems[(f"{at}[1].delays", 19)]
    assert len(problems) == 7


@pytest.mark.parametrize("item, key, line, words", [
    ('expression = "sadness"\ndelays = { "12" = 100 }', "items[0].delays.12", 11, "the item's face does not have"),
    ('map = [0.0, 0.0]\nrise = 300', "items[0].rise", 11, "the map's centre (0, 0) is the neutral face"),
    ('morph = { from = "fear", to = "anger", t = 0.5 }\ndelays = { "4" = 100 }', "items[0].delays.4", 11,
     "the item's face does not have"),
    ('map = [0.5, 0.5]\naus = ["12"]\ndelays = { "4" = 100 }', "items[0].delays.4", 12, "(its AUs: 12)"),
    ('expression = "neutral"\nrise = 300', "items[0].rise", 11, "neutral does not move"),
    ('expression = "sadness"\nmotion = "static"\napex = 100', "items[0].apex", 12, "this item's motion is"),
    ('expression = "sadness"\nsize = 63\nrise = 300', "items[0].size", 11, "even size"),
    ('expression = "sadness"\nmask = true\nrise = 300', "items[0].mask", 11, "cannot hold transparency"),
])
def test_item_timeline_checks_name_the_items_key(tmp_path, item, key, line, words):
    path = tmp_path / "p.toml"
    path.write_text(HEAD + '\n[[stimuli.blocks]]\ndesign = "list"\n[[stimuli.blocks.items]]\n' + item + "\n")
    problems = validate_file(path)
    assert [(p.key, p.line) for p in problems] == [("stimuli.blocks[0]." + key, line)], [str(p) for p in problems]
    assert words in problems[0].message


def test_a_static_item_may_be_a_map_point_in_a_dynamic_block(tmp_path):
    proto = load(tmp_path, HEAD + """[[stimuli.blocks]]
design = "list"
rise = [100]
[[stimuli.blocks.items]]
map = [0.5, 0.5]
motion = "static"
[[stimuli.blocks.items]]
expression = "fear"
""")
    assert [(r.factors["map_x"], r.factors["motion"]) for r in expand(proto)] == [(0.5, "static"), (None, "dynamic")]


MAPS = HEAD + """clip_format = "mkv"
[[stimuli.blocks]]
design = "domain-map"
n = 3
[[stimuli.blocks]]
design = "continuum"
pairs = [["fear", "anger"]]
steps = 3
intensity = 0.8
"""
TIMED = {"motion": '["static", "dynamic"]', "rise": "[100, 200]", "apex": "[100]", "offset": "[0, 100]",
         "fps": "10"}


def _timed(text):
    """Every block of ``text`` with the timeline keys of :data:`TIMED`."""
    keys = "".join(f"{k} = {v}\n" for k, v in TIMED.items())
    return text.replace('n = 3\n', 'n = 3\n' + keys).replace("intensity = 0.8\n", "intensity = 0.8\n" + keys)


def test_map_points_and_continuum_steps_move_and_keep_their_still_ids(tmp_path):
    stills = expand(load(tmp_path, MAPS, "a.toml"))
    requests = expand(load(tmp_path, _timed(MAPS), "b.toml"))
    # 9 map points (the centre static only) and 3 steps, each moving face x (1 static + 2 rises x 2 offsets)
    assert len(stills) == 12 and len(requests) == 1 + 8 * 5 + 3 * 5
    static = [r for r in requests if r.factors["motion"] == "static"]
    assert ids(static) == ids(stills)  # the static level is the still it always was
    dynamic = [r for r in requests if r.motion is not None]
    assert len(set(ids(dynamic))) == len(dynamic) == 8 * 4 + 3 * 4
    centre = [r for r in requests if r.factors["map_x"] == 0.0 and r.factors["map_y"] == 0.0]
    assert [r.factors["motion"] for r in centre] == ["static"]  # the neutral face does not move
    assert [(r.factors["morph_t"], r.factors["motion"], r.factors["rise_ms"], r.factors["offset_ms"])
            for r in requests[-5:]] == [(1.0, "static", None, None), (1.0, "dynamic", 100, 0),
                                        (1.0, "dynamic", 100, 100), (1.0, "dynamic", 200, 0),
                                        (1.0, "dynamic", 200, 100)]


def test_a_map_point_travels_from_the_centre_and_a_step_unfolds_from_neutral(tmp_path):
    rig = FaceRig.default()
    requests = expand(load(tmp_path, _timed(MAPS)))
    point = next(r for r in requests if r.motion is not None and r.factors["map_x"] == 1.0
                 and r.factors["map_y"] == -1.0 and r.factors["rise_ms"] == 200 and r.factors["offset_ms"] == 100)
    timeline = point.timeline()
    assert timeline.kind == "path" and timeline.points == ((0.0, 0.0, 0), (1.0, -1.0, 200), (1.0, -1.0, 300),
                                                           (0.0, 0.0, 400))
    assert timeline.frame_times(10)[-1] == 400 and point.motion.apex_onset_ms == 200.0
    x, y = timeline.spec_at(100).map_point
    assert 0 < x < 1 and -1 < y < 0  # on the way
    for t in (200, 250, 300):  # over the apex the clip's face is the still's
        assert timeline.spec_at(t) == point.face
    assert not resolve(timeline.spec_at(0), rig).shape_weights.any()  # the map's centre: neutral
    step = next(r for r in requests if r.motion is not None and r.factors["morph_t"] == 0.5
                and r.factors["rise_ms"] == 100 and r.factors["offset_ms"] == 100)
    timeline = step.timeline()
    assert timeline.kind == "expression" and timeline.end_ms == 300
    assert timeline.spec_at(100) == timeline.spec_at(200) == step.face  # the step's still, (1-t)A + tB
    half = timeline.spec_at(50).morph
    assert (half.a.name, half.b.name, half.t) == ("fear", "anger", 0.5) and 0 < half.a.intensity < 0.8
    assert not resolve(timeline.spec_at(0), rig).shape_weights.any()
    assert (timeline.face_at(100, rig).shape_weights == resolve(step.face, rig).shape_weights).all()
    apex, rising = timeline.face_at(100, rig), timeline.face_at(50, rig)
    assert apex.expression_weights == resolve(step.face, rig).expression_weights
    assert set(rising.expression_weights) == set(apex.expression_weights)
    assert 0 < rising.expression_weight() < apex.expression_weight()  # a coupled tint grows with the face


def test_list_map_and_morph_items_move_with_their_extra_aus_delayed(tmp_path):
    proto = load(tmp_path, HEAD + """[[stimuli.blocks]]
design = "list"
motion = ["static", "dynamic"]
rise = [100]
apex = [100]
offset = [100]
fps = 10
delays = { "12" = 100 }
[[stimuli.blocks.items]]
map = [0.5, 0.5]
aus = ["12:0.3"]
[[stimuli.blocks.items]]
morph = { from = "fear", to = "anger", t = 0.25 }
[[stimuli.blocks.items]]
map = [0.0, 0.0]
""")
    got = [(r.factors["map_x"], r.factors["morph_t"], r.factors["motion"]) for r in expand(proto)]
    assert got == [(0.5, None, "static"), (0.5, None, "dynamic"), (None, 0.25, "static"), (None, 0.25, "dynamic"),
                   (0.0, None, "static")]
    point, morph = expand(proto)[1], expand(proto)[3]
    assert point.motion.delays == ((12, 100),) and point.motion.apex_onset_ms == 200.0
    timeline = point.timeline()
    # the point reaches its place at the rise's end and leaves with AU12, which rose after its delay
    assert timeline.points == ((0.0, 0.0, 0), (0.5, 0.5, 100), (0.5, 0.5, 300), (0.0, 0.0, 400))
    assert [a.weight for a in timeline.spec_at(100).aus] == [0.0]
    assert timeline.spec_at(200) == timeline.spec_at(300) == point.face
    assert morph.timeline().spec_at(150) == morph.face


@pytest.mark.parametrize("block, key, line, words", [
    ('design = "domain-map"\nn = 3\nmotion = ["dynamic"]', "stimuli.blocks[0].n", 9, "an even n has no centre"),
    ('design = "domain-map"\npoints = [[0.5, 0.5], [0.0, 0.0]]\nrise = [100]', "stimuli.blocks[0].points[1]", 9,
     "the map's centre (0, 0) is the neutral face"),
    ('design = "domain-map"\nn = 2\nrise = [100]\ndelays = { "6" = 100 }', "stimuli.blocks[0].delays.6", 11,
     "no dynamic face of this block has it (their AUs: none)"),
    ('design = "continuum"\npairs = [["fear", "anger"]]\nsteps = 3\nrise = [100]\nsizes = [63]',
     "stimuli.blocks[0].sizes", 12, "even size"),
])
def test_map_and_continuum_timeline_checks_name_the_key(tmp_path, block, key, line, words):
    path = tmp_path / "p.toml"
    path.write_text(HEAD + "\n[[stimuli.blocks]]\n" + block + "\n")
    problems = validate_file(path)
    assert [(p.key, p.line) for p in problems] == [(key, line)], [str(p) for p in problems]
    assert words in problems[0].message


A_TO_B = HEAD + """[[stimuli.blocks]]
design = "continuum"
pairs = [["fear", "anger"]]
steps = 3
intensity = 0.8
"""


def test_a_to_b_steps_move_along_the_continuum_and_keep_their_still_ids(tmp_path):
    rig = FaceRig.default()
    unfold = expand(load(tmp_path, A_TO_B + 'motion = ["static", "dynamic"]\nrise = [100]\nfps = 10\n', "a.toml"))
    along = load(tmp_path, A_TO_B + 'motion = ["static", "dynamic"]\nrise = [100]\nfps = 10\n'
                                    'morph_motion = "a-to-b"\n', "b.toml")
    requests = expand(along)
    # t = 0 is A itself: its still only; t = 0.5 and 1 static and dynamic
    assert [(r.factors["morph_t"], r.factors["motion"]) for r in requests] == [
        (0.0, "static"), (0.5, "static"), (0.5, "dynamic"), (1.0, "static"), (1.0, "dynamic")]
    stills = [r for r in unfold if r.motion is None]
    assert ids([r for r in requests if r.motion is None]) == ids(stills)
    assert not set(ids(requests)) & set(ids([r for r in unfold if r.motion is not None]))
    assert requests[2].parameters()["motion"]["morph_motion"] == "a-to-b"
    assert "morph_motion" not in unfold[1].parameters()["motion"]  # the unfolding clips keep their ids
    timeline = requests[2].timeline()
    assert timeline.kind == "morph" and timeline.end_ms == 1600  # rise 100, apex 1000, offset 500
    assert timeline.spec_at(0).morph.t == 0.0 and 0 < timeline.spec_at(50).morph.t < 0.5
    assert timeline.spec_at(100) == timeline.spec_at(1100) == requests[2].face  # the step's still
    assert (timeline.face_at(100, rig).shape_weights == resolve(requests[2].face, rig).shape_weights).all()
    assert timeline.record()["face"]["morph"][2] == 0.5
    # the default leaves the hash alone; a-to-b enters it
    same = load(tmp_path, A_TO_B + 'motion = ["static", "dynamic"]\nrise = [100]\nfps = 10\n'
                                   'morph_motion = "unfold"\n', "c.toml")
    assert same.hash == load(tmp_path, A_TO_B + 'motion = ["static", "dynamic"]\nrise = [100]\nfps = 10\n',
                             "d.toml").hash != along.hash


@pytest.mark.parametrize("keys, key, line, words", [
    ('morph_motion = "a-to-b"', "stimuli.blocks[0].morph_motion", 11, "applies to dynamic stimuli"),
    ('morph_motion = "a-to-b"\nrise = [100]', "stimuli.blocks[0].pairs[0]", 8, "step t = 0 is fear itself"),
    ('morph_motion = "b-to-a"\nrise = [100]', "stimuli.blocks[0].morph_motion", 11, "a-to-b"),
])
def test_a_to_b_checks_name_the_key(tmp_path, keys, key, line, words):
    path = tmp_path / "p.toml"
    path.write_text(A_TO_B + keys + "\n")
    problems = validate_file(path)
    assert [(p.key, p.line) for p in problems] == [(key, line)], [str(p) for p in problems]
    assert words in problems[0].message
