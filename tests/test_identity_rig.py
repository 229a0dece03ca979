"""Identities on the default rig: the shipped set, identity_rig (framing, landmarks, versions, cache),
intensity calibration, the CLI (`facsim identities list`, `--identity`, `--calibrate-intensity`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stimuli import FaceRig, FaceSpec, resolve
from facsim.cli import main
from stimuli.errors import RigError, UnknownNameError
from stimuli.identity import BASE, get_identity, identities, identity_names, identity_rig
from stimuli.identity.calibration import N_MOST_MOVED, au_displacements, calibration_factors, head_size_mm
from stimuli.identity.identities import _parse_identity, face_modifiers, identity_delta, load_asset
from stimuli.render.renderer import FaceRenderer
from stimuli.rig.eyeballs import sphere_fit


@pytest.fixture(scope="module")
def base():
    return FaceRig.default()


def test_shipped_identities_are_varied_adults():
    ids = [i for i in identities().values() if not i.is_base]
    assert len(ids) >= 6
    assert {i.sex for i in ids} == {"female", "male"}
    bands = {("young" if i.age_years < 35 else "middle" if i.age_years < 60 else "old") for i in ids}
    assert bands == {"young", "middle", "old"}
    dominant = {max(i.mix, key=i.mix.get) if max(i.mix.values()) > 0.5 else "even" for i in ids}
    assert dominant == {"african", "asian", "caucasian", "even"}
    for i in ids:
        assert 25 <= i.age_years <= 90 and i.description
        assert sum(i.mix.values()) == pytest.approx(1.0)


def test_base_is_the_rig_itself(base):
    assert identity_rig(base, BASE) is base
    assert not identity_delta(get_identity(BASE), base).any()


def test_identity_rigs_differ_keep_the_framing_and_are_cached(base):
    versions = {base.version}
    lm = base.landmarks
    for name in identity_names()[1:]:
        rig = identity_rig(base, name)
        assert identity_rig(base, name) is rig
        versions.add(rig.version)
        m = rig.landmarks
        np.testing.assert_allclose((m["eye_l"] + m["eye_r"])[[0, 2]] / 2, (lm["eye_l"] + lm["eye_r"])[[0, 2]] / 2,
                                   atol=1e-5)
        assert (m["head_top"][1] + m["chin"][1]) / 2 == pytest.approx((lm["head_top"][1] + lm["chin"][1]) / 2, abs=1e-5)
        # landmarks are found again on the new neutral
        eye = rig.material_mask("eye") & (rig.neutral[:, 0] > 0)
        np.testing.assert_allclose(m["eye_l"], sphere_fit(rig.neutral[eye])[0], atol=1e-5)
        assert not np.allclose(rig.neutral, base.neutral, atol=1e-3)
        # the neck's cut stays flat, the topology and the expression targets are shared
        ring = load_asset().neck_ring
        assert np.ptp(rig.neutral[ring, 1]) < 1e-5
        assert rig.triangles is base.triangles and rig.deltas is base.deltas
        rec = rig.provenance["identity"]
        assert rec["name"] == name and rec["base_rig_version"] == base.version
        assert rec["parameters"]["age"] == get_identity(name).parameters["age"]
        assert rig.source.endswith(f"#identity={name}")
    assert len(versions) == len(identity_names())


def test_unknown_identity_lists_the_names(base):
    with pytest.raises(UnknownNameError, match="f-young-a") as info:
        identity_rig(base, "nobody")
    assert "unknown identity 'nobody'" in str(info.value)
    assert get_identity("F-Young-A").name == "f-young-a"


def test_identity_file_errors_name_the_key():
    mods = face_modifiers()
    with pytest.raises(RigError, match="identity 'x': unknown key 'sex'"):
        _parse_identity("x", {"sex": "f"}, "ids.toml", mods)
    with pytest.raises(RigError, match="macro parameter 'gender' must lie in 0..1"):
        _parse_identity("x", {"gender": 2}, "ids.toml", mods)
    with pytest.raises(RigError, match="unknown face-shape modifier 'nose-size'"):
        _parse_identity("x", {"modifiers": {"nose-size": 0.2}}, "ids.toml", mods)
    with pytest.raises(RigError, match="modifier 'head-oval' must be a number in 0..1"):
        _parse_identity("x", {"modifiers": {"head-oval": -0.5}}, "ids.toml", mods)
    with pytest.raises(RigError, match="age in years must lie in 1..90"):
        _parse_identity("x", {"age_years": 120}, "ids.toml", mods)


# -- calibration -------------------------------------------------------------------------------------------------

def test_calibration_measure(base):
    d = au_displacements(base)
    assert {1, 4, 12, 26} <= set(d) and all(v > 0 for v in d.values())
    assert 150 < head_size_mm(base) < 260
    cal = calibration_factors(base, "f-old-b")
    rig = identity_rig(base, "f-old-b")
    ratio = head_size_mm(rig) / head_size_mm(base)
    # shared expression deltas: d is the same on every identity, so f is the head-height ratio for every AU
    assert cal.displacement_mm == pytest.approx(cal.reference_mm)
    assert all(f == pytest.approx(ratio) for f in cal.factors.values())
    assert str(N_MOST_MOVED) in cal.record()["measure"]


def test_calibrated_rig_scales_au_weights_and_records_the_factors(base):
    plain = identity_rig(base, "f-old-b")
    calibration = calibration_factors(base, "f-old-b")
    spec = FaceSpec.parse(expression="happiness:0.5", recipes="emfacs")
    a, b = resolve(spec, plain), resolve(spec, plain, calibration=calibration)
    f = calibration.factors[12]
    k = base.target_index("mouthSmileLeft")
    assert b.shape_weights[k] == pytest.approx(a.shape_weights[k] * f, rel=1e-5)
    rec = b.record(plain.target_names)
    assert rec["intensity_calibration"]["factors"]["12"] == round(f, 6)
    assert "intensity_calibration" not in a.record(plain.target_names)
    assert "intensity_calibration" not in resolve(spec, base).record(base.target_names)


def test_identity_renders_a_different_face(base):
    rig = identity_rig(base, "m-old-c")
    w = resolve(FaceSpec.parse(expression="happiness"), base).shape_weights
    with FaceRenderer(base, size=64) as r:
        a = r.render(w)
    with FaceRenderer(rig, size=64) as r:
        b = r.render(w)
    assert np.isfinite(b).all() and np.abs(a - b).max() > 0.05
    # the face fills the frame the same way: the coverage of the head differs by a few per cent at most
    cover_a, cover_b = (np.abs(x[..., :3] - x[0, 0, :3]).sum(-1) > 0.02 for x in (a, b))
    assert abs(cover_a.mean() - cover_b.mean()) < 0.06


# -- CLI ---------------------------------------------------------------------------------------------------------

def test_cli_identities_list(capsys):
    assert main(["identities", "list"]) == 0
    out = capsys.readouterr().out
    for name in identity_names():
        assert name in out
    assert "0.80/0.10/0.10" in out and "female" in out
    assert main(["identities", "list", "--modifiers"]) == 0
    assert "nose-scale-horiz" in capsys.readouterr().out


def test_cli_unknown_identity_exits_2(tmp_path, capsys):
    assert main(["render", "--identity", "nobody", "--size", "32", "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "unknown identity 'nobody'" in err and "m-old-c" in err
    assert not (tmp_path / "x.png").exists()


def test_cli_render_and_mesh_with_an_identity(tmp_path):
    out = tmp_path / "x.png"
    assert main(["render", "--identity", "f-young-a", "--calibrate-intensity", "-e", "fear", "--size", "48",
                 "--samples", "0", "--sidecar", "-o", str(out)]) == 0
    record = json.loads(out.with_name("x.png.json").read_text())
    assert record["rig"]["source"].endswith("#identity=f-young-a")
    assert record["rig"]["version"] == identity_rig(FaceRig.default(), "f-young-a").version
    assert set(record["face"]["intensity_calibration"]["factors"]) >= {"1", "2", "4", "5"}
    assert main(["mesh", "--identity", "m-young-b", "-e", "anger", "-o", str(tmp_path / "m.obj")]) == 0
    assert (tmp_path / "m.obj").stat().st_size > 0


def test_calibrating_the_base_keeps_its_face(base):
    assert identity_rig(base, BASE) is base
    assert set(calibration_factors(base, BASE).factors.values()) == {1.0}
