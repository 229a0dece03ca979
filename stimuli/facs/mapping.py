"""Where AUs become shape weights: the AU -> rig-target mapping of one rig, loaded from TOML.

A mapping file (``stimuli/facs/data/hm08.toml`` for the default head) holds one entry per FACS code. An entry
either drives rig targets (blend shapes) with a coefficient each, or moves the head (``pose``, codes 51-58: the
renderer rotates or shifts the head mesh), or states why the rig cannot show the code (``unsupported``)::

    [au.12]
    name = "Lip Corner Puller"
    left = { mouthSmileLeft = 1.0 }      # used for L12 (the subject's left)
    right = { mouthSmileRight = 1.0 }    # used for R12
    # no 'both': a bilateral 12 drives left + right together
    sources = ["ict", "ozel"]
    decision = "..."

    [au.1]
    both = { browInnerUp = 1.0, "mh/eyebrows-left-inner-up" = 0.5, "mh/eyebrows-right-inner-up" = 0.5 }
    left = { "mh/eyebrows-left-inner-up" = 1.0 }
    right = { "mh/eyebrows-right-inner-up" = 1.0 }

    [au.51]
    pose = { axis = "yaw", amount = 30.0 }

    [au.37]
    unsupported = "a movement (the tongue wiping the lips): a still face cannot show it"

Optional top-level key ``missing_targets``: ``"error"`` (the default: every target an entry names must exist in
the rig) or ``"unsupported"`` (an entry naming a target the rig lacks becomes unsupported on that rig, saying
which targets are missing). ``arkit52.toml`` uses ``"unsupported"``, so a rig with only some of the ARKit-52
shapes shows the AUs it has the shapes for.

**Which mapping a rig uses** (:meth:`AUMapping.for_rig`): the rig's own (``FaceRig.au_mapping_toml``, written
by ``facsim rig import``); else ``hm08`` when the rig has every target it names (the default head); else
``arkit52`` when every target name is an ARKit-52 name (:data:`ARKIT52_TARGETS`).

Optional fields: ``approximation`` (text returned as a warning whenever the AU is used with weight > 0),
``unilateral_approximation`` (a warning for L/R use only), ``sources`` (keys of the file's ``[sources]``
table), ``decision`` (why the entry is as it is), ``name`` (checked against the FACS table).

**Combining rule** (:meth:`AUMapping.shape_weights`). Each activation (code, side, weight) contributes
``weight * coefficient`` to each target its entry lists for that side: the ``left`` table for ``L``, ``right``
for ``R``, ``both`` for a bilateral activation (``both`` defaults to the sum of ``left`` and ``right``). The
contributions to each target are summed over all activations and the sum is clamped to [0, 1]. Repeated
activations of the same (code, side) are summed like any others (``12:0.6`` twice gives the same as ``12:1``,
after clamping). Contributions are added in a canonical order (sorted by code, side, weight), so the result is
bit-for-bit independent of the order the activations were given in.

**Unilateral activations.** ``L``/``R`` use only that side's table; the loader rejects a ``left`` table naming a
right-side target (and vice versa), and a side table naming a midline target unless the entry declares a
``unilateral_approximation`` (then used as a warning). An AU the FACS table lets be lateral but whose entry has
only a ``both`` table, i.e. only midline shapes (e.g. AU21 on ``mh/neck-platysma``), cannot be shown on one side:
``L21`` raises :class:`~stimuli.errors.FACSError` rather than silently showing both sides or half of a midline
shape. A target's side is read from its name: ``...Left``/``...Right`` (ARKit) or ``-left-``/``-right-``
(MakeHuman); "left" is the subject's left.

**Head pose** (:meth:`AUMapping.head_pose`): ``{'yaw_deg', 'pitch_deg', 'roll_deg', 'forward'}``, each the sum of
``weight * amount`` over the pose entries of that axis, clamped to +/- the largest amount the mapping declares
for the axis. Signs: positive yaw turns the face toward the subject's left (AU51), positive pitch lifts the face
(AU53), positive roll tilts the head toward the subject's left shoulder (AU55), positive ``forward`` moves the
head toward the viewer (AU57) in base-mesh units. In the rig frame (x toward the subject's left, y up, z out of
the face) these are right-handed rotations of +yaw about +y, -pitch about +x and -roll about +z.
"""

from __future__ import annotations

import functools
import math
import numbers
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from os import PathLike
from typing import Any, Iterable, Mapping, Sequence, Union

import numpy as np

from stimuli.errors import FACSError, UnknownNameError
from stimuli.facs.au_table import AU_TABLE, ActionUnit, au_info
from stimuli.facs.notation import AUSpec, Registry, parse_au

__all__ = [
    "POSE_AXES",
    "POSE_KEYS",
    "AUEntry",
    "AUMapping",
    "MappedFace",
    "AU_MAPPINGS",
    "ARKIT52_TARGETS",
    "target_side",
    "format_au_table",
]

#: Pose axes a mapping may declare, and the :meth:`AUMapping.head_pose` key each fills.
POSE_KEYS: Mapping[str, str] = {"yaw": "yaw_deg", "pitch": "pitch_deg", "roll": "roll_deg", "forward": "forward"}
POSE_AXES = tuple(POSE_KEYS)

#: Mapping files shipped in ``stimuli/facs/data``, by rig name (case-insensitive).
AU_MAPPINGS: Registry[str] = Registry("AU mapping", {"hm08": "hm08.toml", "arkit52": "arkit52.toml"})

#: The 52 blend-shape names of Apple ARKit (``ARFaceAnchor.BlendShapeLocation``, in its camelCase spelling with
#: ``Left``/``Right`` suffixes: the subject's left and right). Rigs named this way need no mapping file.
ARKIT52_TARGETS: tuple[str, ...] = (
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight", "cheekPuff",
    "cheekSquintLeft", "cheekSquintRight", "eyeBlinkLeft", "eyeBlinkRight", "eyeLookDownLeft", "eyeLookDownRight",
    "eyeLookInLeft", "eyeLookInRight", "eyeLookOutLeft", "eyeLookOutRight", "eyeLookUpLeft", "eyeLookUpRight",
    "eyeSquintLeft", "eyeSquintRight", "eyeWideLeft", "eyeWideRight", "jawForward", "jawLeft", "jawOpen", "jawRight",
    "mouthClose", "mouthDimpleLeft", "mouthDimpleRight", "mouthFrownLeft", "mouthFrownRight", "mouthFunnel",
    "mouthLeft", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthPressLeft", "mouthPressRight", "mouthPucker",
    "mouthRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthSmileLeft",
    "mouthSmileRight", "mouthStretchLeft", "mouthStretchRight", "mouthUpperUpLeft", "mouthUpperUpRight",
    "noseSneerLeft", "noseSneerRight", "tongueOut",
)
MISSING_TARGET_POLICIES = ("error", "unsupported")

Activations = Union[Iterable[Union[AUSpec, str]], Mapping[Any, float]]

_ENTRY_KEYS = frozenset(
    {"name", "both", "left", "right", "approximation", "unilateral_approximation", "unsupported", "pose",
     "sources", "decision"}
)
_SIDE_RE = {
    "L": re.compile(r"(Left$|(^|[-_/])left($|[-_]))"),
    "R": re.compile(r"(Right$|(^|[-_/])right($|[-_]))"),
}


def target_side(name: str) -> str | None:
    """The side a rig target acts on, read from its name: ``'L'``, ``'R'`` or ``None`` (midline).

    >>> target_side("mouthSmileLeft"), target_side("mh/eye-right-slit"), target_side("browInnerUp")
    ('L', 'R', None)
    """
    left, right = bool(_SIDE_RE["L"].search(name)), bool(_SIDE_RE["R"].search(name))
    if left == right:
        return None
    return "L" if left else "R"


Shapes = tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class AUEntry:
    """How one FACS code is shown by a rig (one ``[au.N]`` table of a mapping file).

    ``both``, ``left`` and ``right`` are ``((target, coefficient), ...)`` sorted by target name; ``left`` and
    ``right`` are ``None`` where the code cannot be shown on one side. ``pose`` is ``(axis, amount)`` or ``None``.
    """

    code: int
    both: Shapes = ()
    left: Shapes | None = None
    right: Shapes | None = None
    pose: tuple[str, float] | None = None
    approximation: str | None = None
    unilateral_approximation: str | None = None
    unsupported: str | None = None
    sources: tuple[str, ...] = ()
    decision: str = ""

    @property
    def unit(self) -> ActionUnit:
        """The FACS table row of this code."""
        return AU_TABLE[self.code]

    @property
    def supported(self) -> bool:
        """False when the entry states the rig cannot show the code."""
        return self.unsupported is None

    @property
    def unilateral(self) -> bool:
        """True when ``L``/``R`` activations can be shown (side tables exist)."""
        return self.left is not None

    def shapes(self, side: str | None) -> Shapes:
        """The (target, coefficient) pairs for a bilateral (``None``) or one-sided activation."""
        if side is None:
            return self.both
        table = self.left if side == "L" else self.right
        return table if table is not None else ()

    def targets(self) -> frozenset[str]:
        """Every target the entry names, on any side."""
        names = {t for t, _ in self.both}
        for table in (self.left, self.right):
            names.update(t for t, _ in table or ())
        return frozenset(names)


@dataclass(frozen=True)
class MappedFace:
    """The result of :meth:`AUMapping.evaluate`: everything the renderer needs from a list of AUs.

    Attributes
    ----------
    weights : (K,) float32 ndarray
        Target weights in 0..1, in the order of the rig's target names.
    head_pose : dict
        ``yaw_deg``, ``pitch_deg``, ``roll_deg`` (degrees) and ``forward`` (base-mesh units).
    warnings : tuple of str
        Declared approximations that were used.
    """

    weights: np.ndarray
    head_pose: dict[str, float]
    warnings: tuple[str, ...] = field(default=())


def _load_toml(path: Any) -> dict[str, Any]:
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except OSError as exc:
        raise FACSError(f"cannot read AU mapping file {str(path)!r}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise FACSError(f"AU mapping file {str(path)!r} is not valid TOML: {exc}") from exc


def _text(value: object, where: str, key: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise FACSError(f"{where}: {key!r} must be a non-empty string")
    return " ".join(value.split())


def _shape_table(value: object, where: str, key: str) -> Shapes:
    if not isinstance(value, Mapping) or not value:
        raise FACSError(f"{where}: {key!r} must be a non-empty table of target = coefficient")
    pairs = []
    for target, coef in value.items():
        if isinstance(coef, bool) or not isinstance(coef, numbers.Real) or not 0.0 < float(coef) <= 1.0:
            raise FACSError(f"{where}: coefficient of {target!r} in {key!r} must be a number in (0, 1], got {coef!r}")
        pairs.append((str(target), float(coef)))
    return tuple(sorted(pairs))


def _merge(*tables: Shapes) -> Shapes:
    total: dict[str, float] = {}
    for table in tables:
        for target, coef in table:
            total[target] = total.get(target, 0.0) + coef
    return tuple(sorted(total.items()))


def _parse_entry(code: int, raw: Mapping[str, Any], where: str, source_keys: Iterable[str]) -> AUEntry:
    unit = AU_TABLE[code]
    unknown = sorted(set(raw) - _ENTRY_KEYS)
    if unknown:
        raise FACSError(f"{where}: unknown key(s) {', '.join(unknown)}; valid keys: {', '.join(sorted(_ENTRY_KEYS))}")
    if "name" in raw and _text(raw["name"], where, "name").casefold() != unit.name.casefold():
        raise FACSError(f"{where}: name {raw['name']!r} does not match the FACS name {unit.name!r} of AU{code}")
    has_shapes = any(k in raw for k in ("both", "left", "right"))
    if sum((has_shapes, "pose" in raw, "unsupported" in raw)) != 1:
        raise FACSError(f"{where}: give exactly one of shape tables (both/left/right), 'pose' or 'unsupported'")
    sources = raw.get("sources", [])
    if not isinstance(sources, list) or not all(isinstance(s, str) for s in sources):
        raise FACSError(f"{where}: 'sources' must be a list of source keys")
    known = tuple(source_keys)
    for key in sources:
        if key not in known:
            raise UnknownNameError(f"source key in {where}", key, known)
    common = {
        "sources": tuple(sources),
        "decision": _text(raw["decision"], where, "decision") if "decision" in raw else "",
        "approximation": _text(raw["approximation"], where, "approximation") if "approximation" in raw else None,
    }
    if "unilateral_approximation" in raw and not ("left" in raw or "right" in raw):
        raise FACSError(f"{where}: 'unilateral_approximation' needs 'left' and 'right' tables")
    if "unsupported" in raw:
        if common["approximation"] is not None:
            raise FACSError(f"{where}: an unsupported AU cannot also declare an approximation")
        return AUEntry(code, unsupported=_text(raw["unsupported"], where, "unsupported"), **common)
    if "pose" in raw:
        pose = raw["pose"]
        if unit.kind != "head":
            raise FACSError(f"{where}: 'pose' is for head codes 51-58, not {unit.label}")
        if not isinstance(pose, Mapping) or set(pose) != {"axis", "amount"}:
            raise FACSError(f"{where}: 'pose' must be a table {{ axis = ..., amount = ... }}")
        axis = str(pose["axis"]).strip().lower()
        if axis not in POSE_KEYS:
            raise UnknownNameError(f"pose axis in {where}", pose["axis"], POSE_AXES)
        amount = pose["amount"]
        if isinstance(amount, bool) or not isinstance(amount, numbers.Real) or not math.isfinite(amount) or not amount:
            raise FACSError(f"{where}: pose amount must be a finite non-zero number, got {amount!r}")
        return AUEntry(code, pose=(axis, float(amount)), **common)
    if unit.kind == "head":
        raise FACSError(f"{where}: {unit.label} is a head position: give 'pose' (the rig has no head targets)")

    left = _shape_table(raw["left"], where, "left") if "left" in raw else None
    right = _shape_table(raw["right"], where, "right") if "right" in raw else None
    both = _shape_table(raw["both"], where, "both") if "both" in raw else None
    if (left is None) != (right is None):
        raise FACSError(f"{where}: give both 'left' and 'right', or neither")
    if not unit.lateral and left is not None:
        raise FACSError(f"{where}: {unit.label} cannot be unilateral, so it takes only a 'both' table")
    if unit.laterality == "required" and (both is not None or left is None):
        raise FACSError(f"{where}: {unit.label} is one-sided by definition: give 'left' and 'right' only")
    unilateral_note = None
    if left is not None and right is not None:
        unilateral_note = (
            _text(raw["unilateral_approximation"], where, "unilateral_approximation")
            if "unilateral_approximation" in raw else None
        )
        for side, table, wrong in (("left", left, "R"), ("right", right, "L")):
            for target, _ in table:
                found = target_side(target)
                if found == wrong:
                    raise FACSError(f"{where}: the {side!r} table names {target!r}, a target of the other side")
                if found is None and unilateral_note is None:
                    raise FACSError(
                        f"{where}: the {side!r} table names the midline target {target!r}; declare a "
                        "'unilateral_approximation' or drop it"
                    )
        if both is None and unit.laterality != "required":
            both = _merge(left, right)
    return AUEntry(code, both=both or (), left=left, right=right, unilateral_approximation=unilateral_note, **common)


class AUMapping:
    """The AU -> rig-target mapping of one rig (see the module docstring for the file format and rules).

    Build one with :meth:`load` (a TOML file), :meth:`from_dict`, :meth:`named` (a shipped file) or
    :meth:`default` (the hm08 head). Instances are immutable.
    """

    def __init__(
        self,
        entries: Mapping[int, AUEntry],
        *,
        name: str = "custom",
        description: str = "",
        sources: Mapping[str, str] | None = None,
        origin: str = "<memory>",
        missing_targets: str = "error",
    ) -> None:
        if missing_targets not in MISSING_TARGET_POLICIES:
            raise UnknownNameError("missing_targets policy", missing_targets, MISSING_TARGET_POLICIES)
        self._entries = dict(sorted(entries.items()))
        self.missing_targets = missing_targets
        self.name = name
        self.description = description
        self.sources = dict(sources or {})
        self.origin = origin
        self._validated: frozenset[tuple[str, ...]] = frozenset()

    # -- construction -------------------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, origin: str = "<dict>") -> "AUMapping":
        """Build a mapping from parsed TOML data; errors name ``origin`` and the offending ``au.N`` key."""
        unknown = sorted(set(data) - {"schema", "name", "description", "sources", "au", "missing_targets"})
        if unknown:
            raise FACSError(f"{origin}: unknown top-level key(s) {', '.join(unknown)}")
        if data.get("schema", 1) != 1:
            raise FACSError(f"{origin}: unsupported mapping schema {data.get('schema')!r} (this facsim reads 1)")
        policy = data.get("missing_targets", "error")
        if policy not in MISSING_TARGET_POLICIES:
            raise FACSError(f"{origin}: 'missing_targets' must be one of {', '.join(MISSING_TARGET_POLICIES)}, "
                            f"got {policy!r}")
        sources = data.get("sources", {})
        if not isinstance(sources, Mapping) or not all(isinstance(v, str) for v in sources.values()):
            raise FACSError(f"{origin}: [sources] must map keys to citation strings")
        raw_entries = data.get("au", {})
        if not isinstance(raw_entries, Mapping):
            raise FACSError(f"{origin}: [au] must be a table of [au.N] entries")
        entries: dict[int, AUEntry] = {}
        for key, raw in raw_entries.items():
            where = f"{origin} [au.{key}]"
            if not str(key).strip().isdigit():
                raise FACSError(f"{where}: the key must be a FACS code number")
            code = int(str(key).strip())
            if code not in AU_TABLE:
                raise UnknownNameError(f"AU code in {origin}", key, [str(c) for c in AU_TABLE])
            if not isinstance(raw, Mapping):
                raise FACSError(f"{where}: must be a table")
            entries[code] = _parse_entry(code, raw, where, sources)
        return cls(
            entries,
            name=str(data.get("name", "custom")),
            description=" ".join(str(data.get("description", "")).split()),
            sources=sources,
            origin=origin,
            missing_targets=policy,
        )

    @classmethod
    def from_toml(cls, text: str, *, origin: str = "<toml>") -> "AUMapping":
        """Build a mapping from the text of a mapping file (a rig's ``au_mapping_toml``); errors name ``origin``."""
        return _from_toml_cached(str(text), origin)

    @classmethod
    def load(cls, path: str | PathLike[str]) -> "AUMapping":
        """Read a mapping file (TOML; see the module docstring). Raises :class:`FACSError` naming the file."""
        return cls.from_dict(_load_toml(path), origin=str(path))

    @classmethod
    def named(cls, name: str) -> "AUMapping":
        """A mapping shipped with facsim, by rig name (:data:`AU_MAPPINGS`, case-insensitive)."""
        return _shipped(AU_MAPPINGS.canonical(name))

    @classmethod
    def default(cls) -> "AUMapping":
        """The mapping of the default head, ``stimuli/facs/data/hm08.toml`` (loaded once, then shared)."""
        return _shipped("hm08")

    @classmethod
    def for_rig(cls, rig) -> "AUMapping":
        """The mapping ``rig`` is shown with (see "Which mapping a rig uses" in the module docstring).

        ``rig`` is a :class:`~stimuli.rig.FaceRig` (its ``target_names``, and its own ``au_mapping_toml`` when
        it has one). The result is ready for the rig's targets (:meth:`for_targets`). Raises
        :class:`FACSError` when the rig has no mapping and its target names fit no shipped one, saying how to
        give it one.
        """
        names = tuple(rig.target_names)
        if rig.au_mapping_toml:
            return cls.from_toml(rig.au_mapping_toml, origin=f"{rig.source} [au_mapping_toml]").for_targets(names)
        return _shipped_for(names)

    def for_targets(self, target_names: Sequence[str]) -> "AUMapping":
        """This mapping, ready for a rig with ``target_names``.

        With ``missing_targets = "error"`` that is the mapping itself, after :meth:`validate` (which raises
        listing the missing targets); with ``"unsupported"``, a copy whose entries naming a missing target are
        unsupported (the reason lists the missing targets). Cached per target-name tuple.
        """
        names = tuple(target_names)
        if self.missing_targets == "error":
            self.validate(names)
            return self
        cache = self.__dict__.setdefault("_restricted", {})
        if names not in cache:
            present = set(names)
            entries = {}
            for code, e in self._entries.items():
                missing = sorted(e.targets() - present)
                if missing and e.supported:
                    e = AUEntry(code, unsupported=f"the rig lacks the target(s) {', '.join(missing)}",
                                sources=e.sources, decision=e.decision)
                entries[code] = e
            restricted = AUMapping(entries, name=self.name, description=self.description, sources=self.sources,
                                   origin=self.origin)
            restricted.validate(names)
            cache[names] = restricted
        return cache[names]

    # -- queries --------------------------------------------------------------------------------------------------
    def codes(self) -> tuple[int, ...]:
        """Every code with an entry (supported or not), ascending."""
        return tuple(self._entries)

    def supported_codes(self) -> tuple[int, ...]:
        """The codes this rig can show (shape or pose entries), ascending."""
        return tuple(c for c, e in self._entries.items() if e.supported)

    def entry(self, code: int | str) -> AUEntry:
        """The entry of one code; raises :class:`FACSError` if the mapping has none."""
        unit = au_info(code)
        if unit.code not in self._entries:
            raise FACSError(
                f"{unit.label} has no entry in AU mapping {self.name!r}; supported AUs: {self._supported_text()}"
            )
        return self._entries[unit.code]

    def targets(self) -> frozenset[str]:
        """Every rig target the mapping names."""
        return frozenset().union(*(e.targets() for e in self._entries.values()))

    def describe(self, code: int | str) -> str:
        """A few lines on how the code is shown: shapes per side or pose, notes, sources and the decision."""
        e = self.entry(code)
        unit = e.unit
        lines = [f"{unit.label} ({unit.kind}, laterality {unit.laterality})"]
        if not e.supported:
            lines.append(f"  unsupported: {e.unsupported}")
        elif e.pose is not None:
            lines.append(f"  pose: {POSE_KEYS[e.pose[0]]} {e.pose[1]:+g} at weight 1")
        else:
            if unit.laterality != "required":
                lines.append(f"  both : {_shapes_text(e.both)}")
            if e.left is not None:
                lines.append(f"  left : {_shapes_text(e.left)}")
                lines.append(f"  right: {_shapes_text(e.right or ())}")
            elif unit.lateral:
                lines.append("  left/right: not available (midline shapes only)")
        if e.approximation:
            lines.append(f"  approximation: {e.approximation}")
        if e.unilateral_approximation:
            lines.append(f"  unilateral approximation: {e.unilateral_approximation}")
        if e.sources:
            lines.append(f"  sources: {', '.join(e.sources)}")
        if e.decision:
            lines.append(f"  decision: {e.decision}")
        return "\n".join(lines)

    def _supported_text(self) -> str:
        return ", ".join(map(str, self.supported_codes())) or "(none)"

    def __repr__(self) -> str:
        return f"AUMapping(name={self.name!r}, entries={len(self._entries)}, origin={self.origin!r})"

    # -- validation and evaluation -------------------------------------------------------------------------------
    def validate(self, target_names: Sequence[str]) -> None:
        """Check that every target the mapping names exists in the rig.

        Parameters
        ----------
        target_names : sequence of str
            The rig's K target names, in rig order.

        Raises
        ------
        FACSError
            Listing each AU and the targets it names that the rig lacks (or duplicated rig names).
        """
        names = tuple(target_names)
        if names in self._validated:
            return
        if len(set(names)) != len(names):
            dupes = sorted({n for n in names if names.count(n) > 1})
            raise FACSError(f"rig target names are not unique: {', '.join(dupes)}")
        present = set(names)
        problems = []
        for code, e in self._entries.items():
            missing = sorted(e.targets() - present)
            if missing:
                problems.append(f"AU{code}: {', '.join(missing)}")
        if problems:
            raise FACSError(
                f"AU mapping {self.name!r} ({self.origin}) names targets the rig lacks: {'; '.join(problems)}"
            )
        self._validated = self._validated | {names}

    def _specs(self, activations: Activations) -> list[AUSpec]:
        specs: list[AUSpec] = []
        if isinstance(activations, Mapping):
            for key, weight in activations.items():
                code, side = key if isinstance(key, tuple) else (key, None)
                specs.append(AUSpec(code, side, weight))
        else:
            if isinstance(activations, (str, AUSpec)):
                raise FACSError("activations must be a sequence of AUSpec/tokens or a mapping, not a single item")
            for item in activations:
                specs.append(item if isinstance(item, AUSpec) else parse_au(item))
        # canonical order: makes sums, warnings and errors independent of the caller's order
        specs.sort(key=lambda s: (s.code, s.side or "", s.weight))
        for spec in specs:
            e = self.entry(spec.code)
            if not e.supported:
                raise FACSError(
                    f"{e.unit.label} cannot be shown by rig {self.name!r}: {e.unsupported}; "
                    f"supported AUs: {self._supported_text()}"
                )
            if spec.side is not None and e.pose is None and not e.unilateral:
                shapes = ", ".join(t for t, _ in e.both)
                raise FACSError(
                    f"{spec.side}{spec.code} ({e.unit.label}) cannot be shown on one side by rig {self.name!r}: it "
                    f"has only midline shapes ({shapes}); write {spec.code} for both sides"
                )
        return specs

    @staticmethod
    def _warnings(specs: Iterable[AUSpec], entries: Mapping[int, AUEntry]) -> list[str]:
        out: list[str] = []
        for spec in specs:
            if spec.weight <= 0.0:
                continue
            e = entries[spec.code]
            notes = []
            if e.approximation:
                notes.append(f"{e.unit.label}: approximation: {e.approximation}")
            if spec.side is not None and e.unilateral_approximation:
                notes.append(f"{spec.side}{spec.code} {e.unit.name}: unilateral approximation: "
                             f"{e.unilateral_approximation}")
            out.extend(n for n in notes if n not in out)
        return out

    def shape_weights(self, activations: Activations, target_names: Sequence[str]) -> tuple[np.ndarray, list[str]]:
        """Combine AU activations into rig target weights.

        Parameters
        ----------
        activations : sequence of AUSpec (or AU tokens), or mapping
            The AUs, each with weight 0..1. A mapping may be ``{(code, side): weight}`` or ``{code: weight}``.
            Head codes (pose entries) contribute no shapes; see :meth:`head_pose`.
        target_names : sequence of str
            The rig's K target names, in the order of the returned weights.

        Returns
        -------
        weights : (K,) float32 ndarray
            Per target, the sum over activations of ``weight * coefficient``, clamped to [0, 1]; independent of
            the order of ``activations``.
        warnings : list of str
            The declared approximations used (AUs with weight > 0), de-duplicated, in code order.

        Raises
        ------
        FACSError
            An AU without an entry, marked unsupported, or asked for on one side when only midline shapes exist
            (the message names the AU and lists the supported ones); a target the rig lacks (:meth:`validate`).
        """
        self.validate(target_names)
        index = {name: i for i, name in enumerate(target_names)}
        specs = self._specs(activations)
        total = np.zeros(len(index), dtype=np.float64)
        for spec in specs:
            e = self._entries[spec.code]
            if e.pose is not None:
                continue
            for target, coef in e.shapes(spec.side):
                total[index[target]] += spec.weight * coef
        np.clip(total, 0.0, 1.0, out=total)
        return total.astype(np.float32), self._warnings(specs, self._entries)

    def head_pose(self, activations: Activations) -> dict[str, float]:
        """The head pose asked for by head codes 51-58 (other codes add nothing here; see :meth:`shape_weights`).

        Returns ``{'yaw_deg', 'pitch_deg', 'roll_deg', 'forward'}``: per axis the sum of ``weight * amount`` over
        the pose entries used, clamped to +/- the largest amount the mapping declares for that axis (so turning
        both left and right cancels, and 51 twice cannot exceed the 51 maximum). Signs: see the module docstring.
        Raises :class:`FACSError` for the same unshowable AUs as :meth:`shape_weights`, so neither call drops an AU.
        """
        specs = self._specs(activations)
        limits = {axis: 0.0 for axis in POSE_AXES}
        for e in self._entries.values():
            if e.pose is not None:
                limits[e.pose[0]] = max(limits[e.pose[0]], abs(e.pose[1]))
        total = {axis: 0.0 for axis in POSE_AXES}
        for spec in specs:
            pose = self._entries[spec.code].pose
            if pose is not None:
                total[pose[0]] += spec.weight * pose[1]
        return {POSE_KEYS[a]: float(min(max(v, -limits[a]), limits[a])) + 0.0 for a, v in total.items()}

    def evaluate(self, activations: Activations, target_names: Sequence[str]) -> MappedFace:
        """Shape weights, head pose and warnings in one call (see :meth:`shape_weights`, :meth:`head_pose`)."""
        specs = list(self._specs(activations))
        weights, warnings = self.shape_weights(specs, target_names)
        return MappedFace(weights, self.head_pose(specs), tuple(warnings))


@functools.lru_cache(maxsize=None)
def _shipped(name: str) -> AUMapping:
    resource = resources.files("stimuli.facs").joinpath("data", AU_MAPPINGS[name])
    with resources.as_file(resource) as path:
        return AUMapping.load(path)


@functools.lru_cache(maxsize=64)
def _from_toml_cached(text: str, origin: str) -> AUMapping:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FACSError(f"AU mapping {origin} is not valid TOML: {exc}") from exc
    return AUMapping.from_dict(data, origin=origin)


@functools.lru_cache(maxsize=64)
def _shipped_for(names: tuple[str, ...]) -> AUMapping:
    hm08 = _shipped("hm08")
    if hm08.targets() <= set(names):
        return hm08
    unknown = [n for n in names if n not in ARKIT52_TARGETS]
    if not unknown:
        return _shipped("arkit52").for_targets(names)
    shown = ", ".join(unknown[:12]) + (f" and {len(unknown) - 12} more" if len(unknown) > 12 else "")
    raise FACSError(
        f"the rig carries no AU mapping and its targets are neither the default head's nor ARKit-52 names "
        f"(not ARKit: {shown}); give it a mapping: 'facsim rig import PATH --write-mapping-template MAP.toml', "
        "fill in MAP.toml, then 'facsim rig import PATH --mapping MAP.toml -o RIG.npz'"
    )


def _shapes_text(shapes: Shapes) -> str:
    return ", ".join(f"{t} {c:g}" for t, c in shapes) or "-"


def _laterality_text(unit: ActionUnit, e: AUEntry | None) -> str:
    if unit.laterality == "required":
        return "L/R required"
    if not unit.lateral:
        return "-" if unit.kind in ("head", "eye") else "bilateral"
    if e is not None and e.supported and e.pose is None and not e.unilateral:
        return "L/R: midline only"
    return "L/R"


_MAX_COLUMN = 72


def format_au_table(mapping: AUMapping) -> str:
    """A plain-text table of every FACS code and how ``mapping`` shows it (for ``facsim au list``).

    Columns: code, FACS name, laterality, rig shapes (bilateral; ``L:``/``R:`` for one-sided codes), pose or
    ``unsupported: reason``, and notes (declared approximations; codes without an entry say so).
    """
    rows = [("code", "name", "laterality", "rig shapes", "notes")]
    for code, unit in AU_TABLE.items():
        e = mapping._entries.get(code)
        notes = []
        if e is None:
            shapes = "unsupported: no entry in this mapping"
        elif not e.supported:
            shapes = f"unsupported: {e.unsupported}"
        elif e.pose is not None:
            shapes = f"pose: {POSE_KEYS[e.pose[0]]} {e.pose[1]:+g}"
        elif unit.laterality == "required":
            shapes = f"L: {_shapes_text(e.left or ())}; R: {_shapes_text(e.right or ())}"
        else:
            shapes = _shapes_text(e.both)
        if e is not None and e.approximation:
            notes.append(f"approximation: {e.approximation}")
        if e is not None and e.unilateral_approximation:
            notes.append(f"unilateral: {e.unilateral_approximation}")
        rows.append((f"AU{code}", unit.name, _laterality_text(unit, e), shapes, " | ".join(notes)))
    # a long cell (an unsupported reason) may overrun its column rather than widen every row
    widths = [min(max(len(r[i]) for r in rows), _MAX_COLUMN) for i in range(4)]
    lines = []
    for i, row in enumerate(rows):
        cells = [cell.ljust(w) for cell, w in zip(row[:4], widths)] + [row[4]]
        lines.append("  ".join(cells).rstrip())
        if i == 0:
            lines.append("  ".join("-" * w for w in widths + [len("notes")]))
    return "\n".join(lines) + "\n"
