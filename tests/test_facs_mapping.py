"""The AU -> shape mapping: the default hm08 file against the real rig names, the combining rule, sides, head pose,
and every way a mapping or a request can be wrong."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from stimuli.errors import FACSError, UnknownNameError
from stimuli.facs import (
    AU_TABLE,
    RECIPE_SETS,
    AUMapping,
    AUSpec,
    expression_names,
    format_au_table,
    get_recipe,
    parse_au,
    parse_aus,
    recipe_activations,
    target_side,
)

ARKIT = (
    "browDownLeft browDownRight browInnerUp browOuterUpLeft browOuterUpRight cheekPuff cheekSquintLeft "
    "cheekSquintRight eyeBlinkLeft eyeBlinkRight eyeLookDownLeft eyeLookDownRight eyeLookInLeft eyeLookInRight "
    "eyeLookOutLeft eyeLookOutRight eyeLookUpLeft eyeLookUpRight eyeSquintLeft eyeSquintRight eyeWideLeft "
    "eyeWideRight jawForward jawLeft jawOpen jawRight mouthClose mouthDimpleLeft mouthDimpleRight mouthFrownLeft "
    "mouthFrownRight mouthFunnel mouthLeft mouthLowerDownLeft mouthLowerDownRight mouthPressLeft mouthPressRight "
    "mouthPucker mouthRight mouthRollLower mouthRollUpper mouthShrugLower mouthShrugUpper mouthSmileLeft "
    "mouthSmileRight mouthStretchLeft mouthStretchRight mouthUpperUpLeft mouthUpperUpRight noseSneerLeft "
    "noseSneerRight tongueOut"
).split()
MH = [
    "mh/" + n
    for n in (
        "eye-left-closure eye-left-opened-up eye-left-slit eye-right-closure eye-right-opened-up eye-right-slit "
        "eyebrows-left-down eyebrows-left-extern-up eyebrows-left-inner-up eyebrows-left-up eyebrows-right-down "
        "eyebrows-right-extern-up eyebrows-right-inner-up eyebrows-right-up mouth-compression mouth-corner-puller "
        "mouth-depression mouth-depression-retraction mouth-elevation mouth-eversion mouth-open mouth-parling "
        "mouth-part-later mouth-protusion mouth-pursing mouth-retraction mouth-upward-retraction neck-platysma "
        "nose-compression nose-depression nose-left-dilatation nose-left-elevation nose-right-dilatation "
        "nose-right-elevation"
    ).split()
]
# the procedural targets of stimuli.rig.corrective, as the default-rig build appends them
FX = ["fx/" + n for n in (
    "brow-inner-up-left brow-inner-up-right brow-outer-up-left brow-outer-up-right brow-lower-left brow-lower-right "
    "nose-wrinkle-left nose-wrinkle-right cheek-raise-left cheek-raise-right "
    "lip-press-left lip-press-right lip-tighten-left lip-tighten-right chin-raise-left chin-raise-right dimple-left "
    "dimple-right corner-depress-left corner-depress-right strict/browDownLeft strict/browDownRight "
    "strict/eyeBlinkLeft strict/eyeBlinkRight strict/eyeSquintLeft strict/eyeSquintRight strict/eyeWideLeft "
    "strict/eyeWideRight strict/cheekSquintLeft strict/cheekSquintRight strict/noseSneerLeft strict/noseSneerRight "
    "strict/mouthDimpleLeft strict/mouthDimpleRight strict/mouthFrownLeft strict/mouthFrownRight "
    "strict/mouthLowerDownLeft strict/mouthLowerDownRight strict/mouthPressLeft strict/mouthPressRight "
    "strict/mouthSmileLeft strict/mouthSmileRight strict/mouthStretchLeft strict/mouthStretchRight "
    "strict/mouthUpperUpLeft strict/mouthUpperUpRight"
).split()]
TARGETS = tuple(ARKIT + MH + FX)
INDEX = {n: i for i, n in enumerate(TARGETS)}
FACIAL = [c for c, u in AU_TABLE.items() if u.kind not in ("head", "eye")]


@pytest.fixture(scope="module")
def m() -> AUMapping:
    return AUMapping.default()


def nonzero(weights: np.ndarray) -> set[str]:
    return {TARGETS[i] for i in np.flatnonzero(weights)}


def test_target_list_is_the_132_rig_names():
    assert len(TARGETS) == 132 == len(set(TARGETS)) and len(ARKIT) == 52 and len(MH) == 34 and len(FX) == 46


def test_default_mapping_validates_on_the_real_names(m):
    m.validate(TARGETS)
    assert m.targets() <= set(TARGETS)
    assert m.name == "hm08" and AUMapping.named("HM08") is m


def test_default_mapping_matches_the_shipped_rig(m):
    from stimuli.rig import FaceRig

    names = tuple(FaceRig.default().target_names)
    assert names == TARGETS
    m.validate(names)


def test_coverage(m):
    assert set(m.codes()) == set(AU_TABLE), "every FACS code has an entry, supported or not"
    supported = set(m.supported_codes())
    assert len(set(FACIAL)) == 44
    assert len(supported & set(FACIAL)) >= 40
    assert set(range(51, 59)) <= supported and set(range(61, 67)) <= supported
    assert set(m.codes()) - supported == {31, 35, 36, 37}
    for code in (11, 13, 21, 23, 25, 38, 39, 41, 42, 44):  # the AUs ARKit lacks are built, not dropped
        assert code in supported


@pytest.mark.parametrize("set_name", list(RECIPE_SETS))
def test_every_recipe_au_is_covered(m, set_name):
    for expr in expression_names(set_name):
        acts = recipe_activations(set_name, expr)
        weights, warnings = m.shape_weights(acts, TARGETS)
        assert weights.dtype == np.float32 and weights.shape == (132,)
        assert ((weights >= 0) & (weights <= 1)).all()
        assert isinstance(warnings, list)
        if expr == "neutral":
            assert not weights.any() and warnings == []
        else:
            assert weights.any()
        for a in get_recipe(set_name, expr).aus:  # each AU alone moves something
            assert m.shape_weights([a], TARGETS)[0].any(), f"{set_name}/{expr}: AU{a.code} moves nothing"


@pytest.mark.parametrize("code", sorted(set(AU_TABLE) - {31, 35, 36, 37}))
def test_every_supported_code_is_usable(m, code):
    unit = AU_TABLE[code]
    spec = AUSpec(code, "L" if unit.laterality == "required" else None, 1.0)
    weights, _ = m.shape_weights([spec], TARGETS)
    pose = m.head_pose([spec])
    assert weights.any() != any(pose.values()), "a code moves shapes or the head, not both, not neither"


def test_single_au_weights(m):
    w, warnings = m.shape_weights([AUSpec(12, None, 0.6)], TARGETS)
    assert nonzero(w) == {"mouthSmileLeft", "mouthSmileRight"}
    assert w[INDEX["mouthSmileLeft"]] == pytest.approx(0.6) and warnings == []
    w, _ = m.shape_weights([parse_au("26")], TARGETS)
    assert nonzero(w) == {"jawOpen"} and w[INDEX["jawOpen"]] == pytest.approx(0.6)
    w27, _ = m.shape_weights([parse_au("27")], TARGETS)
    assert w27[INDEX["jawOpen"]] > w[INDEX["jawOpen"]], "AU27 opens the jaw further than AU26"
    w, _ = m.shape_weights([parse_au("61")], TARGETS)
    assert nonzero(w) == {"eyeLookOutLeft", "eyeLookInRight"}
    w, _ = m.shape_weights([parse_au("1")], TARGETS)
    assert nonzero(w) == {"fx/brow-inner-up-left", "fx/brow-inner-up-right"}
    assert w[INDEX["fx/brow-inner-up-left"]] == 1.0 == w[INDEX["fx/brow-inner-up-right"]]


def test_order_independence(m):
    rng = random.Random(20150109)
    acts = list(parse_aus("26 4 17 10 9 20 2 L12C R12:0.3 12:0.6 12:0.6 23 15 1 6D 14 L46 R46 55 51:0.2 38 L41"))
    w0, warn0 = m.shape_weights(acts, TARGETS)
    pose0 = m.head_pose(acts)
    for _ in range(50):
        rng.shuffle(acts)
        w, warn = m.shape_weights(acts, TARGETS)
        assert np.array_equal(w, w0) and warn == warn0
        assert m.head_pose(acts) == pose0
    # a float-sensitive case: many small contributions to one target in different orders
    small = [AUSpec(12, None, x) for x in (0.1, 0.2, 0.3, 0.0001, 0.07, 0.13)]
    ref = m.shape_weights(small, TARGETS)[0]
    for _ in range(50):
        rng.shuffle(small)
        assert np.array_equal(m.shape_weights(small, TARGETS)[0], ref)


def test_sum_then_clamp(m):
    left = INDEX["mouthSmileLeft"]
    w, _ = m.shape_weights([AUSpec(12, None, 0.3), AUSpec(12, None, 0.4)], TARGETS)
    assert w[left] == pytest.approx(0.7), "duplicates of one (code, side) are summed"
    w, _ = m.shape_weights([AUSpec(12, None, 0.8), AUSpec(12, None, 0.8)], TARGETS)
    assert w[left] == 1.0, "and the sum is clamped to 1"
    w, _ = m.shape_weights([AUSpec(12, "L", 0.5), AUSpec(12, None, 0.25)], TARGETS)
    assert w[INDEX["fx/strict/mouthSmileLeft"]] == pytest.approx(0.5) and w[left] == pytest.approx(0.25)
    assert w[INDEX["mouthSmileRight"]] == pytest.approx(0.25)
    # different AUs on one target: AU26 (0.6) + AU27 (1.0) on jawOpen -> 1.6 -> 1.0
    w, _ = m.shape_weights(parse_aus("26 27"), TARGETS)
    assert w[INDEX["jawOpen"]] == 1.0
    w, _ = m.shape_weights(parse_aus("26:0.5 19"), TARGETS)
    assert w[INDEX["jawOpen"]] == pytest.approx(0.5 * 0.6 + 0.2)


def test_mapping_input_form(m):
    a, _ = m.shape_weights({(12, "L"): 0.5, 6: 0.25, (26, None): 1.0}, TARGETS)
    b, _ = m.shape_weights([AUSpec(12, "L", 0.5), AUSpec(6, None, 0.25), AUSpec(26)], TARGETS)
    assert np.array_equal(a, b)
    c, _ = m.shape_weights(["L12:0.5", "6B", "26"], TARGETS)
    assert np.array_equal(a, c)
    with pytest.raises(FACSError, match="single item"):
        m.shape_weights("12", TARGETS)


def test_left_drives_only_left_shapes(m):
    w, warnings = m.shape_weights([parse_au("L12")], TARGETS)
    assert nonzero(w) == {"fx/strict/mouthSmileLeft"} and warnings == []
    w, _ = m.shape_weights([parse_au("R12A")], TARGETS)
    assert nonzero(w) == {"fx/strict/mouthSmileRight"} and w[INDEX["fx/strict/mouthSmileRight"]] == pytest.approx(0.1)
    w, _ = m.shape_weights([parse_au("L1")], TARGETS)
    assert nonzero(w) == {"fx/brow-inner-up-left"}, "L1 is the left half of the brow field only"


@pytest.mark.parametrize("side", ["L", "R"])
def test_every_unilateral_entry_stays_on_its_side(m, side):
    other = "R" if side == "L" else "L"
    checked = 0
    for code in m.supported_codes():
        e = m.entry(code)
        if not e.unilateral:
            continue
        w, _ = m.shape_weights([AUSpec(code, side)], TARGETS)
        sides = {target_side(t) for t in nonzero(w)}
        assert w.any() and other not in sides, f"{side}{code} drives {nonzero(w)}"
        if e.unilateral_approximation is None:
            assert sides == {side}, f"{side}{code} drives midline shapes without declaring it"
        checked += 1
    assert checked >= 20


def _unstrict(weights: np.ndarray) -> np.ndarray:
    """Shape weights with each strictly one-sided copy's weight moved onto its shipped original."""
    out = weights.copy()
    for i, name in enumerate(TARGETS):
        if name.startswith("fx/strict/"):
            out[INDEX[name.removeprefix("fx/strict/")]] += out[i]
            out[i] = 0.0
    return out


def test_left_plus_right_equals_bilateral_where_no_midline_shapes(m):
    for code in (1, 2, 4, 5, 6, 7, 9, 12, 14, 15, 20, 38, 42, 43):
        both, _ = m.shape_weights([AUSpec(code)], TARGETS)
        lr, _ = m.shape_weights([AUSpec(code, "L"), AUSpec(code, "R")], TARGETS)
        # one-sided AUs use strictly one-sided copies of the shipped targets; bilateral ones the originals
        assert np.array_equal(both, _unstrict(lr)), code


def test_one_sided_aus_move_only_their_side(m, rig):
    """L/R use targets whose displacement on the other side of the midline band is zero."""
    x = rig.neutral[:, 0]
    for code in (1, 2, 4, 5, 6, 7, 9, 10, 11, 12, 14, 15, 16, 20, 43, 44, 46):
        for side, sign in (("L", 1.0), ("R", -1.0)):
            w, _ = m.shape_weights([AUSpec(code, side)], TARGETS)
            d = np.linalg.norm(np.tensordot(w, rig.deltas, axes=1), axis=1)
            other = d[sign * x < -0.025]
            assert d.max() > 0.001 and other.max(initial=0.0) == 0.0, (code, side, float(other.max(initial=0.0)))


@pytest.mark.parametrize("token", ["L21", "R13", "L13C"])
def test_unilateral_request_on_midline_only_shapes_is_an_error(m, token):
    with pytest.raises(FACSError, match="midline") as info:
        m.shape_weights([parse_au(token)], TARGETS)
    assert f"AU{parse_au(token).code}" in str(info.value)


@pytest.mark.parametrize("code", [31, 35, 36, 37])
def test_unsupported_au_raises(m, code):
    with pytest.raises(FACSError) as info:
        m.shape_weights([AUSpec(12), AUSpec(code, None, 0.5)], TARGETS)
    msg = str(info.value)
    assert f"AU{code}" in msg and "supported AUs: 1, 2, 4" in msg and m.entry(code).unsupported in msg
    with pytest.raises(FACSError, match=f"AU{code}"):
        m.head_pose([AUSpec(code)])
    with pytest.raises(FACSError, match=f"AU{code}"):
        m.shape_weights([AUSpec(code, None, 0.0)], TARGETS)  # even at weight 0: never dropped


def test_au_without_entry_raises():
    custom = AUMapping.from_dict({"au": {"12": {"left": {"mouthSmileLeft": 1.0}, "right": {"mouthSmileRight": 1.0}}}})
    assert custom.supported_codes() == (12,)
    with pytest.raises(FACSError, match=r"AU6 Cheek Raiser has no entry .*supported AUs: 12"):
        custom.shape_weights(parse_aus("12 6"), TARGETS)


def test_validate_catches_a_missing_target(m):
    bad = AUMapping.from_dict({"au": {"1": {"both": {"browInnerUp": 1.0, "browInnerUpX": 0.5}}}}, origin="bad.toml")
    with pytest.raises(FACSError, match=r"bad\.toml.*AU1: browInnerUpX"):
        bad.validate(TARGETS)
    with pytest.raises(FACSError, match="browInnerUpX"):
        bad.shape_weights([AUSpec(1)], TARGETS)
    with pytest.raises(FACSError, match="mh/mouth-parling"):
        m.validate([t for t in TARGETS if t != "mh/mouth-parling"])
    with pytest.raises(FACSError, match="not unique"):
        m.validate(TARGETS + ("jawOpen",))


def test_warnings_for_declared_approximations(m):
    _, warnings = m.shape_weights(parse_aus("12 41 41 L44C"), TARGETS)
    assert len(warnings) == 2, "de-duplicated per AU"
    assert warnings[0].startswith("AU41 Lid Droop: approximation:")
    assert warnings[1].startswith("AU44 Squint: approximation:")
    _, warnings = m.shape_weights([AUSpec(41, None, 0.0)], TARGETS)
    assert warnings == [], "an AU at weight 0 is not shown, so its approximation is not reported"
    _, warnings = m.shape_weights(recipe_activations("alkawaz2015", "sadness", 0.0), TARGETS)
    assert warnings == []
    _, warnings = m.shape_weights(recipe_activations("alkawaz2015", "sadness", 0.5), TARGETS)
    assert warnings == [], "AU23 is a lip-tightening field of its own, no longer an approximation"
    _, warnings = m.shape_weights(recipe_activations("emfacs", "surprise", 0.5) + (AUSpec(41, None, 0.5),), TARGETS)
    assert [w.split(":")[0] for w in warnings] == ["AU41 Lid Droop"]


def test_head_pose(m):
    assert m.head_pose([]) == {"yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0, "forward": 0.0}
    assert m.head_pose([AUSpec(51, None, 0.5)])["yaw_deg"] == pytest.approx(15.0)
    assert m.head_pose(parse_aus("52"))["yaw_deg"] == -30.0
    assert m.head_pose(parse_aus("51 52")) == m.head_pose([]), "left and right turns cancel"
    assert m.head_pose(parse_aus("51 51 51"))["yaw_deg"] == 30.0, "clamped to the largest declared amount"
    pose = m.head_pose(parse_aus("53:0.5 56 57C 12"))
    assert pose == {"yaw_deg": 0.0, "pitch_deg": 10.0, "roll_deg": -20.0, "forward": pytest.approx(0.15)}
    w, _ = m.shape_weights(parse_aus("51 53 58"), TARGETS)
    assert not w.any(), "head codes add no shapes"
    face = m.evaluate(parse_aus("12 51:0.5 41"), TARGETS)
    assert face.head_pose["yaw_deg"] == 15.0 and face.weights[INDEX["mouthSmileLeft"]] == 1.0
    assert len(face.warnings) == 1


def test_target_side():
    assert [target_side(n) for n in ("mouthSmileLeft", "eyeBlinkRight", "mh/eye-left-slit",
                                     "mh/nose-right-elevation", "browInnerUp", "mh/mouth-compression", "jawLeft")] == [
        "L", "R", "L", "R", None, None, "L"]
    sides = [target_side(n) for n in TARGETS]
    assert sides.count("L") == sides.count("R") == 52  # 20 ARKit pairs, 9 MakeHuman pairs, 23 fx pairs


# -- loading and validating mapping files ------------------------------------------------------------------------

def _entry(**fields):
    return {"sources": {"s": "a source"}, "au": {"12": fields}}


@pytest.mark.parametrize(
    "data, needle",
    [
        ({"au": {"26": {"left": {"jawOpen": 1.0}, "right": {"jawOpen": 1.0}}}}, "cannot be unilateral"),
        ({"au": {"12": {"left": {"mouthSmileLeft": 1.5}, "right": {"mouthSmileRight": 1}}}}, r"\(0, 1\]"),
        ({"au": {"12": {"left": {"mouthSmileLeft": 0}, "right": {"mouthSmileRight": 1}}}}, r"\(0, 1\]"),
        ({"au": {"12": {"left": {"mouthSmileLeft": True}, "right": {"mouthSmileRight": 1}}}}, r"\(0, 1\]"),
        ({"au": {"12": {"left": {"mouthSmileRight": 1.0}, "right": {"mouthSmileRight": 1.0}}}}, "other side"),
        ({"au": {"12": {"left": {"browInnerUp": 1.0}, "right": {"mouthSmileRight": 1.0}}}}, "midline target"),
        ({"au": {"12": {"left": {"mouthSmileLeft": 1.0}}}}, "'left' and 'right'"),
        ({"au": {"12": {"both": {"mouthSmileLeft": 1.0}, "colour": "red"}}}, "unknown key"),
        ({"au": {"12": {"both": {"mouthSmileLeft": 1.0}, "unsupported": "x"}}}, "exactly one"),
        ({"au": {"12": {}}}, "exactly one"),
        ({"au": {"12": {"both": {}}}}, "non-empty table"),
        ({"au": {"12": {"both": {"a": 1.0}, "name": "Lid Corner Puller"}}}, "does not match"),
        ({"au": {"46": {"both": {"eyeBlinkLeft": 1.0}}}}, "one-sided"),
        ({"au": {"51": {"both": {"jawOpen": 1.0}}}}, "head position"),
        ({"au": {"12": {"pose": {"axis": "yaw", "amount": 3}}}}, "head codes"),
        ({"au": {"51": {"pose": {"axis": "yaw", "amount": 0}}}}, "non-zero"),
        ({"au": {"51": {"pose": {"axis": "yaw"}}}}, "axis = ..., amount"),
        ({"au": {"12": {"both": {"a": 1.0}, "unilateral_approximation": "x"}}}, "needs 'left' and 'right'"),
        ({"au": {"12": {"unsupported": "x", "approximation": "y"}}}, "cannot also"),
        ({"au": {"smile": {"both": {"a": 1.0}}}}, "FACS code number"),
        ({"au": {"12": {"both": {"a": 1.0}, "decision": ""}}}, "non-empty string"),
        ({"schema": 2, "au": {}}, "schema"),
        ({"rig": "x", "au": {}}, "top-level"),
    ],
)
def test_bad_mapping_data(data, needle):
    with pytest.raises(FACSError, match=needle):
        AUMapping.from_dict(data, origin="t.toml")


def test_bad_mapping_names_unknown_things():
    with pytest.raises(UnknownNameError, match="AU code in t.toml"):
        AUMapping.from_dict({"au": {"3": {"both": {"a": 1.0}}}}, origin="t.toml")
    with pytest.raises(UnknownNameError, match=r"pose axis .* valid values: yaw, pitch, roll, forward"):
        AUMapping.from_dict({"au": {"51": {"pose": {"axis": "spin", "amount": 3}}}})
    with pytest.raises(UnknownNameError, match="valid values: s"):
        AUMapping.from_dict(_entry(both={"a": 1.0}, sources=["nope"]))
    with pytest.raises(UnknownNameError, match="hm08"):
        AUMapping.named("ict")


def test_midline_target_in_a_side_table_needs_a_declared_approximation():
    data = {"au": {"1": {"both": {"browInnerUp": 1.0}, "left": {"browInnerUp": 0.5},
                         "right": {"browInnerUp": 0.5}, "unilateral_approximation": "half the midline shape"}}}
    custom = AUMapping.from_dict(data)
    w, warnings = custom.shape_weights(parse_aus("L1"), TARGETS)
    assert nonzero(w) == {"browInnerUp"} and w[INDEX["browInnerUp"]] == 0.5
    assert warnings == ["L1 Inner Brow Raiser: unilateral approximation: half the midline shape"]
    w, warnings = custom.shape_weights(parse_aus("1"), TARGETS)
    assert warnings == [] and w[INDEX["browInnerUp"]] == 1.0


def test_load_from_file(tmp_path: Path):
    path = tmp_path / "mini.toml"
    path.write_text('name = "mini"\n[au.12]\nleft = { mouthSmileLeft = 1.0 }\nright = { mouthSmileRight = 0.5 }\n')
    mini = AUMapping.load(path)
    w, _ = mini.shape_weights(parse_aus("12"), TARGETS)
    assert w[INDEX["mouthSmileRight"]] == 0.5 and mini.name == "mini"
    (tmp_path / "broken.toml").write_text("[au.12\n")
    with pytest.raises(FACSError, match="broken.toml.*not valid TOML"):
        AUMapping.load(tmp_path / "broken.toml")
    with pytest.raises(FACSError, match="cannot read"):
        AUMapping.load(tmp_path / "absent.toml")


def test_every_default_entry_cites_and_explains(m):
    for code in m.codes():
        e = m.entry(code)
        assert e.sources and e.decision, f"AU{code} lacks sources or a decision"
        assert set(e.sources) <= set(m.sources)


def test_describe_and_table(m):
    text = m.describe(1)
    assert "AU1 Inner Brow Raiser" in text and "fx/brow-inner-up-right 1" in text
    assert "left : fx/brow-inner-up-left 1" in text
    assert "unsupported:" in m.describe(37)
    assert "pose: yaw_deg +30" in m.describe("AU51")
    assert "approximation:" in m.describe(41)
    table = format_au_table(m)
    lines = table.splitlines()
    assert lines[0].split() == ["code", "name", "laterality", "rig", "shapes", "notes"]
    assert len(lines) == 2 + len(AU_TABLE)
    for code, unit in AU_TABLE.items():
        assert any(line.startswith(f"AU{code} ") and unit.name in line for line in lines), code
    row37 = next(line for line in lines if line.startswith("AU37 "))
    assert "unsupported: a movement" in row37
    row21 = next(line for line in lines if line.startswith("AU21 "))
    assert "midline only" in row21 and "mh/neck-platysma" in row21
    assert "approximation:" in next(line for line in lines if line.startswith("AU41 "))
