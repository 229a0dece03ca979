"""Resolving face requests: expressions, extra AUs, the domain map and morph continua."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli import FaceSpec, blend, interpolate, resolve
from stimuli.errors import FACSError, WeightRangeError


def test_morph_continuum_is_eq1_between_the_two_faces(rig):
    a = resolve(FaceSpec.parse(expression="happiness", recipes="emfacs"), rig).shape_weights
    b = resolve(FaceSpec.parse(expression="sadness", recipes="emfacs"), rig).shape_weights
    for t in (0.0, 0.25, 1.0):
        w = resolve(FaceSpec.parse(recipes="emfacs", morph=("happiness", "sadness", t)), rig).shape_weights
        np.testing.assert_allclose(blend(rig, w), interpolate(blend(rig, b), blend(rig, a), t), atol=1e-5)
    with pytest.raises(WeightRangeError, match="morph"):
        resolve(FaceSpec.parse(morph=("happiness", "sadness", 1.5)), rig)
    with pytest.raises(FACSError, match="happiness"):
        resolve(FaceSpec.parse(morph=("joy", "sadness", 0.5)), rig)


def test_intensity_scales_the_recipe(rig):
    full = resolve(FaceSpec.parse(expression="happiness", recipes="emfacs"), rig)
    half = resolve(FaceSpec.parse(expression="happiness:0.5", recipes="emfacs"), rig)
    np.testing.assert_allclose(half.shape_weights, 0.5 * full.shape_weights, atol=1e-6)
    letter = resolve(FaceSpec.parse(expression="happiness:C", recipes="emfacs"), rig)
    np.testing.assert_allclose(letter.shape_weights, half.shape_weights, atol=1e-6)  # C -> 0.5


def test_extra_aus_add_and_clamp(rig):
    base = resolve(FaceSpec.parse(expression="happiness", recipes="emfacs"), rig)
    more = resolve(FaceSpec.parse(expression="happiness", recipes="emfacs", aus=("12E", "L14A")), rig)
    k = rig.target_index("mouthSmileLeft")
    assert base.shape_weights[k] == 1.0 and more.shape_weights[k] == 1.0  # summed, then clamped
    assert more.shape_weights[rig.target_index("fx/strict/mouthDimpleLeft")] > 0  # L14: strictly one-sided
    assert more.shape_weights[rig.target_index("mouthDimpleRight")] == 0


def test_map_point_matches_algorithm_1(rig):
    face = resolve(FaceSpec.parse(map_point=(0.4, -0.7)), rig)
    assert face.expression_weights == {"happiness": 0.0, "anger": 0.7, "sadness": 0.4, "fear": 0.0}
    anger = resolve(FaceSpec.parse(expression="anger"), rig).shape_weights
    sad = resolve(FaceSpec.parse(expression="sadness"), rig).shape_weights
    np.testing.assert_allclose(face.shape_weights, 0.7 * anger + 0.4 * sad, atol=1e-6)


def test_approximations_are_recorded(rig):
    face = resolve(FaceSpec.parse(expression="sadness", aus=("41C",)), rig)  # AU41 is a declared approximation
    assert any("AU41" in w for w in face.warnings)
    assert face.record(rig.target_names)["warnings"] == face.warnings
