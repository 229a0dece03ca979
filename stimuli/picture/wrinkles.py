"""Where a resolved face becomes expression-wrinkle weights for its picture.

The folds and their drivers are :mod:`stimuli.facs.wrinkles`' (``data/wrinkles.toml``); the weights follow
the face's AU weights (:attr:`stimuli.face.ResolvedFace.au_weights`, every source combined) and, for the
static nasolabial fold and the age lines, the identity's age: an identity rig carries its MakeHuman
parameters in ``rig.provenance["identity"]``; the default head is MakeHuman's default body,
:data:`~stimuli.facs.wrinkles.BASE_AGE_YEARS` (25) years old.
"""

from __future__ import annotations

from ..face import ResolvedFace
from ..facs.wrinkles import BASE_AGE_YEARS, load_wrinkles
from ..identity.macro import age_years
from ..rig import FaceRig

__all__ = ["rig_age_years", "face_wrinkles"]


def rig_age_years(rig: FaceRig) -> float:
    """The age in years of the face a rig shows: its identity's, else :data:`BASE_AGE_YEARS`."""
    params = (rig.provenance.get("identity") or {}).get("parameters")
    if params and "age" in params:
        return float(age_years(params["age"]))
    return BASE_AGE_YEARS


def face_wrinkles(face: "ResolvedFace | None", rig: FaceRig) -> dict[str, tuple[float, float]]:
    """Every fold's ``(left, right)`` weight for a resolved face on ``rig`` (``None``: the face at rest)."""
    return load_wrinkles().weights(face.au_weights if face is not None else {}, rig_age_years(rig))
