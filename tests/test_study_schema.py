"""The study app's protocol tables, [presentation], [responses] and [recruitment]: a full example validates
with its values, every default is valid, and each mistake is reported at its key path and line."""

from __future__ import annotations

import pytest

from stimuli.protocol import validate_file
from stimuli.protocol.presentation import DEMOGRAPHICS, PLATFORM_PARAMETERS, default_labels


STIMULI = """
[stimuli]
size = 32
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["neutral", "anger", "happiness"]
[[stimuli.blocks]]
name = "map"
design = "domain-map"
n = 3
"""  # lines 5-15 of the file (the head has 4); a body added after it starts on line 16

FULL = STIMULI + """
[presentation]
blocks = ["map", "faces"]
block_order = "random"
order = "fixed"
repetitions = 2
break_every = 10
break_text = "Rest a moment."
fixation_ms = 250
stimulus_ms = 500
after_stimulus = "mask"
image_px = 300
fullscreen = false
min_width = 1024
min_height = 700
consent = \"\"\"You are invited.

Do you agree?\"\"\"
instructions = ["Look at each face.", "Choose what it shows."]
demographics = ["age", "gender", "handedness", "vision", "language", "country"]
end_text = "Thanks!"
[presentation.practice]
trials = 4
feedback = false
feedback_ms = 800
[presentation.attention]
checks = 3
prompt = "Please press {label}."

[responses]
labels = ["anger", "happiness", "neutral", "sadness", "fear"]
label_text = { anger = "Angry", happiness = "Happy", none = "Other" }
other = true
other_text = "Something else"
button_order = "trial"
prompt = "What does the face show?"
free_text = true
free_text_prompt = "Describe it."
[[responses.ratings]]
name = "intensity"
prompt = "How intense?"
min = 1
max = 9
start = "middle"
require_movement = false
anchors = ["weak", "strong"]
[[responses.ratings]]
name = "valence"
prompt = "How pleasant?"
scale = "likert"
points = 5
anchors = ["very unpleasant", "unpleasant", "neither", "pleasant", "very pleasant"]

[recruitment]
platform = "prolific"
completion_code = "C1A2B3"
redirect = "https://app.prolific.com/submissions/complete?cc={code}&p={PROLIFIC_PID}"
target = 40
"""


def problems(protocols, body):
    return protocols.by_key(validate_file(protocols.write(body)))


def test_a_full_example_validates_with_its_values(protocols):
    assert validate_file(protocols.write(FULL)) == []
    model = protocols.load(FULL).model
    pres, resp, recr = model.presentation, model.responses, model.recruitment
    assert (pres.blocks, pres.block_order, pres.order, pres.repetitions) == (["map", "faces"], "random", "fixed", 2)
    assert (pres.stimulus_ms, pres.after_stimulus, pres.image_px, pres.fullscreen) == (500, "mask", 300, False)
    assert pres.consent == "You are invited.\n\nDo you agree?" and pres.demographics == list(DEMOGRAPHICS)
    assert (pres.practice.trials, pres.practice.feedback, pres.attention.checks) == (4, False, 3)
    assert resp.label_text == {"anger": "Angry", "happiness": "Happy", "none": "Other"}
    assert [r.name for r in resp.ratings] == ["intensity", "valence"] and resp.ratings[0].start == "middle"
    assert (recr.platform, recr.completion_code, recr.target) == ("prolific", "C1A2B3", 40)


def test_no_study_tables_is_a_valid_study(protocols):
    model = protocols.load(STIMULI).model
    pres, resp, recr = model.presentation, model.responses, model.recruitment
    assert pres.blocks is None and pres.conditions == [] and pres.repetitions == 1 and pres.order == "random"
    assert pres.practice.trials == 0 and pres.attention.checks == 0 and "{label}" in pres.attention.prompt
    assert resp.labels is None and resp.button_order == "participant" and resp.ratings == []
    assert (recr.platform, recr.completion_code, recr.target) == ("none", "", 0)
    assert default_labels(model) == ["anger", "happiness", "sadness", "fear", "neutral"]


def test_the_study_tables_change_the_protocol_hash(protocols):
    assert protocols.load(STIMULI, "a.toml").hash != protocols.load(STIMULI + "[presentation]\nrepetitions = 2\n",
                                                          "b.toml").hash


def test_unknown_keys_get_a_suggestion_and_their_line(protocols):
    found = problems(protocols, STIMULI + """
[presentation]
repetition = 2
[presentation.practice]
trails = 3
[responses]
lables = ["anger"]
[recruitment]
platfrom = "prolific"
""")
    assert {k: (p.line, p.message) for k, p in found.items()} == {
        "presentation.repetition": (18, "unknown key `repetition`; did you mean 'repetitions'?"),
        "presentation.practice.trails": (20, "unknown key `trails`; did you mean 'trials'?"),
        "responses.lables": (22, "unknown key `lables`; did you mean 'labels'?"),
        "recruitment.platfrom": (24, "unknown key `platfrom`; did you mean 'platform'?"),
    }


def test_values_are_checked_at_their_keys(protocols):
    found = problems(protocols, STIMULI + """
[presentation]
repetitions = "2"
order = "shuffled"
demographics = ["age", "income"]
image_px = 10
[[presentation.conditions]]
name = "Group A"
blocks = ["faces"]
[[responses.ratings]]
name = "r"
prompt = "?"
scale = "visual-analogue"
[recruitment]
platform = "prolifc"
""")
    assert found["presentation.repetitions"].line == 18
    assert "must be an integer, got a string ('2')" in found["presentation.repetitions"].message
    assert "'random'" in found["presentation.order"].message and found["presentation.order"].line == 19
    assert found["presentation.demographics[1]"].message.startswith("unknown demographic question 'income'")
    assert "must be at least 64" in found["presentation.image_px"].message
    assert "lower-case" in found["presentation.conditions[0].name"].message
    assert found["presentation.conditions[0].name"].line == 23
    assert "'slider'" in found["responses.ratings[0].scale"].message
    assert "did you mean 'prolific'" in found["recruitment.platform"].message


def test_a_condition_naming_a_missing_block(protocols):
    found = problems(protocols, STIMULI + """
[[presentation.conditions]]
name = "a"
blocks = ["faces"]
[[presentation.conditions]]
name = "b"
blocks = ["faces",
          "mapp"]
""")
    p = found["presentation.conditions[1].blocks[1]"]
    assert p.line == 23 and list(found) == ["presentation.conditions[1].blocks[1]"]
    assert p.message == "no stimulus block is named 'mapp'; did you mean 'map'? blocks: faces, map"


def test_conditions_and_presentation_blocks_are_not_both_given(protocols):
    found = problems(protocols, STIMULI + """
[presentation]
blocks = ["faces"]
[[presentation.conditions]]
name = "a"
blocks = ["map"]
""")
    assert found["presentation.blocks"].line == 18 and "would be ignored" in found["presentation.blocks"].message
    found = problems(protocols, STIMULI + "[presentation]\nblocks = [\"faces\", \"faces\"]\n")
    assert "'faces' is listed twice" in found["presentation.blocks"].message


def test_prolific_and_mturk_need_a_completion_code(protocols):
    for platform in ("prolific", "mturk"):
        found = problems(protocols, STIMULI + f"\n[recruitment]\nplatform = \"{platform}\"\n")
        p = found["recruitment.completion_code"]
        assert p.line == 17  # the table's line, as the key is absent
        assert p.message == f"platform {platform!r} pays on a completion code: set `completion_code`"
    for platform in ("none", "lab", "sona"):
        assert problems(protocols, STIMULI + f"[recruitment]\nplatform = \"{platform}\"\n") == {}


def test_redirect_placeholders_follow_the_platform(protocols):
    found = problems(protocols, STIMULI + """
[recruitment]
platform = "sona"
redirect = "https://example.org/done?id={id}&w={workerId}"
""")
    message = found["recruitment.redirect"].message
    assert found["recruitment.redirect"].line == 19
    assert message.startswith("unknown placeholder {workerId}; with platform 'sona'") and "{id}" in message
    found = problems(protocols, STIMULI + "[recruitment]\nredirect = \"ftp://x/{code}\"\n")
    assert found["recruitment.redirect"].message == "a redirect is an http(s) URL"
    assert set(PLATFORM_PARAMETERS["mturk"]) >= {"workerId", "assignmentId"}


def test_a_rating_with_max_not_above_min(protocols):
    found = problems(protocols, STIMULI + """
[[responses.ratings]]
name = "ok"
prompt = "Fine?"
[[responses.ratings]]
name = "bad"
prompt = "How much?"
min = 10
max = 10
[[responses.ratings]]
name = "start"
prompt = "Where?"
start = 101
[[responses.ratings]]
name = "anchors"
prompt = "Ends?"
anchors = ["one"]
[[responses.ratings]]
name = "likert"
prompt = "Points?"
scale = "likert"
points = 5
anchors = ["a", "b", "c"]
""")
    assert set(found) == {"responses.ratings[1].max", "responses.ratings[2].start", "responses.ratings[3].anchors",
                          "responses.ratings[4].anchors"}
    assert found["responses.ratings[1].max"].line == 24
    assert found["responses.ratings[1].max"].message == "`max` (10) must exceed `min` (10)"
    assert found["responses.ratings[2].start"].message == "`start` 101 lies outside 0..100"
    assert "two anchors" in found["responses.ratings[3].anchors"].message
    assert "5-point Likert scale takes 5 anchors" in found["responses.ratings[4].anchors"].message


def test_labels_missing_an_expression_shown(protocols):
    found = problems(protocols, STIMULI + "[responses]\nlabels = [\"anger\", \"neutral\"]\n")
    p = found["responses.labels"]
    assert p.line == 17 and "include happiness, which no label names" in p.message
    # a block no condition shows does not count
    body = STIMULI + "[presentation]\nblocks = [\"faces\"]\n[responses]\nlabels = [\"anger\", \"happiness\", \"neutral\"]\n"
    assert problems(protocols, body) == {}
    body = body.replace('labels = ["anger", "happiness", "neutral"]', 'labels = ["anger", "neutral"]')
    assert "happiness" in problems(protocols, body)["responses.labels"].message


def test_label_text_names_labels(protocols):
    found = problems(protocols, STIMULI + """
[responses]
labels = ["anger", "happiness", "neutral"]
label_text = { angr = "Angry", none = "Other" }
""")
    assert set(found) == {"responses.label_text.angr", "responses.label_text.none"}
    assert "did you mean 'anger'?" in found["responses.label_text.angr"].message
    assert found["responses.label_text.angr"].line == 19
    # without `labels`, the labels are the expressions shown (the map's poles included)
    found = problems(protocols, STIMULI + "[responses]\nlabel_text = { fear = \"Afraid\", sadnes = \"Sad\" }\n")
    assert list(found) == ["responses.label_text.sadnes"]
    assert "the labels (the expressions shown); did you mean 'sadness'?" in found["responses.label_text.sadnes"].message
    assert problems(protocols, STIMULI + "[responses]\nother = true\nlabel_text = { none = \"Other\" }\n") == {}
    found = problems(protocols, STIMULI + "[responses]\nother = true\nlabels = [\"anger\", \"happiness\", \"neutral\", "
                                         "\"none\"]\n")
    assert "'none' is the label of the `other` choice" in found["responses.labels"].message


def test_a_mask_needs_a_timed_face_and_a_check_names_its_label(protocols):
    found = problems(protocols, STIMULI + """
[presentation]
after_stimulus = "mask"
[presentation.attention]
checks = 1
prompt = "Press the first button."
""")
    assert found["presentation.after_stimulus"].line == 18
    assert "set `stimulus_ms` too" in found["presentation.after_stimulus"].message
    assert found["presentation.attention.prompt"].line == 21
    assert "write {label} where it goes" in found["presentation.attention.prompt"].message
    # without checks, the prompt is never shown
    assert problems(protocols, STIMULI + "[presentation.attention]\nprompt = \"Press.\"\n") == {}


@pytest.mark.parametrize("design, expected", [
    ('design = "continuum"\npairs = [["happiness", "sadness"], ["fear", "anger"]]\nsteps = 3',
     ["happiness", "sadness", "fear", "anger"]),
    ('design = "list"\n[[stimuli.blocks.items]]\nexpression = "neutral"\n[[stimuli.blocks.items]]\n'
     'morph = { from = "anger", to = "fear", t = 0.5 }\n[[stimuli.blocks.items]]\nmap = [0.2, 0.1]\n'
     'poles = ["surprise", "anger", "sadness", "fear"]',
     ["anger", "fear", "surprise", "sadness", "neutral"]),
])
def test_default_labels_cover_morphs_and_map_points(protocols, design, expected):
    body = "[stimuli]\nrecipes = \"emfacs\"\n[[stimuli.blocks]]\n" + design + "\n"
    assert default_labels(protocols.load(body).model) == expected
