"""The eyes, lids, lashes and the mouth's inside as rendered (real Mesa llvmpipe): no gap between lid and eyeball,
lashes that follow the lids, closed lips that hide the mouth, open mouths that show teeth, tongue and dark."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from stimuli import FaceSpec, resolve
from stimuli.colour.cielab import delta_e_2000, linear_srgb_to_lab
from stimuli.picture.image import render_pixels
from stimuli.picture.options import RenderOptions
from stimuli.render.parts import PART_NAMES, DrawOrder, EyeOpenings
from stimuli.rig.lashes import LASH_GROUPS

P = {name: i for i, name in enumerate(PART_NAMES)}
VIEWS = ("frontal", "three-quarter-left", "profile-left")
SIZE = 512


def _weights(rig, *aus):
    return resolve(FaceSpec.parse(aus=list(aus)), rig).shape_weights


@pytest.fixture(scope="module")
def parts(rig):
    """A 512 px renderer's part pass (its own EGL context, shared by this module's tests)."""
    from stimuli.render.renderer import FaceRenderer

    with FaceRenderer(rig, size=SIZE, samples=0) as r:
        yield r


@pytest.mark.parametrize("au", ["5", "7", "43", "45"])
def test_lids_lashes_and_eyes_leave_no_gap(parts, rig, au):
    """AU 5, 7, 43 and 45 at weights 0, 0.5 and 1, frontal, three-quarter-left and profile-left, 512 px: no pixel
    shows the eye socket's inside (skin inside an eyeball's sphere, what a gap between lid and eyeball shows) and
    no background shows through the face (lashes may stand out over the background)."""
    for weight in (0.0, 0.5, 1.0):
        w = _weights(rig, f"{au}:{weight}") if weight else _weights(rig)
        for view in VIEWS:
            ids = parts.render_parts(w, view=view)
            assert (ids == P["socket"]).sum() == 0, (au, weight, view)
            # background not connected to the frame's edge (through background or lashes) is a hole
            label, n = ndimage.label(np.isin(ids, [P["background"], P["lash"]]))
            edge = np.unique(np.concatenate([label[0], label[-1], label[:, 0], label[:, -1]]))
            holes = np.setdiff1d(np.unique(label[ids == P["background"]]), edge)
            assert not len(holes), (au, weight, view, [int((label == k).sum()) for k in holes])


def test_the_lids_open_and_close_over_the_eyes(rig):
    """EyeOpenings: AU5 raises the upper lid over the eyeball's front, AU7 raises the lower one, AU43 closes them."""
    eyes = EyeOpenings(rig)
    mid = len(eyes.azimuths) // 2

    def opening(*aus):
        from stimuli.blend.interpolation import blend

        return eyes(blend(rig, _weights(rig, *aus)))[:, mid - 1:mid + 1].mean(axis=1)  # (eye, upper/lower)

    rest, wide, tight, closed = opening(), opening("5E"), opening("7E"), opening("43E")
    assert (wide[:, 0] > rest[:, 0] + 0.1).all()
    assert (tight[:, 1] > rest[:, 1] + 0.1).all()
    assert (rest[:, 0] - rest[:, 1] > 0.4).all()
    assert (closed[:, 0] - closed[:, 1] < 0.12).all()


def test_lashes_are_dark_strands_that_follow_the_lids(parts, rig):
    """The lash cards are drawn (dark, where a lash covers most of a pixel) along both lids, and they move with
    the lids: at AU45 the upper lashes lie well below where they stand at rest."""
    face = resolve(FaceSpec(), rig)
    ids = parts.render_parts(face.shape_weights)
    lash = ids == P["lash"]
    assert 40 < lash.sum() < 2000  # strands with gaps: a band of solid lash would be several thousand pixels
    img, _ = render_pixels(face, RenderOptions(size=SIZE), parts)
    lab = linear_srgb_to_lab(img[lash][:, :3].astype(np.float64))
    assert np.median(lab[:, 0]) < 35.0
    skin = linear_srgb_to_lab(img[ids == P["skin"]][:, :3].astype(np.float64))
    assert np.median(lab[:, 0]) < np.median(skin[:, 0]) - 25.0
    upper = rig.material_mask("lash") & (rig.neutral[:, 1] > rig.landmarks["eye_l"][1] + 0.01)
    from stimuli.blend.interpolation import blend

    closed = blend(rig, _weights(rig, "45E"))
    assert (rig.neutral[upper, 1] - closed[upper, 1]).mean() > 0.05


def test_every_lid_moving_target_moves_its_lashes(rig):
    """A target that moves the lid margins moves the lash cards (their own moves or ones derived from the lid)."""
    lash = rig.material_mask("lash")
    assert lash.sum() == 250 and {g.split("-")[1] for g in LASH_GROUPS} == {"l", "r"}
    for name in ("eyeBlinkLeft", "eyeWideLeft", "eyeSquintLeft", "mh/eye-left-closure", "mh/eye-left-opened-up",
                 "mh/eye-left-slit", "browInnerUp", "mh/eyebrows-left-up"):
        d = np.linalg.norm(rig.deltas[rig.target_index(name)], axis=1)
        assert d[lash].max() > 0.0009, name
    derived = rig.provenance["derived_lash_moves"]
    assert {"browInnerUp", "mh/eyebrows-left-up", "eyeBlinkLeft", "mh/eye-left-closure"} <= set(derived)
    assert all(d["largest_move"] < 0.2 and d["why"] for d in derived.values())


def test_lashes_are_sorted_farthest_first(rig):
    order = DrawOrder(rig)
    view = np.eye(4)
    tri = order.lashes_sorted(rig.neutral, view)
    depth = rig.neutral[tri].mean(axis=1)[:, 2]
    assert len(tri) == order.lashes[1] > 0 and (np.diff(depth) >= 0).all()  # -z is far: ascending z first
    assert order.skin[0] == 0 and order.parts[0] == order.eyes[0] == order.skin[1]
    assert order.mouth[0] == sum(order.eyes) and order.lashes[0] == sum(order.mouth) == sum(order.parts)


def test_lashes_leave_the_skin_regions_measured_colour(parts, rig):
    """The measured CIELAB of every skin region changes by under 1 CIEDE2000 with the lashes drawn against the
    same frame without them (the region pass leaves what a lash covers out; elsewhere it is the skin's)."""
    w = _weights(rig)
    for view in ("frontal", "three-quarter-left"):
        parts.render(w, view=view, measure=True)
        with_lashes = parts.last_measurement.regions
        keep = parts.order.lashes
        parts.order.lashes = (keep[0], 0)
        try:
            parts.render(w, view=view, measure=True)
        finally:
            parts.order.lashes = keep
        without = parts.last_measurement.regions
        for name, region in with_lashes.items():
            if name == "eyes":
                continue
            de = float(np.atleast_1d(delta_e_2000(np.asarray(region.lab), np.asarray(without[name].lab)))[0])
            assert de < 1.0, (view, name, de)


@pytest.mark.parametrize("aus", [(), ("17E",), ("4E", "7E"), ("1E", "2E", "5E"), ("15C",), ("43E",)])
def test_closed_lips_hide_the_mouth(parts, rig, aus):
    """Lips closed (at rest and in actions that keep them so), three views, 512 px: no tooth or tongue pixel, and
    the mouth's inside only as the lip line (under 0.05 % of the frame). (AU12 and AU23 leave a few
    pixels of the back teeth, in the dark, at a mouth corner, and AU9 a few of the incisors: their targets part the
    lips a little.)"""
    w = _weights(rig, *aus)
    for view in VIEWS:
        ids = parts.render_parts(w, view=view)
        assert (ids == P["teeth"]).sum() == 0 and (ids == P["tongue"]).sum() == 0, (aus, view)
        assert (ids == P["mouth"]).mean() < 0.0005, (aus, view, int((ids == P["mouth"]).sum()))


@pytest.mark.parametrize("au", ["26E", "27E"])
def test_open_mouths_show_incisors_tongue_and_dark(parts, rig, au):
    """Jaw drop and mouth stretch, frontal, 512 px: the upper and the lower incisors show as enamel-coloured bands
    across the middle third of the mouth (not crescents at the corners only), the oral cavity is dark, and the
    tongue lies below the dark."""
    face = resolve(FaceSpec.parse(aus=[au]), rig)
    img, _ = render_pixels(face, RenderOptions(size=SIZE), parts)
    ids = parts.render_parts(face.shape_weights)
    inside = np.isin(ids, [P["teeth"], P["tongue"], P["mouth"]])
    ys, xs = np.nonzero(inside)
    cx, cy, half = np.median(xs), (ys.min() + ys.max()) / 2, (xs.max() - xs.min()) / 2
    ty, tx = np.nonzero(ids == P["teeth"])
    central = np.abs(tx - cx) < half / 3
    assert (central & (ty < cy)).sum() > 25 and (central & (ty > cy)).sum() > 25, au
    # each band spans most of the middle third, column by column
    for band in (ty < cy, ty > cy):
        cols = np.unique(tx[central & band])
        assert len(cols) > 0.6 * (2 * half / 3), (au, len(cols))
    lab = linear_srgb_to_lab(img[ty[central], tx[central], :3].astype(np.float64))
    L, a, b = np.median(lab, axis=0)
    assert 50 < L < 95 and abs(a) < 6 and 0 < b < 20, (au, L, a, b)
    cavity = linear_srgb_to_lab(img[ids == P["mouth"]][:, :3].astype(np.float64))
    assert np.median(cavity[:, 0]) < 20, au
    tongue_y, cavity_y = np.nonzero(ids == P["tongue"])[0], np.nonzero(ids == P["mouth"])[0]
    assert len(tongue_y) > 100 and np.median(tongue_y) > np.median(cavity_y), au


def test_incisors_are_separate_teeth(parts, rig):
    """Lips parted and the upper lip raised (AU10+25), frontal, 512 px: along a row through the upper incisors the
    enamel's luminance dips at the gaps between the teeth, at least three times (the midline and either side of
    the central incisors)."""
    face = resolve(FaceSpec.parse(aus=["10E", "25E"]), rig)
    img, _ = render_pixels(face, RenderOptions(size=SIZE), parts)
    ids = parts.render_parts(face.shape_weights)
    ty, tx = np.nonzero(ids == P["teeth"])
    row = int(np.percentile(ty, 20))
    cols = np.flatnonzero(ids[row] == P["teeth"])
    cols = cols[np.abs(cols - np.median(cols)) < 0.4 * (cols.max() - cols.min())]
    luma = img[row, cols, :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    local = ndimage.median_filter(luma, 9)
    dips = luma < 0.85 * local
    runs = np.flatnonzero(np.diff(np.r_[0, dips.astype(int)]) == 1)
    assert len(runs) >= 3, (len(runs), np.round(luma, 2).tolist())
