"""The checks of a protocol that one key's type cannot express, each reported at the key it concerns.

The schema (:mod:`stimuli.protocol.schema`) checks types, ranges and names one value at a time. This module
checks what needs several values, or the rig:

* ``[stimuli]``: the image format can hold the dtype (PNG: uint8, uint16; TIFF: all; EXR: float);
* every block: each expression (and pole, morph end, continuum end) is in each recipe set it is used with;
  a list item is at most one face (expression, map or morph) and names one; ``intensity`` only with an
  expression or morph, ``poles`` only with a map point; a domain map has exactly one of ``n`` and ``points``;
  the ends of a continuum or morph differ;
* the study app's tables: :func:`stimuli.protocol.presentation.check_study_sections`;
* dynamic stimuli: timeline keys only in a block with a dynamic level; dynamic levels only in factorial and
  list blocks, for faces that move (not neutral alone, not a map point or morph item); clips hold uint8
  samples, WebM and MP4 an even size and no transparency; each per-AU delay names an AU that some face of its
  block has; the same for a list item's own timeline keys (:class:`~stimuli.protocol.schema.ListItem`),
  reported at the item's key (its delays at ``items[i].delays.CODE``), and no timing key on an item whose
  ``motion`` is ``"static"``;
* the whole set: block names are unique; every request resolves (:func:`stimuli.face.resolve`) on the rig;
  no two requests make the same stimulus (the same id).

Whether the rig can show each AU token (the default head unless another rig is given: AU31 cannot, nor a
one-sided AU21) is checked token by token during schema validation (the rig travels in pydantic's validation
context as ``{"rig": as_rig(rig)}``), so it is reported with the schema's own problems.

Each check returns ``(key_path, message)`` pairs, key paths as tuples of names and indices.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable

from ..colour.specs import COUPLING_SUFFIX
from ..errors import FacsimError
from ..face import resolve
from ..facs.recipes import expression_names
from ..output.images import sample_types
from .design import block_faces, expand_with_sources, face_codes, item_face, moves
from .hashing import canonical_json
from .presentation import check_study_sections
from .rig_view import as_rig
from .schema import (
    ContinuumBlock,
    DomainMapBlock,
    FactorialBlock,
    ListBlock,
    StimulusDefaults,
    did_you_mean,
    fill_block,
    item_timeline,
)

__all__ = ["check_defaults", "check_block", "check_item", "check_protocol", "key_string"]

Issue = tuple[tuple, str]



def key_string(path: Iterable) -> str:
    """``("stimuli", "blocks", 1, "aus", 0)`` -> ``"stimuli.blocks[1].aus[0]"``."""
    out = ""
    for seg in path:
        if isinstance(seg, int):
            out += f"[{seg}]"
        else:
            out += ("." if out else "") + str(seg)
    return out


def check_defaults(defaults: StimulusDefaults) -> list[Issue]:
    allowed = sample_types(defaults.format)
    if defaults.dtype not in allowed:
        return [(("stimuli", "dtype"), f"{defaults.format} files cannot hold {defaults.dtype!r} samples; valid "
                                       f"dtypes for format {defaults.format!r}: {', '.join(allowed)}")]
    return []


def _membership(expression: str, set_name: str, path: tuple) -> list[Issue]:
    valid = expression_names(set_name)
    if expression in valid:
        return []
    return [(path, f"expression {expression!r} is not in recipe set {set_name!r}; "
                   f"{did_you_mean(expression, valid)}its expressions: {', '.join(valid)}")]


def check_item(item, raw, path: tuple, *, membership_only: bool = False) -> list[Issue]:
    """The checks of one list item: ``item`` filled with its inherited values, ``raw`` as validated.
    ``membership_only`` keeps only the recipe-set checks (for an item validated with its bad keys removed)."""
    issues: list[Issue] = []
    if membership_only:
        return _item_membership(item, path)
    faces = [k for k in ("expression", "map", "morph") if getattr(item, k) is not None]
    if len(faces) > 1:
        issues.append((path, f"an item is one face: give at most one of expression, map and morph "
                             f"(got {' and '.join(faces)}); aus may be added to any of them"))
    if not faces and not item.aus:
        issues.append((path, "an item needs a face: give expression, map, morph or aus"))
    if item.intensity is not None:
        if item.expression is None and item.morph is None:
            issues.append((path + ("intensity",), "intensity applies to an expression or a morph; this item has "
                                                  "neither"))
        elif item.expression == "neutral":
            issues.append((path + ("intensity",), "neutral has no intensity; remove the key"))
    if raw.poles is not None and item.map is None:
        issues.append((path + ("poles",), "poles apply to a domain-map point only; this item has no map"))
    if item.morph is not None and item.morph.from_ == item.morph.to:
        issues.append((path + ("morph",), f"the two ends of a morph must differ, got {item.morph.to!r} twice"))
    return issues + _item_membership(item, path)


def _item_membership(item, path: tuple) -> list[Issue]:
    issues: list[Issue] = []
    if item.expression is not None:
        issues += _membership(item.expression, item.recipes, path + ("expression",))
    if item.morph is not None:
        issues += _membership(item.morph.from_, item.recipes, path + ("morph", "from"))
        issues += _membership(item.morph.to, item.recipes, path + ("morph", "to"))
    if item.map is not None:
        for j, pole in enumerate(item.poles):
            issues += _membership(pole, item.recipes, path + ("poles", j))
    return issues


def check_block(block, defaults: StimulusDefaults, index: int, *, membership_only: bool = False) -> list[Issue]:
    """The cross-field checks of one block (validated, not yet filled with its inherited values).
    ``membership_only`` keeps only the recipe-set checks (for a block validated with its bad keys removed)."""
    path = ("stimuli", "blocks", index)
    filled = fill_block(block, defaults, index)
    issues: list[Issue] = []
    if isinstance(filled, ListBlock):
        for i, (item, raw) in enumerate(zip(filled.items, block.items)):
            issues += check_item(item, raw, path + ("items", i), membership_only=membership_only)
        if not membership_only:
            issues += _motion_rules(block, filled, defaults, path)
        return _dedupe(issues)
    if not membership_only:
        issues += _block_rules(filled, path)
        issues += _motion_rules(block, filled, defaults, path)
    if isinstance(filled, FactorialBlock):
        for set_name in filled.recipes:
            for e, expression in enumerate(filled.expressions):
                issues += _membership(expression, set_name, path + ("expressions", e))
    elif isinstance(filled, DomainMapBlock):
        for set_name in filled.recipes:
            for j, pole in enumerate(filled.poles):
                issues += _membership(pole, set_name, path + ("poles", j))
    elif isinstance(filled, ContinuumBlock):
        for p, (a, b) in enumerate(filled.pairs):
            for set_name in filled.recipes:
                issues += _membership(a, set_name, path + ("pairs", p, 0))
                issues += _membership(b, set_name, path + ("pairs", p, 1))
    return _dedupe(issues)


def _block_rules(filled, path: tuple) -> list[Issue]:
    issues: list[Issue] = []
    if isinstance(filled, DomainMapBlock) and (filled.n is None) == (filled.points is None):
        issues.append((path, "a domain-map block needs exactly one of n (an n x n grid) and points "
                             f"(got {'both' if filled.n is not None else 'neither'})"))
    if isinstance(filled, ContinuumBlock):
        for p, (a, b) in enumerate(filled.pairs):
            if a == b:
                issues.append((path + ("pairs", p), f"the two ends of a continuum must differ, got {a!r} twice"))
    return issues


def _motion_rules(block, filled, defaults: StimulusDefaults, path: tuple) -> list[Issue]:
    """The timeline keys of one block: where they apply, and what a clip can hold."""
    issues: list[Issue] = []
    motion = filled.motion
    written = block.timeline_keys_written()
    given = [k for k in written if k != "motion"]
    if "dynamic" not in motion:
        if isinstance(filled, ContinuumBlock) and filled.morph_motion != "unfold":
            given = given + ["morph_motion"]
        for key in given:
            issues.append((path + (key,), f"{key} applies to dynamic stimuli, and this block's motion is "
                                          f"{motion!r}; add \"dynamic\" to motion or remove {key}"))
        if isinstance(filled, ListBlock):  # its items may move by their own keys
            issues += _item_motion_rules(filled, defaults, path)
        return issues
    where = path + (written[0],) if written else path
    if isinstance(filled, ListBlock):
        return issues + _item_motion_rules(filled, defaults, path, where)
    if isinstance(filled, (DomainMapBlock, ContinuumBlock)):
        if "static" not in motion:
            issues += _still_faces(filled, path)
    elif "static" not in motion and [] in filled.aus:
        for e, expression in enumerate(filled.expressions):
            if expression == "neutral":
                issues.append((path + ("expressions", e), "neutral does not move, so a block whose motion is "
                               "only \"dynamic\" cannot make it; add \"static\" to motion (its still) or remove "
                               "neutral"))
    if defaults.dtype != "uint8":
        issues.append((("stimuli", "dtype"), f"clips hold 8-bit sRGB samples: dynamic stimuli need dtype "
                                             f"\"uint8\", got {defaults.dtype!r}"))
    if defaults.clip_format in ("webm", "mp4"):
        fmt = defaults.clip_format
        odd = sorted({z for z in filled.sizes if z % 2})
        if odd:
            issues.append((path + ("sizes",), f"{fmt} clips need an even size, got {', '.join(map(str, odd))}; use "
                                              f"an even size or clip_format = \"mkv\""))
        alpha = "transparent" in filled.backgrounds or True in filled.masks
        if alpha:
            issues.append((where, f"{fmt} clips cannot hold transparency (a transparent background or a mask); "
                                  f"use clip_format = \"mkv\" or an opaque background without a mask"))
    return issues


def _still_why(key: str) -> str:
    """Why a map point or continuum step has no dynamic level (:func:`~stimuli.protocol.design.moves`)."""
    if key == "map":
        return "the map's centre (0, 0) is the neutral face and does not move"
    return "this morph is the neutral face (its ends have no AUs at this step) and does not move"


def _still_faces(filled, path: tuple) -> list[Issue]:
    """A domain-map or continuum block whose motion is only ``dynamic``: each face of it that does not move
    (the map's centre, a neutral step) has no stimulus."""
    issues: list[Issue] = []
    morph_motion = getattr(filled, "morph_motion", "unfold")
    for factors, face, where in block_faces(filled, path):
        if not moves(face, morph_motion):
            if isinstance(filled, DomainMapBlock):
                what = (f"{_still_why('map')}, so a block whose motion is only \"dynamic\" cannot make it; add "
                        "\"static\" to motion (its still) or leave the point out" +
                        (" (an even n has no centre)" if filled.n is not None else ""))
            elif morph_motion == "a-to-b" and factors["morph_t"] == 0:
                what = (f"step t = 0 is {factors['morph_from']} itself, where morph_motion = \"a-to-b\" starts, and "
                        "does not move, so a block whose motion is only \"dynamic\" cannot make it; add \"static\" "
                        "to motion (its still)")
            else:
                what = (f"step t = {factors['morph_t']!r} of {factors['morph_from']} -> {factors['morph_to']} at "
                        f"intensity {factors['intensity']!r} is the neutral face and does not move, so a block "
                        "whose motion is only \"dynamic\" cannot make it; add \"static\" to motion (its still)")
            issues.append((where, what))
    return issues


def _item_motion_rules(filled: ListBlock, defaults: StimulusDefaults, path: tuple,
                       block_where: tuple | None = None) -> list[Issue]:
    """The timeline rules of a list block's items (:func:`~stimuli.protocol.schema.item_timeline`): a problem
    an item's own timeline keys cause is reported at the item's first such key, one its block causes as the
    block's rules report it (``block_where``: the block's first timeline key)."""
    issues: list[Issue] = []
    odd: set = set()
    alpha = False
    clips = False  # some item has a dynamic level
    for i, item in enumerate(filled.items):
        at = path + ("items", i)
        own = item.timeline_keys_written()
        if item.motion == "static":
            for key in own[1:]:
                issues.append((at + (key,), f"{key} applies to dynamic stimuli, and this item's motion is "
                                            f"\"static\"; remove {key} or give the item motion = \"dynamic\""))
        levels = item_timeline(item, filled)["motion"]
        if "dynamic" not in levels:
            continue
        clips = True
        mine = item.moves_itself()
        if item.expression == "neutral" and not item.aus:
            if "static" not in levels:
                issues.append((at + (own[0],) if mine else at + ("expression",),
                               "neutral does not move, so a dynamic item cannot be neutral alone; give it aus or "
                               "motion = \"static\"" if mine else "neutral does not move, so a block whose motion "
                               "is only \"dynamic\" cannot make it; add \"static\" to motion or give it aus"))
            continue
        if (item.map is not None or item.morph is not None) and not moves(item_face(item)):
            if "static" not in levels:
                key = "map" if item.map is not None else "morph"
                issues.append((at + (own[0],) if mine else at + (key,),
                               f"{_still_why(key)}, so a dynamic item cannot make it; give it aus or "
                               "motion = \"static\"" if mine else f"{_still_why(key)}, so a block whose motion is "
                               "only \"dynamic\" cannot make it; add \"static\" to motion or give it aus"))
            continue
        if defaults.clip_format in ("webm", "mp4"):
            fmt = defaults.clip_format
            if item.size % 2:
                if mine:
                    issues.append((at + ("size",), f"{fmt} clips need an even size, got {item.size}; use an even "
                                                   f"size or clip_format = \"mkv\""))
                else:
                    odd.add(item.size)
            if item.background == "transparent" or item.mask:
                if mine:
                    issues.append((at + ("mask" if item.mask else "background",), f"{fmt} clips cannot hold "
                                   f"transparency (a transparent background or a mask); use clip_format = \"mkv\" "
                                   "or an opaque background without a mask"))
                else:
                    alpha = True
    if clips and defaults.dtype != "uint8":
        issues.append((("stimuli", "dtype"), f"clips hold 8-bit sRGB samples: dynamic stimuli need dtype "
                                             f"\"uint8\", got {defaults.dtype!r}"))
    fmt = defaults.clip_format
    if odd:
        issues.append((path, f"{fmt} clips need an even size, got {', '.join(map(str, sorted(odd)))}; use an even "
                             f"size or clip_format = \"mkv\""))
    if alpha:
        issues.append((block_where or path, f"{fmt} clips cannot hold transparency (a transparent background or a "
                                            f"mask); use clip_format = \"mkv\" or an opaque background without a "
                                            f"mask"))
    return issues


def _delay_issues(model, pairs) -> list[Issue]:
    """Each per-AU delay (of a block, or of a list item's own ``delays``) must name an AU that some dynamic face
    it applies to has."""
    codes: dict[tuple, set] = {}  # the key of the delays table -> the AUs of the dynamic faces it applies to
    for request, where in pairs:
        if request.motion is not None:
            block = model.stimuli.blocks[where[2]]
            own = isinstance(block, ListBlock) and block.items[where[4]].delays is not None
            codes.setdefault(where[:5] + ("delays",) if own else where[:3] + ("delays",), set()).update(
                face_codes(request.face))
    tables: list[tuple[tuple, dict]] = []
    for b, block in enumerate(model.stimuli.blocks):
        bpath = ("stimuli", "blocks", b)
        # a list block's delays that no item takes (each moving item gives its own) are checked only if written
        if getattr(block, "delays", None) and (bpath + ("delays",) in codes or "delays" in
                                               block.timeline_keys_written()):
            tables.append((bpath + ("delays",), block.delays))
        for i, item in enumerate(getattr(block, "items", None) or []):
            if item.delays:
                tables.append((bpath + ("items", i, "delays"), item.delays))
    issues: list[Issue] = []
    for key, delays in tables:
        if "items" not in key and key not in codes:
            issues.append((key, "the block's delays apply to no face: each dynamic item of the block gives its own "
                                "delays; remove the block's"))
            continue
        have = codes.get(key, set())
        for code in delays:
            if int(code) not in have:
                listed = ", ".join(str(c) for c in sorted(have)) or "none"
                message = (f"AU{code} has a delay but the item's face does not have it (its AUs: {listed})"
                           if "items" in key else
                           f"AU{code} has a delay but no dynamic face of this block has it (their AUs: {listed})")
                issues.append((key + (code,), message))
    return issues


def _dedupe(issues: list[Issue]) -> list[Issue]:
    seen, out = set(), []
    for issue in issues:
        if issue not in seen:
            seen.add(issue)
            out.append(issue)
    return out


def _describe(factors: dict) -> str:
    shown = {k: v for k, v in factors.items() if v not in (None, "") and k not in ("block", "design")}
    return ", ".join(f"{k} {v}" for k, v in shown.items())


def _picture_key(request, weight: float) -> tuple[str, bool]:
    """What decides the picture, as text, and whether coupled tints were dropped from it: a tint coupled to the
    expression (``...@expression``) has strength 0, so no effect, on a face whose expression weight is 0."""
    # the seed follows from the parameters and the repetition index, so (parameters without the seed,
    # repetition) is what the stimulus id tells apart within one protocol
    params = request.parameters()
    params["seed"] = None
    params["repetition"] = request.factors.get("repetition")
    tints = params["options"].get("tints", [])
    kept = [t for t in tints if not t.endswith(COUPLING_SUFFIX)] if weight == 0.0 else tints
    if len(kept) != len(tints):
        params["options"]["tints"] = kept
        if not kept:
            del params["options"]["tints"]
    return canonical_json(params), len(kept) != len(tints)


def check_protocol(model, rig=None) -> tuple[list[Issue], list]:
    """Every check of a fully validated protocol model.

    Returns
    -------
    (issues, requests)
        The problems as ``(key_path, message)`` pairs, and the requests of
        :func:`~stimuli.protocol.expand`, each carrying its resolved face
        (:attr:`~stimuli.protocol.design.StimulusRequest.resolved`); no requests when a block check failed,
        since the set is not well defined then.
    """
    view = as_rig(rig)
    stimuli = model.stimuli
    issues = check_defaults(stimuli)
    names: dict[str, int] = {}
    for i, block in enumerate(stimuli.blocks):
        if block.name in names:
            issues.append((("stimuli", "blocks", i, "name"),
                           f"block name {block.name!r} is already used by {key_string(('stimuli', 'blocks', names[block.name]))}"))
        names.setdefault(block.name, i)
        issues += check_block(block, stimuli, i)
    if not issues:
        issues += check_study_sections(model)
    if issues:
        return _dedupe(issues), []
    pairs = expand_with_sources(model)
    issues += _delay_issues(model, pairs)
    resolved: dict = {}
    first: dict[str, tuple] = {}
    requests = []
    for request, where in pairs:
        # a face resolves the same on every identity unless its AU weights are calibrated per identity
        key = (request.face, request.identity if request.calibrate_intensity else None)
        if key not in resolved:
            try:
                calibration = request.calibration(view.rig)
                resolved[key] = (None, resolve(request.face, view.rig, view.mapping, calibration=calibration))
            except (FacsimError, ValueError) as exc:
                resolved[key] = (str(exc), None)
        problem, face = resolved[key]
        if problem is not None:
            issues.append((where, f"this face cannot be made: {problem}"))
            continue
        requests.append(dataclasses.replace(request, resolved=face))
        sid, inert = _picture_key(request, face.expression_weight())
        if sid in first:
            other, factors = first[sid]
            why = (" (a tint coupled to the expression has no effect on a face without one)" if inert else "")
            issues.append((where, f"makes the same stimulus as {key_string(other)} ({_describe(factors)}){why}; "
                                  f"each stimulus may be made once"))
        else:
            first[sid] = (where, request.factors)
    issues = _dedupe(issues)
    return issues, (requests if not issues else [])
