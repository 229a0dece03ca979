"""Who the face is: MakeHuman identity targets (sex, age, build, ethnic mix, face shape) on the default head.

* :mod:`stimuli.identity.macro` — MakeHuman's macro interpolation (parameters -> target weights);
* :mod:`stimuli.identity.build` — builds ``data/hm08_identity.npz`` from the CC0 makehuman wheel;
* :mod:`stimuli.identity.identities` — named identities (``data/identities.toml``) and :func:`identity_rig`;
* :mod:`stimuli.identity.calibration` — per-identity AU intensity calibration;
* :mod:`stimuli.identity.commands` — ``facsim identities list``.
"""

from .identities import BASE, Identity, get_identity, identities, identity_names, identity_rig
from .macro import macro_weights

__all__ = ["BASE", "Identity", "get_identity", "identities", "identity_names", "identity_rig", "macro_weights"]
