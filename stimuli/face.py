"""Where a face request becomes shape weights: expression recipes, AU lists and domain-map points combined.

A :class:`FaceSpec` is what a researcher asks for (``happiness:0.8`` from the ``emfacs`` set, plus ``L14A``,
or a point on the domain control map). :func:`resolve` turns it into a :class:`ResolvedFace`: the AU
activations, the rig's shape weights, the head pose, and every warning (declared approximations) that must be
recorded with the output. Nothing is dropped silently: an AU the rig cannot show is an error.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .blend.domain_map import DEFAULT_POLES, DomainMap
from .errors import FACSError, WeightRangeError
from .facs.mapping import AUMapping
from .facs.notation import AUSpec, format_au, parse_au
from .facs.recipes import parse_expression_token, recipe_activations

__all__ = ["FaceSpec", "ResolvedFace", "resolve", "domain_map"]


@dataclass(frozen=True)
class FaceSpec:
    """A face request.

    expression : str or None
        ``NAME`` or ``NAME:INTENSITY`` (0..1 or a letter A-E) from ``recipes``; ``neutral`` is the base face.
    recipes : str
        Recipe set name (``alkawaz2015`` or ``emfacs``).
    aus : tuple of str
        Extra AU tokens (``12C``, ``L14A``, ``25:0.4``), added to the expression's AUs.
    map_point : (x, y) or None
        A point of the domain control map (Algorithm 1), each in [-1, 1]; poles from ``poles``.
    poles : 4 expression names for E1 (+y), E2 (-y), E3 (+x), E4 (-x), from ``recipes``.
    morph : (A, B, t) or None
        A point on the morph continuum between two expressions of ``recipes`` (each ``NAME[:INTENSITY]``):
        Eq. 1 between the two faces, ``V = (1 - t) V_A + t V_B`` with t in [0, 1] (linear in the shape
        weights, so it is computed on them).
    """

    expression: str | None = None
    recipes: str = "alkawaz2015"
    aus: tuple[str, ...] = ()
    map_point: tuple[float, float] | None = None
    poles: tuple[str, str, str, str] = DEFAULT_POLES
    morph: tuple[str, str, float] | None = None

    def as_dict(self) -> dict:
        d = asdict(self)
        d["aus"] = list(self.aus)
        d["poles"] = list(self.poles)
        d["map_point"] = list(self.map_point) if self.map_point is not None else None
        d["morph"] = list(self.morph) if self.morph is not None else None
        return d


@dataclass
class ResolvedFace:
    """The result of :func:`resolve`: everything needed to blend, render and record a face."""

    spec: FaceSpec
    activations: tuple[AUSpec, ...]
    shape_weights: np.ndarray  # (K,) float32 over rig.target_names
    head_pose: dict
    warnings: list[str] = field(default_factory=list)
    expression_weights: dict[str, float] = field(default_factory=dict)
    intensity_calibration: dict | None = None  # the per-identity AU factors used (stimuli.identity.calibration)

    def record(self, target_names) -> dict:
        """A JSON-ready description for image metadata (non-zero shape weights only, by name)."""
        out = {
            "spec": self.spec.as_dict(),
            "au": [format_au(a) for a in self.activations],
            "au_weights": {format_au(AUSpec(a.code, a.side, 1.0)).split(":")[0]: round(float(a.weight), 6)
                           for a in self.activations},
            "expression_weights": self.expression_weights,
            "shape_weights": {str(n): round(float(w), 6) for n, w in zip(target_names, self.shape_weights) if w},
            "head_pose": self.head_pose,
            "warnings": list(self.warnings),
        }
        if self.intensity_calibration is not None:  # only when used: other records stay as they were
            out["intensity_calibration"] = self.intensity_calibration
        return out


def _expression_activations(spec: FaceSpec) -> tuple[tuple[AUSpec, ...], dict[str, float]]:
    if spec.expression is None:
        return (), {}
    name, intensity = parse_expression_token(spec.expression)
    return tuple(recipe_activations(spec.recipes, name, intensity)), {name: float(intensity)}


def domain_map(rig, recipes: str = "alkawaz2015", poles=DEFAULT_POLES, mapping: AUMapping | None = None) -> DomainMap:
    """The domain control map over ``rig``'s shape weights, its poles the full-intensity recipes."""
    mapping = mapping or AUMapping.for_rig(rig)
    rows = []
    for pole in poles:
        w, _ = _shape_weights(mapping, recipe_activations(recipes, pole, 1.0), rig)
        rows.append(w)
    return DomainMap(tuple(poles), np.asarray(rows, np.float32))


def _calibration(rig) -> dict | None:
    """The intensity calibration an identity rig carries (:func:`stimuli.identity.identity_rig`), or None."""
    provenance = getattr(rig, "provenance", None) or {}
    return (provenance.get("identity") or {}).get("calibration")


def _shape_weights(mapping: AUMapping, acts, rig) -> tuple[np.ndarray, list[str]]:
    """``mapping.shape_weights`` on ``rig``, with the AU weights scaled by the rig's intensity calibration
    (``{code: factor}``; see :mod:`stimuli.identity.calibration`) where it has one."""
    calibration = _calibration(rig)
    if calibration is None:
        return mapping.shape_weights(acts, rig.target_names)
    from .identity.calibration import scaled_activations

    scaled, clamped = scaled_activations(tuple(parse_au(a) if isinstance(a, str) else a for a in acts),
                                         calibration["factors"])
    weights, warnings = mapping.shape_weights(scaled, rig.target_names)
    return weights, list(warnings) + clamped


def resolve(spec: FaceSpec, rig, mapping: AUMapping | None = None) -> ResolvedFace:
    """Resolve a :class:`FaceSpec` on ``rig``; raises :class:`~stimuli.errors.FACSError` (or a subclass)
    naming the bad token before any rendering."""
    mapping = mapping or AUMapping.for_rig(rig)
    mapping.validate(rig.target_names)
    expr_aus, expr_weights = _expression_activations(spec)
    extra = tuple(parse_au(tok) for tok in spec.aus)
    acts = expr_aus + extra
    weights, warnings = _shape_weights(mapping, acts, rig)
    weights = np.asarray(weights, np.float32)
    if spec.map_point is not None:
        x, y = (float(c) for c in spec.map_point)
        try:
            dm = domain_map(rig, spec.recipes, spec.poles, mapping)
            map_w = dm.shape_weights(x, y)
        except ValueError as exc:
            raise WeightRangeError(f"--map {x},{y}: {exc}") from exc
        expr_weights.update({k: v for k, v in dm.expression_weights(x, y).items()})
        for pole, w in dm.expression_weights(x, y).items():
            if w:
                _, pole_warn = _shape_weights(mapping, recipe_activations(spec.recipes, pole, 1.0), rig)
                warnings.extend(pole_warn)
        # the map is Algorithm 1 verbatim; extra AUs add on top, then the usual clamp to 0..1
        weights = np.clip(weights + map_w, 0.0, 1.0) if acts else map_w
    if spec.morph is not None:
        a, b, t = spec.morph
        t = float(t)
        if not (np.isfinite(t) and 0.0 <= t <= 1.0):
            raise WeightRangeError(f"morph position t must lie in [0, 1], got {t}")
        ends = []
        for token in (a, b):
            name, intensity = parse_expression_token(token)
            w, warn = _shape_weights(mapping, recipe_activations(spec.recipes, name, intensity), rig)
            ends.append(np.asarray(w, np.float32))
            warnings.extend(warn)
        morph_w = np.float32(1.0 - t) * ends[0] + np.float32(t) * ends[1]
        expr_weights.update({f"morph:{a}": 1.0 - t, f"morph:{b}": t})
        weights = np.clip(weights + morph_w, 0.0, 1.0)
    if not np.isfinite(weights).all():
        raise FACSError("resolved shape weights are not finite")
    pose = mapping.head_pose(acts)
    return ResolvedFace(spec, acts, weights.astype(np.float32), dict(pose), sorted(set(warnings)), expr_weights,
                        _calibration(rig))
