"""Where the face comes from: the :class:`FaceRig` type, the builder of the default CC0 head, and your own rig.

* :mod:`stimuli.rig.facerig` -- the rig type and its ``.npz`` file;
* :mod:`stimuli.rig.build_default` -- the default head from CC0 MakeHuman data;
* :mod:`stimuli.rig.importing` -- an OBJ folder or a glTF file checked and made into a rig (``facsim rig import``);
* :mod:`stimuli.rig.gltf` -- a rig as GLB with morph targets and back (``facsim rig export``).
"""

from .facerig import DEFAULT_RIG_PATH, FaceRig

__all__ = ["FaceRig", "DEFAULT_RIG_PATH"]
