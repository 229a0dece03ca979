"""Identities as a protocol factor: crossing, list items, defaults, did-you-mean errors, ids and hash kept for
base-identity protocols, and a rendered 2-identity set (manifest columns, rig versions, rate)."""

from __future__ import annotations

import json
import time

from stimuli.identity.calibration import calibration_factors
from stimuli.identity import identity_rig
from stimuli.protocol import FACTOR_KEYS, expand, validate_file
from stimuli.rig import FaceRig
from stimuli.sets import render_set
from stimuli.sets.manifest import read_manifest


BLOCK = """
    [stimuli]
    size = 64
    samples = 0
    {defaults}
    [[stimuli.blocks]]
    design = "factorial"
    recipes = "emfacs"
    expressions = ["neutral", "happiness", "fear"]
    {block}
"""


def _protocol(protocols, defaults="", block="", name="p.toml"):
    return protocols.load(BLOCK.format(defaults=defaults, block=block), name)


def test_identities_cross_every_face_and_keep_base_ids(protocols):
    plain = expand(_protocol(protocols, name="a.toml"))
    both = expand(_protocol(protocols, block='identities = ["base", "F-Young-A"]', name="b.toml"))
    assert len(both) == 2 * len(plain) == 6
    assert [r.factors["identity"] for r in both] == ["base", "f-young-a"] * 3
    assert all(tuple(r.factors) == FACTOR_KEYS for r in both)
    # the base identity's pictures keep the ids (and seeds) of the same protocol without identities
    assert protocols.ids(both[0::2]) == protocols.ids(plain) and [r.seed for r in both[0::2]] == [r.seed for r in plain]
    assert len(set(protocols.ids(both))) == 6
    assert "identity" not in both[0].parameters() and both[1].parameters()["identity"] == "f-young-a"


def test_writing_the_defaults_keeps_the_protocol_hash(protocols):
    a = _protocol(protocols, name="a.toml")
    b = _protocol(protocols, defaults='identity = "base"\ncalibrate_intensity = false', block='identities = ["base"]',
                  name="b.toml")
    assert a.hash == b.hash
    c = _protocol(protocols, defaults="calibrate_intensity = true", name="c.toml")
    assert c.hash != a.hash


def test_default_identity_and_calibration(protocols):
    requests = expand(_protocol(protocols, defaults='identity = "m-old-c"\ncalibrate_intensity = true'))
    assert {r.factors["identity"] for r in requests} == {"m-old-c"}
    assert all(r.factors["calibrate_intensity"] is True and r.calibrate_intensity for r in requests)
    assert all(r.parameters()["calibrate_intensity"] is True for r in requests)
    rig = requests[0].on_rig(FaceRig.default())
    assert rig is identity_rig(FaceRig.default(), "m-old-c")
    assert requests[0].calibration(FaceRig.default()) is calibration_factors(FaceRig.default(), "m-old-c")
    # the loaded protocol's requests carry their faces resolved with that calibration
    assert requests[0].resolved.intensity_calibration["identity"] == "m-old-c"


def test_list_items_take_an_identity(protocols):
    requests = expand(protocols.load("""
        [stimuli]
        identity = "f-old-b"
        [[stimuli.blocks]]
        design = "list"
        [[stimuli.blocks.items]]
        expression = "fear"
        identity = "m-young-b"
        [[stimuli.blocks.items]]
        expression = "fear"
    """))
    assert [r.factors["identity"] for r in requests] == ["m-young-b", "f-old-b"]
    assert [r.identity for r in requests] == ["m-young-b", "f-old-b"]


def test_unknown_identity_gets_did_you_mean(protocols):
    path = protocols.write(BLOCK.format(defaults="", block='identities = ["base", "f-yung-a"]'))
    problems = protocols.by_key(validate_file(path))
    (key,) = [k for k in problems if k.startswith("stimuli.blocks[0].identities")]
    assert "did you mean 'f-young-a'?" in problems[key].message and "m-old-c" in problems[key].message
    path = protocols.write(BLOCK.format(defaults='identity = "nobody"', block=""), name="q.toml")
    assert "unknown identity 'nobody'" in protocols.by_key(validate_file(path))["stimuli.identity"].message


def test_a_two_identity_set_renders_with_its_columns(tmp_path, protocols):
    base = FaceRig.default()
    one = expand(_protocol(protocols, block='identities = ["base"]\nviews = ["frontal", "three-quarter-left"]',
                           name="one.toml"))
    two = expand(_protocol(protocols, block='identities = ["base", "m-middle-a"]', name="two.toml"))
    assert len(one) == len(two) == 6
    identity_rig(base, "m-middle-a")  # built (and cached) once per process, outside the timing
    t0 = time.perf_counter()
    render_set(one, tmp_path / "one", protocol_hash="h1", progress=False)
    t1 = time.perf_counter()
    render_set(two, tmp_path / "two", protocol_hash="h2", progress=False)
    t2 = time.perf_counter()
    frame = read_manifest(tmp_path / "two" / "manifest.parquet")
    assert sorted(frame["factor.identity"]) == ["base"] * 3 + ["m-middle-a"] * 3
    assert set(frame["factor.calibrate_intensity"]) == {False}
    versions = dict(zip(frame["factor.identity"], frame["rig_version"]))
    assert versions == {"base": base.version, "m-middle-a": identity_rig(base, "m-middle-a").version}
    row = frame[frame["factor.identity"] == "m-middle-a"].iloc[0]
    sidecar = json.loads((tmp_path / "two" / "sidecars" / f"{row['id']}.png.json").read_text())
    assert sidecar["record"]["rig"]["source"].endswith("#identity=m-middle-a")
    # one renderer per identity: a 2-identity set renders at about the rate of a 1-identity one
    assert (t2 - t1) < 2.0 * (t1 - t0) + 1.0, (t1 - t0, t2 - t1)
