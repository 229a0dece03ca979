"""The FACS mapping seen on the mesh: bilateral AUs are mirror-symmetric, unilateral ones stay on their side."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from stimuli import FaceSpec, blend, resolve
from stimuli.facs import AUMapping, au_info

MAPPING = AUMapping.default()
FLIP = np.array([-1.0, 1.0, 1.0], np.float32)
# AUs that are lateral by direction, not by place: both sides move (eyes and jaw turn one way)
DIRECTIONAL = {30, 61, 62, 65, 66}
# measured asymmetry of the source targets themselves (as a fraction of the largest move): faceunits01's
# mouthFunnel is not mirror-symmetric; MakeHuman's left and right inner-brow units differ at one vertex
SOURCE_ASYMMETRY = {22: 0.25}
SIDE_ASYMMETRY = {1: 0.12}


def _displacement(rig, token):
    return blend(rig, resolve(FaceSpec.parse(aus=(token,)), rig).shape_weights) - rig.neutral


@pytest.fixture(scope="module")
def mirror(rig):
    dist, index = cKDTree(rig.neutral).query(rig.neutral * FLIP)
    assert dist.max() < 1e-5, "the neutral head is not mirror-symmetric; the test's premise fails"
    return index


FACIAL_BILATERAL = [c for c in MAPPING.supported_codes()
                    if c < 51 and c not in DIRECTIONAL and au_info(c).laterality != "required"]
LATERAL = [c for c in MAPPING.supported_codes() if au_info(c).lateral and c not in DIRECTIONAL
           and c < 51 and MAPPING.entry(c).left]


@pytest.mark.parametrize("code", FACIAL_BILATERAL)
def test_bilateral_aus_are_mirror_symmetric(rig, mirror, code):
    d = _displacement(rig, f"{code}E")
    scale = np.abs(d).max()
    assert scale > 0.01, f"AU{code} at E moves the face by only {scale:.4f} units"
    asym = np.abs(d - d[mirror] * FLIP).max() / scale
    assert asym <= SOURCE_ASYMMETRY.get(code, 0.10), f"AU{code}: asymmetry {asym:.3f} of its largest move"


@pytest.mark.parametrize("code", LATERAL)
def test_unilateral_aus_are_mirror_images(rig, mirror, code):
    left = _displacement(rig, f"L{code}E")
    right = _displacement(rig, f"R{code}E")
    assert np.abs(left).max() > 0.005
    np.testing.assert_allclose(left, right[mirror] * FLIP, atol=SIDE_ASYMMETRY.get(code, 0.1) * np.abs(left).max())


@pytest.mark.parametrize("code", LATERAL)
def test_unilateral_aus_stay_on_their_side_in_the_picture(make_renderer, rig, code):
    """What a viewer sees: the change a unilateral AU makes lies (almost) all on its own half of the face.

    Measured on the image, not the mesh: several source targets also move hidden vertices of the other side
    (eyeBlinkLeft moves the right eye socket's inside by 0.05 units), and lips and nose are continuous across
    the midline, so a lower-lip depressor on one side drags the midline too.
    """
    r = make_renderer(size=128)
    neutral = r.render(np.zeros(rig.n_targets, np.float32))
    far = 12  # px from the image's midline: about 2.5 cm on the face
    cols = np.arange(128) - 63.5
    for side in ("L", "R"):
        change = np.abs(r.render(resolve(FaceSpec.parse(aus=(f"{side}{code}E",)), rig).shape_weights) - neutral)
        change = change[..., :3].max(axis=2).sum(axis=0)
        assert change.sum() > 0.5, f"{side}{code}E changes almost nothing"
        # frontal view: the subject's left is the image's right
        sign = 1 if side == "L" else -1
        centroid = (change * cols).sum() / change.sum() * sign
        other = change[cols * sign < -far].sum() / change.sum()
        assert centroid > 1, f"{side}{code}E: the change is centred {centroid:.1f} px toward its side"
        assert other <= 0.10, f"{side}{code}E: {other:.0%} of the change lies on the far side of the face"
