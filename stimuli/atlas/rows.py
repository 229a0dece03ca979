"""Which faces an AU atlas shows: one row per AU the rig's mapping supports, and the codes it cannot show.

A row is one activation at two FACS intensities, C and E (weights of
:data:`~stimuli.facs.notation.DEFAULT_SCALE`). Codes that may be one-sided get a bilateral row; codes that are
one-sided by definition (30 Jaw Sideways, 46 Wink) get an ``L`` and an ``R`` row; and the codes of
:data:`UNILATERAL_CHECKS` (12 and 14, the asymmetric expressions researchers most often ask for) get ``L`` and
``R`` rows beside their bilateral one, so their laterality can be checked. Head codes (51-58) are drawn with
their head pose and eye codes (61-66) with their eye-look targets, like any other row. Codes the mapping marks
unsupported, or has no entry for, are listed with the mapping's reason.

Light: nothing here imports the renderer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from ..errors import FACSError
from ..facs.au_table import AU_TABLE, ActionUnit, au_info
from ..facs.mapping import POSE_KEYS, AUMapping
from ..facs.notation import DEFAULT_SCALE, AUSpec

__all__ = ["DEFAULT_VIEWS", "DEFAULT_SIZE", "INTENSITIES", "UNILATERAL_CHECKS", "AtlasRow", "Unsupported", "atlas_rows", "unsupported_codes",
           "parse_codes"]

#: The views an atlas shows by default, left to right, and its picture side (px).
DEFAULT_VIEWS = ("frontal", "three-quarter-left")
DEFAULT_SIZE = 256

#: The FACS intensity letters each row shows, with their weights.
INTENSITIES: tuple[tuple[str, float], ...] = tuple((letter, DEFAULT_SCALE.weight(letter)) for letter in "CE")

#: Codes shown on each side as well as on both, so their laterality can be checked.
UNILATERAL_CHECKS = (12, 14)

_SIDE_TEXT = {None: "both sides", "L": "subject's left", "R": "subject's right"}


@dataclass(frozen=True)
class AtlasRow:
    """One AU of the atlas.

    Attributes
    ----------
    unit : ActionUnit
        The FACS table row (code, FACS 2002 name, kind, laterality).
    side : {None, 'L', 'R'}
        Both sides, or the subject's left or right only.
    shapes : tuple of (str, float)
        The rig targets the activation drives, with their coefficients (empty for head codes).
    pose : (str, float) or None
        ``(head-pose key, amount at weight 1)`` for head codes 51-58.
    notes : tuple of str
        The mapping's declared approximations for this activation.
    """

    unit: ActionUnit
    side: str | None
    shapes: tuple[tuple[str, float], ...]
    pose: tuple[str, float] | None
    notes: tuple[str, ...]

    @property
    def key(self) -> str:
        """``'AU4'``, ``'L12'``, ``'R30'``: the row's FACS code with its side."""
        return f"{self.side}{self.unit.code}" if self.side else f"AU{self.unit.code}"

    @property
    def title(self) -> str:
        """``'AU4 Brow Lowerer'``, ``'L12 Lip Corner Puller'``."""
        return f"{self.key} {self.unit.name}"

    @property
    def laterality(self) -> str:
        """``'both sides'``, ``"subject's left"``, ``"subject's right"``, or ``'head position'``/``'eye position'``."""
        if self.unit.kind in ("head", "eye"):
            return f"{self.unit.kind} position"
        return _SIDE_TEXT[self.side]

    def shapes_text(self) -> str:
        """The rig shapes as ``'browDownLeft 1, mh/eyebrows-left-down 0.5'``, or the head pose."""
        if self.pose is not None:
            return f"head pose: {POSE_KEYS[self.pose[0]]} {self.pose[1]:+g} at E"
        return ", ".join(f"{target} {coef:g}" for target, coef in self.shapes)

    def activation(self, weight: float) -> AUSpec:
        """The row's activation at ``weight`` (0..1)."""
        return AUSpec(self.unit.code, self.side, weight)


@dataclass(frozen=True)
class Unsupported:
    """A FACS code the rig cannot show, and the mapping's reason."""

    unit: ActionUnit
    reason: str


def parse_codes(text: str) -> tuple[int, ...]:
    """``'1,4,AU12'`` -> ``(1, 4, 12)``: FACS codes, each checked against the FACS table.

    Raises
    ------
    stimuli.errors.UnknownNameError
        A code that is not in the FACS table (the message lists the valid ones).
    """
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise FACSError(f"--aus takes FACS codes separated by commas (e.g. 1,4,12), got {text!r}")
    return tuple(dict.fromkeys(au_info(p).code for p in parts))


def _sides(code: int, unit: ActionUnit, unilateral: bool) -> tuple[str | None, ...]:
    if unit.laterality == "required":
        return ("L", "R")
    if code in UNILATERAL_CHECKS and unilateral:
        return (None, "L", "R")
    return (None,)


def atlas_rows(mapping: AUMapping, codes: Iterable[int] | None = None) -> tuple[AtlasRow, ...]:
    """The rows of an atlas of ``mapping``'s rig.

    Parameters
    ----------
    mapping : AUMapping
        The rig's AU mapping (:meth:`AUMapping.for_rig`).
    codes : iterable of int, optional
        Only these FACS codes (default: every supported code). Unsupported ones among them are left out here
        and listed by :func:`unsupported_codes`.

    Returns
    -------
    tuple of AtlasRow
        In code order; per code the bilateral row first, then ``L``, then ``R``.
    """
    wanted = None if codes is None else set(codes)
    rows = []
    for code in mapping.supported_codes():
        if wanted is not None and code not in wanted:
            continue
        entry = mapping.entry(code)
        for side in _sides(code, entry.unit, entry.unilateral):
            notes = [n for n in (entry.approximation, side and entry.unilateral_approximation) if n]
            rows.append(AtlasRow(entry.unit, side, entry.shapes(side), entry.pose, tuple(notes)))
    return tuple(rows)


def unsupported_codes(mapping: AUMapping, codes: Iterable[int] | None = None) -> tuple[Unsupported, ...]:
    """The FACS codes (of ``codes``, default all) that ``mapping``'s rig cannot show, with the reason."""
    wanted = None if codes is None else set(codes)
    supported = set(mapping.supported_codes())
    out = []
    for code, unit in AU_TABLE.items():
        if code in supported or (wanted is not None and code not in wanted):
            continue
        reason = mapping.entry(code).unsupported if code in mapping.codes() else "no entry in this AU mapping"
        out.append(Unsupported(unit, str(reason)))
    return tuple(out)
