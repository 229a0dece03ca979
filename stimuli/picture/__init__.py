"""Where a face becomes a picture: the render options, the calibrated look (skin and tints) and the image file.

* :mod:`stimuli.picture.options` -- :class:`RenderOptions` and the background's text form (light: no OpenGL);
* :mod:`stimuli.picture.mask` -- the oval mask that holds the face, hairline to below the chin, in any view;
* :mod:`stimuli.picture.look` -- skin and tints calibrated into the renderer's albedos, once per look;
* :mod:`stimuli.picture.image` -- :func:`render_image` and the mesh export, with their parameter records.

The names are imported on first use (PEP 562), so that the light parts do not pull in the renderer.
"""

from ..lazy import lazy_exports

_EXPORTS = {
    "RenderOptions": ".options", "parse_background": ".options",
    "oval_mask": ".mask", "apply_mask": ".mask", "face_oval": ".mask", "Oval": ".mask",
    "Look": ".look", "resolve_look": ".look", "calibrate_skin": ".look", "Calibration": ".look",
    "CalibrationError": ".look", "DEFAULT_SKIN": ".look",
    "render_image": ".image", "render_pixels": ".image", "render_preview_pixels": ".image",
    "picture_record": ".image", "export_face_mesh": ".image",
}
__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
