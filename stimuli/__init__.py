"""facsim.stimuli: FACS-controlled avatar faces, rendered offscreen.

The pipeline, one sub-package per step:

* :mod:`stimuli.rig` — the face: :class:`FaceRig` (neutral mesh, shape targets, regions, materials);
* :mod:`stimuli.facs` — where AUs become shape weights (AU table, notation, rig mapping, recipes);
* :mod:`stimuli.face` — a request (expression, AUs, domain-map point) resolved to shape weights;
* :mod:`stimuli.blend` — where shape weights become vertices (Eq. 1, Algorithm 1);
* :mod:`stimuli.render` — where vertices become pixels (moderngl on EGL);
* :mod:`stimuli.output` — where pixels become files (OpenImageIO, trimesh);
* :mod:`stimuli.picture` — the whole chain for one image: options, the calibrated look, provenance;
* :mod:`stimuli.protocol` — a protocol file validated and expanded into stimulus requests;
* :mod:`stimuli.sets` — a protocol's whole design rendered into a folder with a manifest.

>>> from stimuli import FaceRig, FaceSpec, resolve, FaceRenderer
>>> rig = FaceRig.default()
>>> face = resolve(FaceSpec.parse(expression="happiness:0.8", recipes="emfacs"), rig)
>>> with FaceRenderer(rig, size=64) as r:
...     rgba = r.render(face.shape_weights)          # (64, 64, 4) float32, linear light
>>> rgba.shape
(64, 64, 4)
"""

from .lazy import lazy_exports

# light (numpy only) and eager: ``stimuli.blend`` is also a sub-package, and the function must win the name
from .blend import DomainMap, blend, blend_batch, grid, interpolate, map_weights, vertex_normals

# the public names, by the module that holds them; imported on first use (PEP 562), so that light modules
# (the protocol loader, the manifest schema) do not pull in OpenGL
_EXPORTS = {
    "FaceRig": ".rig",
    "FaceSpec": ".face", "ResolvedFace": ".face", "resolve": ".face", "domain_map": ".face",
    "FaceRenderer": ".render.renderer",
    "RenderOptions": ".picture.options", "render_image": ".picture.image", "export_face_mesh": ".picture.image",
    "FacsimError": ".errors",
}
__all__ = ["DomainMap", "blend", "blend_batch", "grid", "interpolate", "map_weights", "vertex_normals", *_EXPORTS]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
