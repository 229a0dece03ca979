"""Where text becomes pixels: lines of text drawn on a block by OpenImageIO's text renderer, for the sheets
(the AU atlas, a stimulus set's preview).

Blocks are ``(H, W, 4)`` float32 linear-light RGBA, opaque, top row first, as
:func:`~stimuli.output.images.write_image` takes them; colours are given in sRGB 0..1 and decoded through
their 8-bit codes (the sheets are stored as 8-bit sRGB, so nothing is lost, and a table look-up is many
times faster than the curve).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .colour_encoding import srgb_to_linear

__all__ = ["Line", "text_block", "wrap_text", "text_width", "srgb_block", "opaque", "code_to_linear", "oiio_module",
           "PAPER", "INK"]

#: The page's white and the text's black (sRGB 0..1).
PAPER = (1.0, 1.0, 1.0)
INK = (0.0, 0.0, 0.0)


@functools.lru_cache(maxsize=1)
def code_to_linear() -> np.ndarray:
    """(256,) float32: the linear value of each 8-bit sRGB code."""
    return np.asarray(srgb_to_linear(np.arange(256) / 255.0), np.float32)


def srgb_block(srgb: np.ndarray) -> np.ndarray:
    """sRGB values 0..1 ``(H, W, 3)`` as opaque linear RGBA, through their 8-bit codes."""
    codes = np.rint(np.clip(srgb, 0.0, 1.0) * 255.0).astype(np.uint8)
    return opaque(code_to_linear()[codes])


def opaque(rgb: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` colour as ``(H, W, 4)`` float32 with alpha 1."""
    out = np.ones(rgb.shape[:2] + (4,), np.float32)
    out[..., :3] = rgb
    return out


def oiio_module():
    """OpenImageIO, imported when text is first drawn."""
    import OpenImageIO as oiio

    return oiio


def text_width(text: str, size: int) -> int:
    """The width in px of ``text`` drawn at ``size`` px."""
    return oiio_module().ImageBufAlgo.text_size(text, size, "").width


def wrap_text(text: str, size: int, width: int) -> list[str]:
    """Greedy word wrap of ``text`` to lines no wider than ``width`` px (a single long word overruns)."""
    lines: list[str] = []
    line = ""
    for word in text.split():
        candidate = f"{line} {word}".strip()
        if line and text_width(candidate, size) > width:
            lines.append(line)
            line = word
        else:
            line = candidate
    return lines + ([line] if line else [])


@dataclass(frozen=True)
class Line:
    """One line of text: the text, its font size (px) and colour (sRGB 0..1)."""

    text: str
    size: int
    colour: tuple = INK


def text_block(width: int, height: int, lines: list[Line], background=PAPER, pad: int = 4) -> np.ndarray:
    """``lines`` drawn top-down on a ``width`` x ``height`` block (lines that do not fit are dropped)."""
    oiio = oiio_module()
    buf = oiio.ImageBuf(oiio.ImageSpec(width, height, 3, oiio.FLOAT))
    oiio.ImageBufAlgo.fill(buf, tuple(background))
    y = pad
    for line in lines:
        if y + line.size + line.size // 5 > height:  # the baseline and the descenders must fit
            break
        oiio.ImageBufAlgo.render_text(buf, pad, y + line.size, line.text, line.size, "", tuple(line.colour))
        y += round(line.size * 1.25)
    return srgb_block(np.asarray(buf.get_pixels(oiio.FLOAT), np.float32).reshape(height, width, 3))
