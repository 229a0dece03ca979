"""Expression-wrinkle weights from AU weights (stimuli.facs.wrinkles): zero without a driver, monotonic,
sided, cited; the wrinkle file's errors."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.errors import FACSError
from stimuli.facs.au_table import AU_TABLE
from stimuli.facs.wrinkles import BASE_AGE_YEARS, WRINKLES_PATH, combine_weights, load_wrinkles

FOLDS = load_wrinkles()
AU_FOLDS = [n for n, f in FOLDS.folds.items() if f.drivers]
AGE_FOLDS = [n for n, f in FOLDS.folds.items() if f.age]

# the folds issue 18 asks for, with the AUs that must drive them (FACS 2002 appearance changes)
REQUIRED = {"glabellar_furrows": {4}, "forehead_lines_medial": {1}, "forehead_lines_lateral": {2},
            "crows_feet": {6}, "nose_wrinkles": {9}, "nasolabial_furrow": {10, 11, 12, 13},
            "chin_wrinkling": {17}, "lip_press": {23, 24}, "dimple": {14}}


def test_the_required_folds_and_their_drivers():
    for name, aus in REQUIRED.items():
        assert aus <= set(FOLDS.folds[name].drivers), name
    assert {"nasolabial_static", "age_lines"} <= set(AGE_FOLDS)
    assert FOLDS.folds["nasolabial_static"].geometry == "nasolabial_furrow"


@pytest.mark.parametrize("name", AU_FOLDS)
def test_a_fold_is_exactly_zero_without_its_aus(name):
    """Every other AU at full strength, on both sides and each side alone: the fold stays at exactly 0."""
    drivers = set(FOLDS.folds[name].drivers)
    others = {}
    for code in AU_TABLE:
        if code not in drivers:
            others[(code, None)] = 1.0
            others[(code, "L")] = 1.0
            others[(code, "R")] = 1.0
    assert FOLDS.weights(others)[name] == (0.0, 0.0)
    assert FOLDS.weights({})[name] == (0.0, 0.0)
    for age in (1.0, 25.0, 90.0):
        assert FOLDS.weights(others, age_years=age)[name] == (0.0, 0.0)


@pytest.mark.parametrize("name", AU_FOLDS)
def test_a_fold_grows_monotonically_with_each_driver(name):
    """Sweeping one driver from 0 to 1 (with and without the others at half strength): the weight never falls,
    rises from the first step on until it reaches 1, and is linear in the driver below 1."""
    fold = FOLDS.folds[name]
    steps = np.linspace(0.0, 1.0, 21)
    for code, coef in fold.drivers.items():
        for base in ({}, {(c, None): 0.5 for c in fold.drivers if c != code}):
            w = np.array([FOLDS.weights({**base, (code, None): float(a)})[name][0] for a in steps])
            assert (np.diff(w) >= 0).all(), (code, w)
            assert w[1] > w[0] or w[0] == 1.0, (code, w)
            assert w[-1] <= 1.0
            if not base:
                np.testing.assert_allclose(w, np.minimum(1.0, coef * steps), atol=1e-6)


def test_one_sided_aus_act_on_their_side_only():
    w = FOLDS.weights({(6, "L"): 0.8})
    assert w["crows_feet"] == (0.8, 0.0)
    w = FOLDS.weights({(12, "R"): 1.0, (12, None): 0.2})
    left, right = w["nasolabial_furrow"]
    assert right == pytest.approx(0.6) and left == pytest.approx(0.12)
    # a bilateral and a one-sided activation of the same AU add, then clip at 1 before the coefficient
    assert FOLDS.weights({(4, None): 0.7, (4, "L"): 0.7})["glabellar_furrows"] == (1.0, 0.7)


def test_age_folds_follow_age_only_and_never_fall_with_it():
    ages = np.linspace(1.0, 90.0, 90)
    for name in AGE_FOLDS:
        w = [FOLDS.weights({}, age_years=float(a))[name] for a in ages]
        assert all(l == r for l, r in w), name
        left = np.array([l for l, _ in w])
        assert (np.diff(left) >= 0).all() and left.min() >= 0 and left.max() <= 1, name
        assert FOLDS.weights({(4, None): 1.0, (12, None): 1.0}, age_years=50.0)[name] == \
            FOLDS.weights({}, age_years=50.0)[name]
    base = FOLDS.weights({}, age_years=BASE_AGE_YEARS)
    assert base["age_lines"] == (0.0, 0.0)  # a 25-year-old has no age lines
    assert 0.0 < base["nasolabial_static"][0] < FOLDS.weights({}, age_years=70.0)["nasolabial_static"][0]


def test_every_fold_is_cited_and_describes_its_appearance_change():
    for name, fold in FOLDS.folds.items():
        assert fold.sources and all(s in FOLDS.sources for s in fold.sources), name
        if fold.drivers:
            assert "facs2002" in fold.sources, name
            # the FACS text names the AUs that drive the fold most
            main = max(fold.drivers, key=fold.drivers.get)
            assert f"AU{main}" in fold.facs, name
    assert "Ekman" in FOLDS.sources["facs2002"] and "Jimenez" in FOLDS.sources["jimenez2011"]


def test_combined_weights_of_shared_marks():
    assert combine_weights([0.0, 0.0]) == 0.0
    assert combine_weights([0.3, 0.0]) == pytest.approx(0.3)
    assert combine_weights([0.5, 0.5]) == pytest.approx(0.75)
    assert combine_weights([1.0, 0.2]) == 1.0
    grid = np.linspace(0, 1, 11)
    for a in grid:
        values = [combine_weights([a, b]) for b in grid]
        assert (np.diff(values) >= -1e-12).all()


def test_bad_weights_are_refused():
    with pytest.raises(FACSError, match="0..1"):
        FOLDS.weights({(4, None): 1.5})
    with pytest.raises(FACSError, match="finite"):
        FOLDS.weights({}, age_years=float("nan"))


def test_the_geometry_hash_follows_the_geometry_only(tmp_path):
    text = WRINKLES_PATH.read_text(encoding="utf-8")
    drivers_changed = tmp_path / "drivers.toml"
    drivers_changed.write_text(text.replace("drivers = { AU4 = 1.0 }", "drivers = { AU4 = 0.8 }"), encoding="utf-8")
    assert load_wrinkles(drivers_changed).geometry_hash() == FOLDS.geometry_hash()
    moved = tmp_path / "moved.toml"
    moved.write_text(text.replace("width_mm = 3.0", "width_mm = 3.1", 1), encoding="utf-8")
    assert load_wrinkles(moved).geometry_hash() != FOLDS.geometry_hash()


@pytest.mark.parametrize("old, new, message", [
    ("drivers = { AU4 = 1.0 }", "drivers = { AU4 = 0.0 }", "coefficient of AU4"),
    ("drivers = { AU4 = 1.0 }", "drivers = { AU400 = 1.0 }", "AU<code>"),
    ("drivers = { AU4 = 1.0 }", "age = [[40, 0.5], [30, 0.9]]", "increasing years"),
    ('geometry = "nasolabial_furrow"', 'geometry = "nowhere"', "not a fold with marks"),
    ("channel = 0\n", "channel = 7\n", "'channel' must be an integer 0..3"),
    ("  width_mm = 3.0\n", "  width_mm = -3.0\n", "'width_mm' must be a positive number"),
    ("  width_mm = 3.0\n", "  width = 3.0\n", "missing key"),
    ('sources = ["facs2002", "jimenez2011"]', 'sources = ["facs1978"]', "'sources' must be a non-empty list"),
    ('  bulge_side = "lateral"', '  bulge_side = "upward"', "'bulge_side' must be one of"),
])
def test_errors_in_the_wrinkle_file_name_the_fold_and_key(tmp_path, old, new, message):
    text = WRINKLES_PATH.read_text(encoding="utf-8")
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(FACSError, match=message) as info:
        load_wrinkles(bad)
    assert "bad.toml" in str(info.value) and "[folds." in str(info.value)
