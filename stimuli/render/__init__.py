"""Where vertices become pixels: EGL contexts, camera framing, light presets, frames and the face renderer.

The renderer and the context need moderngl; the light modules (camera, lights, frame, appearance) do not, so
the public names are imported on first use (PEP 562).
"""

import importlib

_EXPORTS = {
    "create_context": ".context", "check_gl": ".context", "EGL_PACKAGES": ".context",
    "VIEWS": ".camera", "view_yaw": ".camera", "frame_camera": ".camera",
    "LIGHTS": ".lights", "get_light": ".lights",
    "SIZE_RANGE": ".frame", "SAMPLES": ".frame", "MAX_TINTS": ".frame",
    "FaceRenderer": ".renderer",
    "Appearance": ".appearance",
}
__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'stimuli.render' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
