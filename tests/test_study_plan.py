"""Per-participant plans from a real rendered set: determinism from the seed, node order, counts and positions,
block and trial orders, button orders, slider starts, conditions, practice feedback, masks, what the browser
may see, the records expected, the JSON round trip."""

from __future__ import annotations

import json
import re
from collections import Counter

import pytest

from stimuli.protocol import expand, load_protocol
from stimuli.protocol.presentation import default_labels
from stimuli.sets.render_set import render_set
from study.catalogue import Catalogue
from study.plan import (
    Plan,
    PlanError,
    build_plan,
    choose_condition,
    condition_blocks,
    conditions,
    labels,
)

STIMULI = """
facsim_protocol = 1
[study]
name = "plan-test"
[stimuli]
size = 32
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["neutral", "anger", "happiness"]
[[stimuli.blocks]]
name = "map"
design = "domain-map"
points = [[0.5, 0.5], [-0.5, -0.5]]
[[stimuli.blocks]]
name = "extra"
design = "list"
[[stimuli.blocks.items]]
expression = "fear"
"""
BLOCKS = {"faces": 3, "map": 2, "extra": 1}
LABELS = ["anger", "happiness", "sadness", "fear", "neutral"]  # faces, then the map's poles, neutral last


@pytest.fixture(scope="session")
def catalogue(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plan")
    (folder / "p.toml").write_text(STIMULI)
    proto = load_protocol(folder / "p.toml")
    render_set(expand(proto), folder / "set", protocol_hash=proto.hash, jobs=1, progress=False)
    return Catalogue.build(folder / "set", folder / "cache")


@pytest.fixture
def protocol(tmp_path):
    """``protocol(extra)``: the stimuli above with the TOML ``extra`` (presentation, responses...) after them."""
    count = iter(range(1000))

    def make(extra: str = ""):
        path = tmp_path / f"p{next(count)}.toml"
        path.write_text(STIMULI + extra)
        return load_protocol(path)
    return make


def kinds(plan):
    return [n["kind"] for n in plan.nodes]


def trials(plan, phase=None):
    return [n for n in plan.nodes if n["kind"] == "trial" and (phase is None or n["phase"] == phase)]


def ids_of(catalogue, block):
    m = catalogue.manifest
    return m.loc[m["factor.block"] == block, "id"].tolist()


FULL = """
[presentation]
repetitions = 2
break_every = 4
stimulus_ms = 300
after_stimulus = "mask"
demographics = ["age", "handedness"]
instructions = ["Page one.", "Page two."]
consent = "First paragraph.\\n\\nSecond paragraph,\\nstill second.\\n\\n\\nThird."
[presentation.practice]
trials = 3
[presentation.attention]
checks = 2
[responses]
other = true
free_text = true
button_order = "trial"
[[responses.ratings]]
name = "intensity"
prompt = "How intense?"
[[responses.ratings]]
name = "valence"
prompt = "How pleasant?"
scale = "likert"
points = 5
anchors = ["unpleasant", "pleasant"]
"""


# -- order and shape -------------------------------------------------------------------------------------------

def test_a_default_plan(protocol, catalogue):
    plan = build_plan(protocol(), catalogue, seed=1, condition="main")
    assert kinds(plan) == ["consent", "browser-check", "fullscreen", "instructions", "preload"] + ["trial"] * 6 + [
        "end"]
    assert [n["index"] for n in plan.nodes] == list(range(len(plan.nodes)))
    consent = plan.nodes[0]
    assert len(consent["paragraphs"]) == 2 and consent["accept_text"] == "I agree"
    assert consent["decline_text"] == "I do not agree"
    assert plan.nodes[1]["min_width"] == 800 and plan.nodes[1]["min_height"] == 600
    assert plan.nodes[2]["rerun"] and plan.nodes[2]["record"] and plan.nodes[2]["message"]
    assert plan.nodes[4]["rerun"] and not plan.nodes[4]["record"]
    assert plan.nodes[-1]["text"] == "Thank you for taking part. Your answers are saved."
    t = trials(plan)[0]
    assert (t["phase"], t["trial"], t["image_px"], t["fixation_ms"], t["stimulus_ms"]) == ("test", 1, 400, 500, 0)
    assert (t["after_stimulus"], t["mask"], t["feedback"], t["ratings"], t["free_text"]) == ("blank", None, None,
                                                                                            [], None)
    assert t["prompt"] == "Which emotion does this face show?"
    assert sorted(c["label"] for c in t["choices"]) == sorted(LABELS)
    assert [t["block"] for t in trials(plan)] == ["faces"] * 3 + ["map"] * 2 + ["extra"]


def test_every_kind_of_node_in_its_place(protocol, catalogue):
    plan = build_plan(protocol(FULL), catalogue, seed=3, condition="main")
    k = kinds(plan)
    assert k[:6] == ["consent", "browser-check", "fullscreen", "instructions", "demographics", "preload"]
    assert k[6:9] == ["trial"] * 3 and k[9] == "instructions" and k[-1] == "end"
    assert plan.nodes[9]["pages"] == ["The practice is over. The real trials start now."]
    assert [n["phase"] for n in plan.nodes[6:9]] == ["practice"] * 3
    assert plan.nodes[0]["paragraphs"] == ["First paragraph.", "Second paragraph,\nstill second.", "Third."]
    assert plan.nodes[3]["pages"] == ["Page one.", "Page two."]
    assert plan.nodes[4]["questions"] == [
        {"name": "age", "prompt": "Your age in years", "type": "number", "choices": []},
        {"name": "handedness", "prompt": "Your handedness", "type": "choice", "choices": ["right", "left", "both"]}]
    rest = plan.nodes[10:-1]
    assert {n["kind"] for n in rest} == {"trial", "break"}
    assert {n["phase"] for n in rest if n["kind"] == "trial"} == {"test", "attention"}
    t = trials(plan, "test")[0]
    assert t["free_text"] == "In your own words, what does the face express?"
    assert t["choices"][-1] == {"label": "none", "text": "None of these"}


def test_nodes_can_be_left_out(protocol, catalogue):
    plan = build_plan(protocol("[presentation]\nfullscreen = false\nmin_width = 0\nmin_height = 0\n"), catalogue,
                      seed=1, condition="main")
    assert kinds(plan)[:3] == ["consent", "instructions", "preload"]
    plan = build_plan(protocol("[presentation]\nmin_width = 0\nmin_height = 500\n"), catalogue, seed=1,
                      condition="main")
    assert plan.nodes[1] == {"index": 1, "kind": "browser-check", "record": True, "rerun": False, "gate": "passed",
                             "min_width": 0, "min_height": 500, "private": {}}


# -- the seed ----------------------------------------------------------------------------------------------------

def test_the_same_seed_gives_the_same_plan(protocol, catalogue):
    proto = protocol(FULL)
    a = build_plan(proto, catalogue, seed=42, condition="main")
    b = build_plan(load_protocol(proto.path), catalogue, seed=42, condition="main")
    assert a == b and json.dumps(a.to_json()) == json.dumps(b.to_json())
    assert (a.seed, a.condition) == (42, "main")


def test_other_seeds_give_other_plans(protocol, catalogue):
    proto = protocol(FULL)
    plans = [build_plan(proto, catalogue, seed=s, condition="main") for s in range(6)]
    orders = {tuple(n["private"]["stimulus"] for n in trials(p)) for p in plans}
    assert len(orders) == 6
    starts = {tuple(n["ratings"][0]["start"] for n in trials(p)) for p in plans}
    assert len(starts) == 6


def test_parts_are_drawn_independently(protocol, catalogue):
    # more attention checks leave the test order, the practice sample and the button orders as they were
    one = build_plan(protocol(FULL), catalogue, seed=9, condition="main")
    two = build_plan(protocol(FULL.replace("checks = 2", "checks = 5")), catalogue, seed=9, condition="main")
    assert [n["private"]["stimulus"] for n in trials(one, "test")] == [n["private"]["stimulus"]
                                                                       for n in trials(two, "test")]
    assert [n["image"] for n in trials(one, "practice")] == [n["image"] for n in trials(two, "practice")]
    assert len(trials(two, "attention")) == 5


@pytest.mark.parametrize("seed", [True, 1.5, "3", None])
def test_a_seed_is_an_integer(protocol, catalogue, seed):
    with pytest.raises(PlanError, match="seed is an integer"):
        build_plan(protocol(), catalogue, seed=seed, condition="main")


# -- counts and positions ---------------------------------------------------------------------------------------

def test_every_stimulus_is_shown_repetitions_times(protocol, catalogue):
    plan = build_plan(protocol("[presentation]\nrepetitions = 3\n"), catalogue, seed=5, condition="main")
    shown = Counter(n["private"]["stimulus"] for n in trials(plan, "test"))
    assert shown == {sid: 3 for sid in catalogue.ids}
    assert [n["trial"] for n in trials(plan, "test")] == list(range(1, 19))
    # random order within each block, the blocks one after another
    blocks = [n["block"] for n in trials(plan, "test")]
    assert blocks == ["faces"] * 9 + ["map"] * 6 + ["extra"] * 3


def test_fixed_order_shows_passes_over_each_block(protocol, catalogue):
    plan = build_plan(protocol("[presentation]\nrepetitions = 2\norder = \"fixed\"\n"), catalogue, seed=5,
                      condition="main")
    expected = [sid for block in BLOCKS for sid in ids_of(catalogue, block) * 2]
    assert [n["private"]["stimulus"] for n in trials(plan, "test")] == expected


def test_random_block_order(protocol, catalogue):
    proto = protocol("[presentation]\nblock_order = \"random\"\norder = \"fixed\"\n")
    orders = set()
    for seed in range(20):
        blocks = [n["block"] for n in trials(build_plan(proto, catalogue, seed=seed, condition="main"))]
        order = tuple(dict.fromkeys(blocks))
        assert sorted(order) == sorted(BLOCKS) and blocks == [b for b in order for _ in range(BLOCKS[b])]
        orders.add(order)
    assert len(orders) > 3


@pytest.mark.parametrize("k", [2, 6, 9])
def test_practice_is_drawn_from_the_stimuli_shown(protocol, catalogue, k):
    plan = build_plan(protocol(f"[presentation.practice]\ntrials = {k}\n"), catalogue, seed=2, condition="main")
    practice = trials(plan, "practice")
    assert len(practice) == k and [n["trial"] for n in practice] == list(range(1, k + 1))
    assert all(n["block"] is None for n in practice)
    ids = [n["private"]["stimulus"] for n in practice]
    assert set(ids) <= set(catalogue.ids)
    if k <= 6:
        assert len(set(ids)) == k  # without replacement
    assert kinds(plan)[kinds(plan).index("preload") + 1 + k] == "instructions"


def test_attention_checks_at_random_positions_never_first(protocol, catalogue):
    proto = protocol('[presentation.attention]\nchecks = 3\n[responses]\nlabel_text = { fear = "Afraid" }\n')
    positions = set()
    for seed in range(30):
        plan = build_plan(proto, catalogue, seed=seed, condition="main")
        main = [n for n in plan.nodes if n["kind"] == "trial"]
        assert main[0]["phase"] == "test" and len(main) == 9
        checks = trials(plan, "attention")
        assert [n["trial"] for n in checks] == [1, 2, 3]
        for n in checks:
            label = n["private"]["instructed"]
            assert label in LABELS and n["private"]["correct"] == label
            text = "Afraid" if label == "fear" else label.capitalize()
            assert n["prompt"] == f"Attention check: whatever this face shows, please choose \u201c{text}\u201d."
            assert n["private"]["stimulus"] in catalogue.ids
            assert n["block"] == next(m["block"] for m in reversed(main[:main.index(n)]) if m["phase"] == "test")
        positions |= {main.index(n) for n in checks}
    assert positions == set(range(1, 9))  # every place but the first, the last included


def test_breaks_after_every_n_test_trials_not_after_the_last(protocol, catalogue):
    for every, expected in ((2, 2), (3, 1), (6, 0), (1, 5)):
        proto = protocol(f"[presentation]\nbreak_every = {every}\n[presentation.attention]\nchecks = 2\n")
        plan = build_plan(proto, catalogue, seed=every, condition="main")
        breaks = [i for i, n in enumerate(plan.nodes) if n["kind"] == "break"]
        assert len(breaks) == expected
        for i in breaks:
            done = sum(1 for n in plan.nodes[:i] if n["kind"] == "trial" and n["phase"] == "test")
            assert done % every == 0 and 0 < done < 6
            assert plan.nodes[i - 1]["kind"] == "trial" and plan.nodes[i - 1]["phase"] == "test"
            assert plan.nodes[i]["text"] == "Time for a short break. Continue when you are ready."


# -- choices and ratings ----------------------------------------------------------------------------------------

def test_labels_default_to_the_expressions_shown(protocol, catalogue):
    proto = protocol()
    assert labels(proto, catalogue.manifest) == LABELS == default_labels(proto.model)
    proto = protocol('[responses]\nlabels = ["fear", "anger", "happiness", "neutral", "sadness", "disgust"]\n')
    assert labels(proto, catalogue.manifest) == ["fear", "anger", "happiness", "neutral", "sadness", "disgust"]
    proto = protocol('[presentation]\nblocks = ["faces"]\n')
    assert labels(proto, catalogue.manifest) == ["anger", "happiness", "neutral"] == default_labels(proto.model)
    with pytest.raises(PlanError, match=r"1 expression \(fear\), too few.*\[responses\] labels"):
        labels(protocol('[presentation]\nblocks = ["extra"]\n'), catalogue.manifest)


def test_fixed_button_order(protocol, catalogue):
    proto = protocol('[responses]\nbutton_order = "fixed"\nother = true\nother_text = "Something else"\n'
                     'label_text = { anger = "Angry", neutral = "No emotion" }\n')
    plan = build_plan(proto, catalogue, seed=1, condition="main")
    texts = ["Angry", "Happiness", "Sadness", "Fear", "No emotion", "Something else"]
    for n in trials(plan):
        assert [c["label"] for c in n["choices"]] == LABELS + ["none"]
        assert [c["text"] for c in n["choices"]] == texts


def test_participant_button_order(protocol, catalogue):
    proto = protocol('[responses]\nbutton_order = "participant"\nother = true\n[presentation.practice]\ntrials = 2\n'
                     '[presentation.attention]\nchecks = 1\n')
    orders = set()
    for seed in range(8):
        plan = build_plan(proto, catalogue, seed=seed, condition="main")
        mine = {tuple(c["label"] for c in n["choices"]) for n in trials(plan)}
        assert len(mine) == 1  # one order for the whole plan, practice and checks included
        order = mine.pop()
        assert sorted(order[:-1]) == sorted(LABELS) and order[-1] == "none"
        orders.add(order)
    assert len(orders) > 4


def test_trial_button_order(protocol, catalogue):
    plan = build_plan(protocol('[responses]\nbutton_order = "trial"\n[presentation]\nrepetitions = 3\n'), catalogue,
                      seed=4, condition="main")
    orders = [tuple(c["label"] for c in n["choices"]) for n in trials(plan)]
    assert all(sorted(o) == sorted(LABELS) for o in orders)
    assert len(set(orders)) > 10


def test_slider_starts_are_drawn_per_trial_and_recorded(protocol, catalogue):
    proto = protocol("""
[presentation]
repetitions = 4
[[responses.ratings]]
name = "random"
prompt = "R?"
min = -10
max = 10
anchors = ["low", "high"]
[[responses.ratings]]
name = "middle"
prompt = "M?"
min = 1
max = 8
start = "middle"
require_movement = false
[[responses.ratings]]
name = "fixed"
prompt = "F?"
start = 30
[[responses.ratings]]
name = "likert"
prompt = "L?"
scale = "likert"
points = 5
""")
    plan = build_plan(proto, catalogue, seed=8, condition="main")
    starts = []
    for n in trials(plan):
        r, m, f, lk = n["ratings"]
        assert r == {"name": "random", "prompt": "R?", "scale": "slider", "min": -10, "max": 10, "start": r["start"],
                     "require_movement": True, "points": 7, "anchors": ["low", "high"]}
        assert -10 <= r["start"] <= 10 and isinstance(r["start"], int)
        starts.append(r["start"])
        assert (m["start"], m["require_movement"]) == (4, False) and f["start"] == 30
        assert (lk["scale"], lk["min"], lk["max"], lk["start"], lk["points"]) == ("likert", 1, 5, None, 5)
    assert len(set(starts)) > 5
    public = [n for n in plan.public() if n["kind"] == "trial"]
    assert [n["ratings"][0]["start"] for n in public] == starts  # what the browser shows is what the plan holds


# -- conditions ------------------------------------------------------------------------------------------------

CONDITIONS = """
[presentation]
order = "fixed"
[[presentation.conditions]]
name = "maps"
blocks = ["map"]
[[presentation.conditions]]
name = "faces"
blocks = ["extra", "faces"]
[recruitment]
target = {target}
"""


def test_conditions_show_their_blocks(protocol, catalogue):
    proto = protocol(CONDITIONS.format(target=0))
    assert conditions(proto) == ["maps", "faces"] and conditions(protocol()) == ["main"]
    assert condition_blocks(proto, "faces") == ["extra", "faces"]
    maps = build_plan(proto, catalogue, seed=1, condition="maps")
    assert [n["private"]["stimulus"] for n in trials(maps)] == ids_of(catalogue, "map")
    faces = build_plan(proto, catalogue, seed=1, condition="faces")
    assert [n["private"]["stimulus"] for n in trials(faces)] == ids_of(catalogue, "extra") + ids_of(catalogue,
                                                                                                   "faces")
    assert faces.condition == "faces"
    # every condition chooses among the same labels
    assert {tuple(sorted(c["label"] for c in n["choices"])) for n in trials(maps) + trials(faces)} == {
        tuple(sorted(LABELS))}
    with pytest.raises(PlanError, match="unknown condition 'main'; the conditions are maps, faces"):
        build_plan(proto, catalogue, seed=1, condition="main")


def test_presentation_blocks_choose_and_order_the_blocks(protocol, catalogue):
    plan = build_plan(protocol('[presentation]\nblocks = ["extra", "map"]\n'), catalogue, seed=1, condition="main")
    assert [n["block"] for n in trials(plan)] == ["extra", "map", "map"]


def test_the_least_filled_condition_is_chosen(protocol):
    proto = protocol(CONDITIONS.format(target=2))
    assert choose_condition(proto, {}) == "maps"
    assert choose_condition(proto, {"maps": 1}) == "faces"
    assert choose_condition(proto, {"maps": 1, "faces": 1}) == "maps"
    assert choose_condition(proto, {"maps": 2, "faces": 1}) == "faces"
    assert choose_condition(proto, {"maps": 1, "faces": 2, "gone": 0}) == "maps"
    assert choose_condition(proto, {"maps": 2, "faces": 2}) is None
    assert choose_condition(proto, {"maps": 5, "faces": 3}) is None
    unlimited = protocol(CONDITIONS.format(target=0))
    assert choose_condition(unlimited, {"maps": 500, "faces": 499}) == "faces"
    assert choose_condition(protocol(), {"main": 10 ** 6}) == "main"
    assert choose_condition(protocol("[recruitment]\ntarget = 3\n"), {"main": 3}) is None


def test_a_block_the_set_lacks_is_an_error(tmp_path, catalogue):
    path = tmp_path / "other.toml"
    path.write_text(STIMULI.replace('name = "extra"', 'name = "more"'))
    with pytest.raises(PlanError, match="no stimuli of block 'more'.*render it again"):
        build_plan(load_protocol(path), catalogue, seed=1, condition="main")


# -- feedback, mask, preload -----------------------------------------------------------------------------------

def test_practice_feedback_names_the_correct_label(protocol, catalogue):
    plan = build_plan(protocol("[presentation.practice]\ntrials = 6\nfeedback_ms = 900\n"), catalogue, seed=1,
                      condition="main")
    for n in trials(plan, "practice"):
        correct = n["private"]["correct"]
        if n["private"]["factors"]["design"] == "domain-map":
            assert correct is None and n["feedback"] is None
        else:
            assert correct == n["private"]["factors"]["expression"]
            assert n["feedback"] == {"correct": correct, "text": correct.capitalize(), "ms": 900}
    assert all(n["feedback"] is None for n in trials(plan, "test"))
    quiet = build_plan(protocol("[presentation.practice]\ntrials = 6\nfeedback = false\n"), catalogue, seed=1,
                       condition="main")
    assert all(n["feedback"] is None for n in trials(quiet))


def test_the_mask_follows_a_timed_face_and_is_preloaded(protocol, catalogue):
    plan = build_plan(protocol(FULL), catalogue, seed=1, condition="main")
    preload = next(n for n in plan.nodes if n["kind"] == "preload")
    assert plan.nodes.index(preload) < plan.nodes.index(trials(plan)[0])
    assert all(n["mask"] == catalogue.mask_url and n["after_stimulus"] == "mask" and n["stimulus_ms"] == 300
               for n in trials(plan))
    assert set(preload["images"]) == {n["image"] for n in trials(plan)} | {catalogue.mask_url}
    assert len(preload["images"]) == len(set(preload["images"]))
    plain = build_plan(protocol(), catalogue, seed=1, condition="main")
    preload = next(n for n in plain.nodes if n["kind"] == "preload")
    assert set(preload["images"]) == {catalogue.url(i) for i in catalogue.ids}
    assert catalogue.mask_url not in preload["images"]


def test_private_parts_hold_the_stimulus_and_its_factors(protocol, catalogue):
    plan = build_plan(protocol(), catalogue, seed=1, condition="main")
    m = catalogue.manifest.set_index("id")
    for n in trials(plan):
        p = n["private"]
        assert set(p) == {"stimulus", "correct", "factors"}
        assert n["image"] == catalogue.url(p["stimulus"])
        row = m.loc[p["stimulus"]]
        assert p["factors"]["block"] == row["factor.block"] == n["block"]
        assert set(p["factors"]) == {c[len("factor."):] for c in m.columns if c.startswith("factor.")}
        json.dumps(p, allow_nan=False)  # NaN became None
        if p["factors"]["design"] == "domain-map":
            assert p["factors"]["expression"] is None and p["correct"] is None
            assert isinstance(p["factors"]["map_x"], float)
        else:
            assert p["correct"] == row["factor.expression"]


# -- what the browser sees, what is expected, storage ---------------------------------------------------------

def test_the_public_plan_reveals_no_condition(protocol, catalogue):
    plan = build_plan(protocol(FULL.replace('button_order = "trial"', 'button_order = "participant"')), catalogue,
                      seed=11, condition="main")
    public = plan.public()
    assert len(public) == len(plan.nodes) and all("private" not in n for n in public)
    assert all("private" in n for n in plan.nodes)  # public() leaves the plan as it was
    text = json.dumps(public)
    for sid in catalogue.ids:
        assert sid not in text
    for word in ("factors", "\"stimulus\"", "domain-map", "factorial", "alkawaz", "#bcbcbc", "map_x", "instructed"):
        assert word not in text, word
    assert not re.search(r"images/|sidecars/|\.json", text)
    # test trials differ only in their image, number and slider starts: nothing else follows the face
    varying = {"index", "trial", "image", "ratings", "block"}
    shapes = {json.dumps({k: v for k, v in n.items() if k not in varying}, sort_keys=True)
              for n in public if n["kind"] == "trial" and n["phase"] == "test"}
    assert len(shapes) == 1


def test_expected_lists_the_recorded_nodes(protocol, catalogue):
    plan = build_plan(protocol(FULL), catalogue, seed=2, condition="main")
    assert plan.expected == [n["index"] for n in plan.nodes if n["record"]]
    left_out = {plan.nodes[i]["kind"] for i in range(len(plan.nodes)) if i not in plan.expected}
    assert left_out == {"preload", "end"}
    assert all(n["index"] in plan.expected for n in trials(plan))
    assert sum(1 for n in plan.nodes if n["rerun"]) == 2  # fullscreen and preload


def test_a_plan_survives_a_json_round_trip(protocol, catalogue):
    plan = build_plan(protocol(FULL), catalogue, seed=77, condition="main")
    stored = json.dumps(plan.to_json(), allow_nan=False)
    back = Plan.from_json(77, "main", json.loads(stored))
    assert back == plan and back.public() == plan.public() and back.expected == plan.expected
    copy = plan.to_json()
    copy[0]["paragraphs"].append("changed")
    assert plan.nodes[0]["paragraphs"][-1] != "changed"  # a copy, not the plan's own lists


@pytest.mark.parametrize("nodes, message", [
    ({"index": 0}, "a list"),
    ([["consent"]], "not an object"),
    ([{"index": 0, "kind": "consent", "record": True, "rerun": False}], "lacks private"),
    ([{"index": 1, "kind": "end", "record": False, "rerun": False, "private": {}}], "has index 1"),
    ([{"index": 0, "kind": "video", "record": False, "rerun": False, "private": {}}], "unknown kind 'video'"),
])
def test_a_stored_plan_that_is_no_plan_is_refused(nodes, message):
    with pytest.raises(PlanError, match=message):
        Plan.from_json(1, "main", nodes)


def test_the_module_examples_run(doctests):
    doctests("study.plan")
