"""How to picture a face: :class:`RenderOptions` (size, samples, view, light, background, mask, sample type,
skin and tints) and the background's text form (the oval mask itself: :mod:`stimuli.picture.mask`).

Light: nothing here imports the renderer, so a protocol can be expanded into requests without OpenGL.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..colour.specs import parse_skin, parse_tint
from ..errors import FacsimError
from ..output.colour_encoding import srgb_to_linear
from ..output.images import SAMPLE_TYPES
from ..render.camera import view_yaw
from ..render.frame import MAX_TINTS, check_size
from ..render.lights import get_light

__all__ = ["RenderOptions", "parse_background"]


@dataclass(frozen=True)
class RenderOptions:
    """How to picture a face.

    Parameters
    ----------
    size : int
        Image side in pixels (:data:`~stimuli.render.frame.SIZE_RANGE`).
    samples : int
        MSAA samples (0 = off).
    view, light : str
        A view (:data:`~stimuli.render.camera.VIEWS`) and a light preset (:data:`~stimuli.render.lights.LIGHTS`).
    background : (4,) floats
        Linear RGBA; alpha 0 = transparent.
    mask : bool
        An oval mask around the face, hairline to below the chin (:func:`stimuli.picture.mask.face_oval`).
    dtype : str
        The stored sample type: ``uint8``, ``uint16`` (sRGB) or ``float`` (linear).
    skin : str or None
        ``preset:NAME``, ``L=..,a=..,b=..`` or ``melanin=..,haemoglobin=..``; None = the default preset.
    tints : tuple of str
        Regional tints (:mod:`stimuli.colour.specs`), at most :data:`~stimuli.render.frame.MAX_TINTS`.
    """

    size: int = 512
    samples: int = 4
    view: str = "frontal"
    light: str = "neutral"
    background: tuple = (0.5, 0.5, 0.5, 1.0)
    mask: bool = False
    dtype: str = "uint8"
    skin: str | None = None
    tints: tuple = ()

    def validate(self) -> None:
        """Check every option.

        Raises
        ------
        ValueError or stimuli.errors.FacsimError
            Naming the option and the value.
        """
        view_yaw(self.view)
        get_light(self.light)
        if self.skin is not None:
            parse_skin(self.skin)
        if len(self.tints) > MAX_TINTS:
            raise ValueError(f"at most {MAX_TINTS} tints per picture, got {len(self.tints)}")
        for t in self.tints:
            parse_tint(t)
        if self.dtype not in SAMPLE_TYPES:
            raise ValueError(f"dtype must be {', '.join(SAMPLE_TYPES[:-1])} or {SAMPLE_TYPES[-1]}, got {self.dtype!r}")
        check_size(self.size)


def parse_background(text: str) -> tuple[float, float, float, float]:
    """``transparent``, ``#RRGGBB`` (sRGB) or a grey level ``0..255`` (sRGB), as linear RGBA.

    Raises
    ------
    stimuli.errors.FacsimError
        Naming the text and the valid forms.
    """
    t = text.strip().lower()
    if t == "transparent":
        return (0.0, 0.0, 0.0, 0.0)
    try:
        if t.startswith("#") and len(t) == 7:
            rgb = [int(t[i:i + 2], 16) / 255 for i in (1, 3, 5)]
        else:
            if not 0 <= int(t) <= 255:
                raise ValueError
            rgb = [int(t) / 255] * 3
    except ValueError:
        raise FacsimError(f"a background is 'transparent', '#RRGGBB' or a grey level 0..255 (sRGB), "
                          f"got {text!r}") from None
    lin = [float(c) for c in srgb_to_linear(rgb)]
    return (lin[0], lin[1], lin[2], 1.0)
