"""The designer's timeline: a dynamic face in the URL and back, its frames drawn from the server's Timeline, and
what "Save" gives for it (the protocol item's timeline keys, a ``facsim animate`` command that makes the clip
whose frames are the designer's, pixel for pixel)."""

from __future__ import annotations

import shlex
import tomllib
from fractions import Fraction
from urllib.parse import parse_qs

import numpy as np
import pytest
from starlette.testclient import TestClient

from facsim.cli import build_parser, main
from stimuli.commands import animate_timeline, render_options
from stimuli.motion import Easing, parse_easing
from stimuli.protocol.checks import check_protocol
from stimuli.protocol.loader import check_text
from stimuli.protocol.schema import ProtocolModel
from stimuli.output.images import read_image
from study.designer.app import create_design_app
from study.designer.state import DesignState, Motion, StateError

from .test_designer_routes import whole_frame


def state(query: str) -> DesignState:
    return DesignState.from_query(parse_qs(query, keep_blank_values=True))


@pytest.fixture(scope="module")
def client():
    with TestClient(create_design_app()) as c:
        yield c


def test_a_still_face_has_no_timeline_and_a_timeline_key_makes_it_dynamic():
    assert state("map=0.3,0.5").motion is None
    s = state("map=0.3,0.5&rise=200")
    assert s.motion == Motion(rise=200) and s.frame is None
    assert s.query() == "map=0.3,0.5&motion=dynamic&rise=200"
    assert state("motion=dynamic").motion == Motion()  # facsim animate's defaults


def test_the_timeline_goes_into_the_link_and_back():
    s = state("expression=happiness:C&au=R12:0.25&rise=300&apex=400&offset=0&easing=sigmoid:6&fps=12"
              "&delays=6:150,AU12:40&frame=7")
    m = s.motion
    assert (m.rise, m.apex, m.offset, m.fps, m.easing) == (300, 400, 0, 12, Easing("sigmoid", 6.0))
    assert m.delays == ((6, 150), (12, 40)) and s.frame == 7 and s.time_ms() == Fraction(7000, 12)
    assert s.query() == ("expression=happiness:C&au=R12B&motion=dynamic&rise=300&apex=400&offset=0"
                         "&easing=sigmoid:6.0&fps=12&delays=6:150,12:40&frame=7")
    assert DesignState.from_query(parse_qs(s.query())) == s
    f = s.fields()
    assert (f["motion"], f["rise"], f["easing"], f["delays"], f["frame"]) == ("dynamic", 300, "sigmoid:6.0",
                                                                              {"6": 150, "12": 40}, 7)
    assert state("motion=static").fields()["motion"] == "static"


@pytest.mark.parametrize("query, key, words", [
    ("motion=sometimes", "motion", "static or dynamic"),
    ("motion=static&rise=100", "rise", "no timeline"),
    ("rise=-5", "rise", "0..60000"),
    ("apex=1.5", "apex", "whole number"),
    ("easing=bouncy", "easing", "natural"),
    ("fps=0", "fps", "1..120"),
    ("delays=6", "delays", "CODE:MS"),
    ("delays=99:10", "delays", "unknown AU"),
    ("expression=anger&delays=12:100", "delays", "not in the face"),
    ("motion=static&frame=2", "frame", "no timeline"),
    ("motion=dynamic&rise=100&apex=0&offset=100&fps=10&frame=3", "frame", "frames 0..2"),
])
def test_a_bad_timeline_value_names_its_key(query, key, words):
    with pytest.raises(StateError) as e:
        state(query)
    assert e.value.key == key and words in str(e.value)


def test_a_map_point_moves_from_neutral_and_back_along_a_path():
    s = state("map=0.4,-0.6&rise=200&apex=100&offset=300&easing=linear")
    assert s.path_points() == ((0.0, 0.0, 0), (0.4, -0.6, 200), (0.4, -0.6, 300), (0.0, 0.0, 600))
    t = s.timeline()
    assert t.kind == "path" and t.spec_at(100).map_point == pytest.approx((0.2, -0.3))
    assert t.spec_at(250).map_point == (0.4, -0.6) and t.spec_at(600).map_point == (0.0, 0.0)
    # a zero-length rise starts at the point; no offset ends there
    assert state("map=0.4,-0.6&rise=0&offset=0").path_points() == ((0.4, -0.6, 0), (0.4, -0.6, 1000))


@pytest.mark.parametrize("query", [
    "expression=fear:C&recipes=emfacs&au=R12:0.25&rise=300&easing=smoothstep&fps=10&delays=12:120&light=studio",
    "map=-0.5,0.3&au=L14:0.3&rise=250&apex=0&offset=250&fps=8&delays=14:50&poles=happiness,anger,fear,sadness"
    "&identity=f-old-b&calibrate=1&view=three-quarter-left",
    "au=4E&au=R12:0.5&rise=0&apex=300&offset=0&easing=sigmoid:4&fps=24&size=96&mask=1",
])
def test_the_animate_command_parses_to_the_same_faces_at_every_frame(query):
    s = state(query)
    argv = shlex.split(s.animate_command("x.webm"))
    assert argv[:2] == ["facsim", "animate"]
    args = build_parser().parse_args(argv[1:])
    timeline, ours = animate_timeline(args), s.timeline()
    assert args.fps == s.motion.fps
    assert timeline.frame_times(args.fps) == ours.frame_times(s.motion.fps)
    for t in ours.frame_times(s.motion.fps):
        assert timeline.spec_at(t) == ours.spec_at(t), t
    assert render_options(args) == s.options


def test_the_clip_of_the_animate_command_has_the_designers_frames_pixel_for_pixel(client, tmp_path):
    query = ("size=64&map=0.3,0.7&au=L12:0.4&au=4:0.3&rise=400&apex=200&offset=200&fps=5&delays=4:200"
             "&easing=smoothstep&view=three-quarter-right&light=studio&background=100")
    s = client.get(f"/api/state?{query}").json()
    assert s["timeline"]["frames"] == 6  # 0, 200, ..., 1000 ms: AU4 starts 200 ms late, all leave the apex at 800
    argv = shlex.split(s["animate_command"])
    assert argv[-2] == "-o"
    out = tmp_path / "clip"  # a folder of PNG frames: lossless, as facsim render writes each
    assert main([*argv[1:-2], "-o", str(out)]) == 0
    written = sorted(out.glob("frame_*.png"))
    assert len(written) == 6
    for k, path in enumerate(written):
        r = client.get(f"/api/frame?{query}&frame={k}", headers={"x-facsim-seq": str(k), "x-facsim-page": "clip"})
        assert r.status_code == 200, r.text
        assert r.headers["x-facsim-frame"] == str(k) and float(r.headers["x-facsim-time-ms"]) == 200.0 * k
        pixels, _ = read_image(path)
        shown = whole_frame(r)
        assert (pixels[..., :3] == shown[..., :3]).all(), f"frame {k}"
    first, apex = (read_image(written[i])[0] for i in (0, 2))
    assert (first != apex).any()  # the face moved


def test_the_state_route_gives_the_frame_grid_and_the_frame_route_refuses_a_frame_past_the_end(client):
    s = client.get("/api/state?expression=happiness&rise=300&apex=600&offset=300&fps=10&delays=6:100").json()
    assert s["timeline"] == {"frames": 14, "end_ms": 1300.0, "last_ms": 1300.0, "apex_onset_ms": 400.0,
                             "apex_end_ms": 1000.0}
    assert s["animate_command"].startswith("facsim animate --expression=happiness ")
    assert "--au-timing=6:delay=100" in s["animate_command"]
    r = client.get("/api/frame?size=64&expression=happiness&fps=10&frame=99")
    assert r.status_code == 400 and r.json()["key"] == "frame"
    still = client.get("/api/frame?size=64&expression=happiness")
    assert "x-facsim-frame" not in still.headers
    o = client.get("/api/options").json()
    assert set(o["easings"]) == {"natural", "linear", "smoothstep", "sigmoid"} and o["fps"] == [1, 120]


def test_the_protocol_item_holds_the_timeline_keys():
    s = state("expression=sadness:D&rise=900&apex=1000&offset=0&easing=linear&fps=25&delays=1:100,4:50&frame=3")
    item = tomllib.loads(s.protocol_item())["stimuli"]["blocks"]["items"][0]
    assert {k: item[k] for k in ("motion", "rise", "apex", "offset", "easing", "fps", "delays")} == {
        "motion": "dynamic", "rise": 900, "apex": 1000, "offset": 0, "easing": "linear", "fps": 25,
        "delays": {"1": 100, "4": 50}}
    assert (item["expression"], item["intensity"]) == ("sadness", "D")
    assert "frame" not in item  # the frame shown is the page's, not the stimulus's
    assert "motion" not in tomllib.loads(state("expression=sadness:D").protocol_item())["stimuli"]["blocks"]["items"][0]


def _saved_request(s: DesignState):
    """The designer's saved item pasted into a list block: the check's problems and the one request it makes."""
    text = ('facsim_protocol = 1\n[study]\nname = "saved"\n[stimuli]\n'
            + ("calibrate_intensity = true\n" if s.calibrate else "")
            + '[[stimuli.blocks]]\ndesign = "list"\n' + s.protocol_item())
    model = ProtocolModel.model_validate(tomllib.loads(text))
    issues, requests = check_protocol(model)
    _, problems, _ = check_text(text)
    return issues + problems, requests


@pytest.mark.parametrize("query", [
    "expression=happiness:D&au=4:0.3&rise=600&apex=300&offset=300&easing=natural&fps=30&size=64",
    "expression=fear:C&recipes=emfacs&au=R12:0.25&rise=300&easing=sigmoid:6&fps=10&identity=f-old-b&calibrate=1"
    "&view=three-quarter-left&size=64",
    "au=4E&au=R12:0.5&rise=0&apex=300&offset=0&easing=smoothstep&fps=24&size=96",
])
def test_the_saved_item_validates_and_its_clip_has_the_designers_faces(query):
    s = state(query)
    problems, (request,) = _saved_request(s)
    assert problems == []
    m = request.motion
    assert (m.rise, m.apex, m.offset, m.fps, parse_easing(m.easing)) == (s.motion.rise, s.motion.apex,
                                                                          s.motion.offset, s.motion.fps, s.motion.easing)
    ours, theirs = s.timeline(), request.timeline()
    assert theirs.frame_times(m.fps) == ours.frame_times(s.motion.fps)
    for t in ours.frame_times(s.motion.fps):
        assert theirs.spec_at(t) == ours.spec_at(t), t
    assert request.options == s.options and request.identity == s.identity


DELAYED = "expression=happiness:D&au=4:0.3&rise=600&apex=300&offset=300&fps=30&delays=4:100&size=64"


def test_a_saved_item_with_delays_validates_and_rises_as_the_designer_shows_it():
    s = state(DELAYED)
    problems, (request,) = _saved_request(s)
    assert problems == [] and request.motion.delays == ((4, 100),)
    ours, theirs = s.timeline(), request.timeline()
    for t in ours.frame_times(s.motion.fps):
        if t <= s.motion.rise + s.motion.apex:  # every AU rises and reaches its apex alike
            assert theirs.spec_at(t) == ours.spec_at(t), t


def test_a_saved_item_with_delays_falls_as_the_designer_shows_it():
    """Delayed AUs start later and every AU leaves the apex together, in the designer as in a protocol's clip
    (one rule: stimuli.motion.staggered), so the saved item moves as the designer showed it, frame for frame."""
    s = state(DELAYED)
    _, (request,) = _saved_request(s)
    ours, theirs = s.timeline(), request.timeline()
    assert [theirs.spec_at(t) for t in ours.frame_times(30)] == [ours.spec_at(t) for t in ours.frame_times(30)]


@pytest.mark.parametrize("query", [
    "map=0.3,0.5&rise=200&apex=100&offset=100&easing=linear&fps=10&size=64",
    "map=-0.4,0.6&poles=fear,sadness,anger,happiness&au=12:0.3&delays=12:100&rise=300&apex=200&offset=0"
    "&fps=10&size=64",
])
def test_a_saved_map_point_item_validates_and_moves_as_the_designer_shows_it(query):
    """A dynamic map point travels from the map's centre to the point and back, in the designer as in a
    protocol's clip (one path: stimuli.motion.map_path), so the saved item gives the designer's face at every frame."""
    s = state(query)
    problems, (request,) = _saved_request(s)
    assert problems == [] and request.factors["motion"] == "dynamic"
    ours, theirs = s.timeline(), request.timeline()
    assert theirs.kind == ours.kind == "path" and theirs.points == ours.points == s.path_points()
    times = ours.frame_times(s.motion.fps)
    assert theirs.frame_times(request.motion.fps) == times
    assert [theirs.spec_at(t) for t in times] == [ours.spec_at(t) for t in times]
    assert theirs.spec_at(0).map_point == (0.0, 0.0)
    assert theirs.spec_at(request.motion.apex_onset_ms).map_point == s.face.map_point
