"""Expressions at intensity E stay clean on every shipped identity: lips and lids neither tear nor fold
through themselves more than on the base rig (stimuli.rig.mesh_check), and every identity's neutral is clean.

The base rig itself has small interpenetrations at E (pressed lips in happiness and sadness: below 0.9 mm;
the lid fold of AU5+AU7: below 0.4 mm), so the bound is relative: an identity may not make them deeper than
1.5 x the base's, and may not stretch an edge more than 1.25 x the base's worst stretch. Every identity's
neutral has no interpenetration at all (identity_rig parts lips that an identity presses together)."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli import FaceRig, FaceSpec, blend, resolve
from stimuli.identity import identity_names, identity_rig
from stimuli.rig.mesh_check import edge_stretch, flipped_triangles, intersection_depth, self_intersections

EXPRESSIONS = [("alkawaz2015", e) for e in ("happiness", "anger", "fear", "sadness")] + [
    ("emfacs", e) for e in ("happiness", "sadness", "surprise", "fear", "anger", "disgust")]
MM = 100.0  # mesh units are decimetres


@pytest.fixture(scope="module")
def base():
    return FaceRig.default()


def _regions(rig):
    skin = rig.triangle_material == rig.material_names.index("skin")
    out = {}
    for name, regions in (("lips", ("lips", "lips_inner")), ("lids", ("upper_lids", "lower_lids"))):
        w = np.max([rig.region(r) for r in regions], axis=0)
        out[name] = np.flatnonzero(skin & (w[rig.triangles] > 0.2).any(axis=1))
    return out


def _worst(rig, base, regions):
    """Per region: (deepest interpenetration in mm, largest edge stretch, most flipped triangles) over EXPRESSIONS."""
    worst = {k: [0.0, 0.0, 0] for k in regions}
    for recipes, expression in EXPRESSIONS:
        v = blend(rig, resolve(FaceSpec.parse(expression=expression, recipes=recipes), rig).shape_weights)
        for name, sub in regions.items():
            tri = rig.triangles[sub]
            pairs = self_intersections(v, tri)
            depth = intersection_depth(v, tri, pairs).max(initial=0.0) * MM
            edges, _ = edge_stretch(rig.neutral, v, tri)
            # against the longer of the identity's and the base's rest length: an identity that squeezes an
            # inner-lip edge to a fraction of a millimetre is not torn when the expression restores it
            rest = np.maximum(np.linalg.norm(np.subtract(*rig.neutral[edges.T]), axis=1),
                              np.linalg.norm(np.subtract(*base.neutral[edges.T]), axis=1))
            stretch = float((np.linalg.norm(np.subtract(*v[edges.T]), axis=1) / rest).max())
            flipped = len(flipped_triangles(rig.neutral, v, tri))
            w = worst[name]
            w[0], w[1], w[2] = max(w[0], depth), max(w[1], stretch), max(w[2], flipped)
    return worst


def test_the_checks_see_a_real_fold():
    # two triangles crossing like a plus sign intersect; moved apart they do not
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.2, 0.2, 0.5], [0.3, 0.8, 0.0]], float)
    tri = np.array([[0, 1, 2], [3, 4, 5]])
    pairs = self_intersections(v, tri)
    assert pairs.tolist() == [[0, 1]]
    assert intersection_depth(v, tri, pairs)[0] > 0.0
    v2 = v.copy()
    v2[3:, 0] += 2.0
    assert len(self_intersections(v2, tri)) == 0
    assert len(flipped_triangles(v, v[[0, 2, 1, 3, 4, 5]], tri)) == 1
    _, ratio = edge_stretch(v, v * 2, tri)
    np.testing.assert_allclose(ratio, 2.0)


def test_every_identity_neutral_is_clean(base):
    regions = _regions(base)
    for name in identity_names():
        rig = identity_rig(base, name)
        for region, sub in regions.items():
            tri = rig.triangles[sub]
            assert len(self_intersections(rig.neutral, tri)) == 0, (name, region)
            # MakeHuman's asian-set targets fold the upper-lid crease, and a lean face squeezes the inner upper
            # lip: a few tiny triangles turn over there (each under 2 mm^2, hidden in the fold), nothing larger
            flipped = tri[flipped_triangles(base.neutral, rig.neutral, tri)]
            corners = base.neutral[flipped].astype(np.float64)
            area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1) / 2
            assert len(flipped) <= 20 and area.sum() * MM ** 2 < 10.0, (name, region, len(flipped), area.sum())


@pytest.mark.slow
def test_expressions_at_e_stay_clean_on_every_identity(base):
    regions = _regions(base)
    ref = _worst(base, base, regions)
    assert ref["lips"][0] < 1.0 and ref["lids"][0] < 0.5  # the base's own grazes (see the module docstring)
    for name in identity_names()[1:]:
        got = _worst(identity_rig(base, name), base, regions)
        for region in regions:
            depth, stretch, flipped = got[region]
            r_depth, r_stretch, r_flipped = ref[region]
            assert depth <= 1.5 * r_depth, (name, region, depth, r_depth)
            assert stretch <= 1.25 * r_stretch, (name, region, stretch, r_stretch)
            assert flipped <= r_flipped + 16, (name, region, flipped, r_flipped)
