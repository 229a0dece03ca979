"""Skin and tints in rendered pictures: calibration, locality, monotonicity, coupling, measured colour."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli import FaceSpec, RenderOptions, render_image, resolve
from stimuli.picture.look import _region_weights, calibrate_skin, resolve_look
from stimuli.colour import SKIN_PRESETS
from stimuli.colour.cielab import delta_e_2000, lab_to_linear_srgb
from stimuli.output import read_image


def _measure(make_renderer, rig, skin, tints=(), expression=None, size=256, view="frontal", light="neutral"):
    face = resolve(FaceSpec.parse(expression=expression), rig)
    look = resolve_look(skin, tints, rig, face)
    r = make_renderer(size=size)
    r.set_appearance(look.appearance)
    r.set_tints(look.tints)
    img = r.render(face.shape_weights, view=view, light=light, measure=True)
    return img, r.last_measurement.regions, look


def _random_skins(n, seed=11):
    """Random in-gamut skin-like CIELAB targets (L* 35-75, a* 5-18, b* 10-22)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        lab = np.array([rng.uniform(35, 75), rng.uniform(5, 18), rng.uniform(10, 22)])
        rgb = lab_to_linear_srgb(lab)
        if (rgb > 0.005).all() and (rgb < 0.995).all():
            out.append(lab)
    return out


@pytest.mark.parametrize("target", [p.lab for p in SKIN_PRESETS.values()] + _random_skins(8),
                         ids=list(SKIN_PRESETS) + [f"random{i}" for i in range(8)])
def test_calibrated_skin_is_seen_as_requested(make_renderer, rig, target):
    """Frontal, neutral light, 256 px with 4x MSAA (not the calibration's size or sampling): each matte patch
    (forehead, cheeks) shows the requested colour within CIEDE2000 2.0."""
    skin = "L={:.3f},a={:.3f},b={:.3f}".format(*target)
    _, regions, look = _measure(make_renderer, rig, skin)
    assert not look.record["calibration"]["clipped"]
    for patch in ("forehead", "cheeks"):
        de = float(np.atleast_1d(delta_e_2000(np.asarray(regions[patch].lab), np.asarray(target)))[0])
        assert de <= 2.0, f"{patch}: CIEDE2000 {de:.2f} from {np.round(target, 2)}"


@pytest.mark.parametrize("preset", list(SKIN_PRESETS))
def test_the_sclera_is_seen_near_its_colour_and_not_clipped(make_renderer, rig, preset):
    """Frontal and both three-quarter views, neutral light, 256 px: the sclera's pixels (those that change when
    the sclera is made black) have a 90th-percentile L* within 7 of the sclera's stated CIELAB, and at most 5 %
    of them reach white in any channel (the cornea's catchlight may). Taken as an albedo, as it once was, the
    sclera was seen at L* 94-100 and clipped on 10-53 % of its pixels."""
    from stimuli.colour import surface_labs
    from stimuli.colour.cielab import linear_srgb_to_lab
    from stimuli.render.appearance import Appearance

    look = resolve_look(f"preset:{preset}", (), rig)
    stated = surface_labs(SKIN_PRESETS[preset].lab)["sclera"][0]
    black = Appearance(**{**look.appearance.as_dict(), "sclera": (0.0, 0.0, 0.0)})
    w = resolve(FaceSpec(), rig).shape_weights
    r = make_renderer(size=256)
    for view in ("frontal", "three-quarter-left", "three-quarter-right"):
        r.set_appearance(black)
        without = r.render(w, view=view)[..., :3]
        r.set_appearance(look.appearance)
        img = r.render(w, view=view)[..., :3]
        sclera = (img - without).max(axis=2) > 0.02
        assert sclera.sum() > 30, view
        seen = linear_srgb_to_lab(np.clip(img[sclera], 0.0, None))[:, 0]
        assert abs(np.percentile(seen, 90) - stated) <= 7.0, (view, np.percentile(seen, 90), stated)
        assert (img[sclera].max(axis=1) >= 1.0).mean() <= 0.05, view


def test_every_surface_colour_is_corrected_like_the_skin(rig):
    """Lips, lids, brows and sclera: their derived colours are colours to be seen, turned into albedos by the
    skin calibration's per-channel gain."""
    from stimuli.colour import surface_colours

    look = resolve_look("preset:ita-tan", (), rig)
    target = SKIN_PRESETS["ita-tan"].lab
    gain = np.asarray(look.appearance.skin) / np.asarray(lab_to_linear_srgb(target))
    surfaces = surface_colours(target)
    ap = look.appearance
    for name, albedo in (("lips", ap.lip), ("upper_lids", ap.lid), ("brows", ap.brow), ("sclera", ap.sclera)):
        np.testing.assert_allclose(albedo, np.clip(np.asarray(surfaces[name]) * gain, 0, 1), rtol=1e-5, err_msg=name)


def test_unreachable_or_out_of_gamut_skin_is_refused():
    from stimuli.picture.look import CalibrationError
    from stimuli.errors import FacsimError

    with pytest.raises(CalibrationError, match="outside the sRGB gamut"):
        calibrate_skin([50.0, 90.0, -60.0])
    with pytest.raises(FacsimError):
        resolve_look("L=40,a=-20,b=5")  # not a skin colour


def test_tint_is_local_to_its_falloff(make_renderer, rig):
    plain, regions0, _ = _measure(make_renderer, rig, "preset:ita-light")
    tinted, regions1, look = _measure(make_renderer, rig, "preset:ita-light", ("cheeks:da=+10",))
    weights = _region_weights(rig, ("cheeks",))
    assert weights[rig.region("forehead") > 0.5].max() == 0.0  # outside the falloff: exactly 0
    assert regions1["forehead"].lab == regions0["forehead"].lab
    changed = np.abs(tinted - plain)[..., :3].max(axis=2) > 1e-6
    rows = np.nonzero(changed.any(axis=1))[0]
    # only the middle of the face changes: nothing above the eyes (the top third of the frame)
    assert rows.min() > tinted.shape[0] * 0.4
    assert regions1["cheeks"].lab[1] > regions0["cheeks"].lab[1] + 5
    assert regions1["cheeks"].delta_e00 > 3 and regions1["forehead"].delta_e00 == 0.0
    assert regions1["cheeks"].lab_untinted == pytest.approx(regions0["cheeks"].lab, abs=0.05)


@pytest.mark.parametrize("tint", ["face:dL=-6", "fear-pallor:1"])
def test_untinted_colour_of_every_region_matches_an_untinted_render(make_renderer, rig, tint):
    """A tinted frame's recorded colour without the tint (its colour less what the region pass says the tints
    added, shaded per vertex with the brow hair's share per pixel) against the same face rendered untinted:
    every region within 0.3 in L*, a* and b*, under a tint that reaches all of them (most come within 0.1)."""
    _, plain, _ = _measure(make_renderer, rig, "preset:ita-light", expression="anger")
    _, tinted, _ = _measure(make_renderer, rig, "preset:ita-light", (tint,), expression="anger")
    assert set(tinted) == set(plain)
    for name, region in tinted.items():
        if name != "eyes":
            assert region.delta_e00 > 0.2, name  # (the neck lies in the falloff: 0.35-0.7)
        np.testing.assert_allclose(region.lab_untinted, plain[name].lab, atol=0.3, err_msg=name)


@pytest.mark.parametrize("tint, sign", [("anger-flush", +1), ("embarrassment-blush", +1), ("fear-pallor", -1)])
def test_more_flush_more_red(make_renderer, rig, tint, sign):
    a_star = []
    for strength in (0.0, 0.3, 0.6, 1.0):
        _, regions, _ = _measure(make_renderer, rig, "preset:ita-intermediate", (f"{tint}:{strength}",), size=128)
        a_star.append(regions["cheeks"].lab[1])
    steps = np.diff(a_star) * sign
    assert (steps > 0.05).all(), f"{tint}: cheek a* over strength 0..1 = {np.round(a_star, 2)}"


def test_coupled_tint_follows_the_expression(rig):
    weak = resolve_look(None, ("anger-flush:1@expression",), rig, resolve(FaceSpec.parse(expression="anger:0.4"), rig))
    full = resolve_look(None, ("anger-flush:1@expression",), rig, resolve(FaceSpec.parse(expression="anger"), rig))
    neutral = resolve_look(None, ("anger-flush:1@expression",), rig, resolve(FaceSpec(), rig))
    assert weak.record["tints"][0]["strength_applied"] == pytest.approx(0.4)
    assert full.record["tints"][0]["strength_applied"] == pytest.approx(1.0)
    assert neutral.record["tints"][0]["strength_applied"] == 0.0
    assert np.abs(neutral.tints[0][1]).max() == 0.0


def test_measured_colour_is_in_the_image_metadata(tmp_path):
    out = tmp_path / "t.png"
    record = render_image(FaceSpec.parse(expression="anger"), out,
                          RenderOptions(size=96, skin="preset:ita-brown", tints=("anger-flush:0.7@expression",)),
                          sidecar=True)
    _, meta = read_image(out)
    assert meta == record
    colour = meta["colour"]
    assert colour["skin"]["request"] == "preset:ita-brown"
    assert colour["calibration"]["delta_e00"] <= 2.0
    assert colour["tints"][0]["strength_applied"] == pytest.approx(0.7)
    cheeks = colour["measured"]["regions"]["cheeks"]
    assert cheeks["delta_e00"] > 0 and len(cheeks["lab"]) == 3 and cheeks["pixels"] > 10
    assert meta["render"]["tints"] == ["anger-flush:0.7@expression"]


def test_every_region_is_measured(make_renderer, rig):
    _, regions, _ = _measure(make_renderer, rig, None)
    for name in ("brows", "upper_lids", "lower_lids", "lips", "cheeks", "forehead", "nose", "chin", "jaw", "face",
                 "eyes"):
        assert regions[name].pixels > 0, name
    # lips are redder than cheeks, brows darker than the forehead
    assert regions["lips"].lab[1] > regions["cheeks"].lab[1]
    assert regions["brows"].lab[0] < regions["forehead"].lab[0] - 5


@pytest.mark.parametrize("layout", ["flipped view", "contiguous", "both axes flipped", "fortran"])
@pytest.mark.parametrize("f, width", [(4, 64), (2, 64), (1, 64), (4, 66), (2, 63)])
def test_box_means_read_any_layout(layout, f, width):
    """The box means the measurement gathers straight from the pixels' memory equal a plain 2-D average (box rows
    read as one piece when the width is a multiple of the box, pixel by pixel when not)."""
    from stimuli.render.measure import _box_means

    rng = np.random.default_rng(5)
    raw = rng.random((64, width, 4), dtype=np.float32)
    image = {"flipped view": raw[::-1], "contiguous": raw, "both axes flipped": raw[::-1, ::-1],
             "fortran": np.asfortranarray(raw)}[layout]
    rows, cols = rng.integers(0, 64 // f, 200), rng.integers(0, width // f, 200)
    expect = np.stack([image[r * f:r * f + f, c * f:c * f + f].reshape(-1, 4).astype(np.float64).mean(axis=0)
                       for r, c in zip(rows, cols)])
    np.testing.assert_allclose(_box_means(image, rows, cols, f), expect, rtol=0, atol=1e-12)


@pytest.mark.parametrize("tinted", [False, True])
def test_measurement_equals_a_region_by_region_average(tinted):
    """measure_regions (sums per bit pattern, then per region) against the definition written out region by
    region: the interior boxes (not on a region's or the silhouette's edge) of each region, averaged in linear
    light, with and without the tints' added colour."""
    from stimuli.colour.cielab import linear_srgb_to_lab
    from stimuli.render.measure import EYE_BIT, measure_regions

    rng = np.random.default_rng(8)
    names = ("a", "b", "c")
    # blocky bits (so that interiors exist): 8 x 8 cells of random patterns, some of them eyes
    cells = rng.choice([0, 1, 2, 3, 5, 6, 1 << EYE_BIT], size=(8, 8))
    bits = np.kron(cells, np.ones((6, 6), int)).astype(np.uint16)[::-1]  # a flipped view, as the renderer's
    scale = 2
    image = rng.uniform(0.05, 0.9, (96, 96, 4)).astype(np.float32)
    image[..., 3] = 1.0
    image[:10, :10, 3] = 0.5  # a silhouette corner: its boxes are left out
    added = rng.uniform(-0.02, 0.05, (48, 48, 4)).astype(np.float32)[::-1] if tinted else None
    m = measure_regions(image, bits, added, scale, names)
    b = np.asarray(bits)
    # a box is interior when its 4 neighbours (those inside the array) carry the same bits: padding with the
    # edge's own values makes the missing neighbours agree
    p = np.pad(b, 1, mode="edge")
    inner = ((p[1:-1, 1:-1] == p[:-2, 1:-1]) & (p[1:-1, 1:-1] == p[2:, 1:-1])
             & (p[1:-1, 1:-1] == p[1:-1, :-2]) & (p[1:-1, 1:-1] == p[1:-1, 2:]))
    boxes = image.astype(np.float64).reshape(48, 2, 48, 2, 4).mean(axis=(1, 3))
    inner &= (b != 0) & (boxes[..., 3] >= 1.0)
    expected = {}
    for i, name in enumerate(list(names) + ["eyes"]):
        bit = EYE_BIT if name == "eyes" else i
        sel = inner & ((b >> bit) & 1).astype(bool)
        if sel.any():
            mean = boxes[sel][:, :3].mean(axis=0)
            base = mean - (np.asarray(added)[sel][:, :3].mean(axis=0) if tinted else 0.0)
            expected[name] = (int(sel.sum()) * scale * scale, mean, base)
    assert set(m.regions) == set(expected) and len(expected) == 4
    for name, (pixels, mean, base) in expected.items():
        got = m.regions[name]
        assert got.pixels == pixels, name
        np.testing.assert_allclose(got.linear_rgb, mean, rtol=1e-9, err_msg=name)
        np.testing.assert_allclose(got.lab, linear_srgb_to_lab(mean), atol=1e-9, err_msg=name)
        np.testing.assert_allclose(got.lab_untinted, linear_srgb_to_lab(np.clip(base, 0, None)), atol=1e-6,
                                   err_msg=name)
        assert (got.delta_e00 > 0) == tinted


def test_lean_and_tinted_region_passes_find_the_same_regions(make_renderer, rig):
    """Untinted frames use a lean region pass (region bits only); tinted ones the pass that also shades the
    tints' added colour: for the same frame both give the same bits, so a tint never moves a region."""
    face = resolve(FaceSpec.parse(expression="happiness"), rig)
    look = resolve_look("preset:ita-light", ("cheeks:da=+10",), rig, face)
    r = make_renderer(size=256)
    r.render(face.shape_weights, measure=True)
    with r.ctx:
        lean_bits, lean_added, _ = r._read_region_pass()
    assert lean_added is None
    r.set_tints(look.tints)
    r.render(face.shape_weights, measure=True)
    with r.ctx:
        bits, added, _ = r._read_region_pass()
    assert (bits != 0).mean() > 0.2
    np.testing.assert_array_equal(bits, lean_bits)
    assert added is not None and added[..., 0].max() > 0.0
