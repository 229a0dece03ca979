"""Where an atlas's pictures become one contact sheet: heat maps of difference maps, labels and the grid.

**Heat maps.** A difference map (:func:`stimuli.atlas.difference.difference_map`, sRGB code values) is drawn
with matplotlib's ``inferno`` colour map from 0 to :data:`HEAT_SCALE` code values (larger differences take
its top colour), the same scale on every tile, added to a faint copy of the neutral face (its grey level
times :data:`CONTEXT`) so that a change can be placed on the face; where nothing changed the tile shows only
that faint face.

**The sheet.** One row per atlas row, under a header (title, legend, view names, column names) and above a
footer (notes, the codes the rig cannot show): a label column (the FACS code and name, the side, the rig
shapes, approximation flags and the measured change), then per view the tiles of :data:`COLUMNS`. Tiles are
the pictures reduced by an integer factor to at most :data:`SHEET_TILE_MAX` pixels (averaged in linear
light); the full-size pictures are the atlas's ``images/``. Text is drawn by OpenImageIO's text renderer
(:mod:`stimuli.output.text`).

All arrays here are ``(H, W, 4)`` float32 linear-light RGBA, top row first, as
:func:`~stimuli.output.images.write_image` takes them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..output.text import INK as _INK
from ..output.text import PAPER as _PAPER
from ..output.text import Line, code_to_linear, oiio_module, text_block, wrap_text
from ..output.text import opaque as _opaque
from ..output.text import srgb_block as _linear
from ..output.text import text_width as _text_width

__all__ = ["HEAT_SCALE", "CONTEXT", "SHEET_TILE_MAX", "COLUMNS", "SheetLayout", "ContactSheet", "heat_tile",
           "legend", "sheet_tile_size"]

#: The difference (sRGB code values, mean of R, G, B) at the top of the heat maps' colour scale.
HEAT_SCALE = 64.0
#: How bright the faint neutral face under a heat map is (times its grey level, sRGB).
CONTEXT = 0.22
#: The largest tile side on the sheet, in pixels.
SHEET_TILE_MAX = 128
#: The tiles of each view, left to right: the neutral face, the AU at C and at E, and their difference maps.
COLUMNS = ("neutral", "C", "E", "|C-N|", "|E-N|")

_GREY_INK = (0.36, 0.36, 0.36)
_FLAG_INK = (0.62, 0.06, 0.0)
_NOTE_INK = (0.55, 0.3, 0.0)


@functools.lru_cache(maxsize=1)
def _heat_colours() -> np.ndarray:
    """(256, 3) sRGB colours of the heat scale, 0 to :data:`HEAT_SCALE`."""
    import matplotlib  # only the colour-map table: no figure, no backend

    return np.asarray(matplotlib.colormaps["inferno"](np.linspace(0.0, 1.0, 256))[:, :3], np.float64)


def heat_tile(diff: np.ndarray, neutral: np.ndarray) -> np.ndarray:
    """The heat map of a difference map over a faint copy of the neutral face.

    Parameters
    ----------
    diff : (H, W) float
        sRGB code values (0..255).
    neutral : (H, W, C) uint8
        The neutral picture, sRGB.

    Returns
    -------
    (H, W, 4) float32
        Linear light, opaque.
    """
    t = np.clip(np.asarray(diff, np.float32) * (255.0 / HEAT_SCALE), 0.0, 255.0)
    colour = _heat_colours().astype(np.float32)[np.rint(t).astype(np.intp)]
    grey = np.asarray(neutral)[..., :3].mean(axis=-1, dtype=np.float32) * (CONTEXT / 255.0)
    return _linear(colour + grey[..., None])


def sheet_tile_size(size: int) -> int:
    """The side of a sheet tile for pictures of ``size`` px: ``size`` reduced by the smallest integer factor
    that brings it to :data:`SHEET_TILE_MAX` or less."""
    return size // math.ceil(size / SHEET_TILE_MAX)


def _reduce(image: np.ndarray, tile: int) -> np.ndarray:
    """Average ``image`` (H, W, 4) over square blocks down to ``tile`` x ``tile`` (the edge rows that do not
    fill a block are dropped)."""
    f = image.shape[0] // tile
    if f == 1:
        return np.asarray(image[:tile, :tile], np.float32)
    total = np.zeros((tile, tile, 4), np.float32)
    for dy in range(f):
        for dx in range(f):
            total += image[dy:tile * f:f, dx:tile * f:f]
    return total / np.float32(f * f)


def legend(width: int, font: int) -> np.ndarray:
    """The heat scale as a colour bar with its ticks in code values, ``width`` px wide."""
    pad = 4
    bar_h = max(6, font)
    height = pad + bar_h + round(font * 1.6)
    t = np.clip((np.arange(width) - pad) / max(width - 2 * pad - 1, 1), 0.0, 1.0)
    colours = _heat_colours()[np.rint(t * 255).astype(np.intp)]
    block = text_block(width, height, [])
    block[pad:pad + bar_h, pad:width - pad] = _linear(colours[None, pad:width - pad])
    oiio = oiio_module()
    buf = oiio.ImageBuf(oiio.ImageSpec(width, height - pad - bar_h, 3, oiio.FLOAT))
    oiio.ImageBufAlgo.fill(buf, _PAPER)
    for value in (0, HEAT_SCALE / 2, HEAT_SCALE):
        label = f"{value:g}" + ("+" if value == HEAT_SCALE else "")
        x = pad + round(value / HEAT_SCALE * (width - 2 * pad - 1)) - _text_width(label, font) // 2
        x = min(max(x, 0), width - _text_width(label, font) - 1)
        oiio.ImageBufAlgo.render_text(buf, x, font + 2, label, font, "", _INK)
    block[pad + bar_h:] = _linear(np.asarray(buf.get_pixels(oiio.FLOAT), np.float32).reshape(-1, width, 3))
    return block


# ------------------------------------------------------------------------------------------------ the sheet
@dataclass(frozen=True)
class SheetLayout:
    """Where everything sits on the sheet, in pixels.

    Attributes
    ----------
    tile : int
        Tile side.
    label_width : int
        The label column, left of the tiles.
    header, footer : int
        Heights above and below the rows.
    n_rows, n_columns : int
        Tile rows (atlas rows) and tile columns (``len(COLUMNS)`` per view).
    """

    tile: int
    label_width: int
    header: int
    footer: int
    n_rows: int
    n_columns: int

    @property
    def width(self) -> int:
        """The sheet's width: the label column and every tile column."""
        return self.label_width + self.n_columns * self.tile

    @property
    def height(self) -> int:
        """The sheet's height: header, rows and footer."""
        return self.header + self.n_rows * self.tile + self.footer

    def as_dict(self) -> dict:
        """JSON-ready, with the sheet's width and height."""
        return {"tile": self.tile, "label_width": self.label_width, "header": self.header, "footer": self.footer,
                "rows": self.n_rows, "columns": self.n_columns, "width": self.width, "height": self.height}


class ContactSheet:
    """The atlas's contact sheet, filled tile by tile (so that full-size pictures need not be kept).

    Parameters
    ----------
    size : int
        The pictures' side (reduced to :func:`sheet_tile_size`).
    views : sequence of str
        The views, left to right.
    n_rows : int
        The atlas rows.
    title : str
        The header's first line (rig, identity).
    footer : sequence of str
        Paragraphs under the rows (notes, unsupported codes).
    """

    def __init__(self, size: int, views, n_rows: int, title: str, footer=()):
        tile = sheet_tile_size(size)
        self.big = max(10, round(tile * 0.095))
        self.small = max(9, round(tile * 0.075))
        self.views = tuple(views)
        label_width = round(2.4 * tile)
        width = label_width + len(COLUMNS) * len(self.views) * tile
        self._footer = [Line(text, self.small, _GREY_INK) for para in footer
                        for text in wrap_text(para, self.small, width - 8)]
        self._legend = legend(label_width - 8, self.small)
        big, small = round(self.big * 1.25), round(self.small * 1.25)
        header = max(big + small + self._legend.shape[0], 2 * big + small) + 8
        footer_h = 8 + sum(round(line.size * 1.25) for line in self._footer) + 4 if self._footer else 0
        self.layout = SheetLayout(tile, label_width, header, footer_h, n_rows, len(COLUMNS) * len(self.views))
        lay = self.layout
        self.pixels = _opaque(np.ones((lay.height, lay.width, 3), np.float32))
        self._header(title, big, small)
        if self._footer:
            self.pixels[lay.height - footer_h:] = text_block(lay.width, footer_h, self._footer)

    def _header(self, title: str, big: int, small: int) -> None:
        lay = self.layout
        self.pixels[:lay.header] = text_block(lay.width, lay.header, [
            Line(title, self.big), Line("|AU - neutral|, sRGB code values (mean of R, G, B):", self.small)])
        y = lay.header - self._legend.shape[0] - 4
        self.pixels[y:y + self._legend.shape[0], 4:4 + self._legend.shape[1]] = self._legend
        group = len(COLUMNS) * lay.tile
        for v, view in enumerate(self.views):
            x = lay.label_width + v * group
            self.pixels[lay.header - big - small - 4:lay.header - small - 4, x:x + group] = text_block(
                group, big, [Line(view, self.big)], pad=0)
            for c, name in enumerate(COLUMNS):
                cx = x + c * lay.tile
                self.pixels[lay.header - small - 4:lay.header, cx:cx + lay.tile] = text_block(
                    lay.tile, small + 4, [Line(name, self.small)], pad=2)

    def _cell(self, row: int, column: int) -> tuple[slice, slice]:
        lay = self.layout
        y, x = lay.header + row * lay.tile, lay.label_width + column * lay.tile
        return slice(y, y + lay.tile), slice(x, x + lay.tile)

    def reduce(self, image: np.ndarray) -> np.ndarray:
        """A picture (linear RGBA) reduced to the sheet's tile size (for a picture placed many times)."""
        return _reduce(np.asarray(image, np.float32), self.layout.tile)

    def put_tile(self, row: int, view: int, column: int, image: np.ndarray, caption: str = "") -> None:
        """Place a picture (linear RGBA, full size or :meth:`reduce`-d) in ``row``, view ``view``, tile
        ``column`` (an index of :data:`COLUMNS`), with an optional caption burned in at its top left (white)."""
        tile = self.reduce(image)
        if caption:
            tile = _caption(tile, caption, self.small)
        self.pixels[self._cell(row, view * len(COLUMNS) + column)] = tile

    def put_label(self, row: int, title: str, lines: list[tuple[str, str]]) -> None:
        """The label of ``row``: ``title`` (``'AU4 Brow Lowerer'``) and ``(kind, text)`` lines wrapped to the
        label column; kind ``'flag'`` (a warning), ``'note'`` (approximation) or ``'plain'``."""
        lay = self.layout
        ink = {"flag": _FLAG_INK, "note": _NOTE_INK, "plain": _GREY_INK}
        out = [Line(t, self.big) for t in wrap_text(title, self.big, lay.label_width - 8)]
        for kind, text in lines:
            out += [Line(t, self.small, ink[kind]) for t in wrap_text(text, self.small, lay.label_width - 8)]
        y = lay.header + row * lay.tile
        self.pixels[y:y + lay.tile, :lay.label_width] = text_block(lay.label_width, lay.tile, out)
        self.pixels[y:y + 1, :, :3] = code_to_linear()[204]  # a light grey hairline between rows


def _caption(tile: np.ndarray, text: str, font: int) -> np.ndarray:
    """``text`` in white at the top left of a tile (above the head, where little changes)."""
    oiio = oiio_module()
    h, w = tile.shape[:2]
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h, 4, oiio.FLOAT))
    buf.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, 4), np.ascontiguousarray(tile))
    oiio.ImageBufAlgo.render_text(buf, 3, font + 1, text, font, "", (1.0, 1.0, 1.0, 1.0))
    return np.asarray(buf.get_pixels(oiio.FLOAT), np.float32).reshape(h, w, 4)
