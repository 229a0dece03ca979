"""Where vertices become pixels: EGL contexts, camera framing, light presets, frames and the face renderer.

The renderer and the context need moderngl; the light modules (camera, lights, frame, appearance) do not, so
the public names are imported on first use (PEP 562).
"""

from ..lazy import lazy_exports

_EXPORTS = {
    "create_context": ".context", "check_gl": ".context", "EGL_PACKAGES": ".context",
    "VIEWS": ".camera", "view_yaw": ".camera", "frame_camera": ".camera",
    "LIGHTS": ".lights", "get_light": ".lights",
    "SIZE_RANGE": ".frame", "SAMPLES": ".frame", "MAX_TINTS": ".frame",
    "FaceRenderer": ".renderer",
    "Appearance": ".appearance",
}
__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
