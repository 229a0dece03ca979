"""Where a face request becomes shape weights: expression recipes, AU lists and domain-map points combined.

A :class:`FaceSpec` is what a researcher asks for (``happiness`` at 0.8 from the ``emfacs`` set, plus
``L14A``, or a point on the domain control map), held as typed values: an :class:`Expression` (name and
intensity as a float), :class:`~stimuli.facs.notation.AUSpec` activations, floats for map points and morph
positions. Text is read once, at the edges (the command line, the protocol loader, the designer's URL), by
:meth:`FaceSpec.parse` and the parsers beside it.

:func:`resolve` turns a spec into a :class:`ResolvedFace`: the AU activations, the rig's shape weights, the
head pose, and every warning (declared approximations) that must be recorded with the output. Nothing is
dropped silently: an AU the rig cannot show is an error. A stimulus is resolved once and the resolved face is
carried on to the renderer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable

import numpy as np

from .blend.domain_map import DEFAULT_POLES, DomainMap
from .errors import FACSError, WeightRangeError
from .facs.mapping import AUMapping
from .facs.notation import AUSpec, canonical_token, check_weight, format_au, parse_au, scale_activations
from .facs.recipes import parse_expression_token, recipe_activations

if TYPE_CHECKING:
    from .identity.calibration import Calibration

__all__ = ["Expression", "Morph", "FaceSpec", "ResolvedFace", "resolve", "domain_map", "parse_map_point",
           "parse_poles", "parse_morph"]


@dataclass(frozen=True)
class Expression:
    """An expression of a recipe set at an intensity.

    Parameters
    ----------
    name : str
        The expression's name in lower case (``neutral`` is the base face and has no intensity).
    intensity : float
        0..1 (the recipe's AU weights are multiplied by it).
    """

    name: str
    intensity: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "intensity", check_weight(self.intensity, f"intensity of {self.name!r}"))

    @classmethod
    def parse(cls, token: str, recipes: str | None = None) -> "Expression":
        """Read ``NAME``, ``NAME:0.8`` or ``NAME:C`` (checked against ``recipes`` when given).

        Parameters
        ----------
        token : str
            ``NAME`` (intensity 1.0), ``NAME:0.8`` (a number in 0..1) or ``NAME:C`` (an intensity letter A-E).
        recipes : str, optional
            A recipe set whose expressions the name must be one of.

        Returns
        -------
        Expression

        Raises
        ------
        stimuli.errors.FACSError
            A token that cannot be read; :class:`~stimuli.errors.WeightRangeError` for an intensity outside
            0..1, :class:`~stimuli.errors.UnknownNameError` for a name not in ``recipes``.
        """
        name, intensity = parse_expression_token(token, recipes)
        return cls(name, intensity)

    def token(self) -> str:
        """The canonical text: ``neutral``, or ``NAME:INTENSITY`` with the float's shortest exact repr."""
        return "neutral" if self.name == "neutral" else f"{self.name}:{float(self.intensity)!r}"


@dataclass(frozen=True)
class Morph:
    """A point on the morph continuum from expression ``a`` to ``b``: Eq. 1 between the two faces,
    ``V = (1 - t) V_A + t V_B`` with ``t`` in [0, 1] (linear in the shape weights, so computed on them)."""

    a: Expression
    b: Expression
    t: float


@dataclass(frozen=True)
class FaceSpec:
    """A face request, typed.

    Parameters
    ----------
    expression : Expression or None
        An expression of ``recipes``.
    recipes : str
        Recipe set name (``alkawaz2015`` or ``emfacs``).
    aus : tuple of AUSpec
        Extra action units, added to the expression's AUs.
    map_point : (float, float) or None
        A point of the domain control map (Algorithm 1), each in [-1, 1]; poles from ``poles``.
    poles : 4 expression names
        E1 (+y), E2 (-y), E3 (+x), E4 (-x), from ``recipes``.
    morph : Morph or None
        A point on the morph continuum between two expressions of ``recipes``.
    """

    expression: Expression | None = None
    recipes: str = "alkawaz2015"
    aus: tuple[AUSpec, ...] = ()
    map_point: tuple[float, float] | None = None
    poles: tuple[str, str, str, str] = DEFAULT_POLES
    morph: Morph | None = None

    @classmethod
    def parse(cls, expression: str | None = None, recipes: str = "alkawaz2015", aus: Iterable[str] = (),
              map_point: tuple[float, float] | None = None, poles: Iterable[str] = DEFAULT_POLES,
              morph: tuple[str, str, float] | None = None) -> "FaceSpec":
        """A spec from text, as the edges give it: ``expression`` ``NAME[:INTENSITY]``, AU tokens (``12C``,
        ``L14A``, ``25:0.4``), ``morph`` as ``(A, B, t)`` with ``A`` and ``B`` expression tokens.

        Names are not checked against ``recipes`` here; :func:`resolve` does that.

        Parameters
        ----------
        expression : str, optional
            An expression token, ``NAME``, ``NAME:0.8`` or ``NAME:C``.
        recipes : str
            Recipe set name (``alkawaz2015`` or ``emfacs``).
        aus : iterable of str
            Extra AU tokens (:func:`~stimuli.facs.notation.parse_au`).
        map_point : (float, float), optional
            A point of the domain control map, each coordinate in [-1, 1] (checked by :func:`resolve`).
        poles : iterable of str
            Four expression names, E1 (+y), E2 (-y), E3 (+x), E4 (-x).
        morph : (str, str, float), optional
            Two expression tokens and the position ``t`` in [0, 1] between them.

        Returns
        -------
        FaceSpec

        Raises
        ------
        stimuli.errors.FACSError
            A token that cannot be read (the message names it).
        """
        return cls(expression=None if expression is None else Expression.parse(expression),
                   recipes=recipes, aus=tuple(parse_au(t) for t in aus),
                   map_point=None if map_point is None else (float(map_point[0]), float(map_point[1])),
                   poles=tuple(poles),
                   morph=None if morph is None else Morph(Expression.parse(morph[0]), Expression.parse(morph[1]),
                                                          float(morph[2])))

    def as_dict(self) -> dict:
        """The spec as canonical JSON-ready text: expression tokens ``NAME:WEIGHT``, AU tokens canonical
        (:func:`~stimuli.facs.notation.canonical_token`). Stimulus ids hash this."""
        return {"expression": None if self.expression is None else self.expression.token(),
                "recipes": self.recipes, "aus": [canonical_token(a) for a in self.aus],
                "map_point": list(self.map_point) if self.map_point is not None else None,
                "poles": list(self.poles),
                "morph": None if self.morph is None else [self.morph.a.token(), self.morph.b.token(), self.morph.t]}


def parse_map_point(text: str) -> tuple[float, float]:
    """``"X,Y"`` -> ``(x, y)``; raises :class:`~stimuli.errors.FACSError` naming the text."""
    try:
        x, y = (float(t) for t in text.split(","))
    except ValueError:
        raise FACSError(f"a map point is X,Y (two numbers in -1..1), got {text!r}") from None
    return x, y


def parse_poles(text: str) -> tuple[str, str, str, str]:
    """``"E1,E2,E3,E4"`` -> four expression names (lower case)."""
    names = tuple(t.strip().lower() for t in text.split(","))
    if len(names) != 4 or not all(names):
        raise FACSError(f"poles are four expression names E1,E2,E3,E4, got {text!r}")
    return names  # type: ignore[return-value]


def parse_morph(text: str) -> tuple[str, str, float]:
    """``"A,B,T"`` -> ``(A, B, t)``: two expression tokens and a number in 0..1."""
    parts = [t.strip() for t in text.split(",")]
    try:
        a, b, t = parts
        return a, b, float(t)
    except ValueError:
        raise FACSError(f"a morph is A,B,T (two expressions and a number in 0..1), got {text!r}") from None


@dataclass
class ResolvedFace:
    """The result of :func:`resolve`: everything needed to blend, render and record a face.

    Attributes
    ----------
    spec : FaceSpec
    activations : tuple of AUSpec
        The AUs of the expression, then the extra ones (before any intensity calibration).
    shape_weights : (K,) float32
        Over the rig's ``target_names``.
    head_pose : dict
        Yaw, pitch, roll (degrees) and forward shift from head-movement codes.
    warnings : list of str
    expression_weights : dict
        Expression name -> weight (the intensity; map poles; morph ends).
    intensity_calibration : dict or None
        The record of the per-identity AU factors used (:mod:`stimuli.identity.calibration`).
    au_weights : dict
        ``(code, side) -> weight`` (side ``None``, ``'L'`` or ``'R'``): how strongly each AU acts on the face
        from every source, combined as the shape weights are (the expression's and the extra AUs summed, the
        map's poles and a morph's ends weighted by their weights), after the intensity calibration, each
        clipped to 0..1. Appearance that follows AUs rather than shapes (expression wrinkles) reads this.
    """

    spec: FaceSpec
    activations: tuple[AUSpec, ...]
    shape_weights: np.ndarray
    head_pose: dict
    warnings: list[str] = field(default_factory=list)
    expression_weights: dict[str, float] = field(default_factory=dict)
    intensity_calibration: dict | None = None
    au_weights: dict = field(default_factory=dict)

    def expression_weight(self) -> float:
        """The weight a coupled tint follows: the strongest non-neutral expression weight (the requested
        intensity; on the domain map, the larger pole weight; on a continuum, the larger end), or 0 for the
        neutral face."""
        weights = [w for name, w in self.expression_weights.items() if not name.endswith("neutral")]
        return float(max(weights, default=0.0))

    def record(self, target_names) -> dict:
        """A JSON-ready description for image metadata (non-zero shape weights only, by name)."""
        out = {
            "spec": self.spec.as_dict(),
            "au": [format_au(a) for a in self.activations],
            "au_weights": {format_au(AUSpec(a.code, a.side, 1.0)): round(float(a.weight), 6)
                           for a in self.activations},
            "expression_weights": self.expression_weights,
            "shape_weights": {str(n): round(float(w), 6) for n, w in zip(target_names, self.shape_weights) if w},
            "head_pose": self.head_pose,
            "warnings": list(self.warnings),
        }
        if self.intensity_calibration is not None:  # only when used: other records stay as they were
            out["intensity_calibration"] = self.intensity_calibration
        return out


def domain_map(rig, recipes: str = "alkawaz2015", poles=DEFAULT_POLES, mapping: AUMapping | None = None, *,
               calibration: "Calibration | None" = None) -> DomainMap:
    """The domain control map over ``rig``'s shape weights, its poles the full-intensity recipes (their AU
    weights scaled by ``calibration``'s factors when given).

    Parameters
    ----------
    rig : FaceRig
    recipes : str
        Recipe set the poles come from (``alkawaz2015`` or ``emfacs``).
    poles : sequence of 4 str
        Expression names of E1 (+y), E2 (-y), E3 (+x), E4 (-x) (default happiness, anger, sadness, fear).
    mapping : AUMapping, optional
        The rig's AU mapping (default :meth:`AUMapping.for_rig`).
    calibration : stimuli.identity.calibration.Calibration, optional
        An identity's intensity calibration: every AU weight of the poles is multiplied by its factor.

    Returns
    -------
    DomainMap
        ``pole_weights`` ``(4, K) float32`` over ``rig.target_names``.

    Raises
    ------
    stimuli.errors.FACSError
        (or a subclass) for an unknown recipe set or pole expression, or an AU of a pole's recipe the rig
        cannot show.
    """
    mapping = mapping or AUMapping.for_rig(rig)
    factors = None if calibration is None else calibration.factors
    rows = [_shape_weights(mapping, recipe_activations(recipes, pole, 1.0), rig, factors)[0] for pole in poles]
    return DomainMap(tuple(poles), np.asarray(rows, np.float32))


def _add_au_weights(total: dict, acts, scale: float = 1.0, factors=None) -> None:
    """Add ``scale`` times the (calibrated) weights of ``acts`` to ``total`` (``(code, side) -> weight``)."""
    if factors is not None:
        acts, _ = scale_activations(acts, factors)
    for a in acts:
        total[a.key] = total.get(a.key, 0.0) + scale * float(a.weight)


def _shape_weights(mapping: AUMapping, acts, rig, factors) -> tuple[np.ndarray, list[str]]:
    """``mapping.shape_weights`` on ``rig``, the AU weights first scaled by ``factors`` (``{code: factor}``,
    an identity's intensity calibration) when given."""
    if factors is None:
        weights, warnings = mapping.shape_weights(acts, rig.target_names)
        return np.asarray(weights, np.float32), list(warnings)
    scaled, clamped = scale_activations(acts, factors)
    weights, warnings = mapping.shape_weights(scaled, rig.target_names)
    return np.asarray(weights, np.float32), list(warnings) + clamped


def resolve(spec: FaceSpec, rig, mapping: AUMapping | None = None, *,
            calibration: "Calibration | None" = None) -> ResolvedFace:
    """Resolve ``spec`` on ``rig``.

    Parameters
    ----------
    spec : FaceSpec
    rig : FaceRig
    mapping : AUMapping, optional
        The rig's AU mapping (default :meth:`AUMapping.for_rig`).
    calibration : stimuli.identity.calibration.Calibration, optional
        An identity's intensity calibration: every AU weight is multiplied by its factor.

    Returns
    -------
    ResolvedFace

    Raises
    ------
    stimuli.errors.FACSError
        (or a subclass) naming the bad token, before any rendering.
    """
    mapping = mapping or AUMapping.for_rig(rig)
    mapping.validate(rig.target_names)
    factors = None if calibration is None else calibration.factors
    expr_aus: tuple[AUSpec, ...] = ()
    expr_weights: dict[str, float] = {}
    if spec.expression is not None:
        e = spec.expression
        expr_aus = tuple(recipe_activations(spec.recipes, e.name, e.intensity))
        expr_weights[e.name] = float(e.intensity)
    acts = expr_aus + tuple(spec.aus)
    weights, warnings = _shape_weights(mapping, acts, rig, factors)
    au_weights: dict = {}
    _add_au_weights(au_weights, acts, 1.0, factors)
    if spec.map_point is not None:
        x, y = (float(c) for c in spec.map_point)
        try:
            dm = domain_map(rig, spec.recipes, spec.poles, mapping, calibration=calibration)
            map_w = dm.shape_weights(x, y)
        except ValueError as exc:
            raise WeightRangeError(f"--map {x},{y}: {exc}") from exc
        pole_weights = dm.expression_weights(x, y)
        expr_weights.update(pole_weights)
        for pole, w in pole_weights.items():
            if w:
                pole_acts = recipe_activations(spec.recipes, pole, 1.0)
                warnings.extend(_shape_weights(mapping, pole_acts, rig, factors)[1])
                _add_au_weights(au_weights, pole_acts, w, factors)
        # the map is Algorithm 1 verbatim; extra AUs add on top, then the usual clamp to 0..1
        weights = np.clip(weights + map_w, 0.0, 1.0) if acts else map_w
    if spec.morph is not None:
        m = spec.morph
        t = float(m.t)
        if not (np.isfinite(t) and 0.0 <= t <= 1.0):
            raise WeightRangeError(f"morph position t must lie in [0, 1], got {t}")
        ends = []
        for end, share in ((m.a, 1.0 - t), (m.b, t)):
            end_acts = recipe_activations(spec.recipes, end.name, end.intensity)
            w, warn = _shape_weights(mapping, end_acts, rig, factors)
            ends.append(w)
            warnings.extend(warn)
            _add_au_weights(au_weights, end_acts, share, factors)
        morph_w = np.float32(1.0 - t) * ends[0] + np.float32(t) * ends[1]
        expr_weights.update({f"morph:{m.a.token()}": 1.0 - t, f"morph:{m.b.token()}": t})
        weights = np.clip(weights + morph_w, 0.0, 1.0)
    if not np.isfinite(weights).all():
        raise FACSError("resolved shape weights are not finite")
    pose = mapping.head_pose(acts)
    au_weights = {k: min(1.0, w) for k, w in sorted(au_weights.items(), key=lambda kv: (kv[0][0], kv[0][1] or ""))
                  if w > 0.0}
    return ResolvedFace(spec, acts, np.asarray(weights, np.float32), dict(pose), sorted(set(warnings)), expr_weights,
                        None if calibration is None else calibration.record(), au_weights)
