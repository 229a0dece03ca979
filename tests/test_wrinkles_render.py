"""Expression wrinkles in rendered pictures: nothing without weights, each fold where FACS 2002 puts it and
growing with its weight, the same in previews, recorded in every picture, absent (and said so) on rigs
without maps."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stimuli import FaceSpec, RenderOptions, render_image, resolve
from stimuli.facs.wrinkles import load_wrinkles
from stimuli.output import read_image
from stimuli.picture.image import render_pixels, render_preview_pixels
from stimuli.picture.wrinkles import face_wrinkles, rig_age_years

FOLDS = load_wrinkles()


def _landmark_px(r, rig, name, view="frontal"):
    """Image (column, row) of a rest-pose landmark."""
    p = np.append(rig.landmarks[name], 1.0)
    clip = r.camera.proj @ r.camera.view @ r.model_matrix(view) @ p
    ndc = clip[:3] / clip[3]
    return (ndc[0] + 1) / 2 * r.size, (1 - ndc[1]) / 2 * r.size


def test_no_weights_no_change(make_renderer, rig):
    """Zero weights leave every pixel as a renderer that never heard of wrinkles draws it, to the bit."""
    w = resolve(FaceSpec.parse(aus=["4E", "12E"]), rig).shape_weights
    plain = make_renderer(size=128).render(w)
    r = make_renderer(size=128)
    r.set_wrinkles({name: (0.0, 0.0) for name in FOLDS.names})
    np.testing.assert_array_equal(r.render(w), plain)
    r.set_wrinkles(None)
    np.testing.assert_array_equal(r.render(w), plain)


# each fold at full weight changes the picture around the point FACS 2002 names (landmark, offset in units of
# the eye distance in the image, columns then rows), and little elsewhere
SITES = {
    "glabellar_furrows": ("brow_mid", (0.0, 0.05)),
    "forehead_lines_medial": ("brow_mid", (0.0, -0.45)),
    "crows_feet": ("eye_l", (0.4, 0.0)),
    "nose_wrinkles": ("eye_mid", (0.0, 0.1)),
    "nasolabial_furrow": ("nose_tip", (0.3, 0.35)),
    "chin_wrinkling": ("chin", (0.0, -0.1)),
    "dimple": ("lip_seam", (0.48, 0.0)),
}


@pytest.mark.parametrize("name", list(SITES))
def test_each_fold_shows_where_facs_places_it(make_renderer, rig, name):
    r = make_renderer(size=256)
    w = np.zeros(rig.n_targets, np.float32)
    base = r.render(w)
    r.set_wrinkles({name: (1.0, 1.0)})
    img = r.render(w)
    change = np.abs(img - base)[..., :3].max(axis=2)
    assert change.max() > 0.02, name
    rows, cols = np.nonzero(change > 0.25 * change.max())
    eye_l, eye_r = (np.array(_landmark_px(r, rig, k)) for k in ("eye_l", "eye_r"))
    d = np.linalg.norm(eye_l - eye_r)
    mark, (dx, dy) = SITES[name]
    target = np.array(_landmark_px(r, rig, mark)) + np.array([dx, dy]) * d
    # the subject's left (+x) is on the image's right; a bilateral fold changes both sides alike
    near = np.hypot(np.abs(cols - r.size / 2) - abs(target[0] - r.size / 2), rows - target[1]) < 0.45 * d
    assert near.mean() > 0.6, (name, near.mean())


def test_a_fold_grows_with_its_weight_and_keeps_its_side(make_renderer, rig):
    r = make_renderer(size=192)
    w = np.zeros(rig.n_targets, np.float32)
    base = r.render(w)
    amounts = []
    for a in (0.25, 0.5, 1.0):
        r.set_wrinkles({"crows_feet": (a, a)})
        amounts.append(np.abs(r.render(w) - base)[..., :3].sum())
    assert amounts[0] > 0 and amounts[0] < amounts[1] < amounts[2]
    r.set_wrinkles({"crows_feet": (1.0, 0.0)})  # the subject's left only: the image's right half
    change = np.abs(r.render(w) - base)[..., :3].max(axis=2)
    assert change[:, :96].max() == 0.0 and change[:, 96:].max() > 0.02


def test_pictures_draw_and_record_the_faces_wrinkles(tmp_path, rig):
    face = resolve(FaceSpec.parse(aus=["4E", "R6C"]), rig)
    expected = face_wrinkles(face, rig)
    assert expected["glabellar_furrows"] == (1.0, 1.0) and expected["crows_feet"][0] == 0.0
    record = render_image(face, tmp_path / "x.png", RenderOptions(size=64))
    wr = record["render"]["wrinkles"]
    assert wr["maps"]["version"] and wr["age_years"] == 25.0
    assert wr["weights"]["glabellar_furrows"] == [1.0, 1.0]
    assert wr["weights"]["crows_feet"] == [0.0, pytest.approx(face.au_weights[(6, "R")])] and \
        face.au_weights[(6, "R")] > 0
    assert wr["weights"]["nasolabial_static"] == [0.25, 0.25]  # the static fold of a 25-year-old
    assert "dimple" not in wr["weights"]  # only non-zero folds are listed
    _, meta = read_image(tmp_path / "x.png")
    assert meta["render"]["wrinkles"] == wr


def test_identities_age_their_folds(rig):
    from stimuli.identity import identity_rig

    old = identity_rig(rig, "m-old-c")
    assert rig_age_years(old) > 60
    w = face_wrinkles(None, old)
    assert w["age_lines"][0] > 0.5 and w["nasolabial_static"][0] > face_wrinkles(None, rig)["nasolabial_static"][0]


def test_the_preview_draws_the_same_wrinkles(make_renderer, rig):
    """render_preview_pixels sets the face's wrinkles as render_pixels does: a frown's preview is its unsampled
    picture within one code value."""
    from stimuli.output.colour_encoding import encode

    face = resolve(FaceSpec.parse(aus=["4E", "9E"]), rig)
    opts = RenderOptions(size=96, samples=0)
    r = make_renderer(size=96, samples=0)
    exact = encode(render_pixels(face, opts, r)[0], "uint8")
    preview = render_preview_pixels(face, opts, r)
    assert np.abs(preview.astype(int) - exact.astype(int)).max() <= 1
    plain = make_renderer(size=96, samples=0)
    plain.set_appearance(r.appearance)
    assert np.abs(plain.render_preview(face.shape_weights).astype(int) - preview.astype(int)).max() > 8


def test_a_rig_without_maps_is_drawn_without_wrinkles_and_says_so(tmp_path, make_renderer, rig):
    other = dataclasses.replace(rig, neutral=rig.neutral * np.float32(1.001))
    r = make_renderer(size=64, rig=other)
    assert r.wrinkle_maps is None
    face = resolve(FaceSpec.parse(aus=["4E"]), other)
    w = face.shape_weights
    before = r.render(w)
    r.set_wrinkles(face_wrinkles(face, other))
    np.testing.assert_array_equal(r.render(w), before)
    record = render_image(face, tmp_path / "o.png", RenderOptions(size=64), renderer=r)
    assert record["render"]["wrinkles"]["maps"] is None
    assert "no wrinkle maps" in record["render"]["wrinkles"]["note"]
    assert record["render"]["wrinkles"]["weights"]["glabellar_furrows"] == [1.0, 1.0]


def test_bad_wrinkle_weights_are_refused(make_renderer):
    from stimuli.errors import UnknownNameError

    r = make_renderer()
    with pytest.raises(UnknownNameError, match="wrinkle fold"):
        r.set_wrinkles({"frown": (1.0, 1.0)})
    with pytest.raises(ValueError, match="0..1"):
        r.set_wrinkles({"dimple": (1.5, 0.0)})
    with pytest.raises(ValueError, match="pair"):
        r.set_wrinkles({"dimple": 0.5})
