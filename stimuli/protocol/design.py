"""Where a protocol's stimulus design becomes a list of stimulus requests (one per image to make).

:func:`expand` walks ``[[stimuli.blocks]]`` in file order and yields, for each block, its stimuli in a fixed
nesting order (the last factor varies fastest):

=============  =========================================================================================
design         order
=============  =========================================================================================
factorial      recipe set, expression, intensity, AU combination, identity, skin, tint combination, view, light, size,
               background, mask, motion and timing, repetition (``neutral`` once per AU combination x view x ... x repetition, not once per
               intensity or recipe set: see :class:`~stimuli.protocol.schema.FactorialBlock`)
list           item, motion and timing, repetition
domain-map     recipe set, point (grid row-major in y then x, or as listed), identity, skin, tint combination,
               view, ..., repetition
continuum      recipe set, pair, step (t = 0 first), identity, skin, tint combination, view, ..., repetition
=============  =========================================================================================

Every request carries the same factor keys (:data:`FACTOR_KEYS`; ``None`` where a factor does not apply), so
a manifest built from them is one tidy table. Numbers are made exactly and without numpy (grid coordinates
``(2i - (n-1)) / (n-1)``, continuum steps ``i / (k-1)``: one correctly rounded division each), so ids do not
depend on a library version.

**Stimulus ids** (:meth:`StimulusRequest.stimulus_id`): ``"s"`` and the first 16 hex digits of the sha256 of
the canonical JSON (:mod:`stimuli.protocol.hashing`) of the request's :meth:`~StimulusRequest.parameters` (the
FaceSpec fields, the render options, the image format, the seed), the rig version and the software version.
They depend on what is drawn, never on labels (block names, factor names, the protocol's name or path), and
reveal nothing about the condition. Expression tokens are written ``NAME:WEIGHT`` (``fear:0.5`` whether the
file said 0.5 or ``C``), AU tokens canonically and sorted, and the recipe set of a face that uses none (neutral,
AUs only) is :class:`~stimuli.face.FaceSpec`'s default, so one face has one id whichever way it was asked for.
The linear background enters ids rounded to 9 decimals, so a last-bit difference of ``pow`` between
platforms cannot change an id. Skin and tints enter in their canonical spelling
(:class:`~stimuli.protocol.schema.StimulusDefaults`), and only when not the default skin and no tints, so the
ids of pictures that use neither are those they had before skin and tints existed. The same holds for the
identity (entered only when not ``base``) and the intensity calibration (only when on).

**Dynamic stimuli** (a block whose ``motion`` levels include ``dynamic``, :class:`~stimuli.protocol.schema.StimulusDefaults`):
every face that moves (an expression other than neutral, or AUs) is crossed, innermost before the repetition,
with ``motion`` and, for its dynamic level, with ``rise`` x ``apex`` x ``offset`` x ``easing`` (in that order);
its static level appears once, with the timing factors ``None``, and is the still it would be without the
motion factor (the same parameters, so the same id). A dynamic request carries a :class:`MotionSpec`; only
then do its parameters hold ``"motion"`` (rise, apex, offset, easing, fps, the delays of the AUs the face has)
and the clip format as ``"format"``. A face that does not move (neutral alone, the domain map's centre) has the
static level only. Every design moves the same way, from the neutral face to the still and back
(:meth:`MotionSpec.timeline`): an expression or AUs unfold along the envelopes; a domain-map point travels
from the map's centre (the neutral face of Algorithm 1) to the point over the rise, holds it over the apex
and returns over the offset; a continuum step ``t`` keeps its position on the continuum and unfolds like an
expression (both ends' intensities times the envelope, so the blend ``(1-t)A + tB`` grows from neutral). The
apex frames are the still. Delays apply to the AUs that move on their own: the recipe's and extra AUs of an
expression, the extra AUs of a map point or a continuum step.
A list item's own timeline keys replace the block's levels of those keys for that item
(:class:`~stimuli.protocol.schema.ListItem`, :func:`timeline_levels`).

**Seeds**: each request's seed is the first 32 bits of the sha256 of the canonical JSON of the protocol's
``[stimuli].seed``, the request's parameters (seed aside) and its repetition index.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field
from typing import Iterator

from ..colour.specs import DEFAULT_SKIN
from ..face import Expression, FaceSpec, Morph, ResolvedFace
from ..facs.notation import AUSpec, parse_au
from ..identity import identity_rig
from ..facs.recipes import recipe_activations
from ..identity.calibration import Calibration, calibration_factors
from ..motion import Phases, Timeline, parse_easing, staggered
from ..output.colour_encoding import srgb_to_linear
from ..picture.options import RenderOptions
from ..rig import FaceRig
from .hashing import canonical_json
from .loaded import Protocol
from .schema import (
    DEFAULT_POLES,
    ContinuumBlock,
    DomainMapBlock,
    FactorialBlock,
    ListBlock,
    TIMELINE_KEYS,
    ListItem,
    ProtocolModel,
    StimuliSection,
    item_timeline,
)

__all__ = ["FACTOR_KEYS", "TIMING_FACTORS", "MotionSpec", "StimulusRequest", "expand", "protocol_model", "expand_with_sources", "grid_points", "continuum_steps",
           "timeline_levels"]

#: The factor keys of every request, in this order.
FACTOR_KEYS = ("block", "design", "recipes", "expression", "intensity", "aus", "map_x", "map_y", "poles",
               "morph_from", "morph_to", "morph_t", "view", "light", "size", "background", "mask", "repetition",
               "skin", "tints", "identity", "calibrate_intensity", "motion", "rise_ms", "apex_ms", "offset_ms",
               "easing")
#: The factors of a dynamic stimulus's timing (``None`` for a static one).
TIMING_FACTORS = ("rise_ms", "apex_ms", "offset_ms", "easing")

_DEFAULT_RECIPES = FaceSpec().recipes


@dataclass(frozen=True)
class MotionSpec:
    """How a dynamic stimulus moves: neutral -> apex -> neutral, drawn as a clip.

    Every AU rises over ``rise`` ms after its delay; the apex hold ``apex`` is the time with every AU at its
    apex: AUs with a shorter delay than the longest (``D``) hold theirs ``D - delay`` ms longer, so all AUs
    leave the apex together, at ``D + rise + apex``, and fall over ``offset`` ms (0: the clip ends at the apex).

    Attributes
    ----------
    rise, apex, offset : int
        Milliseconds.
    easing : str
        The canonical easing name (``natural``, ``linear``, ``smoothstep``, ``sigmoid:SLOPE``).
    fps : int
        Frames a second.
    delays : tuple of (int, int)
        ``(AU code, ms)`` sorted by code: onset delays of AUs the face has.
    clip_format : str
        ``webm``, ``mp4`` or ``mkv``.
    morph_motion : str
        How a continuum step moves (:data:`~stimuli.protocol.schema.MORPH_MOTIONS`): ``unfold`` from neutral,
        or ``a-to-b`` from the continuum's first end.
    """

    rise: int
    apex: int
    offset: int
    easing: str = "natural"
    fps: int = 30
    delays: tuple = ()
    clip_format: str = "webm"
    morph_motion: str = "unfold"

    @property
    def longest_delay(self) -> int:
        """``D``: the longest delay (ms), 0 without delays."""
        return max((ms for _, ms in self.delays), default=0)

    @property
    def apex_onset_ms(self) -> float:
        """When the last moving AU reaches its apex: ``max(delay + rise)``."""
        return float(self.longest_delay + self.rise)

    @property
    def apex_end_ms(self) -> float:
        """When the offset starts: :attr:`apex_onset_ms` + ``apex``."""
        return float(self.longest_delay + self.rise + self.apex)

    def as_dict(self) -> dict:
        """JSON-able, as it enters the stimulus id: the timing, the frame rate and the delays by AU code."""
        out = {"rise_ms": self.rise, "apex_ms": self.apex, "offset_ms": self.offset, "easing": self.easing,
               "fps": self.fps, "delays": {str(code): ms for code, ms in self.delays}}
        if self.morph_motion != "unfold":  # only when used: the other clips keep their ids
            out["morph_motion"] = self.morph_motion
        return out

    def timeline(self, face: FaceSpec) -> Timeline:
        """The :class:`~stimuli.motion.Timeline` of ``face`` moving this way (:meth:`Timeline.of_face
        <stimuli.motion.Timeline.of_face>`, as the designer moves it): an expression and/or AUs, or a continuum
        step, unfold from neutral; a map point travels from the map's centre (:func:`stimuli.motion.map_path`).
        With :attr:`morph_motion` ``a-to-b`` a continuum step moves from its first end to its t
        (:meth:`Timeline.morph <stimuli.motion.Timeline.morph>`)."""
        phases = Phases(rise=self.rise, apex=self.apex, offset=self.offset, easing=parse_easing(self.easing))
        if self.morph_motion == "a-to-b" and face.morph is not None:
            m = face.morph
            main, own = staggered(phases, self.delays)
            return Timeline.morph(m.a, m.b, main, recipes=face.recipes, aus=face.aus, au_phases=own, t=m.t)
        if face.expression is not None and face.expression.name == "neutral":
            face = FaceSpec(recipes=face.recipes, aus=face.aus, poles=face.poles)
        return Timeline.of_face(face, phases, self.delays)


def face_codes(face: FaceSpec) -> set[int]:
    """The AU codes of a face that can be delayed: its recipe's (at its intensity) and its extra AUs (a map
    point's or a continuum step's extra AUs only: the map and the morph move as one)."""
    codes = {a.code for a in face.aus}
    e = face.expression
    if e is not None and e.name != "neutral" and face.map_point is None and face.morph is None:
        codes |= {a.code for a in recipe_activations(face.recipes, e.name, e.intensity) if a.weight > 0}
    return codes


def moves(face: FaceSpec, morph_motion: str = "unfold") -> bool:
    """Whether ``face`` can be dynamic: it differs from the neutral face. An expression (not neutral), AUs, a
    map point other than the map's centre (0, 0), or a continuum step whose ends have some AU at their share;
    with ``morph_motion`` ``a-to-b`` (from the first end) a step other than t = 0."""
    if face_codes(face):
        return True
    if face.morph is not None and morph_motion == "a-to-b":
        return face.morph.t > 0
    if face.map_point is not None:
        return tuple(float(c) for c in face.map_point) != (0.0, 0.0)
    if face.morph is not None:
        m = face.morph
        return any(share > 0 and any(a.weight > 0 for a in recipe_activations(face.recipes, end.name, end.intensity))
                   for end, share in ((m.a, 1.0 - m.t), (m.b, m.t)))
    return False


@dataclass(frozen=True)
class StimulusRequest:
    """One stimulus to make.

    Attributes
    ----------
    factors : dict
        Factor name -> level (JSON-able), the keys of :data:`FACTOR_KEYS`, e.g. ``{"block": "block1",
        "design": "factorial", "recipes": "emfacs", "expression": "fear", "intensity": 0.5, ..., "view":
        "frontal", ..., "repetition": 0, "skin": "preset:ita-intermediate", "tints": ""}``; ``background`` is the
        sRGB ``"#rrggbb"`` or ``"transparent"``; ``skin`` the canonical skin string (the default skin written
        out); ``tints`` the canonical tint strings joined by ``;`` (``""`` for none); ``identity`` the identity's
        name (``base`` for the rig's own face); ``calibrate_intensity`` whether AU weights are normalised per
        identity (the protocol's ``[stimuli].calibrate_intensity``).
    face : FaceSpec
        What :func:`stimuli.face.resolve` takes.
    options : RenderOptions
        Size, MSAA samples, view, light, background (linear RGBA), mask, dtype, skin (``None`` for the default
        skin), tints.
    image_format : str
        ``"png"``, ``"tif"`` or ``"exr"``.
    seed : int or None
        The stimulus's seed (an int for every request :func:`expand` makes).
    identity : str
        The face identity (:func:`stimuli.identity.identity_rig`); ``"base"`` is the rig's own face.
    calibrate_intensity : bool
        Normalise AU weights per identity (:mod:`stimuli.identity.calibration`).
    resolved : ResolvedFace or None
        The face resolved once (:func:`stimuli.protocol.checks.check_protocol` fills it in; not part of the
        request's identity); for a dynamic request the apex face.
    motion : MotionSpec or None
        ``None`` for a still image; for a dynamic stimulus how it moves (the clip's format included).
    """

    factors: dict = field(hash=False)
    face: FaceSpec
    options: RenderOptions
    image_format: str = "png"
    seed: int | None = None
    identity: str = "base"
    calibrate_intensity: bool = False
    resolved: ResolvedFace | None = field(default=None, compare=False, hash=False, repr=False)
    motion: MotionSpec | None = None

    @property
    def file_format(self) -> str:
        """The file's extension: the image format, or the clip format of a dynamic request."""
        return self.image_format if self.motion is None else self.motion.clip_format

    def timeline(self) -> Timeline:
        """The timeline of a dynamic request (:meth:`MotionSpec.timeline`); ValueError for a still."""
        if self.motion is None:
            raise ValueError("a static stimulus has no timeline")
        return self.motion.timeline(self.face)

    def parameters(self) -> dict:
        """Everything that decides the picture, JSON-able: ``{"face", "options", "format", "seed"}``, and
        ``"motion"`` for a dynamic request (``"format"`` then the clip format)."""
        o = self.options
        options = {"size": o.size, "samples": o.samples, "view": o.view, "light": o.light,
                   "background": [round(float(c), 9) for c in o.background], "mask": bool(o.mask), "dtype": o.dtype}
        # only when used: the ids of pictures without skin or tints stay those made before they existed
        if o.skin is not None:
            options["skin"] = o.skin
        if o.tints:
            options["tints"] = list(o.tints)
        out = {
            "face": self.face.as_dict(),
            "options": options,
            "format": self.file_format,
            "seed": self.seed,
        }
        if self.motion is not None:  # only for clips: a still's id is the one it had before clips existed
            out["motion"] = self.motion.as_dict()
        # only when used, like skin and tints: the ids of base-identity pictures stay as they were
        if self.identity != "base":
            out["identity"] = self.identity
        if self.calibrate_intensity:
            out["calibrate_intensity"] = True
        return out

    def on_rig(self, rig: FaceRig) -> FaceRig:
        """The rig this request is drawn on: ``rig`` with the request's identity (cached)."""
        return identity_rig(rig, self.identity)

    def calibration(self, rig: FaceRig) -> Calibration | None:
        """The identity's intensity calibration against ``rig`` when the request asks for one, else None."""
        return calibration_factors(rig, self.identity) if self.calibrate_intensity else None

    def stimulus_id(self, rig_version: str, software_version: str) -> str:
        """``"s"`` + 16 hex digits: stable, opaque, the same for the same picture on the same rig and software."""
        text = canonical_json({"parameters": self.parameters(), "rig": str(rig_version),
                               "software": str(software_version)})
        return "s" + hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def grid_points(n: int) -> list[tuple[float, float]]:
    """The ``n x n`` control-domain grid of :func:`stimuli.blend.grid` (row-major in y then x), computed exactly."""
    if n < 2:
        raise ValueError(f"grid size must be at least 2, got {n}")
    c = [(2 * i - (n - 1)) / (n - 1) + 0.0 for i in range(n)]
    return [(x, y) for y in c for x in c]


def continuum_steps(k: int) -> list[float]:
    """``t = 0, 1/(k-1), ..., 1`` for ``k >= 2`` steps."""
    if k < 2:
        raise ValueError(f"a continuum needs at least 2 steps, got {k}")
    return [i / (k - 1) for i in range(k)]


@functools.lru_cache(maxsize=None)
def _au(token: str) -> AUSpec:
    """A validated protocol's AU token (canonical already) as an activation."""
    return parse_au(token)


def _aus(tokens) -> tuple[AUSpec, ...]:
    return tuple(_au(t) for t in tokens)


def _linear_background(background: str) -> tuple[float, float, float, float]:
    if background == "transparent":
        return (0.0, 0.0, 0.0, 0.0)
    lin = srgb_to_linear([int(background[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    return (float(lin[0]), float(lin[1]), float(lin[2]), 1.0)


class _Maker:
    """Builds requests for one protocol (caches the render-option class and linear backgrounds)."""

    def __init__(self, stimuli: StimuliSection):
        self.stimuli = stimuli
        self._bg: dict[str, tuple] = {}

    def make(self, factors: dict, face: FaceSpec, repetition: int, timing: dict | None = None,
             timed: dict | None = None) -> StimulusRequest:
        s = self.stimuli
        factors = dict(factors)
        motion = None
        if timing is not None:
            codes = face_codes(face)
            delays = tuple((int(c), ms) for c, ms in (timed["delays"] or {}).items() if int(c) in codes)
            motion = MotionSpec(timing["rise_ms"], timing["apex_ms"], timing["offset_ms"], timing["easing"],
                                timed["fps"], delays, s.clip_format, timed.get("morph_motion", "unfold"))
        bg = factors["background"]
        if bg not in self._bg:
            self._bg[bg] = _linear_background(bg)
        skin, tints = factors.pop("skin"), tuple(factors.pop("tints"))
        identity = factors.pop("identity", None) or s.identity
        options = RenderOptions(size=factors["size"], samples=s.samples, view=factors["view"],
                                   light=factors["light"], background=self._bg[bg], mask=factors["mask"],
                                   dtype=s.dtype, skin=skin, tints=tints)
        unseeded = StimulusRequest({}, face, options, s.format, None, identity, s.calibrate_intensity,
                                   motion=motion).parameters()
        digest = hashlib.sha256(canonical_json({"protocol_seed": s.seed, "parameters": unseeded,
                                                "repetition": repetition}).encode("utf-8")).hexdigest()
        full = {k: None for k in FACTOR_KEYS}
        full.update(factors, repetition=repetition, skin=skin or DEFAULT_SKIN, tints=";".join(tints),
                    identity=identity, calibrate_intensity=s.calibrate_intensity,
                    motion="static" if timing is None else "dynamic", **(timing or {}))
        return StimulusRequest(full, face, options, s.format, int(digest[:8], 16), identity, s.calibrate_intensity,
                               motion=motion)


def _crossed(block) -> Iterator[dict]:
    for identity in block.identities:
        yield from _crossed_look(block, identity)


def _crossed_look(block, identity: str) -> Iterator[dict]:
    for skin in block.skins:
        for tints in block.tints:
            for view in block.views:
                for light in block.lights:
                    for size in block.sizes:
                        for background in block.backgrounds:
                            for mask in block.masks:
                                yield {"identity": identity, "skin": skin, "tints": tints, "view": view,
                                       "light": light, "size": size, "background": background, "mask": mask}


def timeline_levels(block, where: tuple) -> dict:
    """The timeline levels (``motion``, ``rise``, ... ``delays``) of the entry at key path ``where`` of a
    filled block: a list item's own (:func:`~stimuli.protocol.schema.item_timeline`), else the block's (a
    continuum's with its ``morph_motion``)."""
    if isinstance(block, ListBlock):
        return item_timeline(block.items[where[4]], block)
    out = {key: getattr(block, key) for key in ("motion", *TIMELINE_KEYS)}
    if isinstance(block, ContinuumBlock):
        out["morph_motion"] = block.morph_motion
    return out


def _timings(timed: dict, face: FaceSpec) -> list[dict | None]:
    """The motion levels of one face: ``None`` for the static level, then a dict of the timing factors per
    dynamic combination (rise, apex, offset, easing; the last varies fastest). A face that does not move has the
    static level only."""
    motion = timed["motion"] or ["static"]
    out: list[dict | None] = []
    for level in motion:
        if level == "static":
            out.append(None)
        elif moves(face, timed.get("morph_motion", "unfold")):
            out += [{"rise_ms": r, "apex_ms": a, "offset_ms": o, "easing": e}
                    for r in timed["rise"] for a in timed["apex"] for o in timed["offset"] for e in timed["easing"]]
    return out


def _factorial(block: FactorialBlock, path: tuple) -> Iterator[tuple[dict, FaceSpec, tuple]]:
    neutral_done = False
    for r, recipes in enumerate(block.recipes):
        for e, expression in enumerate(block.expressions):
            if expression == "neutral":
                if neutral_done:
                    continue
                neutral_done = True
                levels = [(None, 0.0)]
            else:
                levels = [(recipes, i) for i in block.intensities]
            for set_name, intensity in levels:
                for aus in block.aus:
                    face = FaceSpec(expression=Expression("neutral") if set_name is None else
                                    Expression(expression, intensity),
                                    recipes=set_name or _DEFAULT_RECIPES, aus=_aus(aus))
                    factors = {"recipes": set_name, "expression": expression, "intensity": intensity,
                               "aus": "+".join(aus)}
                    yield factors, face, path + ("expressions", e)


def _list(block: ListBlock, path: tuple) -> Iterator[tuple[dict, FaceSpec, tuple]]:
    for i, item in enumerate(block.items):
        yield _item_factors(item), item_face(item), path + ("items", i)


def item_face(item: ListItem) -> FaceSpec:
    intensity = 1.0 if item.intensity is None else item.intensity
    aus = _aus(item.aus)
    if item.expression is not None:
        if item.expression == "neutral":
            return FaceSpec(expression=Expression("neutral"), aus=aus)
        return FaceSpec(expression=Expression(item.expression, intensity), recipes=item.recipes, aus=aus)
    if item.map is not None:
        return FaceSpec(recipes=item.recipes, aus=aus, map_point=(item.map[0], item.map[1]),
                        poles=tuple(item.poles or DEFAULT_POLES))
    if item.morph is not None:
        m = item.morph
        return FaceSpec(recipes=item.recipes, aus=aus, morph=Morph(Expression(m.from_, intensity),
                                                                     Expression(m.to, intensity), float(m.t)))
    return FaceSpec(aus=aus)


def _item_factors(item: ListItem) -> dict:
    intensity = 1.0 if item.intensity is None else item.intensity
    uses_set = item.map is not None or item.morph is not None or (
        item.expression is not None and item.expression != "neutral")
    f = {"recipes": item.recipes if uses_set else None, "aus": "+".join(item.aus),
         "view": item.view, "light": item.light, "size": item.size, "background": item.background,
         "mask": item.mask, "skin": item.skin, "tints": item.tints, "identity": item.identity}
    if item.expression is not None:
        f.update(expression=item.expression, intensity=0.0 if item.expression == "neutral" else intensity)
    elif item.map is not None:
        f.update(map_x=item.map[0], map_y=item.map[1], poles=",".join(item.poles or DEFAULT_POLES))
    elif item.morph is not None:
        f.update(intensity=intensity, morph_from=item.morph.from_, morph_to=item.morph.to, morph_t=float(item.morph.t))
    return f


def _domain_map(block: DomainMapBlock, path: tuple) -> Iterator[tuple[dict, FaceSpec, tuple]]:
    points = grid_points(block.n) if block.n is not None else [(p[0], p[1]) for p in block.points]
    poles = tuple(block.poles)
    for recipes in block.recipes:
        for j, (x, y) in enumerate(points):
            face = FaceSpec(recipes=recipes, map_point=(x, y), poles=poles)
            where = path + (("n",) if block.n is not None else ("points", j))
            yield {"recipes": recipes, "aus": "", "map_x": x, "map_y": y, "poles": ",".join(poles)}, face, where


def _continuum(block: ContinuumBlock, path: tuple) -> Iterator[tuple[dict, FaceSpec, tuple]]:
    steps = continuum_steps(block.steps)
    for recipes in block.recipes:
        for p, (a, b) in enumerate(block.pairs):
            for t in steps:
                face = FaceSpec(recipes=recipes, morph=Morph(Expression(a, block.intensity),
                                                             Expression(b, block.intensity), t))
                factors = {"recipes": recipes, "intensity": block.intensity, "aus": "", "morph_from": a,
                           "morph_to": b, "morph_t": t}
                yield factors, face, path + ("pairs", p)


_DESIGNS = {FactorialBlock: _factorial, ListBlock: _list, DomainMapBlock: _domain_map, ContinuumBlock: _continuum}


def block_faces(block, path: tuple) -> Iterator[tuple[dict, FaceSpec, tuple]]:
    """The faces of a filled block in expansion order, before crossing: ``(factors, face, key path)`` each (one
    per list item, expression x intensity x AU combination, map point, continuum step)."""
    return _DESIGNS[type(block)](block, path)


def protocol_model(protocol: "Protocol | ProtocolModel") -> ProtocolModel:
    """The validated model of a loaded :class:`~stimuli.protocol.Protocol`, or the model itself.

    Parameters
    ----------
    protocol : Protocol or ProtocolModel

    Returns
    -------
    ProtocolModel

    Raises
    ------
    TypeError
        ``protocol`` is neither (for instance a path: load it with :func:`~stimuli.protocol.load_protocol`).
    """
    if isinstance(protocol, Protocol):
        return protocol.model
    if not isinstance(protocol, ProtocolModel):
        raise TypeError(f"expected a loaded protocol (stimuli.protocol.load_protocol), got {type(protocol).__name__}")
    return protocol


def expand_with_sources(protocol) -> list[tuple[StimulusRequest, tuple]]:
    """Like :func:`expand`, each request paired with the key path (a tuple) of the protocol entry that made it."""
    stimuli = protocol_model(protocol).stimuli
    maker = _Maker(stimuli)
    out = []
    for b, block in enumerate(stimuli.blocks):
        path = ("stimuli", "blocks", b)
        base = {"block": block.name, "design": block.design}
        for factors, face, where in block_faces(block, path):
            combos = [{}] if isinstance(block, ListBlock) else _crossed(block)
            timed = timeline_levels(block, where)
            timings = _timings(timed, face)
            for crossed in combos:
                for timing in timings:
                    for rep in range(block.repetitions):
                        out.append((maker.make({**base, **factors, **crossed}, face, rep, timing, timed), where))
    return out


def expand(protocol) -> list[StimulusRequest]:
    """The stimulus requests of a protocol, in the deterministic order of the module docstring.

    Parameters
    ----------
    protocol : Protocol or ProtocolModel
        A protocol from :func:`~stimuli.protocol.load_protocol`, whose requests carry their resolved faces, or a
        validated :class:`~stimuli.protocol.schema.ProtocolModel` (expanded here, faces not resolved).

    Returns
    -------
    list of StimulusRequest
    """
    if isinstance(protocol, Protocol) and protocol.requests:
        return list(protocol.requests)
    return [request for request, _ in expand_with_sources(protocol)]
