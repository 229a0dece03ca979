"""Per-identity AU intensity calibration: the same AU letter moves every identity's face by the same relative amount.

**The measure.** For an AU at weight 1 on a rig, the displacement field is ``D = sum_k w_k (T_k - N)`` (the
rig's shape weights of that AU alone, :meth:`stimuli.facs.AUMapping.shape_weights`). Its *displacement*
``d`` is the mean length of ``D`` over the AU's :data:`N_MOST_MOVED` most-moved skin vertices, chosen once on
the base rig (the same vertices on every identity: the topology is shared), in millimetres (a base-mesh unit
is a decimetre). Its *size* ``s`` is the head's crown-to-chin height (landmarks ``head_top`` and ``chin`` of
the neutral, in mm): the height the camera frames (:func:`stimuli.render.camera.frame_camera`), so ``d / s``
is the AU's movement as a fraction of the picture's face height. The *relative displacement* is ``r = d / s``.

**The option.** With calibration, an identity's AU weights are multiplied by ``f = r_base / r_identity``
(clamped to 0.5..2; a scaled weight above 1 is clamped to 1 and reported): an AU at a given letter then moves
every identity's face by the base face's relative amount. :func:`calibration_factors` computes the factors;
:func:`stimuli.face.resolve` applies them when it is given them (``calibration=``), and records them with every
picture (``face.intensity_calibration`` in the image metadata).

On the default head the expression targets are one set of deltas shared by every identity, so ``d`` is the
same on every identity and ``f`` is the ratio of head heights (``s_identity / s_base``), the same for every
AU; the per-AU measure stays general for rigs whose expression targets differ per identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FacsimError
from ..facs.mapping import AUMapping
from ..facs.notation import AUSpec
from .identities import get_identity, identity_rig

__all__ = ["N_MOST_MOVED", "FACTOR_RANGE", "Calibration", "au_displacements", "head_size_mm",
           "calibration_factors"]

N_MOST_MOVED = 32
FACTOR_RANGE = (0.5, 2.0)
MM_PER_UNIT = 100.0  # base-mesh units are decimetres


@dataclass(frozen=True)
class Calibration:
    """Calibration factors of one identity against the base rig.

    factors : dict int -> float
        AU code -> weight factor ``f``.
    displacement_mm, reference_mm : dict int -> float
        ``d`` on the identity and on the base rig.
    size_mm, reference_size_mm : float
        ``s`` (crown-to-chin height) of the identity and of the base rig.
    """

    identity: str
    factors: dict
    displacement_mm: dict
    reference_mm: dict
    size_mm: float
    reference_size_mm: float

    def record(self) -> dict:
        """JSON-ready (codes as strings)."""
        return {"identity": self.identity, "reference": "base",
                "measure": f"mean displacement of the AU's {N_MOST_MOVED} most-moved skin vertices / "
                           "crown-to-chin height",
                "factors": {str(c): round(f, 6) for c, f in self.factors.items()},
                "size_mm": round(self.size_mm, 3), "reference_size_mm": round(self.reference_size_mm, 3)}


def _au_weights(mapping: AUMapping, code: int, target_names) -> np.ndarray | None:
    try:
        w, _ = mapping.shape_weights([AUSpec(code, None, 1.0)], target_names)
    except (FacsimError, ValueError):  # a unilateral-only code: not measured, its factor stays 1
        return None
    return w


def _shape_codes(mapping: AUMapping) -> list[int]:
    return [c for c in mapping.supported_codes() if mapping.entry(c).pose is None]


def au_displacements(rig, reference=None, mapping: AUMapping | None = None) -> dict[int, float]:
    """AU code -> ``d`` in mm on ``rig`` (most-moved vertices chosen on ``reference``, default ``rig``)."""
    mapping = mapping or AUMapping.for_rig(rig)
    reference = reference or rig
    skin = reference.material_mask("skin")
    out = {}
    for code in _shape_codes(mapping):
        w = _au_weights(mapping, code, rig.target_names)
        if w is None or not w.any():
            continue
        d = np.linalg.norm((w @ rig.deltas_flat).reshape(-1, 3), axis=1)
        d_ref = d if reference is rig else np.linalg.norm((w @ reference.deltas_flat).reshape(-1, 3), axis=1)
        moved = np.flatnonzero(skin)[np.argsort(-d_ref[skin], kind="stable")[:N_MOST_MOVED]]
        out[code] = float(d[moved].mean() * MM_PER_UNIT)
    return out


def head_size_mm(rig) -> float:
    """``s``: crown-to-chin height of the neutral, in mm."""
    return float((rig.landmarks["head_top"][1] - rig.landmarks["chin"][1]) * MM_PER_UNIT)


_CACHE: dict = {}


def calibration_factors(base_rig, identity) -> Calibration:
    """The factors ``f = r_base / r_identity`` per AU for ``identity`` (name or :class:`Identity`) on
    ``base_rig`` (cached); :func:`stimuli.face.resolve` takes the result as ``calibration``.

    Parameters
    ----------
    base_rig : FaceRig
        The base rig the identity is built on (:func:`~stimuli.identity.identity_rig`).
    identity : str or Identity
        A shipped identity's name (case-insensitive) or an :class:`Identity`.

    Returns
    -------
    Calibration
        ``factors`` maps AU code to ``f``, clipped to :data:`FACTOR_RANGE`, for every AU that moves the
        identity's face; 1 for every AU of the base identity.

    Raises
    ------
    stimuli.errors.UnknownNameError
        An identity name that is not shipped.
    stimuli.errors.RigError
        A rig the identity asset was not built for.
    """
    ident = get_identity(identity)
    key = (base_rig.version, ident.name, repr(ident.record()))
    if key not in _CACHE:
        rig = identity_rig(base_rig, ident)
        d_ref = au_displacements(base_rig)
        d_id = au_displacements(rig, reference=base_rig)
        s_ref, s_id = head_size_mm(base_rig), head_size_mm(rig)
        lo, hi = FACTOR_RANGE
        factors = {c: float(np.clip((d_ref[c] / s_ref) / (d_id[c] / s_id), lo, hi)) for c in d_ref if d_id.get(c)}
        _CACHE[key] = Calibration(ident.name, factors, d_id, d_ref, s_id, s_ref)
    return _CACHE[key]
