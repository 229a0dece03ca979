"""The protocol file's schema, version 1: one pydantic v2 model per TOML table.

A protocol is one TOML file. Its top level holds the schema version and six tables::

    facsim_protocol = 1            # schema version (required)

    [study]                        # what the study is (name required)
    [stimuli]                      # the faces to make: defaults, then one or more [[stimuli.blocks]]
    [presentation]                 # how the set is shown (:mod:`stimuli.protocol.presentation`)
    [responses]                    # what participants answer (same module)
    [recruitment]                  # where participants come from, completion codes (same module)
    [analysis]                     # exclusions and the settings of the scores (:mod:`stimuli.protocol.analysis`)

Every table forbids keys it does not define, so a misspelt key is an error (with a suggestion), never ignored.
A table listed in :data:`RESERVED_SECTIONS` (none at present) would define no keys yet: an empty table (or
none) is valid, any key in one is an error until the work that owns it defines its keys. Names (recipe sets, expressions, views, lights, AU tokens) are
case-insensitive and stored in their canonical spelling; numbers keep their TOML type rules (an integer key
refuses ``512.0``; a number key takes ``1`` or ``1.0`` alike); NaN and infinities are refused.

**[stimuli]** holds defaults for every block and the blocks themselves (see :class:`StimulusDefaults`,
:class:`FactorialBlock`, :class:`ListBlock`, :class:`DomainMapBlock`, :class:`ContinuumBlock`). A block picks
its kind with ``design``. After validation each block carries every value it inherits from ``[stimuli]``
(recipe set, views, lights, sizes, backgrounds, masks, repetitions, a name), so the validated model (and the
protocol hash, :mod:`stimuli.protocol.hashing`) does not depend on whether a default was written or inherited.

AU tokens are checked against the rig during validation: pass ``context={"rig": rig}`` to
``model_validate`` to check on another rig than the packaged head. Cross-field rules (an expression that its
recipe set lacks, ``n`` together with ``points``, a PNG holding float samples...) are checked by
:mod:`stimuli.protocol.checks`, which reports each at the key it concerns.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Callable, Iterable, Literal, Optional, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainValidator,
    PrivateAttr,
    ValidationInfo,
    model_validator,
)

from ..blend.domain_map import DEFAULT_POLES
from ..colour.specs import COUPLING_SUFFIX, DEFAULT_SKIN, parse_skin, parse_tint
from ..colour.tints import REGIONS, tint_names
from ..errors import FacsimError
from ..facs.notation import DEFAULT_SCALE, canonical_token, parse_au
from ..facs.recipes import RECIPE_SETS
from ..facs.au_table import AU_TABLE
from ..identity import identity_names
from ..motion import FPS_RANGE, parse_easing
from ..output.images import SAMPLE_TYPES, SET_FORMATS
from ..render.camera import VIEWS
from ..render.frame import MAX_TINTS, SAMPLES, SIZE_RANGE
from ..render.lights import LIGHTS
from ._base import Model as _Model
from ._base import did_you_mean, toml_type
from ._base import name_text as _name
from ._base import unknown as _unknown
from .analysis import AnalysisSection
from .presentation import PresentationSection, RecruitmentSection, ResponsesSection
from .rig_view import as_rig


__all__ = [
    "SCHEMA_VERSION",
    "DEFAULT_SKIN",
    "DESIGNS",
    "RESERVED_SECTIONS",
    "ProtocolModel",
    "StudySection",
    "StimulusDefaults",
    "StimuliSection",
    "FactorialBlock",
    "ListBlock",
    "ListItem",
    "MorphSpec",
    "DomainMapBlock",
    "ContinuumBlock",
    "Block",
    "PresentationSection",
    "ResponsesSection",
    "RecruitmentSection",
    "AnalysisSection",
    "MOTIONS",
    "CLIP_FORMATS",
    "TIMELINE_KEYS",
    "TIMELINE_DEFAULTS",
    "fill_block",
    "fill_item",
    "item_timeline",
    "canonical_au",
    "did_you_mean",
    "toml_type",
]

#: The schema version this facsim reads (the ``facsim_protocol`` key).
SCHEMA_VERSION = 1
#: The values of a block's ``design`` key.
DESIGNS = ("factorial", "list", "domain-map", "continuum")
#: Top-level tables whose keys later work defines (table -> who owns it); none at present, the loader's message
#: for a key in such a table stays ready for the next one.
RESERVED_SECTIONS: dict[str, str] = {}

FORMATS = tuple(SET_FORMATS)
DTYPES = SAMPLE_TYPES
#: The levels of the ``motion`` factor: a still image at the apex, or a clip.
MOTIONS = ("static", "dynamic")
#: How a continuum block's dynamic steps move (``morph_motion``): ``unfold`` from neutral, or ``a-to-b``.
MORPH_MOTIONS = ("unfold", "a-to-b")
#: The values of ``[stimuli].clip_format``: the extension of the clips of dynamic stimuli.
CLIP_FORMATS = ("webm", "mp4", "mkv")
#: The timeline keys of a block (and of ``[stimuli]``): given, they make the block's stimuli dynamic unless
#: ``motion`` says otherwise.
TIMELINE_KEYS = ("rise", "apex", "offset", "easing", "fps", "delays")
#: What a dynamic block's timeline keys are when neither it nor ``[stimuli]`` gives them (``facsim animate``'s
#: defaults: rise 500 ms, apex 1000 ms, offset 500 ms, the natural easing, 30 frames a second, no delays).
TIMELINE_DEFAULTS = {"rise": [500], "apex": [1000], "offset": [500], "easing": ["natural"], "fps": 30, "delays": {}}
_MAX_MS = 600_000  # ten minutes, as stimuli.motion.timing allows


# -- names ---------------------------------------------------------------------------------------------------------

def _recipe_set(value: object) -> str:
    name = _name(value, "a recipe set")
    if name not in RECIPE_SETS:
        raise _unknown("recipe set", name, RECIPE_SETS)
    return RECIPE_SETS.canonical(name)


def _all_expressions() -> list[str]:
    names: list[str] = []
    for recipe_set in RECIPE_SETS.values():
        names.extend(n for n in recipe_set.recipes if n not in names)
    return names


def _expression(value: object) -> str:
    name = _name(value, "an expression").lower()
    valid = _all_expressions()
    if name not in valid:
        raise _unknown("expression", name, valid)
    return name


def _view(value: object) -> str:
    name = _name(value, "a view").lower()
    if name not in VIEWS:
        raise _unknown("view", name, VIEWS)
    return "profile-left" if name == "profile" else name  # one spelling per picture: 'profile' is profile-left


def _identity(value: object) -> str:
    name = _name(value, "an identity").lower()
    valid = identity_names()
    if name not in valid:
        raise _unknown("identity", name, valid)
    return name


def _light(value: object) -> str:
    name = _name(value, "a light preset").lower()
    if name not in LIGHTS:
        raise _unknown("light preset", name, LIGHTS)
    return name


def canonical_au(token: object) -> str:
    """The canonical spelling of an AU token: side prefix, code, then a letter A-E when the weight is a letter's
    weight in the default scale, nothing for weight 1, else ``:`` and the weight (``"l14a"`` -> ``"L14A"``,
    ``"12:0.5"`` -> ``"12C"``, ``"AU25:0.40"`` -> ``"25:0.4"``)."""
    text = _name(token, "an AU token")
    try:
        return canonical_token(parse_au(text))
    except FacsimError as exc:
        raise ValueError(str(exc)) from None


def _au_token(value: object, info: ValidationInfo) -> str:
    """A canonical AU token that the rig in the validation context (default: the packaged head) can show."""
    token = canonical_au(value)
    rig = as_rig((info.context or {}).get("rig"))
    why = rig.au_problem(token)
    if why is not None:
        raise ValueError(f"AU {token!r} cannot be shown on this rig: {why}")
    return token


def _au_sort_key(token: str) -> tuple:
    spec = parse_au(token)
    return (spec.code, spec.side or "", spec.weight)


def _au_list(tokens: list[str]) -> list[str]:
    """AUs combine order-free (the mapping sums them in a canonical order), so store them sorted."""
    return sorted(tokens, key=_au_sort_key)


def _intensity(value: object) -> float:
    if isinstance(value, str):
        letter = value.strip().upper()
        if letter in DEFAULT_SCALE.letters:
            return DEFAULT_SCALE.weight(letter)
        raise ValueError(f"intensity {value!r} is neither a number in (0, 1] nor a FACS letter A-E")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"an intensity is a number in (0, 1] or a letter A-E, got {toml_type(value)} ({value!r})")
    x = float(value)
    if x == 0.0:
        raise ValueError("intensity 0 is the neutral face: list the expression 'neutral' instead")
    if not (math.isfinite(x) and 0.0 < x <= 1.0):
        raise ValueError(f"intensity {value!r} is outside (0, 1]")
    return x


def _background(value: object) -> str:
    """``"transparent"``, ``"#rrggbb"`` (sRGB) or a grey level 0..255 (sRGB) -> ``"transparent"`` / ``"#rrggbb"``."""
    if isinstance(value, bool):
        raise ValueError("a background is 'transparent', '#RRGGBB' or a grey level 0..255 (sRGB), got a boolean")
    if isinstance(value, int):
        if not 0 <= value <= 255:
            raise ValueError(f"a grey-level background lies in 0..255 (sRGB), got {value}")
        return "#" + f"{value:02x}" * 3
    if isinstance(value, str):
        text = value.strip().lower()
        if text == "transparent":
            return text
        if len(text) == 7 and text[0] == "#" and all(c in "0123456789abcdef" for c in text[1:]):
            return text
        raise ValueError(f"a background is 'transparent', '#RRGGBB' or a grey level 0..255 (sRGB), got {value!r}")
    raise ValueError(f"a background is 'transparent', '#RRGGBB' or a grey level 0..255 (sRGB), got "
                     f"{toml_type(value)} ({value!r})")


def _point(value: object) -> list[float]:
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in value))
    if not ok:
        raise ValueError(f"a domain-map point is [x, y] (two numbers in -1..1), got {value!r}")
    x, y = (float(c) for c in value)
    for axis, c in (("x", x), ("y", y)):
        if not (math.isfinite(c) and -1.0 <= c <= 1.0):
            raise ValueError(f"domain-map {axis} must lie in [-1, 1], got {c!r}")
    return [x + 0.0, y + 0.0]  # + 0.0 turns -0.0 into 0.0


def _unique(key: Callable[[Any], Any] = lambda v: v) -> AfterValidator:
    def check(values: list) -> list:
        seen: dict = {}
        for i, v in enumerate(values):
            k = key(v)
            if k in seen:
                raise ValueError(f"item {i} repeats item {seen[k]} ({v!r}): each level may appear once")
            seen[k] = i
        return values
    return AfterValidator(check)


def _skin(value: object) -> Optional[str]:
    """A skin string (:func:`stimuli.colour.specs.parse_skin`) in its canonical spelling: ``preset:NAME`` (name
    lower-case), ``L=..,a=..,b=..`` or ``melanin=..,haemoglobin=..`` (numbers in their shortest form). The default
    skin (:data:`DEFAULT_SKIN`) is stored as ``None``, so writing it and leaving it out are one protocol."""
    text = _name(value, "a skin")
    try:
        spec = parse_skin(text)
    except FacsimError as exc:
        raise ValueError(str(exc)) from None
    if spec.kind == "preset":
        canonical = f"preset:{spec.name}"
        return None if canonical == DEFAULT_SKIN else canonical
    if spec.kind == "lab":
        return "L={},a={},b={}".format(*(_number_text(v) for v in spec.lab))
    return f"melanin={_number_text(spec.melanin)},haemoglobin={_number_text(spec.haemoglobin)}"


def _number_text(x: float, sign: bool = False) -> str:
    x = float(x) + 0.0
    text = str(int(x)) if x.is_integer() and abs(x) < 2 ** 53 else repr(x)
    return ("+" + text) if sign and x > 0 else text


def _tint(value: object) -> str:
    """A tint string (:func:`stimuli.colour.specs.parse_tint`) in its canonical spelling: a named tint as
    ``name:STRENGTH`` (the tint's default strength written out), a regional change as ``REGIONS:CHANGES``
    (regions lower-case, de-duplicated, in :data:`stimuli.colour.tints.REGIONS` order; only the non-zero
    ``dL``, ``da``, ``db`` in that order, or ``haemoglobin``), then ``@expression`` when coupled."""
    text = _name(value, "a tint")
    try:
        spec = parse_tint(text)
    except FacsimError as exc:
        raise ValueError(str(exc)) from None
    tint = spec.tint
    if tint.name in tint_names():
        canonical = f"{tint.name}:{_number_text(spec.base_strength)}"
    else:
        regions = ",".join(r for r in REGIONS if r in tint.regions)
        if tint.lab is not None:
            changes = ",".join(f"{k}={_number_text(v, sign=True)}" for k, v in zip(("dL", "da", "db"), tint.lab)
                               if v != 0.0) or "dL=0"
        else:
            changes = f"haemoglobin={_number_text(tint.d_haemoglobin, sign=True)}"
        canonical = f"{regions}:{changes}"
    return canonical + (COUPLING_SUFFIX if spec.coupled_to_expression else "")


def _max_tints() -> int:
    return MAX_TINTS


def _tint_combination(values: list) -> list:
    if len(values) > _max_tints():
        raise ValueError(f"at most {_max_tints()} tints per picture, got {len(values)}")
    return values


def _combinations(value: object) -> object:
    if isinstance(value, list) and any(isinstance(v, str) for v in value):
        raise ValueError("a block's `tints` is a list of tint combinations, each a list of tint strings (like "
                         "`aus`): write tints = [[], [\"anger-flush:0.8@expression\"]], not a flat list")
    return value


def _one_or_list(value: object) -> object:
    return [value] if isinstance(value, str) else value


def _ms(value: object) -> int:
    """A duration in whole milliseconds, 0..600000 (TOML integers only: ``200``, not ``200.0`` or ``"200"``)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"a duration is a whole number of milliseconds (an integer >= 0), got {toml_type(value)} "
                         f"({value!r})")
    if not 0 <= value <= _MAX_MS:
        raise ValueError(f"a duration lies in 0..{_MAX_MS} ms, got {value}")
    return int(value)


def _easing(value: object) -> str:
    """An easing name (:data:`stimuli.motion.EASINGS`) in its canonical spelling: the name lower-case, the
    sigmoid always with its slope (``sigmoid`` -> ``sigmoid:10``)."""
    text = _name(value, "an easing")
    try:
        easing = parse_easing(text)
    except (FacsimError, ValueError) as exc:
        raise ValueError(str(exc)) from None
    return f"sigmoid:{_number_text(easing.slope)}" if easing.name == "sigmoid" else easing.name


def _fps(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"fps is a whole number of frames a second, got {toml_type(value)} ({value!r})")
    if not FPS_RANGE[0] <= value <= FPS_RANGE[1]:
        raise ValueError(f"fps lies in {FPS_RANGE[0]}..{FPS_RANGE[1]}, got {value}")
    return int(value)


def _delays(value: object) -> dict[str, int]:
    """``{ "6" = 150 }``: AU code (a string of digits, as TOML keys are) -> delay in ms; stored with the codes
    in their plain spelling (``"06"`` -> ``"6"``) and sorted by code."""
    if not isinstance(value, dict):
        raise ValueError(f"delays is a table of AU code -> ms (delays = {{ \"6\" = 150 }}), got {toml_type(value)}")
    out: dict[int, int] = {}
    for key, ms in value.items():
        text = str(key).strip().upper().removeprefix("AU")
        if not text.isdigit() or int(text) not in AU_TABLE:
            raise ValueError(f"delays: {key!r} is not an AU code (a number of the AU table, e.g. \"6\")")
        if int(text) in out:
            raise ValueError(f"delays: AU{int(text)} is given twice")
        try:
            out[int(text)] = _ms(ms)
        except ValueError as exc:
            raise ValueError(f"delays: AU{int(text)}: {exc}") from None
    return {str(code): out[code] for code in sorted(out)}


RecipeSetName = Annotated[str, PlainValidator(_recipe_set)]
ExpressionName = Annotated[str, PlainValidator(_expression)]
ViewName = Annotated[str, PlainValidator(_view)]
LightName = Annotated[str, PlainValidator(_light)]
IdentityName = Annotated[str, PlainValidator(_identity)]
AUToken = Annotated[str, PlainValidator(_au_token)]
AUList = Annotated[list[AUToken], AfterValidator(_au_list)]
Intensity = Annotated[float, PlainValidator(_intensity)]
Background = Annotated[str, PlainValidator(_background)]
Point = Annotated[list[float], PlainValidator(_point)]
Size = Annotated[int, Field(ge=SIZE_RANGE[0], le=SIZE_RANGE[1])]
Repetitions = Annotated[int, Field(ge=1, le=1000)]
RecipeSets = Annotated[list[RecipeSetName], BeforeValidator(_one_or_list), Field(min_length=1), _unique()]
Poles = Annotated[list[ExpressionName], Field(min_length=4, max_length=4)]
BlockName = Annotated[str, Field(min_length=1, max_length=64)]
Skin = Annotated[Optional[str], PlainValidator(_skin)]
TintText = Annotated[str, PlainValidator(_tint)]
Tints = Annotated[list[TintText], AfterValidator(_tint_combination)]
Ms = Annotated[int, PlainValidator(_ms)]
EasingName = Annotated[str, PlainValidator(_easing)]
Motions = Annotated[list[Literal[MOTIONS]], Field(min_length=1), _unique()]
MsLevels = Annotated[list[Ms], Field(min_length=1), _unique()]
EasingLevels = Annotated[list[EasingName], Field(min_length=1), _unique()]
Fps = Annotated[int, PlainValidator(_fps)]
Delays = Annotated[dict[str, int], PlainValidator(_delays)]


def _one_level(key: str, example: str) -> BeforeValidator:
    """A list item's timeline key holds one value: a list of levels is refused with the spelling to use."""
    def check(value: object) -> object:
        if isinstance(value, list):
            raise ValueError(f"a list item's {key} is one value, not a list of levels: write {key} = {example} "
                             f"(levels to cross belong to the block: {key} = [{example}, ...])")
        return value
    return BeforeValidator(check)


ItemMotion = Annotated[Literal[MOTIONS], _one_level("motion", '"dynamic"')]
ItemRise = Annotated[Ms, _one_level("rise", "500")]
ItemApex = Annotated[Ms, _one_level("apex", "1000")]
ItemOffset = Annotated[Ms, _one_level("offset", "500")]
ItemEasing = Annotated[EasingName, _one_level("easing", '"natural"')]


class _Timed(_Model):
    """The timeline keys of a block (see :class:`StimulusDefaults`): ``motion``, ``rise``, ``apex``, ``offset`` and
    ``easing`` are level lists crossed with the block's other factors (for its dynamic stimuli), ``fps`` and
    ``delays`` one value for the block. Omitted, each is the ``[stimuli]`` default, else
    :data:`TIMELINE_DEFAULTS`; ``motion`` is ``["dynamic"]`` when some timeline key is given (in the block or
    ``[stimuli]``), else ``["static"]``. After validation a block without a dynamic level holds ``None`` in
    every timeline key but ``motion``."""

    motion: Optional[Motions] = None
    rise: Optional[MsLevels] = None
    apex: Optional[MsLevels] = None
    offset: Optional[MsLevels] = None
    easing: Optional[EasingLevels] = None
    fps: Optional[Fps] = None
    delays: Optional[Delays] = None
    # the timeline keys written in the block itself (set when it is filled): the checks name them
    _written: Optional[frozenset] = PrivateAttr(default=None)

    def timeline_keys_written(self) -> tuple[str, ...]:
        """The timeline keys (``motion`` first) written in this block, not inherited, in :data:`TIMELINE_KEYS`
        order."""
        written = self._written
        if written is None:
            written = frozenset(k for k in ("motion", *TIMELINE_KEYS) if getattr(self, k) is not None)
        return tuple(k for k in ("motion", *TIMELINE_KEYS) if k in written)


class _Crossed(_Timed):
    """Crossing factors shared by the factorial, domain-map and continuum designs: every face of the block is
    made at every combination of these levels. Omitted, each is the one-level list of the ``[stimuli]``
    default (``views = [view]`` ...)."""

    name: Optional[BlockName] = None
    views: Optional[Annotated[list[ViewName], Field(min_length=1), _unique()]] = None
    lights: Optional[Annotated[list[LightName], Field(min_length=1), _unique()]] = None
    sizes: Optional[Annotated[list[Size], Field(min_length=1), _unique()]] = None
    backgrounds: Optional[Annotated[list[Background], Field(min_length=1), _unique()]] = None
    masks: Optional[Annotated[list[bool], Field(min_length=1), _unique()]] = None
    skins: Optional[Annotated[list[Skin], Field(min_length=1), _unique()]] = None
    tints: Optional[Annotated[list[Tints], BeforeValidator(_combinations), Field(min_length=1),
                              _unique(tuple)]] = None
    identities: Optional[Annotated[list[IdentityName], Field(min_length=1), _unique()]] = None
    repetitions: Optional[Repetitions] = None


class FactorialBlock(_Crossed):
    """``design = "factorial"``: the full cross of recipe sets x expressions x intensities x AU combinations x
    skins x tint combinations x views x lights x sizes x backgrounds x masks x repetitions, in that nesting
    order (the last varies fastest).

    * ``recipes``: a set name or a list of them (default: ``[stimuli].recipes``);
    * ``expressions``: expression names of every listed set (``neutral`` included);
    * ``intensities``: numbers in (0, 1] or FACS letters A-E (stored as their default-scale weights:
      A 0.10, B 0.25, C 0.50, D 0.80, E 1.0); default ``[1.0]``;
    * ``aus``: AU combinations added on top of the expression, each a list of tokens (``[[], ["L14A"]]`` makes
      every face with and without AU14 on the left); default ``[[]]`` (none);
    * ``skins`` (crossed by every design but list): skin strings (``preset:ita-brown``, ``L=62,a=12,b=18``,
      ``melanin=0.1,haemoglobin=0.05``); default ``[stimuli].skin``;
    * ``tints`` (crossed by every design but list): tint combinations, each a list of at most 4 tint strings
      (``[[], ["anger-flush:0.8@expression"]]``); default ``[stimuli].tints``;
    * ``identities`` (crossed by every design but list): face identities (``facsim identities list``:
      ``base``, ``f-young-a``, ...); default ``[stimuli].identity``. Crossed outside skins.

    **Neutral appears once**, not once per intensity or recipe set: ``neutral`` has no intensity (its factors
    record intensity 0 and no recipe set) and is the same base face in every set, so it is crossed with the AU
    combinations, views, lights, sizes, backgrounds, masks and repetitions only, at its place among the
    expressions of the first recipe set. A block with E non-neutral expressions, I intensities, S sets and
    neutral makes ``(S*E*I + 1) * A * N * K * T * V * L * Z * B * M * R`` stimuli (N identities, K skins, T tint
    combinations).
    """

    design: Literal["factorial"]
    recipes: Optional[RecipeSets] = None
    expressions: Annotated[list[ExpressionName], Field(min_length=1), _unique()]
    intensities: Annotated[list[Intensity], Field(min_length=1), _unique()] = Field(default_factory=lambda: [1.0])
    aus: Annotated[list[AUList], Field(min_length=1), _unique(tuple)] = Field(default_factory=lambda: [[]])


class MorphSpec(_Model):
    """``morph = { from = "happiness", to = "sadness", t = 0.25 }``: the point ``t`` (0..1) of the continuum from
    one expression to another of the item's recipe set, Eq. 1 between the two faces; the item's ``intensity``
    (default 1) is the intensity of both ends."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, populate_by_name=True)

    from_: ExpressionName = Field(alias="from")
    to: ExpressionName
    t: Annotated[float, Field(ge=0.0, le=1.0)]


class ListItem(_Model):
    """One explicitly listed stimulus (``[[stimuli.blocks.items]]``).

    The face is at most one of ``expression`` (with ``intensity``, default 1), ``map`` (a domain-map point
    ``[x, y]`` with the block's ``poles``) and ``morph`` (see :class:`MorphSpec`); ``aus`` are added on top of it
    (or make the whole face when none of the three is given). ``recipes``, ``view``, ``light``, ``size``,
    ``background``, ``mask``, ``skin``, ``tints`` (one combination) and ``identity`` override the ``[stimuli]``
    defaults for this item; ``poles`` (only with ``map``) overrides Algorithm 1's default poles (happiness,
    anger, sadness, fear at +y, -y, +x, -x).

    **Timeline overrides** (what the designer saves for a dynamic face): ``motion`` (``"static"`` or
    ``"dynamic"``), ``rise``, ``apex``, ``offset`` (whole ms), ``easing``, ``fps`` and ``delays`` (a table AU
    code -> ms), each one value. Each key the item gives replaces that key's levels in the block (or
    ``[stimuli]``) by its one value, for this item only; the keys it omits keep the block's levels (or, in a
    block without a dynamic level, the ``[stimuli]`` defaults, else :data:`TIMELINE_DEFAULTS`), so an item in a
    block with one level per key is one stimulus, and one in a block with ``rise = [200, 500]`` that gives only
    ``apex`` is crossed with both rises. An item that gives any timeline key is dynamic only (its ``motion`` is
    ``["dynamic"]``) unless it says ``motion = "static"``; ``motion = "static"`` alone makes the item the still
    even in a dynamic block; an item with no timeline key takes the block's motion levels. ``delays`` replaces
    the block's whole table. The block's rules hold for the item (see :mod:`stimuli.protocol.checks`), reported
    at the item's key: neutral alone cannot move (nor a ``map`` item at the map's centre without ``aus``), and
    each delay must name an AU the item's face has (a map or morph item's extra ``aus``). A dynamic ``map``
    item travels from the map's centre to its point and back, a dynamic ``morph`` item unfolds from neutral at
    its ``t`` (:meth:`~stimuli.protocol.design.MotionSpec.timeline`). :func:`item_timeline` gives an item's levels.
    """

    expression: Optional[ExpressionName] = None
    intensity: Optional[Intensity] = None
    aus: AUList = Field(default_factory=list)
    map: Optional[Point] = None
    poles: Optional[Poles] = None
    morph: Optional[MorphSpec] = None
    recipes: Optional[RecipeSetName] = None
    view: Optional[ViewName] = None
    light: Optional[LightName] = None
    size: Optional[Size] = None
    background: Optional[Background] = None
    mask: Optional[bool] = None
    skin: Skin = None
    tints: Optional[Tints] = None
    identity: Optional[IdentityName] = None
    motion: Optional[ItemMotion] = None
    rise: Optional[ItemRise] = None
    apex: Optional[ItemApex] = None
    offset: Optional[ItemOffset] = None
    easing: Optional[ItemEasing] = None
    fps: Optional[Fps] = None
    delays: Optional[Delays] = None

    def timeline_keys_written(self) -> tuple[str, ...]:
        """The timeline keys (``motion`` first) this item gives, in :data:`TIMELINE_KEYS` order."""
        return tuple(k for k in ("motion", *TIMELINE_KEYS) if getattr(self, k) is not None)

    def moves_itself(self) -> bool:
        """Whether the item's own keys make it dynamic: ``motion = "dynamic"``, or a timeline key without
        ``motion``."""
        return self.motion == "dynamic" or (self.motion is None and any(getattr(self, k) is not None
                                                                         for k in TIMELINE_KEYS))


class ListBlock(_Timed):
    """``design = "list"``: the stimuli of ``items`` (``[[stimuli.blocks.items]]``, at least one), in order,
    each made ``repetitions`` times (default ``[stimuli].repetitions``); with timeline keys each item is crossed
    with the block's motion and timing levels (every kind of item moves: see
    :meth:`~stimuli.protocol.design.MotionSpec.timeline`). An item's own timeline keys override the block's for that item (see :class:`ListItem`); a block
    without a dynamic level whose items move holds, after validation, the values its items take for the keys
    they omit (the ``[stimuli]`` defaults, else :data:`TIMELINE_DEFAULTS`), ``motion`` staying ``["static"]``."""

    design: Literal["list"]
    name: Optional[BlockName] = None
    repetitions: Optional[Repetitions] = None
    items: Annotated[list[ListItem], Field(min_length=1)]


class DomainMapBlock(_Crossed):
    """``design = "domain-map"``: points of Alkawaz et al.'s (2015) control domain, Algorithm 1.

    Give exactly one of ``n`` (the ``n x n`` grid of :func:`stimuli.blend.grid`: coordinates
    ``(2i - (n-1)) / (n-1)``, i = 0..n-1, row-major in y then x, so (0, 0), the neutral face, is on the grid when
    n is odd) and ``points`` (explicit ``[x, y]`` pairs in [-1, 1]). ``poles`` are the expressions at +y, -y,
    +x, -x (default happiness, anger, sadness, fear), each at full intensity, from every set of ``recipes``.
    Count: ``S * P * K * T * V * L * Z * B * M * R`` with P = n^2 or len(points), times the motion levels.

    With a dynamic level (timeline keys) each point other than the centre is also a clip: the face travels
    from the map's centre (the neutral face) to the point over ``rise``, holds it over ``apex`` and returns over
    ``offset``, as the designer moves a map point (:func:`stimuli.motion.map_path`); the centre has its still
    only. The faces have no extra AUs, so the block takes no ``delays``.
    """

    design: Literal["domain-map"]
    recipes: Optional[RecipeSets] = None
    poles: Poles = Field(default_factory=lambda: list(DEFAULT_POLES))
    n: Optional[Annotated[int, Field(ge=2, le=101)]] = None
    points: Optional[Annotated[list[Point], Field(min_length=1), _unique(tuple)]] = None


class ContinuumBlock(_Crossed):
    """``design = "continuum"``: morph continua between two expressions in ``steps`` = k steps,
    t = 0, 1/(k-1), ..., 1 (Eq. 1 between the two faces; t = 0 is the first expression of the pair).

    ``pairs`` lists ``[from, to]`` expression pairs of every set of ``recipes``; ``intensity`` (default 1) is the
    intensity of both ends. Count: ``S * len(pairs) * k * K * T * V * L * Z * B * M * R``, times the motion
    levels.

    With a dynamic level (timeline keys) each step is also a clip of that step unfolding like an expression:
    the blend ``(1-t)A + tB`` with both ends' intensity times the envelope, from neutral over ``rise`` to the
    step's still, held over ``apex``, back over ``offset``. With ``morph_motion = "a-to-b"`` the face moves
    along the continuum instead: from A (t = 0) to the step's t over ``rise``, held over ``apex``, back to A over
    ``offset`` (``facsim animate --morph A,B`` is the step t = 1), so the step t = 0 has its still only. Either
    way the apex frames are the step's still. The faces have no extra AUs, so the block takes no ``delays``.
    """

    design: Literal["continuum"]
    recipes: Optional[RecipeSets] = None
    pairs: Annotated[list[Annotated[list[ExpressionName], Field(min_length=2, max_length=2)]], Field(min_length=1),
                     _unique(tuple)]
    steps: Annotated[int, Field(ge=2, le=1001)]
    intensity: Intensity = 1.0
    morph_motion: Literal[MORPH_MOTIONS] = "unfold"


#: One ``[[stimuli.blocks]]`` entry; its ``design`` key says which model applies.
Block = Annotated[Union[FactorialBlock, ListBlock, DomainMapBlock, ContinuumBlock], Field(discriminator="design")]


class StimulusDefaults(_Model):
    """The keys of ``[stimuli]`` other than ``blocks``: defaults for every block and item, and the output format.

    ============== ===================================================== ==============
    key            meaning                                               default
    ============== ===================================================== ==============
    recipes        recipe set (``alkawaz2015``, ``emfacs``)              ``alkawaz2015``
    size           image side in pixels, 16..8192                        512
    samples        MSAA samples: 0 (off), 1, 2, 4, 8, 16                 4
    view           ``frontal``, ``three-quarter-left`` ... (see README)  ``frontal``
    light          ``neutral``, ``studio``, ``top``                      ``neutral``
    background     ``transparent``, ``#RRGGBB`` or grey 0..255, sRGB     ``#bcbcbc`` (188)
    mask           an oval mask around the face                          false
    format         ``png``, ``tif`` or ``exr``                           ``png``
    dtype          ``uint8``, ``uint16`` (sRGB) or ``float`` (linear)    ``uint8``
    repetitions    distinct stimuli per condition, 1..1000               1
    seed           base of every stimulus's seed, an integer >= 0        0
    skin           ``preset:NAME``, ``L=..,a=..,b=..`` or                ``preset:ita-intermediate``
                   ``melanin=..,haemoglobin=..``
    tints          at most 4 tint strings (``anger-flush:0.6``,          ``[]``
                   ``cheeks:da=+8``, ``fear-pallor:1@expression``)
    identity       face identity (``facsim identities list``)            ``base``
    calibrate_     scale AU weights per identity so an AU moves every    false
    intensity      face by the base face's relative amount
    motion         levels ``static`` (the apex still) and ``dynamic``    see below
                   (a clip)
    rise, apex,    levels in whole ms (onset neutral -> apex, hold,      500, 1000, 500
    offset         apex -> neutral; offset 0 ends the clip at the apex)
    easing         levels: ``natural``, ``linear``, ``smoothstep``,      ``natural``
                   ``sigmoid:SLOPE``
    fps            frames a second of the clips, 1..120                  30
    delays         per-AU onset delays in ms, ``{ "6" = 150 }``          none
    clip_format    ``webm`` (VP9), ``mp4`` (H.264), ``mkv`` (FFV1)       ``webm``
    ============== ===================================================== ==============

The timeline keys (``motion`` to ``delays``) are defaults of every block's own (:class:`_Timed`); ``motion``
defaults to ``["dynamic"]`` when a timeline key is given anywhere a block inherits from, else ``["static"]``,
so a protocol without them makes the still images it always made.

    PNG holds uint8 and uint16, TIFF all three, EXR float only. Each stimulus's seed is derived from ``seed``,
    its parameters and its repetition index (:mod:`stimuli.protocol.design`), so repetitions are distinct
    stimuli with their own seeds; today no step of the renderer is random, and the seed is recorded so that a
    later random factor (e.g. skin texture noise) is reproducible.

    Skin and tint strings are parsed (:mod:`stimuli.colour.specs`) and stored in a canonical spelling (see
    :func:`_skin`, :func:`_tint`), so ``preset:ITA-Brown`` and ``preset:ita-brown``, ``anger-flush`` and
    ``anger-flush:1`` (its default strength), ``cheeks:da=+8`` and ``cheeks: da=8.0`` are one protocol and one
    picture; the default skin is stored as ``None``.
    """

    recipes: RecipeSetName = "alkawaz2015"
    size: Size = 512
    samples: Literal[SAMPLES] = 4
    view: ViewName = "frontal"
    light: LightName = "neutral"
    background: Background = "#bcbcbc"
    mask: bool = False
    format: Literal[FORMATS] = "png"
    dtype: Literal[DTYPES] = "uint8"
    repetitions: Repetitions = 1
    seed: Annotated[int, Field(ge=0, le=2 ** 63 - 1)] = 0
    skin: Skin = None
    tints: Tints = Field(default_factory=list)
    identity: IdentityName = "base"
    calibrate_intensity: bool = False
    motion: Optional[Motions] = None
    rise: Optional[MsLevels] = None
    apex: Optional[MsLevels] = None
    offset: Optional[MsLevels] = None
    easing: Optional[EasingLevels] = None
    fps: Optional[Fps] = None
    delays: Optional[Delays] = None
    clip_format: Literal[CLIP_FORMATS] = "webm"


_CROSSED = (("views", "view"), ("lights", "light"), ("sizes", "size"), ("backgrounds", "background"),
            ("masks", "mask"), ("skins", "skin"), ("tints", "tints"), ("identities", "identity"))
_ITEM_DEFAULTS = ("recipes", "view", "light", "size", "background", "mask", "tints", "identity")


def fill_item(item: "ListItem", defaults: StimulusDefaults) -> "ListItem":
    """A copy of a list item with its recipe set, view, light, size, background and mask from ``defaults``
    where it gives none, and (for a map point) Algorithm 1's default poles."""
    fill: dict[str, Any] = {k: getattr(defaults, k) for k in _ITEM_DEFAULTS if getattr(item, k) is None}
    if "skin" not in item.model_fields_set:  # an item's skin None is the default skin only when written
        fill["skin"] = defaults.skin
    if item.map is not None and item.poles is None:
        fill["poles"] = list(DEFAULT_POLES)
    return item.model_copy(update=fill)


def fill_block(block: BaseModel, defaults: StimulusDefaults, index: int) -> BaseModel:
    """A copy of ``block`` with every value it inherits filled in: ``name`` (``block1``, ``block2``... by
    position), ``repetitions``, the recipe sets and the crossing factors of the defaults (one-level lists), and
    its list items (:func:`fill_item`)."""
    update: dict[str, Any] = _timeline_fill(block, defaults)
    if block.name is None:
        update["name"] = f"block{index + 1}"
    if block.repetitions is None:
        update["repetitions"] = defaults.repetitions
    if isinstance(block, ListBlock):
        update["items"] = [fill_item(item, defaults) for item in block.items]
    else:
        if block.recipes is None:
            update["recipes"] = [defaults.recipes]
        for plural, singular in _CROSSED:
            if getattr(block, plural) is None:
                update[plural] = [getattr(defaults, singular)]
    written = block.timeline_keys_written()
    block = block.model_copy(update=update)
    block._written = frozenset(written)
    return block


def _timeline_fill(block: BaseModel, defaults: StimulusDefaults) -> dict[str, Any]:
    """The timeline keys of ``block`` filled in (see :class:`_Timed`): every key ``None`` unless a level is
    dynamic, or (a list block) an item moves by its own keys."""
    given = any(getattr(block, k) is not None or getattr(defaults, k) is not None for k in TIMELINE_KEYS)
    motion = block.motion or defaults.motion or (["dynamic"] if given else ["static"])
    update: dict[str, Any] = {"motion": list(motion)}
    # what a moving item of a still block takes for the keys it omits (so the protocol hash covers it)
    items_move = isinstance(block, ListBlock) and any(item.moves_itself() for item in block.items)
    for key in TIMELINE_KEYS:
        if "dynamic" not in motion and not items_move:
            update[key] = None
        else:
            own, inherited = getattr(block, key), getattr(defaults, key)
            value = own if own is not None else inherited if inherited is not None else TIMELINE_DEFAULTS[key]
            update[key] = value.copy() if isinstance(value, (list, dict)) else value
    return update


#: The timeline keys whose values are level lists (the others, ``fps`` and ``delays``, one value per block).
_LEVEL_KEYS = ("motion", "rise", "apex", "offset", "easing")


def item_timeline(item: ListItem, block: ListBlock) -> dict[str, Any]:
    """The timeline levels of one item of a filled list block (:func:`fill_block`).

    Parameters
    ----------
    item : ListItem
        One of ``block.items``.
    block : ListBlock
        The block, filled with its inherited values.

    Returns
    -------
    dict
        ``motion``, ``rise``, ``apex``, ``offset``, ``easing`` (level lists), ``fps`` (int) and ``delays``
        (AU code -> ms): each key the item gives as its one level, the others the block's (see
        :class:`ListItem`); when the item has no dynamic level every key but ``motion`` is ``None``.
    """
    motion = [item.motion] if item.motion is not None else ["dynamic"] if item.moves_itself() else block.motion
    out: dict[str, Any] = {"motion": list(motion)}
    for key in TIMELINE_KEYS:
        own = getattr(item, key)
        if "dynamic" not in motion:
            out[key] = None
        elif own is not None:
            out[key] = [own] if key in _LEVEL_KEYS else own
        else:
            out[key] = getattr(block, key)
    return out


class StimuliSection(StimulusDefaults):
    """``[stimuli]``: the defaults of :class:`StimulusDefaults` and ``[[stimuli.blocks]]`` (at least one).

    The stimulus set is the blocks' stimuli in file order (:func:`stimuli.protocol.expand`). Blocks are filled
    with their inherited values on validation (:func:`fill_block`).
    """

    blocks: Annotated[list[Block], Field(min_length=1)]

    @model_validator(mode="after")
    def _inherit(self) -> "StimuliSection":
        self.blocks = [fill_block(b, self, i) for i, b in enumerate(self.blocks)]
        return self


def _study_name(value: object) -> str:
    name = _name(value, "a study name")
    ok = 0 < len(name) <= 64 and name[0].isascii() and name[0].isalnum() and all(
        c.isascii() and (c.isalnum() or c in "._-") for c in name)
    if not ok:
        raise ValueError(f"a study name is 1-64 characters, ASCII letters, digits, '.', '_' or '-', starting "
                         f"with a letter or digit; got {value!r}")
    return name


class StudySection(_Model):
    """``[study]``: ``name`` (required; 1-64 ASCII letters, digits, ``.``, ``_``, ``-``: it may name output
    folders), ``title``, ``description`` and ``authors``; ``code_when_flagged`` (default true): whether a
    session with a plausibility flag (:data:`stimuli.protocol.analysis.SESSION_FLAGS`) still gets the
    completion code; false: its answers are kept and the participant is told that the session is under
    review."""

    name: Annotated[str, PlainValidator(_study_name)]
    title: str = ""
    description: str = ""
    authors: list[str] = Field(default_factory=list)
    code_when_flagged: bool = True


class ProtocolModel(_Model):
    """A whole protocol file (schema version :data:`SCHEMA_VERSION`).

    Attributes
    ----------
    facsim_protocol : int
        The schema version, :data:`SCHEMA_VERSION`.
    study : StudySection
        ``[study]``.
    stimuli : StimuliSection
        ``[stimuli]``: the design's defaults and blocks.
    presentation, responses, recruitment, analysis : section models
        ``[presentation]``, ``[responses]``, ``[recruitment]`` and ``[analysis]`` (:class:`PresentationSection`
        and its siblings), each defaulted when absent.
    """

    facsim_protocol: Literal[SCHEMA_VERSION]
    study: StudySection
    stimuli: StimuliSection
    presentation: PresentationSection = Field(default_factory=PresentationSection)
    responses: ResponsesSection = Field(default_factory=ResponsesSection)
    recruitment: RecruitmentSection = Field(default_factory=RecruitmentSection)
    analysis: AnalysisSection = Field(default_factory=AnalysisSection)

    def canonical(self) -> dict:
        """The JSON-able dict that the protocol hash covers: every field, defaults filled, keys as in the file.

        Skin, tint and identity keys at their defaults (the default skin, no tints, the base identity, no
        intensity calibration), the plausibility keys at theirs (``code_when_flagged`` true, no flag
        exclusions), ``recruitment.code_on_withdrawal`` at false and ``presentation.response_during_clip`` at
        true are left out, so a protocol that uses none has the hash it had before they existed. So are the
        timeline keys of a block without dynamic stimuli (``motion = ["static"]``, the others ``None``), those of
        ``[stimuli]`` (the blocks hold them filled in), the timeline keys a list item does not give, a continuum's
        ``morph_motion = "unfold"`` and ``clip_format = "webm"``."""
        out = self.model_dump(mode="json", by_alias=True)
        _drop(out["study"], code_when_flagged=True)
        _drop(out["analysis"]["exclusions"], flagged=False, flags=[])
        _drop(out["presentation"], response_during_clip=True)
        stimuli = out["stimuli"]
        _drop(stimuli, skin=None, tints=[], identity="base", calibrate_intensity=False, clip_format="webm")
        for key in ("motion", *TIMELINE_KEYS):  # every block holds them filled in: the defaults say nothing more
            stimuli.pop(key, None)
        _drop(out.get("recruitment") or {}, code_on_withdrawal=False)
        for block in stimuli["blocks"]:
            _drop(block, skins=[None], tints=[[]], identities=["base"], motion=["static"], morph_motion="unfold",
                  **_NO_TIMING)
            for item in block.get("items", []):
                _drop(item, skin=None, tints=[], identity="base", motion=None, **_NO_TIMING)
        # psychometric_over at its default (every factor it can run over) came later: left out the same way
        _drop(out["analysis"], psychometric_over=["intensity", "rise_ms"])
        return out


_NO_TIMING = {k: None for k in TIMELINE_KEYS}


def _drop(table: dict, **absent: Any) -> None:
    for key, value in absent.items():
        if key in table and table[key] == value:
            del table[key]
