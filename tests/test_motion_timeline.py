"""Timelines (stimuli.motion): easing curves, rise/apex/offset envelopes, exact frame times, per-AU timing,
blinks, morphs and map paths, each frame's face resolved as ``facsim render`` resolves a still. No GL here."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from stimuli.errors import FACSError, UnknownNameError
from stimuli.face import Expression, FaceSpec, resolve
from stimuli.facs import parse_au
from stimuli.motion import EASINGS, Blinks, Easing, Phases, Timeline, parse_easing

XS = np.linspace(0.0, 1.0, 101)


@pytest.mark.parametrize("easing", [Easing(n) for n in EASINGS] + [Easing("sigmoid", 3.0), Easing("sigmoid", 40)])
def test_every_easing_runs_from_0_to_1_without_turning_back(easing):
    ys = np.array([easing(x) for x in XS])
    assert ys[0] == 0.0 and ys[-1] == 1.0
    assert np.all(np.diff(ys) >= 0)
    assert abs(easing(0.5) - 0.5) < 1e-12  # every curve is symmetric about the middle
    assert easing(-1) == 0.0 and easing(2) == 1.0


def test_natural_is_minimum_jerk_and_sigmoid_slope_sharpens():
    assert Easing()(0.25) == pytest.approx(10 * 0.25**3 - 15 * 0.25**4 + 6 * 0.25**5)
    assert parse_easing("sigmoid:20")(0.3) < parse_easing("sigmoid:5")(0.3)
    assert parse_easing("sigmoid").slope == 10.0 and parse_easing("Linear").name == "linear"


@pytest.mark.parametrize("text", ["bouncy", "linear:3", "sigmoid:-1", "sigmoid:x"])
def test_bad_easings_are_refused(text):
    with pytest.raises(ValueError):
        parse_easing(text)


def test_unknown_easing_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="natural, linear, smoothstep, sigmoid"):
        Easing("bouncy")


def test_phases_rest_rise_hold_fall_rest():
    p = Phases(rise=300, apex=200, offset=400, delay=100, easing=Easing("linear"))
    assert p.end == 1000
    assert [p.value(t) for t in (0, 100, 250, 400, 500, 600, 800, 1000, 1200)] == [
        0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 0.5, 0.0, 0.0]
    assert p.value(Fraction(1000, 3)) == pytest.approx(Fraction(700, 900))


@pytest.mark.parametrize("key", ["rise", "apex", "offset", "delay"])
def test_negative_or_absurd_durations_are_refused_by_name(key):
    with pytest.raises(ValueError, match=key):
        Phases(**{key: -1})
    with pytest.raises(ValueError, match=key):
        Phases(**{key: float("nan")})


def test_frame_times_are_exact_multiples_of_one_over_fps():
    tl = Timeline.expression(FaceSpec.parse("fear:E"), Phases(500, 1000, 500))
    times = tl.frame_times(30)
    assert len(times) == 61 and times[-1] == 2000
    assert all(t == Fraction(1000 * k, 30) for k, t in enumerate(times))
    assert len(Timeline.expression(FaceSpec.parse("fear"), Phases(10, 0, 0)).frame_times(30)) == 1


@pytest.mark.parametrize("fps", [0, 121, -5, 29.97, True])
def test_fps_out_of_range_is_refused(fps):
    tl = Timeline.expression(FaceSpec.parse("fear"))
    with pytest.raises(ValueError, match="--fps"):
        tl.frame_times(fps)


def test_apex_face_is_the_still_face(rig):
    spec = FaceSpec.parse("fear:0.8", aus=["25:0.4"])
    tl = Timeline.expression(spec, Phases(500, 1000, 500))
    still = resolve(spec, rig)
    for t in (500, 1000, 1500):
        face = tl.face_at(t, rig)
        assert np.array_equal(face.shape_weights, still.shape_weights)
        assert face.au_weights == still.au_weights and face.head_pose == still.head_pose
        assert face.expression_weight() == still.expression_weight() == 0.8
    assert not tl.face_at(0, rig).shape_weights.any() and not tl.face_at(2000, rig).shape_weights.any()


def test_weights_rise_then_fall_monotonically(rig):
    tl = Timeline.expression(FaceSpec.parse("happiness"), Phases(300, 200, 300))
    totals = [float(tl.shape_weights(t, rig).sum()) for t in tl.frame_times(30)]
    peak = int(np.argmax(totals))
    assert np.all(np.diff(totals[: peak + 1]) >= 0) and np.all(np.diff(totals[peak:]) <= 0)
    assert totals[0] == 0.0 and totals[-1] == 0.0


def test_au6_can_follow_au12_in_a_duchenne_smile(rig):
    main = Phases(300, 600, 300)
    tl = Timeline.expression(FaceSpec.parse(aus=["12D", "6C"]), main, au_phases={6: main.replace(delay=200)})
    acts = {a.code: a.weight for a in tl.spec_at(150).aus}
    assert acts[12] > 0 and acts[6] == 0
    assert tl.end_ms == 1400
    assert {a.code: a.weight for a in tl.spec_at(600).aus}[6] == parse_au("6C").weight


def test_timing_an_au_the_face_lacks_or_no_au_at_all_is_refused():
    with pytest.raises(FACSError, match="AU7 has its own timing but is not in the face"):
        Timeline.expression(FaceSpec.parse("happiness"), au_phases={7: Phases()})
    with pytest.raises(UnknownNameError, match="AU code"):
        Timeline.expression(FaceSpec.parse("happiness"), au_phases={99: Phases()})
    with pytest.raises(UnknownNameError):
        Timeline.expression(FaceSpec.parse("glee"))


def test_natural_blinks_are_seeded_and_never_overlap(rig):
    a, b, c = Blinks(rate=30, seed=1), Blinks(rate=30, seed=1), Blinks(rate=30, seed=2)
    assert a.starts(20000) == b.starts(20000) != c.starts(20000)
    starts = a.starts(20000)
    assert len(starts) > 3 and all(y - x >= 300 for x, y in zip(starts, starts[1:]))
    tl = Timeline.expression(FaceSpec.parse("happiness"), blinks=Blinks(times=(600,)))
    assert tl.blink_weight(700) == 1.0 and tl.blink_weight(500) == 0.0
    assert 45 in {a.code for a in tl.spec_at(700).aus}
    closed = tl.face_at(700, rig)
    assert closed.shape_weights[rig.target_names.index("eyeBlinkLeft")] == 1.0
    assert not any(w.startswith("AU45") for w in closed.warnings)  # "a still shows only the closed phase"


def test_head_motion_from_head_codes(rig):
    tl = Timeline.expression(FaceSpec.parse(aus=["51C"]), Phases(200, 0, 200))
    yaws = [tl.face_at(t, rig).head_pose["yaw_deg"] for t in tl.frame_times(20)]
    assert yaws[0] == 0.0 and max(yaws) == pytest.approx(parse_au("51C").weight * 30) and yaws[-1] == 0.0


def test_morph_follows_the_envelope_along_the_continuum(rig):
    a, b = Expression("happiness"), Expression("sadness", 0.8)
    tl = Timeline.morph(a, b, Phases(400, 200, 0, easing=Easing("linear")))
    assert tl.spec_at(200).morph.t == 0.5 and tl.end_ms == 600
    end = resolve(FaceSpec(morph=tl.face.morph), rig)
    assert np.array_equal(tl.face_at(500, rig).shape_weights, end.shape_weights)
    assert np.array_equal(tl.face_at(0, rig).shape_weights, resolve(FaceSpec(expression=a), rig).shape_weights)


def test_a_path_over_the_domain_map(rig):
    tl = Timeline.path([(0, 0, 0), (0.6, 0.2, 400), (-0.4, -0.8, 1000)], easing=Easing("linear"))
    assert tl.map_point(0) == (0, 0) and tl.map_point(200) == pytest.approx((0.3, 0.1))
    assert tl.map_point(400) == pytest.approx((0.6, 0.2)) and tl.map_point(5000) == (-0.4, -0.8)
    assert tl.end_ms == 1000
    still = resolve(FaceSpec(map_point=(0.6, 0.2)), rig)
    assert np.array_equal(tl.face_at(400, rig).shape_weights, still.shape_weights)
    with pytest.raises(FACSError, match="times must increase"):
        Timeline.path([(0, 0, 100), (0.1, 0.1, 100)])
    with pytest.raises(FACSError, match="in \\[-1, 1\\]"):
        Timeline.path([(2, 0, 0)])


def test_the_record_holds_every_envelope():
    tl = Timeline.expression(FaceSpec.parse("fear:E", aus=["6B"]), Phases(500, 1000, 500),
                             au_phases={6: Phases(200, 100, 100, delay=50)}, blinks=Blinks(rate=17, seed=3))
    rec = tl.record(30)
    assert rec["phases"] == {"delay": 0, "rise": 500, "apex": 1000, "offset": 500, "easing": "natural"}
    assert rec["au_phases"]["AU6"]["delay"] == 50 and rec["frames"] == 61 and rec["blinks"]["seed"] == 3


def test_timelines_and_the_command_line_load_neither_the_codecs_nor_opengl():
    import subprocess
    import sys

    code = ("import sys, stimuli.motion, stimuli.commands, stimuli.output.clips; "
            "print(sorted(m for m in ('av', 'moderngl') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"
