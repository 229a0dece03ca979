"""The command line's skin and tint strings, parsed into :class:`SkinSpec` and :class:`~stimuli.colour.tints.TintSpec`.

Skin (``--skin``), one of three forms:

=====================================  =====================================================================
``preset:NAME``                        a preset of :mod:`stimuli.colour.skin_presets` (``preset:ita-tan``)
``L=62,a=12,b=18``                     a CIELAB target (D65, 2-degree); keys ``L``, ``a``, ``b`` (``L*`` etc.
                                       also accepted), in any order, all three required
``melanin=0.1,haemoglobin=0.05``       the skin model's parameters (``hemoglobin`` also accepted)
=====================================  =====================================================================

A CIELAB target must have L* in 0..100, a linear sRGB albedo inside 0..1, and look like skin: a* > 0, b* > 0 and a
chroma of at least :data:`MIN_SKIN_CHROMA` (else :class:`ColourError`). It is then fitted with the skin model (used
for haemoglobin tints and the lips and lids): a target farther than CIEDE2000 :data:`MAX_SKIN_DELTA_E` from every
skin the model can make is refused as "not a skin colour"; one farther than :data:`WARN_SKIN_DELTA_E` is accepted
with a warning stating the CIEDE2000 achieved, which the caller records with the image (``SkinSpec.warnings``,
``SkinSpec.delta_e``). Presets are checked the same way (``ita-light`` carries such a warning, CIEDE2000 4.5).

Tint (``--tint``, repeatable):

=========================================  =================================================================
``anger-flush``                            a named tint at its default strength
``anger-flush:0.6``                        ... at strength 0.6 (0..1)
``cheeks:da=+8``                           a CIELAB shift on one region (strength 1)
``cheeks,nose:dL=-2,da=+6,db=+1``          on several regions; keys ``dL``, ``da``, ``db``
``face:haemoglobin=+0.02``                 a change of dermal blood fraction (``hemoglobin`` also accepted)
``anger-flush:0.6@expression``             any form + ``@expression``: strength x the expression's weight
=========================================  =================================================================

Errors name the bad part of the string and list the valid names or keys.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ..errors import ColourError, UnknownNameError
from .cielab import lab_to_linear_srgb
from .skin_presets import get_skin_preset, skin_preset_names
from .jacques1998 import HAEMOGLOBIN_RANGE, MELANIN_RANGE, fit_skin_parameters, skin_albedo, skin_lab
from .tints import REGIONS, Tint, TintSpec, get_tint, tint_names

__all__ = [
    "DEFAULT_SKIN",
    "SkinSpec",
    "parse_skin",
    "parse_tint",
    "COUPLING_SUFFIX",
    "MAX_SKIN_DELTA_E",
    "MIN_SKIN_CHROMA",
    "WARN_SKIN_DELTA_E",
]

#: The skin of a picture that names none.
DEFAULT_SKIN = "preset:ita-intermediate"

#: The suffix that couples a tint's strength to the expression's weight.
COUPLING_SUFFIX = "@expression"
#: A CIELAB skin farther than this CIEDE2000 from every model skin is refused. Loose on purpose: the model
#: misses measured dark skins by up to ~7 (see :mod:`stimuli.colour.jacques1998`), and they must not be refused.
MAX_SKIN_DELTA_E = 12.0
#: Below this CIELAB chroma a colour is a grey, not a skin (a plausibility check, not a measured bound).
MIN_SKIN_CHROMA = 3.0
#: A CIELAB skin farther than this from every model skin is accepted with a recorded warning.
WARN_SKIN_DELTA_E = 3.0

_SKIN_FORMS = "preset:NAME, L=..,a=..,b=.. or melanin=..,haemoglobin=.."
_LAB_KEYS = {"l": "L", "l*": "L", "a": "a", "a*": "a", "b": "b", "b*": "b"}
_BIO_KEYS = {"melanin": "melanin", "haemoglobin": "haemoglobin", "hemoglobin": "haemoglobin"}
_TINT_LAB_KEYS = {"dl": 0, "dl*": 0, "da": 1, "da*": 1, "db": 2, "db*": 2}
_TINT_BLOOD_KEYS = ("haemoglobin", "hemoglobin")


@dataclasses.dataclass(frozen=True)
class SkinSpec:
    """A skin as requested.

    ``kind``: ``"preset"``, ``"lab"`` or ``"biophysical"``; ``lab``: the 3 CIELAB values of the skin (for a
    biophysical skin, the model's colour); ``melanin`` / ``haemoglobin``: the model parameters when given (else
    ``None``); ``name``: the preset name (else ``None``); ``delta_e``: CIEDE2000 between the skin and the nearest
    model skin (0 for a biophysical skin); ``warnings``: notes to record with the image.
    """

    kind: str
    lab: tuple[float, float, float]
    melanin: float | None = None
    haemoglobin: float | None = None
    name: str | None = None
    delta_e: float = 0.0
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("preset", "lab", "biophysical"):
            raise ColourError(f"SkinSpec.kind must be 'preset', 'lab' or 'biophysical', got {self.kind!r}")
        lab = tuple(float(v) for v in np.asarray(self.lab, dtype=np.float64).ravel())
        if len(lab) != 3:
            raise ColourError(f"SkinSpec.lab must be 3 numbers (L*, a*, b*), got {self.lab!r}")
        object.__setattr__(self, "lab", lab)
        object.__setattr__(self, "delta_e", float(self.delta_e))
        object.__setattr__(self, "warnings", tuple(self.warnings))

    def target_lab(self) -> np.ndarray:
        """``(3,)`` CIELAB the skin should have."""
        return np.array(self.lab, dtype=np.float64)

    def albedo(self) -> np.ndarray:
        """``(3,)`` linear sRGB albedo in 0..1."""
        if self.kind == "biophysical":
            return skin_albedo(self.melanin, self.haemoglobin)
        return np.clip(lab_to_linear_srgb(self.target_lab()), 0.0, 1.0)

    def describe(self) -> dict:
        """A JSON-ready record (for image provenance)."""
        return {"kind": self.kind, "lab": [round(float(v), 4) for v in self.lab], "melanin": self.melanin,
                "haemoglobin": self.haemoglobin, "name": self.name, "delta_e": round(float(self.delta_e), 4),
                "warnings": list(self.warnings)}


def _number(text: str, what: str, whole: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ColourError(f"{what}: {text!r} is not a number (in {whole!r})") from None
    if not math.isfinite(value):
        raise ColourError(f"{what}: {text!r} is not a finite number (in {whole!r})")
    return value


def _pairs(body: str, whole: str, what: str) -> list[tuple[str, str]]:
    pairs = []
    for part in body.split(","):
        part = part.strip()
        if "=" not in part:
            raise ColourError(f"{what}: {part!r} is not KEY=VALUE (in {whole!r})")
        key, value = (s.strip() for s in part.split("=", 1))
        if not key or not value:
            raise ColourError(f"{what}: {part!r} is not KEY=VALUE (in {whole!r})")
        pairs.append((key, value))
    return pairs


@functools.lru_cache(maxsize=256)
def _model_distance(lab: tuple[float, float, float]) -> float:
    """CIEDE2000 from ``lab`` to the nearest skin the model makes: a fit of about 20 ms, so it is done once per
    colour (every picture of a stimulus set parses its skin again)."""
    return fit_skin_parameters(np.array(lab))[2]


def _checked_lab_skin(lab: np.ndarray, whole: str) -> tuple[float, tuple[str, ...]]:
    if not 0.0 <= lab[0] <= 100.0:
        raise ColourError(f"skin {whole!r}: L* must be in 0..100, got {lab[0]:g}")
    rgb = lab_to_linear_srgb(lab)
    if (rgb < -1e-9).any() or (rgb > 1 + 1e-9).any():
        raise ColourError(f"skin {whole!r}: L*a*b* {lab.tolist()} lies outside the sRGB gamut (linear RGB "
                          f"{np.round(rgb, 4).tolist()}, must be within 0..1)")
    chroma = float(np.hypot(lab[1], lab[2]))
    if lab[1] <= 0.0 or lab[2] <= 0.0 or chroma < MIN_SKIN_CHROMA:
        raise ColourError(f"skin {whole!r}: not a skin colour: skin has a* > 0 and b* > 0 (a yellowish red) and "
                          f"chroma of at least {MIN_SKIN_CHROMA:g}; got a* {lab[1]:g}, b* {lab[2]:g}, "
                          f"chroma {chroma:.1f}")
    de = _model_distance(tuple(float(c) for c in lab))
    if de > MAX_SKIN_DELTA_E:
        raise ColourError(f"skin {whole!r}: not a skin colour: the nearest skin the model can make is CIEDE2000 "
                          f"{de:.1f} away (at most {MAX_SKIN_DELTA_E:g} accepted)")
    warnings = ()
    if de > WARN_SKIN_DELTA_E:
        warnings = (f"skin {whole!r}: the skin model reaches this colour only within CIEDE2000 {de:.2f}; "
                    "haemoglobin tints, lips and lids are computed at that nearest model skin",)
    return de, warnings


def parse_skin(text: str) -> SkinSpec:
    """Parse a skin string (see the module docstring) into a :class:`SkinSpec`.

    >>> parse_skin("preset:ita-brown").name
    'ita-brown'
    >>> parse_skin("L=62, a=12, b=18").target_lab().tolist()
    [62.0, 12.0, 18.0]
    >>> parse_skin("melanin=0.1,haemoglobin=0.05").kind
    'biophysical'
    """
    whole = str(text)
    body = whole.strip()
    if not body:
        raise ColourError(f"skin: empty string; expected {_SKIN_FORMS}")
    if body.lower().startswith("preset:"):
        preset = get_skin_preset(body.split(":", 1)[1])
        lab = preset.lab_array
        de, warnings = _checked_lab_skin(lab, whole)
        return SkinSpec("preset", lab, name=preset.name, delta_e=de, warnings=warnings)
    if ":" in body:
        head = body.split(":", 1)[0]
        raise ColourError(f"skin {whole!r}: unknown prefix {head!r}; expected {_SKIN_FORMS} "
                          f"(presets: {', '.join(skin_preset_names())})")
    pairs = _pairs(body, whole, "skin")
    keys = [k.lower() for k, _ in pairs]
    if all(k in _LAB_KEYS for k in keys):
        values: dict[str, float] = {}
        for key, value in pairs:
            name = _LAB_KEYS[key.lower()]
            if name in values:
                raise ColourError(f"skin {whole!r}: {name} is given twice")
            values[name] = _number(value, f"skin {name}", whole)
        missing = [k for k in ("L", "a", "b") if k not in values]
        if missing:
            raise ColourError(f"skin {whole!r}: missing {', '.join(missing)}; a CIELAB skin needs L, a and b")
        lab = np.array([values["L"], values["a"], values["b"]])
        de, warnings = _checked_lab_skin(lab, whole)
        return SkinSpec("lab", lab, delta_e=de, warnings=warnings)
    if all(k in _BIO_KEYS for k in keys):
        values = {}
        for key, value in pairs:
            name = _BIO_KEYS[key.lower()]
            if name in values:
                raise ColourError(f"skin {whole!r}: {name} is given twice")
            values[name] = _number(value, f"skin {name}", whole)
        missing = [k for k in ("melanin", "haemoglobin") if k not in values]
        if missing:
            raise ColourError(f"skin {whole!r}: missing {', '.join(missing)}; a biophysical skin needs melanin "
                              "and haemoglobin")
        m, h = values["melanin"], values["haemoglobin"]
        for name, v, (lo, hi) in (("melanin", m, MELANIN_RANGE), ("haemoglobin", h, HAEMOGLOBIN_RANGE)):
            if not lo <= v <= hi:
                raise ColourError(f"skin {whole!r}: {name} must be in {lo:g}..{hi:g}, got {v:g}")
        return SkinSpec("biophysical", skin_lab(m, h), melanin=m, haemoglobin=h)
    bad = [k for k, _ in pairs if k.lower() not in _LAB_KEYS and k.lower() not in _BIO_KEYS]
    if bad:
        raise ColourError(f"skin {whole!r}: unknown key {bad[0]!r}; valid keys: L, a, b (CIELAB) or melanin, "
                          "haemoglobin (biophysical)")
    raise ColourError(f"skin {whole!r}: mixes CIELAB keys (L, a, b) with biophysical ones (melanin, haemoglobin)")


def parse_tint(text: str) -> TintSpec:
    """Parse a tint string (see the module docstring) into a :class:`~stimuli.colour.tints.TintSpec`.

    >>> spec = parse_tint("anger-flush:0.6@expression")
    >>> spec.tint.name, spec.strength, spec.coupled_to_expression
    ('anger-flush', 0.6, True)
    >>> parse_tint("cheeks,nose:dL=-2,da=+6,db=+1").tint.lab
    (-2.0, 6.0, 1.0)
    """
    whole = str(text)
    body = whole.strip()
    coupled = False
    if "@" in body:
        body, flag = body.rsplit("@", 1)
        if "@" + flag.strip().lower() != COUPLING_SUFFIX:
            raise ColourError(f"tint {whole!r}: unknown flag {'@' + flag!r}; the only flag is {COUPLING_SUFFIX!r}")
        coupled = True
        body = body.strip()
    if not body:
        raise ColourError(f"tint {whole!r}: empty; expected NAME[:STRENGTH] or REGIONS:CHANGES "
                          f"(tints: {', '.join(tint_names())})")
    head, sep, rest = body.partition(":")
    head = head.strip()
    if head.lower() in {n.lower() for n in tint_names()}:
        tint = get_tint(head)
        strength = None
        if rest.strip():
            strength = _number(rest.strip(), f"tint {tint.name!r} strength", whole)
            if not 0.0 <= strength <= 1.0:
                raise ColourError(f"tint {whole!r}: strength must be in 0..1, got {strength:g}")
        elif sep:
            raise ColourError(f"tint {whole!r}: nothing after ':'; give a strength in 0..1 or drop the ':'")
        return TintSpec(tint, strength=strength, coupled_to_expression=coupled)
    regions = [r.strip().lower() for r in head.split(",")]
    for region in regions:
        if region not in REGIONS:
            if len(regions) == 1:
                raise UnknownNameError("tint or region", head, (*tint_names(), *REGIONS))
            raise UnknownNameError("tint region", region, REGIONS)
    if not rest.strip():
        raise ColourError(f"tint {whole!r}: regions need changes, e.g. '{head}:da=+6' or "
                          f"'{head}:haemoglobin=+0.02'")
    pairs = _pairs(rest, whole, "tint")
    shift = [0.0, 0.0, 0.0]
    seen: set[str] = set()
    blood = None
    for key, value in pairs:
        k = key.lower()
        if k in seen or (k in _TINT_BLOOD_KEYS and blood is not None):
            raise ColourError(f"tint {whole!r}: {key} is given twice")
        seen.add(k)
        if k in _TINT_LAB_KEYS:
            shift[_TINT_LAB_KEYS[k]] = _number(value, f"tint {key}", whole)
        elif k in _TINT_BLOOD_KEYS:
            blood = _number(value, f"tint {key}", whole)
        else:
            raise ColourError(f"tint {whole!r}: unknown key {key!r}; valid keys: dL, da, db (CIELAB shift) or "
                              "haemoglobin (blood change)")
    if blood is not None and seen & set(_TINT_LAB_KEYS):
        raise ColourError(f"tint {whole!r}: give either a CIELAB shift (dL, da, db) or a haemoglobin change, not both")
    if blood is not None:
        if abs(blood) > HAEMOGLOBIN_RANGE[1]:
            raise ColourError(f"tint {whole!r}: haemoglobin change must be in -{HAEMOGLOBIN_RANGE[1]:g}.."
                              f"{HAEMOGLOBIN_RANGE[1]:g}, got {blood:g}")
        tint = Tint(body, tuple(regions), d_haemoglobin=blood, citation="user-defined")
    else:
        tint = Tint(body, tuple(regions), lab=tuple(shift), citation="user-defined")
    return TintSpec(tint, strength=None, coupled_to_expression=coupled)
