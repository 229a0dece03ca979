"""Each action unit shows what the FACS manual says it shows, where it says, and only on its side.

The expected regions come from ``stimuli/facs/data/appearance.toml`` (the manual's appearance changes, written
down per AU). Pixels are read from real 512 px frontal renders (the picture path of ``facsim render``): a pixel
"changed" when a channel differs from the neutral face's by more than 10 sRGB code values. A region's pixels are
those of the neutral mesh's vertices with that region's weight above one half, projected into the frame and
closed into a patch.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from stimuli import FaceSpec, resolve
from stimuli.facs import AUMapping
from stimuli.facs.appearance import appearance, appearance_codes, appearance_sources
from stimuli.facs.au_table import AU_TABLE
from stimuli.output.colour_encoding import encode
from stimuli.picture.image import render_pixels
from stimuli.picture.options import RenderOptions

SIZE = 512
CHANGED = 10  # sRGB code values
MIDLINE_PX = 16  # the band around the face's midline that laterality leaves out (about 7 mm at 512 px)


@pytest.fixture(scope="module")
def frames(rig, gl_ctx):
    """Render AUs at E on demand (one renderer for the module); also the region masks and the midline column."""
    from stimuli.render.renderer import FaceRenderer

    r = FaceRenderer(rig, size=SIZE, ctx=gl_ctx)
    options = RenderOptions(size=SIZE)

    def render(tokens=()):
        img, _ = render_pixels(resolve(FaceSpec.parse(aus=tokens), rig), options, r)
        return encode(img, "uint8")[..., :3].astype(np.int16)

    m = r.camera.proj @ r.camera.view @ r.model_matrix("frontal")
    clip = np.c_[rig.neutral, np.ones(rig.n_vertices)] @ m.T
    px = ((clip[:, 0] / clip[:, 3] + 1) / 2 * SIZE).astype(int)
    py = ((1 - clip[:, 1] / clip[:, 3]) / 2 * SIZE).astype(int)
    inside = (px >= 0) & (px < SIZE) & (py >= 0) & (py < SIZE) & rig.material_mask("skin")
    masks = {}
    for name in rig.region_names:
        mask = np.zeros((SIZE, SIZE), bool)
        sel = inside & (rig.region(name) > 0.5)
        mask[py[sel], px[sel]] = True
        masks[name] = ndimage.binary_closing(ndimage.binary_dilation(mask, iterations=5), iterations=4)
    # the eyes region is the eyeballs: the patch between the lids
    masks["eyes"] = ndimage.binary_dilation(masks["upper_lids"] | masks["lower_lids"], iterations=2)
    centre = m @ np.array([0.0, float(rig.landmarks["nose_tip"][1]), 1.5, 1.0])
    midline = (centre[0] / centre[3] + 1) / 2 * SIZE
    yield {"render": render, "neutral": render(), "masks": masks, "midline": midline}
    r.close()


def _shown_codes(rig):
    mapping = AUMapping.for_rig(rig)
    return [c for c in appearance_codes() if c in mapping.supported_codes() and mapping.entry(c).pose is None]


def test_every_au_the_default_head_shows_is_described(rig):
    mapping = AUMapping.for_rig(rig)
    shown = {c for c in mapping.supported_codes() if mapping.entry(c).pose is None and AU_TABLE[c].kind != "eye"}
    # every main facial AU and eyelid code the head shows is written down (the descriptors 19, 29, 30, 32-34
    # name the action itself)
    main = {c for c in shown if AU_TABLE[c].kind in ("main", "misc")}
    assert main <= set(appearance_codes()), sorted(main - set(appearance_codes()))
    sources = appearance_sources()
    for code in appearance_codes():
        a = appearance(code)
        assert a.name == AU_TABLE[code].name
        assert a.changes and all(c.split(":")[0] in ("movement", "shape", "bulges", "wrinkles") for c in a.changes)
        assert set(a.regions) <= set(rig.region_names) | {"eyes"}, (code, a.regions)
        for key in [k for k in sources if k in a.magnitude]:
            assert sources[key]


@pytest.mark.parametrize("code", [1, 2, 4, 5, 6, 7, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 22, 23, 24, 25, 26,
                                  27, 28, 39, 41, 42, 43, 44, 45])
def test_each_au_changes_its_own_regions_and_little_elsewhere(frames, code):
    """At E: at least 3 % of the AU's own regions' pixels change, and the pixels that change away from those
    regions (beyond 8 px of them) are fewer than those that change in them."""
    a = appearance(code)
    changed = np.abs(frames["render"]((f"{code}E",)) - frames["neutral"]).max(axis=-1) > CHANGED
    own = np.zeros((SIZE, SIZE), bool)
    for region in a.regions:
        own |= frames["masks"][region]
    near = ndimage.binary_dilation(own, iterations=8)
    in_own, away = int((changed & own).sum()), int((changed & ~near).sum())
    assert in_own >= 0.03 * own.sum(), f"AU{code} {a.name} barely changes {a.regions}: {in_own} of {own.sum()} px"
    assert away <= in_own, f"AU{code} {a.name} changes more away from {a.regions} ({away} px) than in them ({in_own})"


def _lateral_codes():
    return [1, 2, 4, 5, 6, 7, 9, 10, 11, 12, 14, 15, 16, 20, 38, 41, 42, 43, 44]


@pytest.mark.parametrize("code", _lateral_codes())
def test_a_one_sided_au_stays_on_its_side(frames, code):
    """L and R at E: beyond the midline band, the other half of the face changes by at most 15 % of the pixels
    the AU changes on its own half."""
    cols = np.arange(SIZE)
    subject_left = cols > frames["midline"] + MIDLINE_PX  # the subject's left is on the image's right
    subject_right = cols < frames["midline"] - MIDLINE_PX
    for side, own, other in (("L", subject_left, subject_right), ("R", subject_right, subject_left)):
        changed = np.abs(frames["render"]((f"{side}{code}E",)) - frames["neutral"]).max(axis=-1) > CHANGED
        n_own, n_other = int(changed[:, own].sum()), int(changed[:, other].sum())
        assert n_own > 50, f"{side}{code} changes almost nothing on its own side ({n_own} px)"
        assert n_other <= 0.15 * n_own, f"{side}{code}: {n_other} px on the other side against {n_own} on its own"
