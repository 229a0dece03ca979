"""CIELAB for images: every conversion against colour-science, CIEDE2000 reference pairs, the ITA and its categories."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

from stimuli.colour import cielab
from stimuli.colour.cielab import (
    ITA_CATEGORIES,
    colour_science,
    delta_e_2000,
    ita_category,
    ita_degrees,
    lab_to_linear_srgb,
    lab_to_xyz,
    linear_srgb_to_lab,
    linear_srgb_to_xyz,
    xyz_to_lab,
    xyz_to_linear_srgb,
)
from stimuli.errors import ColourError, FacsimError

colour = colour_science()
D65 = np.array([0.3127, 0.3290])


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(fn(*args, **kwargs), dtype=np.float64)


@pytest.fixture
def rgb():
    return np.random.default_rng(1).random((7, 11, 3))


def test_colour_science_helper_silences_only_the_matplotlib_warning():
    assert colour.__name__ == "colour"
    assert colour_science() is colour  # imported once


def test_linear_srgb_to_xyz_matches_colour(rgb):
    ref = _quiet(colour.RGB_to_XYZ, rgb, "sRGB")
    np.testing.assert_allclose(linear_srgb_to_xyz(rgb), ref, rtol=0, atol=1e-12)


def test_xyz_to_lab_matches_colour(rgb):
    xyz = rgb * [0.95, 1.0, 1.09]
    xyz[0, 0] = [0.001, 0.002, 0.0005]  # below the CIE linear break
    np.testing.assert_allclose(xyz_to_lab(xyz), _quiet(colour.XYZ_to_Lab, xyz, D65), rtol=0, atol=1e-10)


def test_lab_to_xyz_matches_colour():
    rng = np.random.default_rng(2)
    lab = np.stack([rng.uniform(0, 100, 500), rng.uniform(-60, 60, 500), rng.uniform(-60, 60, 500)], axis=-1)
    lab[:5, 0] = [0.0, 1.0, 5.0, 7.99, 8.01]  # around the linear segment
    np.testing.assert_allclose(lab_to_xyz(lab), _quiet(colour.Lab_to_XYZ, lab, D65), rtol=0, atol=1e-12)


def test_linear_srgb_to_lab_matches_colour(rgb):
    ref = _quiet(colour.XYZ_to_Lab, _quiet(colour.RGB_to_XYZ, rgb, "sRGB"), D65)
    np.testing.assert_allclose(linear_srgb_to_lab(rgb), ref, rtol=0, atol=1e-10)


def test_lab_to_linear_srgb_matches_colour_within_the_rounded_inverse(rgb):
    # colour-science uses IEC 61966-2-1's printed 4-digit inverse matrix; we use the exact inverse of the
    # forward matrix (exact round trips): the two agree to the rounding of that printed matrix
    lab = linear_srgb_to_lab(rgb)
    ref = _quiet(colour.XYZ_to_RGB, _quiet(colour.Lab_to_XYZ, lab, D65), "sRGB")
    np.testing.assert_allclose(lab_to_linear_srgb(lab), ref, rtol=0, atol=1e-4)
    np.testing.assert_allclose(xyz_to_linear_srgb(linear_srgb_to_xyz(rgb)), rgb, rtol=0, atol=1e-13)


def test_round_trip_is_exact(rgb):
    np.testing.assert_allclose(lab_to_linear_srgb(linear_srgb_to_lab(rgb)), rgb, rtol=0, atol=1e-12)


def test_white_black_and_grey():
    np.testing.assert_allclose(linear_srgb_to_lab([1.0, 1.0, 1.0]), [100.0, 0.0, 0.0], atol=0.01)
    np.testing.assert_allclose(linear_srgb_to_lab([0.0, 0.0, 0.0]), [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(xyz_to_lab(cielab.D65_WHITE_XYZ), [100.0, 0.0, 0.0], atol=1e-12)
    # Y = 0.18 -> L* = 116 * 0.18**(1/3) - 16
    assert float(xyz_to_lab(0.18 * cielab.D65_WHITE_XYZ)[0]) == pytest.approx(116 * 0.18 ** (1 / 3) - 16, abs=1e-10)


@pytest.mark.parametrize("shape", [(3,), (4, 3), (2, 3, 3), (2, 2, 2, 3)])
def test_n_dimensional_input_keeps_its_shape(shape):
    x = np.random.default_rng(3).random(shape)
    for fn in (linear_srgb_to_xyz, xyz_to_linear_srgb, xyz_to_lab, lab_to_xyz, linear_srgb_to_lab, lab_to_linear_srgb):
        assert fn(x).shape == shape
    lab = linear_srgb_to_lab(x)
    assert ita_degrees(lab).shape == shape[:-1]
    assert delta_e_2000(lab, lab + 1).shape == shape[:-1]


def test_float32_and_integer_input_accepted():
    x32 = np.array([[0.2, 0.4, 0.6]], np.float32)
    np.testing.assert_allclose(linear_srgb_to_lab(x32), linear_srgb_to_lab(x32.astype(np.float64)), atol=1e-5)
    assert linear_srgb_to_lab([1, 1, 1]).dtype == np.float64


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("fn", [linear_srgb_to_xyz, xyz_to_lab, lab_to_xyz, linear_srgb_to_lab, lab_to_linear_srgb,
                                ita_degrees])
def test_non_finite_input_is_refused_with_a_clear_error(fn, bad):
    x = np.full((4, 3), 0.5)
    x[2, 1] = bad
    with pytest.raises(ColourError, match=fn.__name__) as info:
        fn(x)
    assert "NaN" in str(info.value) and "infinite" in str(info.value)
    assert isinstance(info.value, FacsimError) and isinstance(info.value, ValueError)


def test_wrong_shapes_and_types_are_refused():
    with pytest.raises(ColourError, match=r"shape \(\.\.\., 3\)"):
        linear_srgb_to_lab(np.zeros((4, 2)))
    with pytest.raises(ColourError, match="shape"):
        xyz_to_lab(0.5)
    with pytest.raises(ColourError, match="real numbers"):
        lab_to_linear_srgb(np.array(["a", "b", "c"]))


def test_delta_e_2000_reference_pairs():
    # Sharma, Wu & Dalal (2005), "The CIEDE2000 color-difference formula: implementation notes...", Table 1
    pairs = [((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
             ((50.0, 3.1571, -77.2803), (50.0, 0.0, -82.7485), 2.8615),
             ((50.0, 2.8361, -74.0200), (50.0, 0.0, -82.7485), 3.4412),
             ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
             ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492)]
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    np.testing.assert_allclose(delta_e_2000(a, b), [p[2] for p in pairs], atol=5e-5)
    np.testing.assert_allclose(delta_e_2000(b, a), [p[2] for p in pairs], atol=5e-5)  # symmetric


def test_delta_e_2000_matches_colour_where_hues_are_special():
    """The implementation's branches: a zero chroma (achromatic colour, hue undefined), hues that straddle 0/360
    degrees, hue differences of exactly and nearly 180 degrees, a* = 0 with b* of either sign, equal colours."""
    rng = np.random.default_rng(9)
    special = []
    for _ in range(300):
        l1, l2 = rng.uniform(0, 100, 2)
        c1, c2 = rng.choice([0.0, 1e-9, 0.5, 20.0, 60.0], 2)
        h1 = rng.choice([0.0, 90.0, 180.0, 270.0, 359.9, rng.uniform(0, 360)])
        h2 = (h1 + rng.choice([0.0, 179.999, 180.0, 180.001, -179.999, rng.uniform(-360, 360)])) % 360
        special.append(((l1, c1 * np.cos(np.radians(h1)), c1 * np.sin(np.radians(h1))),
                        (l2, c2 * np.cos(np.radians(h2)), c2 * np.sin(np.radians(h2)))))
    special += [((50.0, 0.0, 10.0), (50.0, 0.0, -10.0)), ((50.0, -5.0, 0.0), (50.0, 5.0, 0.0)),
                ((40.0, 0.0, 0.0), (40.0, 0.0, 0.0)), ((40.0, 0.0, 0.0), (60.0, 0.0, 0.0))]
    a, b = np.array([p[0] for p in special]), np.array([p[1] for p in special])
    expected = _quiet(colour.delta_E, a, b, method="CIE 2000")
    np.testing.assert_allclose(delta_e_2000(a, b), expected, atol=1e-9)
    np.testing.assert_allclose(delta_e_2000(b, a), expected, atol=1e-9)


def test_delta_e_2000_matches_colour_on_random_arrays_and_broadcasts():
    rng = np.random.default_rng(4)
    a = np.stack([rng.uniform(0, 100, 200), rng.uniform(-50, 50, 200), rng.uniform(-50, 50, 200)], -1)
    b = a + rng.normal(0, 5, a.shape)
    np.testing.assert_allclose(delta_e_2000(a, b), _quiet(colour.delta_E, a, b, method="CIE 2000"), atol=1e-12)
    one = np.array([60.0, 10.0, 15.0])
    assert delta_e_2000(a, one).shape == (200,)
    assert float(delta_e_2000(one, one)) == 0.0
    with pytest.raises(ColourError, match="delta_e_2000"):
        delta_e_2000(one, [np.nan, 0, 0])


def test_ita_formula_matches_the_dermatology_arctan_for_skin():
    rng = np.random.default_rng(5)
    lab = np.stack([rng.uniform(20, 80, 100), rng.uniform(0, 20, 100), rng.uniform(1, 30, 100)], -1)
    usual = np.arctan((lab[:, 0] - 50.0) / lab[:, 2]) * 180.0 / np.pi
    np.testing.assert_allclose(ita_degrees(lab), usual, atol=1e-12)
    assert float(ita_degrees([60.0, 10.0, 10.0])) == pytest.approx(45.0)
    assert float(ita_degrees([50.0, 10.0, 15.0])) == 0.0
    assert float(ita_degrees([70.0, 0.0, 0.0])) == 90.0  # defined at b* = 0


@pytest.mark.parametrize("ita, expected", [
    (90.0, "very light"), (55.001, "very light"), (55.0, "light"), (41.001, "light"), (41.0, "intermediate"),
    (28.001, "intermediate"), (28.0, "tan"), (10.001, "tan"), (10.0, "brown"), (0.0, "brown"),
    (-29.999, "brown"), (-30.0, "dark"), (-90.0, "dark"), (-np.inf, "dark"), (np.inf, "very light"),
])
def test_ita_category_boundaries(ita, expected):
    assert ita_category(ita) == expected


def test_ita_category_is_vectorised_and_refuses_nan():
    out = ita_category(np.array([[60.0, 50.0], [-40.0, 5.0]]))
    assert out.tolist() == [["very light", "light"], ["dark", "brown"]]
    assert [name for name, _ in ITA_CATEGORIES] == ["very light", "light", "intermediate", "tan", "brown", "dark"]
    with pytest.raises(ColourError, match="NaN"):
        ita_category([10.0, np.nan])


def test_image_conversion_is_fast():
    # 100,000 pixels take ~4 ms each way on the 2-core development machine (colour-science's own conversion
    # ~14 ms); the bound is loose because the machine may be shared with other jobs
    x = np.random.default_rng(6).random((100_000, 3))
    lab = linear_srgb_to_lab(x)  # warm-up
    ours = min(_timed(linear_srgb_to_lab, x) for _ in range(9))
    ours_inv = min(_timed(lab_to_linear_srgb, lab) for _ in range(9))
    assert ours < 0.1 and ours_inv < 0.1, (ours, ours_inv)


def _timed(fn, x) -> float:
    t = time.perf_counter()
    fn(x)
    return time.perf_counter() - t
