"""MakeHuman's macro interpolation: the weights of the ``macrodetails`` targets for a set of macro parameters.

Read from MakeHuman 1.3.2 (``apps/human.py``: ``_setGenderVals``, ``_setAgeVals``, ``_setMuscleVals``,
``_setWeightVals``, ``_setEthnicVals``; ``apps/humanmodifier.py``: ``getTargetWeights``), reimplemented here.
Each parameter lies in 0..1 and is split into the values of its levels:

* gender ``g``: female ``1 - g``, male ``g``;
* age ``a`` (0 = 1 year, 0.1875 = 10, 0.5 = 25, 1 = 90 years): below 0.5, baby ``max(0, 1 - 5.333 a)``,
  young ``max(0, 3.2 (a - 0.1875))``, child ``max(0, min(1, 5.333 a) - young)``, old 0; from 0.5, old
  ``2a - 1``, young ``1 - old``, baby and child 0 (MakeHuman writes 1/0.1875 as 5.333; so do we, so that the
  weights are MakeHuman's to the last digit);
* muscle ``m`` and weight ``w`` (same rule): min ``max(0, 1 - 2m)``, max ``max(0, 2m - 1)``, average
  ``1 - min - max``;
* the ethnic mix (african, asian, caucasian): normalised to sum 1 (MakeHuman keeps it so whenever one slider
  moves; all zero is refused here rather than reset to 1/3 each).

A target's weight is the product of the values its name lists: ``universal-{gender}-{age}-{muscle}muscle-
{weight}weight`` gets ``gender * age * muscle * weight``; ``{race}-{gender}-{age}`` gets
``race * gender * age``. Both families apply at once (they are deltas from the base mesh, summed).

>>> w = macro_weights(gender=1.0, age=0.5, muscle=0.5, weight=0.5)
>>> w["universal-male-young-averagemuscle-averageweight"]
1.0
>>> round(w["caucasian-male-young"], 6)
0.333333
"""

from __future__ import annotations

import math

__all__ = ["MACRO_PARAMETERS", "GENDERS", "AGES", "LEVELS", "RACES", "macro_values", "macro_weights",
           "age_years", "age_value", "universal_name", "race_name", "MIN_AGE_YEARS", "MID_AGE_YEARS",
           "MAX_AGE_YEARS"]

#: The parameters, each in 0..1, in MakeHuman's order.
MACRO_PARAMETERS = ("gender", "age", "muscle", "weight", "african", "asian", "caucasian")
GENDERS = ("female", "male")
AGES = ("baby", "child", "young", "old")
LEVELS = ("min", "average", "max")
RACES = ("african", "asian", "caucasian")
#: MakeHuman's age scale (``Human.MIN_AGE``, ``MID_AGE``, ``MAX_AGE``): age 0, 0.5 and 1 in years.
MIN_AGE_YEARS, MID_AGE_YEARS, MAX_AGE_YEARS = 1.0, 25.0, 90.0
_INV_CHILD = 5.333  # MakeHuman's literal for 1 / 0.1875
_INV_YOUNG = 3.2    # 1 / (0.5 - 0.1875)


def _check(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"macro parameter {name!r} must be a number in 0..1, got {type(value).__name__} ({value!r})")
    x = float(value)
    if not (math.isfinite(x) and 0.0 <= x <= 1.0):
        raise ValueError(f"macro parameter {name!r} must lie in 0..1, got {value!r}")
    return x


def _three_levels(x: float) -> dict[str, float]:
    lo, hi = max(0.0, 1.0 - 2.0 * x), max(0.0, 2.0 * x - 1.0)
    return {"min": lo, "average": 1.0 - (lo + hi), "max": hi}


def _age_levels(a: float) -> dict[str, float]:
    if a < 0.5:
        young = max(0.0, (a - 0.1875) * _INV_YOUNG)
        return {"baby": max(0.0, 1.0 - a * _INV_CHILD), "child": max(0.0, min(1.0, _INV_CHILD * a) - young),
                "young": young, "old": 0.0}
    old = max(0.0, a * 2.0 - 1.0)
    return {"baby": 0.0, "child": 0.0, "young": 1.0 - old, "old": old}


def macro_values(gender: float = 0.5, age: float = 0.5, muscle: float = 0.5, weight: float = 0.5,
                 african: float = 1 / 3, asian: float = 1 / 3, caucasian: float = 1 / 3) -> dict[str, dict[str, float]]:
    """The level values of each group: ``{"gender": {"female", "male"}, "age": {"baby", ...}, "muscle":
    {"min", "average", "max"}, "weight": {...}, "race": {"african", "asian", "caucasian"}}``, each group's
    values in 0..1 summing to 1. Raises ``ValueError`` naming a parameter outside 0..1 (or NaN)."""
    g, a, m, w = (_check(n, v) for n, v in zip(MACRO_PARAMETERS, (gender, age, muscle, weight)))
    races = {n: _check(n, v) for n, v in zip(RACES, (african, asian, caucasian))}
    total = sum(races.values())
    if total == 0.0:
        raise ValueError("macro parameters 'african', 'asian', 'caucasian' are all 0: the ethnic mix needs a "
                         "positive value (they are normalised to sum 1)")
    return {"gender": {"female": 1.0 - g, "male": g}, "age": _age_levels(a), "muscle": _three_levels(m),
            "weight": _three_levels(w), "race": {n: v / total for n, v in races.items()}}


def universal_name(gender: str, age: str, muscle: str, weight: str) -> str:
    """``universal-male-young-averagemuscle-maxweight`` (a ``targets/macrodetails/`` name)."""
    return f"universal-{gender}-{age}-{muscle}muscle-{weight}weight"


def race_name(race: str, gender: str, age: str) -> str:
    """``asian-female-old`` (a ``targets/macrodetails/`` name)."""
    return f"{race}-{gender}-{age}"


def macro_weights(gender: float = 0.5, age: float = 0.5, muscle: float = 0.5, weight: float = 0.5,
                  african: float = 1 / 3, asian: float = 1 / 3, caucasian: float = 1 / 3, *,
                  nonzero: bool = False) -> dict[str, float]:
    """Weight (0..1) of every ``targets/macrodetails/`` target, by name (without the folder).

    All 72 universal targets (2 x 4 x 3 x 3) and 24 race targets (3 x 2 x 4) are listed (``nonzero=True``:
    only those with a positive weight). The universal weights sum to 1, and so do the race weights.
    """
    v = macro_values(gender, age, muscle, weight, african, asian, caucasian)
    out: dict[str, float] = {}
    for gname, gv in v["gender"].items():
        for aname, av in v["age"].items():
            for mname, mv in v["muscle"].items():
                for wname, wv in v["weight"].items():
                    out[universal_name(gname, aname, mname, wname)] = gv * av * mv * wv
    for rname, rv in v["race"].items():
        for gname, gv in v["gender"].items():
            for aname, av in v["age"].items():
                out[race_name(rname, gname, aname)] = rv * gv * av
    return {k: w for k, w in out.items() if w > 0.0} if nonzero else out


def age_years(age: float) -> float:
    """MakeHuman's age value (0..1) in years (``Human.getAgeYears``): 0 -> 1, 0.5 -> 25, 1 -> 90."""
    a = _check("age", age)
    if a < 0.5:
        return MIN_AGE_YEARS + (MID_AGE_YEARS - MIN_AGE_YEARS) * 2.0 * a
    return MID_AGE_YEARS + (MAX_AGE_YEARS - MID_AGE_YEARS) * 2.0 * (a - 0.5)


def age_value(years: float) -> float:
    """The inverse of :func:`age_years` (``Human.setAgeYears``): years in 1..90 -> age value 0..1."""
    y = float(years)
    if not (math.isfinite(y) and MIN_AGE_YEARS <= y <= MAX_AGE_YEARS):
        raise ValueError(f"age in years must lie in {MIN_AGE_YEARS:g}..{MAX_AGE_YEARS:g}, got {years!r}")
    if y < MID_AGE_YEARS:
        return (y - MIN_AGE_YEARS) / ((MID_AGE_YEARS - MIN_AGE_YEARS) * 2.0)
    return (y - MID_AGE_YEARS) / ((MAX_AGE_YEARS - MID_AGE_YEARS) * 2.0) + 0.5
