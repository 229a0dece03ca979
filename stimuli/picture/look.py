"""Where a skin and tint request becomes surface albedos: calibration against the rendered colour, once per look.

A requested skin colour is a colour to be *seen* (CIELAB under the display's D65 white), but the renderer takes
an *albedo*: shading (the lights, the wrapped diffuse, specular highlights) makes the two differ. So the albedo
is solved for: in the frontal view under the ``neutral`` light, with the neutral face, the mean colour of the
matte patch (the forehead and cheek regions' interior pixels) must land on the requested CIELAB (the face at
rest as pictures draw it: with its static folds, :mod:`stimuli.picture.wrinkles`). Shading is
linear in the albedo (``seen = gain * albedo + specular``, per channel), so two renders give the gain and the
offset, a third checks the result (CIEDE2000 recorded). Lips, eyelids, brows and sclera take colours derived
from the skin (:func:`stimuli.colour.surface_colours`), corrected by the same per-channel gain.

Tints are resolved the same way: the tinted colour of the skin (its CIELAB plus the tint's shift at the
requested strength) is calibrated too, and the renderer adds the albedo difference, weighted by the regions'
soft falloff, to the skin.

The calibration frames are drawn by a small renderer of the default head of its own, on the caller's GL
context when one is given (a picture's renderer's), else on a context made for it; each colour is calibrated
once per process (cached by its CIELAB).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..colour.cielab import delta_e_2000, lab_to_linear_srgb, linear_srgb_to_lab
from ..colour.skin_presets import surface_colours
from ..colour.specs import DEFAULT_SKIN, parse_skin, parse_tint
from ..errors import FacsimError
from ..face import ResolvedFace
from ..render.appearance import Appearance
from ..render.renderer import FaceRenderer
from ..rig import FaceRig
from .wrinkles import face_wrinkles

__all__ = ["Calibration", "calibrate_skin", "CALIBRATION_PATCH", "CALIBRATION_SIZE", "CalibrationError", "Look",
           "resolve_look", "DEFAULT_SKIN"]

CALIBRATION_PATCH = ("forehead", "cheeks")
CALIBRATION_SIZE = 160  # px: the patch's mean colour is the same at any size (checked in the tests)
CALIBRATION_TOLERANCE = 2.0  # CIEDE2000


class CalibrationError(FacsimError, ValueError):
    """A requested colour cannot be reached by any albedo in 0..1 under the calibration light."""


@dataclass(frozen=True)
class Calibration:
    """The result of solving for an albedo.

    target_lab : requested CIELAB; albedo : (3,) linear sRGB albedo in 0..1; gain, offset : the per-channel
    linear model seen = gain * albedo + offset fitted on the patch; achieved_lab, delta_e00 : the patch's
    measured colour with that albedo and its CIEDE2000 difference from the target; clipped : True when the
    solution needed an albedo outside 0..1 and was clipped (then ``delta_e00`` says how far it is).
    """

    target_lab: tuple
    albedo: tuple
    gain: tuple
    offset: tuple
    achieved_lab: tuple
    delta_e00: float
    clipped: bool
    notes: tuple = field(default=())

    def as_dict(self) -> dict:
        r = lambda xs, d=4: [round(float(x), d) for x in xs]  # noqa: E731
        return {"target_lab": r(self.target_lab, 3), "albedo": r(self.albedo, 5), "gain": r(self.gain),
                "offset": r(self.offset, 5), "achieved_lab": r(self.achieved_lab, 3),
                "delta_e00": round(self.delta_e00, 3), "clipped": self.clipped, "notes": list(self.notes),
                "method": f"mean colour of the {' and '.join(CALIBRATION_PATCH)} regions, frontal, neutral light, "
                          f"neutral face, {CALIBRATION_SIZE} px"}


def _patch_colour(renderer, albedo) -> np.ndarray:
    """Mean linear colour of the calibration patch with a skin albedo (the renderer's other colours kept)."""
    ap = renderer.appearance
    renderer.set_appearance(Appearance(skin=albedo, lip=ap.lip, brow=ap.brow, iris=ap.iris, lid=albedo,
                                       sclera=ap.sclera, grain=ap.grain))
    renderer.render(np.zeros(renderer.rig.n_targets, np.float32), view="frontal", light="neutral", measure=True)
    regions = renderer.last_measurement.regions
    total = np.zeros(3)
    count = 0
    for name in CALIBRATION_PATCH:
        if name in regions:
            total += np.asarray(regions[name].linear_rgb) * regions[name].pixels
            count += regions[name].pixels
    if count == 0:
        raise CalibrationError(f"the calibration patch ({', '.join(CALIBRATION_PATCH)}) is not in view")
    return total / count


def calibrate_skin(target_lab, ctx=None, tolerance: float = CALIBRATION_TOLERANCE) -> Calibration:
    """Solve for the skin albedo whose rendered patch colour is ``target_lab`` (L* 0..100, a*, b*).

    Parameters
    ----------
    target_lab : (3,) floats
        The requested CIELAB (D65).
    ctx : moderngl.Context, optional
        The GL context to draw the calibration frames on (a new one when needed and none is given).
    tolerance : float
        CIEDE2000 beyond which the result carries a note.

    Returns
    -------
    Calibration
        Cached per target and tolerance: the same colour is calibrated once per process. A target the shading
        cannot reach within ``tolerance`` comes back clipped with the achieved CIEDE2000 and a note (the caller
        records it or refuses it).

    Raises
    ------
    CalibrationError
        A target outside the sRGB gamut.
    """
    key = (tuple(round(float(c), 4) for c in np.asarray(target_lab, float).reshape(3)), float(tolerance))
    if key not in _CALIBRATIONS:
        rig = FaceRig.default()
        with FaceRenderer(rig, size=CALIBRATION_SIZE, samples=0, ctx=ctx) as r:
            r.set_wrinkles(face_wrinkles(None, rig))  # the neutral face as pictures draw it (its static folds)
            _CALIBRATIONS[key] = _calibrate(key[0], r, key[1])
    return _CALIBRATIONS[key]


_CALIBRATIONS: dict[tuple, Calibration] = {}


def _calibrate(target: tuple, r, tolerance: float) -> Calibration:
    want = np.asarray(lab_to_linear_srgb(np.asarray(target, float)), float)
    if not (np.isfinite(want).all() and (want >= -1e-6).all() and (want <= 1 + 1e-6).all()):
        raise CalibrationError(f"skin colour L*={target[0]}, a*={target[1]}, b*={target[2]} lies outside the "
                               f"sRGB gamut (linear RGB {np.round(want, 4).tolist()})")
    a0 = np.clip(want * 0.9, 0.02, 1.0)
    a1 = np.clip(a0 * 0.6, 0.01, 1.0)
    m0, m1 = _patch_colour(r, a0), _patch_colour(r, a1)
    gain = (m0 - m1) / (a0 - a1)
    offset = m0 - gain * a0
    solved = (want - offset) / gain
    clipped = bool((solved < 0).any() or (solved > 1).any())
    albedo = np.clip(solved, 0.0, 1.0)
    achieved = np.asarray(linear_srgb_to_lab(np.clip(_patch_colour(r, albedo), 0, None)), float)
    de = float(np.atleast_1d(delta_e_2000(achieved, np.asarray(target)))[0])
    notes = []
    if clipped:
        notes.append(f"albedo {np.round(solved, 4).tolist()} needed, clipped to 0..1: the patch shows "
                     f"CIEDE2000 {de:.2f} from the request")
    elif de > tolerance:
        notes.append(f"calibrated patch is CIEDE2000 {de:.2f} from the request (tolerance {tolerance})")
    return Calibration(target, tuple(albedo), tuple(gain), tuple(offset), tuple(achieved), de, clipped, tuple(notes))


# ---------------------------------------------------------------------------------------------- the look


@dataclass
class Look:
    """Everything about a picture's colours: the renderer's :class:`~stimuli.render.appearance.Appearance`,
    its tints as ``(vertex_weights, albedo_delta)`` pairs, the record for the image's metadata, and warnings."""

    appearance: Appearance
    tints: list
    record: dict
    warnings: list


TINT_SMOOTHING = 40  # Laplacian passes over the mesh: a flush fades over ~2 cm, it has no edge
TINT_CUTOFF = 0.02  # diffused weights below this are 0: outside its falloff a tint changes nothing


def _region_weights(rig, regions) -> np.ndarray:
    """The tint's weight per vertex: the union (max) of its regions, diffused over the mesh so that the
    colour change fades out smoothly (a blush has no edge); never spreads onto the eyes, teeth or tongue."""
    w = np.zeros(rig.n_vertices, np.float64)
    for name in regions:
        w = np.maximum(w, rig.region(name))
    skin = rig.vertex_material == rig.material_names.index("skin")
    tri = rig.triangles
    i = np.concatenate([tri[:, 0], tri[:, 1], tri[:, 2], tri[:, 1], tri[:, 2], tri[:, 0]])
    j = np.concatenate([tri[:, 1], tri[:, 2], tri[:, 0], tri[:, 0], tri[:, 1], tri[:, 2]])
    degree = np.bincount(i, minlength=rig.n_vertices).astype(np.float64)
    peak = w.max()
    for _ in range(TINT_SMOOTHING):
        w = 0.5 * w + 0.5 * np.bincount(i, weights=w[j], minlength=rig.n_vertices) / np.maximum(degree, 1)
    w = np.clip(w * (peak / max(w.max(), 1e-9)), 0.0, 1.0)  # the diffusion keeps the shape, not the peak
    # a compact support: below TINT_CUTOFF the weight is exactly 0 (smoothly: smoothstep from the cutoff)
    t = np.clip((w - TINT_CUTOFF) / (1.0 - TINT_CUTOFF), 0.0, 1.0)
    w = t * t * (3.0 - 2.0 * t)
    return np.where(skin, w, 0.0).astype(np.float32)


def resolve_look(skin: str | None, tints: tuple = (), rig: FaceRig | None = None,
                 face: ResolvedFace | None = None, ctx=None) -> Look:
    """Resolve a skin and tints into the renderer's colours.

    Parameters
    ----------
    skin : str or None
        ``preset:NAME``, ``L=..,a=..,b=..`` or ``melanin=..,haemoglobin=..``; default :data:`DEFAULT_SKIN`.
    tints : tuple of str
        Tint strings (:mod:`stimuli.colour.specs`).
    rig : FaceRig, optional
        The rig the tints' region weights are made for (default: the packaged head).
    face : ResolvedFace, optional
        Gives the expression weight for tints coupled to it (``...@expression``).
    ctx : moderngl.Context, optional
        Where to draw calibration frames that are not cached yet (:func:`calibrate_skin`).

    Returns
    -------
    Look

    Raises
    ------
    stimuli.errors.ColourError, CalibrationError
        A skin or tint that cannot be read, or a colour outside the sRGB gamut.
    """
    rig = rig or FaceRig.default()
    spec = parse_skin(skin or DEFAULT_SKIN)
    target = np.asarray(spec.target_lab(), float)
    cal = calibrate_skin(target, ctx)
    warnings = list(spec.warnings) + list(cal.notes)
    # the calibration's per-channel correction (albedo / colour seen) applies to every skin-shaded surface
    correction = np.asarray(cal.albedo) / np.maximum(np.asarray(lab_to_linear_srgb(target), float), 1e-6)
    surfaces = surface_colours(target)
    # every surface's colour is a colour to be seen, as the skin's is
    lip, lid, brow, sclera = (np.clip(surfaces[name] * correction, 0, 1)
                              for name in ("lips", "upper_lids", "brows", "sclera"))
    appearance = Appearance(skin=cal.albedo, lip=lip, lid=lid, brow=brow, sclera=sclera)
    weight = face.expression_weight() if face is not None else 0.0
    resolved, tint_records = [], []
    for text in tints:
        tspec = parse_tint(text)
        strength = tspec.effective_strength(weight)
        shift, notes = tspec.tint.lab_shift_with_notes(target, strength)
        tinted = calibrate_skin(target + shift, ctx) if strength > 0 else cal
        if tinted.clipped:
            notes.append(f"tint {tspec.tint.name!r}: the tinted skin needs an albedo outside 0..1 and is clipped "
                         f"(CIEDE2000 {tinted.delta_e00:.2f} from the tinted colour requested)")
        delta = np.asarray(tinted.albedo) - np.asarray(cal.albedo)
        resolved.append((_region_weights(rig, tspec.tint.regions), delta))
        warnings.extend(notes)
        tint_records.append({**tspec.describe(), "request": text, "strength_applied": round(strength, 6),
                             "expression_weight": round(weight, 6) if tspec.coupled_to_expression else None,
                             "lab_shift": [round(float(c), 4) for c in shift],
                             "albedo_delta": [round(float(c), 6) for c in delta], "notes": notes})
    record = {"skin": {**spec.describe(), "request": skin or DEFAULT_SKIN}, "calibration": cal.as_dict(),
              "surfaces": {k: [round(float(c), 6) for c in v] for k, v in appearance.as_dict().items()
                           if k != "grain"}, "tints": tint_records}
    return Look(appearance, resolved, record, warnings)
