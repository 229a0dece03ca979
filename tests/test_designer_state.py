"""The designer's state: reading a link, writing it back, and what "Save this face" gives (no browser)."""

from __future__ import annotations

import shlex
from urllib.parse import parse_qs

import pytest

from facsim.cli import build_parser
from stimuli.commands import face_spec, render_options
from stimuli.face import FaceSpec
from stimuli.facs.notation import canonical_token
from study.designer.state import DesignState, StateError


def state(query: str) -> DesignState:
    return DesignState.from_query(parse_qs(query, keep_blank_values=True))


def test_defaults_are_the_neutral_face_as_facsim_render_draws_it():
    s = state("")
    assert s.face == FaceSpec()
    assert (s.options.size, s.options.view, s.options.light, s.options.mask) == (512, "frontal", "neutral", False)
    assert s.query() == ""
    # the page's grey is the protocol's default (#bcbcbc), which `facsim render` must be told
    assert s.render_command() == "facsim render --background=188 -o face.png"


def test_a_link_is_read_and_written_canonically():
    s = state("map=0.30,-0.5&au=12:0.5&au=L14:0.300&view=three-quarter-left&skin=preset:ita-tan&tint=anger-flush:0.6"
              "&size=128&background=%23a0a0a0&mask=1")
    assert s.face.map_point == (0.3, -0.5)
    assert [canonical_token(a) for a in s.face.aus] == ["12C", "L14:0.3"]  # 0.5 is C's representative weight; the protocol's spelling
    assert s.query() == ("map=0.3,-0.5&au=12C&au=L14:0.3&view=three-quarter-left&skin=preset:ita-tan"
                         "&tint=anger-flush:0.6&size=128&background=%23a0a0a0&mask=1")
    again = DesignState.from_query(parse_qs(s.query()))
    assert again == s


def test_the_render_command_parses_to_the_same_face_and_options():
    s = state("expression=fear:C&recipes=emfacs&au=R12:0.250&light=studio&size=96&background=120")
    argv = shlex.split(s.render_command("x.png"))[2:]
    args = build_parser().parse_args(["render", *argv])
    assert face_spec(args) == s.face
    assert render_options(args) == s.options


def test_the_protocol_item_loads_as_the_same_stimulus(tmp_path):
    from stimuli.protocol import load_protocol
    from stimuli.protocol.design import expand

    s = state("map=0.25,0.75&poles=happiness,anger,sadness,fear&au=L12:0.4&view=profile-right&size=64&mask=1"
              "&skin=L=62,a=12,b=18")
    text = ('facsim_protocol = 1\n[study]\nname = "designed"\n[stimuli]\n[[stimuli.blocks]]\ndesign = "list"\n'
            + s.protocol_item())
    path = tmp_path / "p.toml"
    path.write_text(text)
    (request,) = list(expand(load_protocol(path).model))
    assert request.face == s.face
    o, r = s.options, request.options
    assert (r.size, r.view, r.light, r.mask, r.tints) == (o.size, o.view, o.light, o.mask, o.tints)
    assert tuple(round(c, 9) for c in r.background) == tuple(round(c, 9) for c in o.background)
    assert r.skin == o.skin


@pytest.mark.parametrize("query, key, words", [
    ("map=2,0", "map", "-1..1"),
    ("map=abc", "map", "X,Y"),
    ("map=0.1,0.1&expression=fear", "map", "not both"),
    ("expression=joy", "expression", "joy"),
    ("expression=fear:7", "expression", "fear:7"),
    ("recipes=nope", "recipes", "nope"),
    ("poles=happiness,anger,sadness", "poles", "four"),
    ("poles=happiness,anger,sadness,joy", "poles", "joy"),
    ("au=99", "au", "99"),
    ("au=12:1.5", "au", "12:1.5"),
    ("view=top", "view", "top"),
    ("light=disco", "light", "disco"),
    ("skin=preset:nope", "skin", "nope"),
    ("tint=cheeks:dq=1", "tint", "dq"),
    ("size=5000", "size", "64..1024"),
    ("size=big", "size", "big"),
    ("background=transparent", "background", "opaque"),
    ("background=300", "background", "300"),
    ("mask=yes", "mask", "yes"),
    ("view=frontal&view=profile-left", "view", "once"),
    ("expresion=fear", "expresion", "expression"),
    ("identity=f-yung-a", "identity", "f-young-a"),
    ("calibrate=2", "calibrate", "0 or 1"),
])
def test_bad_values_name_the_key(query, key, words):
    with pytest.raises(StateError) as err:
        state(query)
    assert err.value.key == key
    assert words in str(err.value)


def test_an_identity_is_part_of_the_link_the_command_and_the_item():
    s = state("identity=m-old-c&calibrate=1&map=0,0.5")
    assert s.query() == "map=0,0.5&identity=m-old-c&calibrate=1"
    assert "--identity=m-old-c" in s.render_command() and "--calibrate-intensity" in s.render_command()
    assert 'identity = "m-old-c"' in s.protocol_item()
    assert s.protocol_item().startswith("# with calibrate_intensity = true in [stimuli]")
    rig = s.rig_for()
    assert rig.version != state("").rig_for().version or rig.provenance.get("identity")
