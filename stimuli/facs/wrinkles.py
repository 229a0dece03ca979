"""Where AU weights become expression-wrinkle weights: the folds of ``data/wrinkles.toml`` and their drivers.

Animated wrinkle maps (Oat 2007, "Animated wrinkle maps"; Jimenez et al. 2011, "Practical and realistic
facial wrinkles animation") blend wrinkle detail into the skin region by region, each region's weight taken
from the animation. Here a region is a *fold*: a set of furrows, bulges and pits placed on the rest-pose head
(the geometry, baked into UV-space height maps by :mod:`stimuli.rig.build_wrinkles`) with its own weight on
each side of the face, computed from the face's AU weights (:attr:`stimuli.face.ResolvedFace.au_weights`) by
the fold's *drivers*, or from the identity's age for static folds and age lines.

The rule, per fold and side ``s`` (``'L'`` the subject's left, ``'R'`` the right)::

    a_k(s) = min(1, w(k, None) + w(k, s))            # AU k on side s: bilateral plus one-sided activation
    weight(s) = min(1, sum_k c_k * a_k(s))           # c_k > 0: the fold's coefficient for AU k

so a weight is exactly 0 when none of the fold's AUs acts, grows linearly (then stays at 1) and never falls
as any AU grows. An age-driven fold's weight is a piecewise-linear function of age in years, constant beyond
its first and last points. The file format is documented at the top of ``data/wrinkles.toml``.

>>> folds = load_wrinkles()
>>> w = folds.weights({(4, None): 0.5, (12, 'L'): 1.0})
>>> w["glabellar_furrows"], w["crows_feet"], w["dimple"]
((0.5, 0.5), (0.3, 0.0), (0.0, 0.0))
>>> folds.weights({}, age_years=25.0)["nasolabial_static"]
(0.25, 0.25)
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

from ..errors import FACSError
from .au_table import AU_TABLE

__all__ = ["Fold", "WrinkleSet", "load_wrinkles", "WRINKLES_PATH", "BASE_AGE_YEARS", "N_CHANNELS", "MARK_TYPES",
           "combine_weights"]

WRINKLES_PATH = Path(str(resources.files("stimuli.facs") / "data" / "wrinkles.toml"))

#: The age of MakeHuman's default body (its age parameter 0.5), the default head's identity.
BASE_AGE_YEARS = 25.0

#: Channels of the baked height map (one RGBA texture).
N_CHANNELS = 4

#: Mark types and their keys (required, optional); every mark may also take ``anchor``, ``mirror``, ``window_x``.
MARK_TYPES = {
    "groove": ({"points", "width_mm", "depth_mm"},
               {"taper", "ridge", "irregular", "bulge_mm", "bulge_width_mm", "bulge_offset_mm", "bulge_side"}),
    "lines": ({"points", "offsets", "width_mm", "depth_mm"}, {"depths", "taper", "ridge", "irregular"}),
    "fan": ({"origin", "angles_deg", "r0", "r1", "width_mm", "depth_mm"}, {"bend_deg", "taper", "ridge", "irregular"}),
    "blob": ({"center", "radii", "height_mm"}, {"angle_deg"}),
    "stipple": ({"center", "radii", "cell_mm", "depth_mm"}, set()),
}
_COMMON_MARK_KEYS = {"anchor", "mirror", "window_x"}
_FOLD_KEYS = {"channel", "drivers", "age", "geometry", "facs", "sources", *MARK_TYPES}
_BULGE_SIDES = ("lateral", "medial", "above", "below")


@dataclass(frozen=True)
class Fold:
    """One fold: its weight's drivers (or age curve) and its marks.

    Attributes
    ----------
    name : str
    drivers : dict int -> float
        AU code -> coefficient (> 0); empty for an age-driven fold.
    age : tuple of (years, weight)
        The age curve (weights 0..1, years increasing); empty for an AU-driven fold.
    geometry : str
        The fold whose marks this one draws (its own name when it has marks).
    channel : int or None
        The height map channel of its own marks (None when it draws another fold's).
    marks : tuple of (type, dict)
        Its own marks as written in the file (validated; see ``data/wrinkles.toml``).
    facs, sources : str, tuple of str
        The appearance change it shows and its citation keys.
    """

    name: str
    drivers: dict
    age: tuple
    geometry: str
    channel: int | None
    marks: tuple
    facs: str
    sources: tuple

    def weight(self, au_weights: dict, side: str, age_years: float = BASE_AGE_YEARS) -> float:
        """This fold's weight (0..1) on one side (``'L'`` or ``'R'``) for ``au_weights`` (``(code, side) ->
        weight``, :attr:`stimuli.face.ResolvedFace.au_weights`) and an age in years."""
        if self.age:
            return _piecewise(self.age, float(age_years))
        total = 0.0
        for code, coef in self.drivers.items():
            a = min(1.0, float(au_weights.get((code, None), 0.0)) + float(au_weights.get((code, side), 0.0)))
            total += coef * max(a, 0.0)
        return min(1.0, total)


def _piecewise(points: tuple, x: float) -> float:
    if x <= points[0][0]:
        return points[0][1]
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        if x <= x1:
            return y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    return points[-1][1]


def combine_weights(weights) -> float:
    """Weights of folds drawn with the same marks, combined: ``1 - prod(1 - w)`` (0 when all are 0, monotonic
    in each, at most 1)."""
    rest = 1.0
    for w in weights:
        rest *= 1.0 - float(w)
    return 1.0 - rest


@dataclass(frozen=True)
class WrinkleSet:
    """The folds of one wrinkle file.

    Attributes
    ----------
    folds : dict str -> Fold
        In file order.
    sources : dict str -> str
        Citation key -> reference.
    origin : str
        The file it was read from (for messages).
    """

    folds: dict
    sources: dict
    origin: str

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.folds)

    @property
    def geometries(self) -> tuple[str, ...]:
        """The folds that have marks of their own, in file order (what the bake rasterises)."""
        return tuple(n for n, f in self.folds.items() if f.geometry == n)

    def weights(self, au_weights: dict, age_years: float = BASE_AGE_YEARS) -> dict[str, tuple[float, float]]:
        """Every fold's ``(left, right)`` weight, each 0..1 (see the module docstring for the rule).

        Parameters
        ----------
        au_weights : dict
            ``(code, side) -> weight`` with side ``None``, ``'L'`` or ``'R'`` and weights 0..1.
        age_years : float
            The identity's age (:data:`BASE_AGE_YEARS` for the default head).
        """
        if not (isinstance(age_years, (int, float)) and math.isfinite(age_years)):
            raise FACSError(f"age must be a finite number of years, got {age_years!r}")
        for key, w in au_weights.items():
            if not (isinstance(w, (int, float)) and math.isfinite(w) and 0.0 <= w <= 1.0):
                raise FACSError(f"AU weight of {key!r} must be a number in 0..1, got {w!r}")
        return {name: (round(f.weight(au_weights, "L", age_years), 6), round(f.weight(au_weights, "R", age_years), 6))
                for name, f in self.folds.items()}

    def geometry_hash(self) -> str:
        """sha256 of everything the bake reads (each geometry fold's name, channel and marks), canonical JSON:
        the baked maps record it, so a change of geometry without a rebake is caught."""
        payload = {n: {"channel": self.folds[n].channel, "marks": [[t, m] for t, m in self.folds[n].marks]}
                   for n in self.geometries}
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode("utf-8")).hexdigest()


@lru_cache(maxsize=8)
def _load_cached(path: str) -> WrinkleSet:
    return _parse(path)


def load_wrinkles(path: "str | Path | None" = None) -> WrinkleSet:
    """Read and validate a wrinkle file (default: the packaged ``data/wrinkles.toml``; cached per path).

    Raises
    ------
    stimuli.errors.FACSError
        The file cannot be read, or a key is missing, unknown or out of range (the message names the fold
        and the key).
    """
    return _load_cached(str(path or WRINKLES_PATH))


def _parse(path: str) -> WrinkleSet:
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise FACSError(f"cannot read wrinkle file {path!r}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise FACSError(f"wrinkle file {path!r} is not valid TOML: {exc}") from exc
    unknown = set(data) - {"format", "sources", "folds"}
    if unknown:
        raise FACSError(f"{path}: unknown top-level key(s) {', '.join(sorted(unknown))}")
    if data.get("format") != 1:
        raise FACSError(f"{path}: unsupported wrinkle file format {data.get('format')!r} (this facsim reads 1)")
    sources = data.get("sources", {})
    if not isinstance(sources, dict) or not all(isinstance(v, str) for v in sources.values()):
        raise FACSError(f"{path}: [sources] must map keys to citation strings")
    raw = data.get("folds")
    if not isinstance(raw, dict) or not raw:
        raise FACSError(f"{path}: [folds] must hold at least one [folds.NAME] table")
    folds = {name: _fold(f"{path} [folds.{name}]", name, entry, sources) for name, entry in raw.items()}
    for name, fold in folds.items():
        if fold.geometry != name:
            target = folds.get(fold.geometry)
            if target is None or target.geometry != target.name:
                raise FACSError(f"{path} [folds.{name}]: geometry {fold.geometry!r} is not a fold with marks of "
                                f"its own; valid: {', '.join(n for n, f in folds.items() if f.geometry == n)}")
    return WrinkleSet(folds, dict(sources), path)


def _fold(where: str, name: str, entry, sources: dict) -> Fold:
    if not isinstance(entry, dict):
        raise FACSError(f"{where}: must be a table")
    unknown = set(entry) - _FOLD_KEYS
    if unknown:
        raise FACSError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}; valid keys: "
                        f"{', '.join(sorted(_FOLD_KEYS))}")
    facs = entry.get("facs")
    if not isinstance(facs, str) or not facs.strip():
        raise FACSError(f"{where}: 'facs' must describe the appearance change (a non-empty string)")
    cites = entry.get("sources", [])
    if not isinstance(cites, list) or not cites or any(c not in sources for c in cites):
        raise FACSError(f"{where}: 'sources' must be a non-empty list of keys of [sources] "
                        f"({', '.join(sorted(sources))})")
    if ("drivers" in entry) == ("age" in entry):
        raise FACSError(f"{where}: give exactly one of 'drivers' (AU coefficients) and 'age' (an age curve)")
    drivers: dict[int, float] = {}
    for key, coef in entry.get("drivers", {}).items():
        m = re.fullmatch(r"AU(\d+)", str(key))
        if not m or int(m.group(1)) not in AU_TABLE:
            raise FACSError(f"{where}: driver {key!r} must be AU<code> with a FACS code (e.g. AU4)")
        if isinstance(coef, bool) or not isinstance(coef, (int, float)) or not (0.0 < coef <= 4.0):
            raise FACSError(f"{where}: coefficient of {key} must be a number in (0, 4], got {coef!r}")
        drivers[int(m.group(1))] = float(coef)
    if "drivers" in entry and not drivers:
        raise FACSError(f"{where}: 'drivers' must name at least one AU")
    age = ()
    if "age" in entry:
        pts = entry["age"]
        ok = isinstance(pts, list) and pts and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                        for v in p) for p in pts)
        if not ok or any(not 0.0 <= p[1] <= 1.0 for p in pts) or any(
                b[0] <= a[0] for a, b in zip(pts, pts[1:])):
            raise FACSError(f"{where}: 'age' must be [[years, weight], ...] with increasing years and weights "
                            f"in 0..1, got {pts!r}")
        age = tuple((float(y), float(w)) for y, w in pts)
    marks = tuple((kind, _mark(f"{where} {kind}[{i}]", kind, m))
                  for kind in MARK_TYPES for i, m in enumerate(entry.get(kind, [])))
    geometry = entry.get("geometry", name)
    if not isinstance(geometry, str):
        raise FACSError(f"{where}: 'geometry' must be the name of another fold")
    if geometry != name:
        if marks or "channel" in entry:
            raise FACSError(f"{where}: a fold drawn with {geometry!r}'s marks has no marks or channel of its own")
        channel = None
    else:
        if not marks:
            raise FACSError(f"{where}: no marks (give {', '.join(MARK_TYPES)} entries, or 'geometry')")
        channel = entry.get("channel")
        if isinstance(channel, bool) or not isinstance(channel, int) or not 0 <= channel < N_CHANNELS:
            raise FACSError(f"{where}: 'channel' must be an integer 0..{N_CHANNELS - 1}, got {channel!r}")
    return Fold(name, drivers, age, geometry, channel, marks, facs.strip(), tuple(cites))


def _numbers(value, n: int | None = None) -> bool:
    return (isinstance(value, list) and (n is None or len(value) == n) and len(value) > 0
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value))


def _mark(where: str, kind: str, mark) -> dict:
    if not isinstance(mark, dict):
        raise FACSError(f"{where}: must be a table")
    required, optional = MARK_TYPES[kind]
    missing = required - set(mark)
    if missing:
        raise FACSError(f"{where}: missing key(s) {', '.join(sorted(missing))}")
    unknown = set(mark) - required - optional - _COMMON_MARK_KEYS
    if unknown:
        raise FACSError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}; valid keys: "
                        f"{', '.join(sorted(required | optional | _COMMON_MARK_KEYS))}")
    for key in ("points",):
        if key in mark and not (isinstance(mark[key], list) and len(mark[key]) >= 2
                                and all(_numbers(p, 2) for p in mark[key])):
            raise FACSError(f"{where}: {key!r} must be a list of at least two [x, y] pairs")
    for key in ("origin", "center", "radii"):
        if key in mark and not _numbers(mark[key], 2):
            raise FACSError(f"{where}: {key!r} must be [x, y]")
    if "radii" in mark and min(mark["radii"]) <= 0:
        raise FACSError(f"{where}: 'radii' must be positive")
    for key in ("offsets", "depths", "angles_deg"):
        if key in mark and not _numbers(mark[key]):
            raise FACSError(f"{where}: {key!r} must be a non-empty list of numbers")
    if "depths" in mark and len(mark["depths"]) != len(mark["offsets"]):
        raise FACSError(f"{where}: 'depths' must have one entry per offset")
    for key in ("width_mm", "cell_mm", "r1", "bulge_width_mm"):
        if key in mark and not (_numbers([mark[key]]) and mark[key] > 0):
            raise FACSError(f"{where}: {key!r} must be a positive number")
    for key in ("depth_mm", "r0", "bend_deg", "angle_deg", "ridge", "bulge_mm", "bulge_offset_mm", "height_mm"):
        if key in mark and not _numbers([mark[key]]):
            raise FACSError(f"{where}: {key!r} must be a number")
    if "r0" in mark and not 0 <= mark["r0"] < mark["r1"]:
        raise FACSError(f"{where}: need 0 <= r0 < r1")
    if "irregular" in mark and not (_numbers([mark["irregular"]]) and 0 <= mark["irregular"] <= 1):
        raise FACSError(f"{where}: 'irregular' must be a number in 0..1")
    if "taper" in mark and not (_numbers(mark["taper"], 2) and all(0 <= t <= 0.5 for t in mark["taper"])):
        raise FACSError(f"{where}: 'taper' must be two fractions in 0..0.5")
    if "window_x" in mark and not (_numbers(mark["window_x"], 4) and all(
            a <= b for a, b in zip(mark["window_x"], mark["window_x"][1:]))):
        raise FACSError(f"{where}: 'window_x' must be four non-decreasing numbers [a, b, c, d]")
    if "bulge_side" in mark and mark["bulge_side"] not in _BULGE_SIDES:
        raise FACSError(f"{where}: 'bulge_side' must be one of {', '.join(_BULGE_SIDES)}")
    if "anchor" in mark and not isinstance(mark["anchor"], str):
        raise FACSError(f"{where}: 'anchor' must be a landmark name")
    if "mirror" in mark and not isinstance(mark["mirror"], bool):
        raise FACSError(f"{where}: 'mirror' must be true or false")
    return dict(mark)
