"""FACS notation: AU tokens, intensity letters and the case-insensitive name registries of :mod:`stimuli.facs`.

Token forms accepted by :func:`parse_au` (case-insensitive, surrounding blanks ignored):

==============  ===========================================  =================================
form            meaning                                      :class:`AUSpec`
==============  ===========================================  =================================
``12``          AU12, both sides, full weight                ``AUSpec(12, None, 1.0)``
``AU12``        the same                                     ``AUSpec(12, None, 1.0)``
``12C``         intensity letter C                           ``AUSpec(12, None, 0.5)``
``L12``         subject's left side only (FACS prefix)       ``AUSpec(12, 'L', 1.0)``
``12R``         right side (suffix form, also accepted)      ``AUSpec(12, 'R', 1.0)``
``L14A``        left side, intensity A                       ``AUSpec(14, 'L', 0.1)``
``12:0.7``      explicit weight 0..1                         ``AUSpec(12, None, 0.7)``
``L12:0.3``     left side, explicit weight                   ``AUSpec(12, 'L', 0.3)``
==============  ===========================================  =================================

A token without letter or weight has weight 1.0. Letters map to weights through an :class:`IntensityScale`
(default :data:`DEFAULT_SCALE`). A side is allowed only for codes that may be lateral
(:attr:`stimuli.facs.au_table.ActionUnit.lateral`), and required for 30 Jaw Sideways and 46 Wink.
"""

from __future__ import annotations

import bisect
import math
import numbers
import re
from dataclasses import dataclass
from typing import Generic, Iterable, Iterator, Mapping, TypeVar

from stimuli.errors import FACSError, UnknownNameError, WeightRangeError
from stimuli.facs.au_table import AU_TABLE, lateral_codes

__all__ = [
    "SIDES",
    "Registry",
    "IntensityScale",
    "DEFAULT_SCALE",
    "EQUAL_SCALE",
    "INTENSITY_SCALES",
    "AUSpec",
    "check_weight",
    "parse_au",
    "parse_aus",
    "format_au",
    "format_aus",
    "canonical_token",
    "scale_activations",
]

SIDES = ("L", "R")

V = TypeVar("V")


class Registry(Mapping[str, V], Generic[V]):
    """A read-only, case-insensitive name -> value mapping.

    Looking up a name that is not registered raises :class:`~stimuli.errors.UnknownNameError` naming the kind of
    thing looked up and listing the valid names, so every registry in facsim reports a bad name the same way.
    Iteration yields the canonical (registered) spellings in registration order.

    >>> r = Registry("colour", {"Red": 1})
    >>> r["RED"], r.canonical("red")
    (1, 'Red')
    """

    def __init__(self, kind: str, items: Mapping[str, V] | Iterable[tuple[str, V]]):
        self.kind = kind
        pairs = list(items.items() if isinstance(items, Mapping) else items)
        self._values: dict[str, V] = {}
        self._fold: dict[str, str] = {}
        for name, value in pairs:
            folded = str(name).strip().casefold()
            if folded in self._fold:
                raise ValueError(f"{kind} {name!r} registered twice (names are case-insensitive)")
            self._fold[folded] = name
            self._values[name] = value

    def canonical(self, name: object) -> str:
        """The registered spelling of ``name``; raises :class:`UnknownNameError` listing valid names."""
        folded = str(name).strip().casefold() if isinstance(name, str) else None
        if folded is None or folded not in self._fold:
            raise UnknownNameError(self.kind, name, tuple(self._values))
        return self._fold[folded]

    def __getitem__(self, name: str) -> V:
        return self._values[self.canonical(name)]

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name.strip().casefold() in self._fold

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self._values)!r})"


def check_weight(weight: object, what: str = "weight") -> float:
    """Return ``weight`` as a float after checking it lies in the closed range 0..1.

    Raises :class:`~stimuli.errors.WeightRangeError` (NaN, infinities and values outside 0..1) naming ``what``,
    or :class:`~stimuli.errors.FACSError` when it is not a real number.
    """
    if isinstance(weight, bool) or not isinstance(weight, numbers.Real):
        raise FACSError(f"{what} must be a number in 0..1, got {weight!r}")
    value = float(weight)
    if not math.isfinite(value) or not 0.0 <= value <= 1.0:
        raise WeightRangeError(f"{what} {weight!r} is outside the range 0..1")
    return value


class IntensityScale:
    """The mapping between FACS intensity letters A-E and AU weights on 0..1.

    Each letter owns a half-open interval ``(lower, upper]``; the intervals tile (0, 1] without gaps. Each letter
    also has a representative weight inside its interval, used when a token such as ``12C`` is turned into a
    weight; the representative weight of E must be 1.0, so ``12E`` is the same as ``12`` (full weight).

    The FACS 2002 manual draws its A-E scale with unequal steps: A (trace) and E (maximum) are narrow and C
    (marked or pronounced) is the widest. :data:`DEFAULT_SCALE` follows that shape with these numbers (chosen
    by facsim, not taken from the manual, which gives no numbers):

    ======  ================  =====================  ======================
    letter  FACS wording      interval               representative weight
    ======  ================  =====================  ======================
    A       trace             (0.00, 0.15]           0.10
    B       slight            (0.15, 0.35]           0.25
    C       marked            (0.35, 0.65]           0.50
    D       severe            (0.65, 0.90]           0.80
    E       maximum           (0.90, 1.00]           1.00
    ======  ================  =====================  ======================

    :data:`EQUAL_SCALE` has equal 0.2-wide intervals, for sensitivity checks.

    Parameters
    ----------
    upper_bounds : sequence of 5 floats
        Upper (inclusive) ends of the A..E intervals, strictly increasing, the last exactly 1.0.
    weights : sequence of 5 floats
        Representative weight per letter, each inside its interval, the last (E) exactly 1.0.
    name : str
        A label for messages and ``repr``.

    Round trip: ``letter(weight(L)) == L`` for every letter, and for every weight ``w`` in (0, 1],
    ``lower < w <= upper`` where ``(lower, upper) = interval(letter(w))``.
    """

    letters: tuple[str, ...] = ("A", "B", "C", "D", "E")

    __slots__ = ("_upper", "_weights", "name")

    def __init__(
        self,
        upper_bounds: Iterable[float] = (0.15, 0.35, 0.65, 0.90, 1.0),
        weights: Iterable[float] = (0.10, 0.25, 0.50, 0.80, 1.0),
        name: str = "custom",
    ) -> None:
        upper = tuple(float(u) for u in upper_bounds)
        reps = tuple(float(w) for w in weights)
        n = len(self.letters)
        if len(upper) != n or len(reps) != n:
            raise FACSError(f"intensity scale {name!r} needs {n} upper bounds and {n} weights (letters A-E)")
        lowers = (0.0,) + upper[:-1]
        if any(not math.isfinite(u) for u in upper) or any(lo >= hi for lo, hi in zip(lowers, upper)):
            raise FACSError(f"intensity scale {name!r}: upper bounds {upper} must increase strictly from above 0")
        if upper[-1] != 1.0:
            raise FACSError(f"intensity scale {name!r}: the last upper bound (E) must be 1.0, got {upper[-1]}")
        for letter, lo, hi, rep in zip(self.letters, lowers, upper, reps):
            if not lo < rep <= hi:
                raise FACSError(
                    f"intensity scale {name!r}: weight {rep} of letter {letter} is outside its interval ({lo}, {hi}]"
                )
        if reps[-1] != 1.0:
            raise FACSError(f"intensity scale {name!r}: the weight of letter E must be 1.0, got {reps[-1]}")
        object.__setattr__(self, "_upper", upper)
        object.__setattr__(self, "_weights", reps)
        object.__setattr__(self, "name", name)

    def __setattr__(self, key: str, value: object) -> None:
        raise AttributeError("IntensityScale is immutable")

    def _index(self, letter: object) -> int:
        folded = letter.strip().upper() if isinstance(letter, str) else None
        if folded not in self.letters:
            raise UnknownNameError("intensity letter", letter, self.letters)
        return self.letters.index(folded)

    def weight(self, letter: str) -> float:
        """The representative weight (0..1] of an intensity letter A-E (case-insensitive)."""
        return self._weights[self._index(letter)]

    def interval(self, letter: str) -> tuple[float, float]:
        """``(lower, upper)``: the weights in ``(lower, upper]`` carry this letter."""
        i = self._index(letter)
        return (0.0 if i == 0 else self._upper[i - 1], self._upper[i])

    def letter(self, weight: float) -> str:
        """The letter whose interval holds ``weight``; domain (0, 1] (0 means absent and has no letter)."""
        value = check_weight(weight)
        if value == 0.0:
            raise WeightRangeError("weight 0 has no intensity letter: letters cover weights in (0, 1]")
        return self.letters[bisect.bisect_left(self._upper, value)]

    @property
    def upper_bounds(self) -> tuple[float, ...]:
        """Upper ends of the A..E intervals."""
        return self._upper

    @property
    def weights(self) -> tuple[float, ...]:
        """Representative weights of A..E."""
        return self._weights

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, IntensityScale):
            return NotImplemented
        return self._upper == other._upper and self._weights == other._weights

    def __hash__(self) -> int:
        return hash((self._upper, self._weights))

    def __repr__(self) -> str:
        return f"IntensityScale(upper_bounds={self._upper}, weights={self._weights}, name={self.name!r})"


#: The default scale: unequal intervals after the FACS 2002 A-E scale (see :class:`IntensityScale`).
DEFAULT_SCALE = IntensityScale(name="default")
#: Equal-width intervals (0.2 each), representative weights at the midpoints, E = 1.0.
EQUAL_SCALE = IntensityScale((0.2, 0.4, 0.6, 0.8, 1.0), (0.1, 0.3, 0.5, 0.7, 1.0), name="equal")
#: Case-insensitive registry of the shipped intensity scales.
INTENSITY_SCALES: Registry[IntensityScale] = Registry(
    "intensity scale", {"default": DEFAULT_SCALE, "equal": EQUAL_SCALE}
)


def _check_code_side(code: int, side: str | None, context: str) -> None:
    unit = AU_TABLE[code]
    if side is not None and not unit.lateral:
        raise FACSError(
            f"{unit.label} cannot be unilateral{context}; codes that may take a side L/R: "
            f"{', '.join(map(str, lateral_codes()))}"
        )
    if side is None and unit.laterality == "required":
        raise FACSError(f"{unit.label} is one-sided by definition{context}: write L{code} or R{code}")


@dataclass(frozen=True)
class AUSpec:
    """One activated action unit.

    Attributes
    ----------
    code : int
        A FACS code from :data:`stimuli.facs.au_table.AU_TABLE`.
    side : {'L', 'R', None}
        The subject's left or right side only, or ``None`` for both sides (bilateral).
    weight : float
        Activation 0..1 (0 = absent, 1 = maximum).

    Construction validates all three fields (unknown code: :class:`UnknownNameError`; weight outside 0..1:
    :class:`WeightRangeError`; a side on a code that cannot be lateral, or none on 30/46: :class:`FACSError`).
    """

    code: int
    side: str | None = None
    weight: float = 1.0

    def __post_init__(self) -> None:
        code = self.code
        if isinstance(code, bool) or not isinstance(code, numbers.Integral) or int(code) not in AU_TABLE:
            raise UnknownNameError("AU code", code, [str(c) for c in AU_TABLE])
        object.__setattr__(self, "code", int(code))
        unit = AU_TABLE[self.code]
        side = self.side
        if side is not None:
            folded = side.strip().upper() if isinstance(side, str) else None
            if folded not in SIDES:
                raise UnknownNameError("side", side, SIDES + ("None",))
            object.__setattr__(self, "side", folded)
        _check_code_side(unit.code, self.side, "")
        object.__setattr__(self, "weight", check_weight(self.weight, f"weight of {unit.label}"))

    @property
    def key(self) -> tuple[int, str | None]:
        """``(code, side)``: what identifies the action regardless of weight."""
        return (self.code, self.side)

    def scaled(self, factor: float) -> "AUSpec":
        """A copy with the weight multiplied by ``factor`` (0..1)."""
        return AUSpec(self.code, self.side, self.weight * check_weight(factor, "scale factor"))

    def __str__(self) -> str:
        return format_au(self)


_TOKEN_RE = re.compile(r"^(?:AU)?(?P<pre>[LR])?(?P<code>\d+)(?P<tail>[A-Z]*)(?::(?P<weight>.*))?$")
_FORMS = "12, AU12, 12C, L12, R12, 12L, 12R, L14A, 12:0.7, L12:0.3"


def parse_au(token: str, *, scale: IntensityScale | None = None) -> AUSpec:
    """Parse one AU token (see the module docstring for the forms) into an :class:`AUSpec`.

    Parameters
    ----------
    token : str
        The token, case-insensitive.
    scale : IntensityScale, optional
        Letter -> weight mapping; :data:`DEFAULT_SCALE` when omitted.

    Returns
    -------
    AUSpec
        The code, the side (``'L'``, ``'R'`` or ``None``) and the weight: the explicit one, the letter's in
        ``scale``, or 1.0 when the token gives neither.

    Raises
    ------
    UnknownNameError
        Unknown AU code (lists the valid codes) or intensity letter (lists A-E).
    WeightRangeError
        An explicit weight outside 0..1 (the message names the token).
    FACSError
        Anything else that cannot be read: a side on a code that cannot be lateral, two sides, a letter and a
        weight together, text that is not an AU token.
    """
    scale = DEFAULT_SCALE if scale is None else scale
    if not isinstance(token, str):
        raise FACSError(f"an AU token must be a string, got {token!r}")
    text = token.strip().upper().replace(" ", "")
    match = _TOKEN_RE.match(text)
    if not text or match is None:
        raise FACSError(f"cannot read AU token {token!r}; expected forms like {_FORMS}")
    code = int(match.group("code"))
    if code not in AU_TABLE:
        raise UnknownNameError("AU code", code, [str(c) for c in AU_TABLE])
    side = match.group("pre")
    letter = None
    for char in match.group("tail"):
        if char in SIDES:
            if side is not None:
                raise FACSError(f"AU token {token!r} gives a side twice; write L{code} or R{code}")
            side = char
        elif letter is not None:
            raise FACSError(f"AU token {token!r} gives two intensity letters")
        else:
            scale._index(char)  # raises UnknownNameError listing A-E
            letter = char
    _check_code_side(code, side, f" (token {token!r})")
    if match.group("weight") is not None:
        weight_text = token.split(":", 1)[1].strip()
        if letter is not None:
            raise FACSError(f"AU token {token!r} gives both an intensity letter and a weight; give one")
        try:
            value = float(weight_text)
        except ValueError:
            raise FACSError(f"weight {weight_text!r} in AU token {token!r} is not a number") from None
        weight = check_weight(value, f"weight in AU token {token!r}:")
    elif letter is not None:
        weight = scale.weight(letter)
    else:
        weight = 1.0
    return AUSpec(code, side, weight)


def parse_aus(text: str | Iterable[str], *, scale: IntensityScale | None = None) -> tuple[AUSpec, ...]:
    """Parse a list of AU tokens, e.g. ``"1+2+5B+26"``, ``"R12A R14A"`` or ``["L12", "6C"]``.

    Tokens in a string are separated by ``+``, commas or blanks; an empty string gives ``()``.
    """
    tokens: Iterable[str]
    if isinstance(text, str):
        tokens = [t for t in re.split(r"[+,\s]+", text.strip()) if t]
    else:
        tokens = text
    return tuple(parse_au(t, scale=scale) for t in tokens)


def format_au(spec: AUSpec, *, scale: IntensityScale | None = None, letters: bool = True, decimals: int = 3) -> str:
    """Render an :class:`AUSpec` as a FACS token.

    Weight 1.0 gives the bare code (``'L12'``); with ``letters`` a weight equal to a letter's representative
    weight gives the letter form (``'L12C'``); any other weight gives ``'12:0.700'`` with ``decimals`` places,
    so ``parse_au(format_au(s)) == s`` holds exactly for weights with at most ``decimals`` decimals.
    """
    scale = DEFAULT_SCALE if scale is None else scale
    head = f"{spec.side or ''}{spec.code}"
    if spec.weight == 1.0:
        return head
    if letters:
        for letter, rep in zip(scale.letters, scale.weights):
            if spec.weight == rep:
                return head + letter
    return f"{head}:{spec.weight:.{decimals}f}"


def format_aus(specs: Iterable[AUSpec], *, scale: IntensityScale | None = None) -> str:
    """``'1+2+5B+26'``: tokens joined with ``+``; ``''`` for no AUs."""
    return "+".join(format_au(s, scale=scale) for s in specs)


def canonical_token(spec: AUSpec) -> str:
    """The one spelling of an activation that protocols, stimulus ids and records use: side prefix, code, then
    a letter A-E when the weight is that letter's weight in :data:`DEFAULT_SCALE`, nothing for weight 1, else
    ``:`` and the weight's shortest exact repr (``AUSpec(14, 'L', 0.1)`` -> ``'L14A'``, ``AUSpec(25, None,
    0.4)`` -> ``'25:0.4'``). Unlike :func:`format_au` it never rounds, so ``parse_au(canonical_token(s)) == s``.
    """
    head = f"{spec.side or ''}{spec.code}"
    if spec.weight == 1.0:
        return head
    for letter, weight in zip(DEFAULT_SCALE.letters, DEFAULT_SCALE.weights):
        if spec.weight == weight:
            return head + letter
    return f"{head}:{spec.weight!r}"


def scale_activations(activations: Iterable[AUSpec], factors: Mapping) -> tuple[tuple[AUSpec, ...], list[str]]:
    """Activations with their weights multiplied by ``factors[code]`` (codes as ints or strings; missing codes
    keep factor 1), each product clamped to 1 with a warning naming the AU.

    Returns
    -------
    (tuple of AUSpec, list of str)
        The scaled activations and the warnings, one per clamp.
    """
    out, warnings = [], []
    for a in activations:
        f = factors.get(str(a.code), factors.get(a.code, 1.0))
        w = a.weight * f
        if w > 1.0:
            warnings.append(f"AU{a.code}: calibrated weight {w:.3f} clamped to 1 (factor {f:.3f})")
            w = 1.0
        out.append(AUSpec(a.code, a.side, float(w)))
    return tuple(out), warnings
