"""MakeHuman's macro interpolation (stimuli.identity.macro): corners, in-between sums, domain checks, and a
comparison with MakeHuman's own code read from the wheel (downloaded into the wheel cache when missing)."""

from __future__ import annotations

import ast
import functools
import itertools
import operator
import warnings
import zipfile
from pathlib import Path

import pytest

from stimuli.identity.macro import (AGES, GENDERS, LEVELS, RACES, age_value, age_years, macro_values,
                                    macro_weights, race_name, universal_name)


@pytest.fixture(scope="module")
def wheel(wheel_cache) -> Path:
    """The CC0 makehuman wheel: downloaded (pip download --no-deps, never installed) into the cache as the rig's
    rebuild test does, so this comparison runs on a fresh machine too."""
    from stimuli.rig.build_default import fetch_wheels

    return fetch_wheels(wheel_cache)["makehuman"]


def _groups(w: dict) -> tuple[dict, dict]:
    uni = {k: v for k, v in w.items() if k.startswith("universal-")}
    return uni, {k: v for k, v in w.items() if not k.startswith("universal-")}


def test_the_documented_corner():
    w = macro_weights(gender=1.0, age=0.5, muscle=0.5, weight=0.5, african=0.0, asian=0.0, caucasian=1.0)
    uni, race = _groups(w)
    assert uni["universal-male-young-averagemuscle-averageweight"] == 1.0
    assert sum(uni.values()) == 1.0 and sum(1 for v in uni.values() if v) == 1
    assert race["caucasian-male-young"] == 1.0 and sum(race.values()) == 1.0


@pytest.mark.parametrize("g,a,m,wt", list(itertools.product((0.0, 1.0), (0.0, 0.1875, 0.5, 1.0), (0.0, 0.5, 1.0),
                                                            (0.0, 0.5, 1.0))))
def test_every_corner_selects_one_universal_target(g, a, m, wt):
    w = macro_weights(g, a, m, wt, 1.0, 0.0, 0.0, nonzero=True)
    uni, race = _groups(w)
    gender = GENDERS[int(g)]
    age = {0.0: "baby", 0.1875: "child", 0.5: "young", 1.0: "old"}[a]
    level = {0.0: "min", 0.5: "average", 1.0: "max"}
    # 5.333 (MakeHuman's literal for 1/0.1875) leaves child at 0.99994 at age 0.1875, as in MakeHuman
    name = universal_name(gender, age, level[m], level[wt])
    assert uni[name] == pytest.approx(1.0, abs=1e-4)
    present = {k: v for k, v in race.items() if v > 1e-3}
    assert present == {race_name("african", gender, age): pytest.approx(1.0, abs=1e-4)}


def test_in_between_weights_sum_to_one_per_group():
    for g, a, m, wt in itertools.product((0.2, 0.5, 0.7), (0.05, 0.3, 0.6, 0.9), (0.1, 0.5, 0.8), (0.25, 0.75)):
        uni, race = _groups(macro_weights(g, a, m, wt, 0.2, 0.3, 0.5))
        assert sum(uni.values()) == pytest.approx(1.0, abs=2e-4)
        assert sum(race.values()) == pytest.approx(1.0, abs=2e-4)
        assert all(v >= 0.0 for v in uni.values())


def test_products_of_level_values():
    v = macro_values(0.3, 0.75, 0.25, 0.9, 2.0 / 10, 3.0 / 10, 5.0 / 10)
    assert v["age"] == {"baby": 0.0, "child": 0.0, "young": 0.5, "old": 0.5}
    assert v["muscle"] == {"min": 0.5, "average": 0.5, "max": 0.0}
    w = macro_weights(0.3, 0.75, 0.25, 0.9, 0.2, 0.3, 0.5)
    assert w["universal-female-old-minmuscle-maxweight"] == pytest.approx(0.7 * 0.5 * 0.5 * 0.8)
    assert w["asian-male-young"] == pytest.approx(0.3 * 0.3 * 0.5)


def test_ethnic_mix_is_normalised():
    a = macro_weights(african=2.0 / 10 * 0.5, asian=0.3 * 0.5, caucasian=0.5 * 0.5)
    b = macro_weights(african=0.2, asian=0.3, caucasian=0.5)
    assert a == pytest.approx(b)


@pytest.mark.parametrize("name,value", [("gender", 1.5), ("age", -0.1), ("muscle", float("nan")),
                                        ("weight", float("inf")), ("asian", 2.0), ("african", "0.5")])
def test_domain_errors_name_the_parameter(name, value):
    with pytest.raises(ValueError, match=repr(name)):
        macro_weights(**{name: value})


def test_all_zero_mix_is_refused():
    with pytest.raises(ValueError, match="all 0"):
        macro_weights(african=0.0, asian=0.0, caucasian=0.0)


def test_age_in_years_round_trips():
    assert age_years(0.0) == 1.0 and age_years(0.5) == 25.0 and age_years(1.0) == 90.0
    for years in (1.0, 10.0, 25.0, 45.0, 70.0, 90.0):
        assert age_years(age_value(years)) == pytest.approx(years)
    with pytest.raises(ValueError, match="1..90"):
        age_value(95)


def test_names_cover_every_level():
    w = macro_weights()
    assert len(w) == len(GENDERS) * len(AGES) * len(LEVELS) ** 2 + len(RACES) * len(GENDERS) * len(AGES)


# -- MakeHuman's own code ----------------------------------------------------------------------------------------

def _makehuman_functions(wheel: Path):
    """MakeHuman's value-splitting methods and getTargetWeights, compiled from the wheel's source (never imported
    as a package: it needs a GUI stack)."""
    with zipfile.ZipFile(wheel) as z:
        human_src = z.read("makehuman/apps/human.py").decode("utf-8")
        modifier_src = z.read("makehuman/apps/humanmodifier.py").decode("utf-8")
    with warnings.catch_warnings():  # MakeHuman's docstrings hold invalid escapes
        warnings.simplefilter("ignore")  # DeprecationWarning on 3.11, SyntaxWarning from 3.12
        human_tree, modifier_tree = ast.parse(human_src), ast.parse(modifier_src)
    wanted = {"_setGenderVals", "_setAgeVals", "_setMuscleVals", "_setWeightVals"}
    human = next(n for n in human_tree.body if isinstance(n, ast.ClassDef) and n.name == "Human")
    methods = [n for n in human.body if isinstance(n, ast.FunctionDef) and n.name in wanted]
    assert {m.name for m in methods} == wanted
    cls = ast.ClassDef(name="MH", bases=[], keywords=[], body=methods, decorator_list=[])
    tw = next(n for n in modifier_tree.body if isinstance(n, ast.FunctionDef) and n.name == "getTargetWeights")
    module = ast.fix_missing_locations(ast.Module(body=[cls, tw], type_ignores=[]))
    ns = {"reduce": functools.reduce, "operator": operator}
    exec(compile(module, "makehuman-extract", "exec"), ns)
    return ns["MH"], ns["getTargetWeights"]


@pytest.mark.parametrize("g,a,m,wt", [(0.0, 0.5, 0.5, 0.5), (1.0, 1.0, 0.0, 1.0), (0.0, 0.0, 1.0, 0.0),
                                      (1.0, 0.1875, 0.5, 0.0), (0.3, 0.62, 0.71, 0.4), (0.5, 0.35, 0.2, 0.95)])
def test_matches_makehumans_code(g, a, m, wt, wheel):
    MH, get_target_weights = _makehuman_functions(wheel)
    h = MH()
    h.gender, h.age, h.muscle, h.weight = g, a, m, wt
    h._setGenderVals(); h._setAgeVals(); h._setMuscleVals(); h._setWeightVals()  # noqa: E702
    factors = {name: getattr(h, name + "Val") for name in
               ("male", "female", "baby", "child", "young", "old", "minmuscle", "averagemuscle", "maxmuscle",
                "minweight", "averageweight", "maxweight")}
    factors.update(african=0.2, asian=0.3, caucasian=0.5)
    targets = []
    for gn, an, mn, wn in itertools.product(GENDERS, AGES, LEVELS, LEVELS):
        targets.append((universal_name(gn, an, mn, wn), [gn, an, mn + "muscle", wn + "weight"]))
    for rn, gn, an in itertools.product(RACES, GENDERS, AGES):
        targets.append((race_name(rn, gn, an), [rn, gn, an]))
    theirs = get_target_weights(targets, factors)
    ours = macro_weights(g, a, m, wt, 0.2, 0.3, 0.5)
    assert set(ours) == set(theirs)
    for name, value in theirs.items():
        assert ours[name] == pytest.approx(value, abs=1e-12), name
