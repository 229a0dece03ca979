"""Where a stimulus set becomes one page to check before a study runs: a contact sheet grouped by factors.

:func:`make_preview` reads a set's manifest (:mod:`stimuli.sets.manifest`), groups its images by the factors
named in ``by`` (a section per combination of their levels, in design order), and writes either

* a PNG (or TIFF) sheet: a title, then per section a heading and its images as tiles of ``tile`` pixels,
  ``columns`` to a line, each with its stimulus id and the levels of the other factors that vary in the set,
  written with :func:`~stimuli.output.images.write_image`; or
* an HTML page with the same sections, whose tiles show the set's own image files (linked relative to the
  page, so it is read beside the set) with the same captions.

Images are read with :func:`~stimuli.output.images.read_image` (a clip's tile is its frame farthest from
the first, the apex, decoded with :func:`~stimuli.output.clips.read_clip`; the page plays the clip), decoded
to linear light, composited over a
light grey (a transparent background stays visible against the white page) and resized with OpenImageIO
(aspect kept). Nothing is written unless every listed image reads.
"""

from __future__ import annotations

import html
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import OutputError
from ..output.colour_encoding import srgb_to_linear
from ..output.files import write_atomically
from ..output.images import IMAGE_FORMATS, check_output_path, read_image, write_image
from ..output.text import Line, text_block
from . import manifest as mf

__all__ = ["make_preview", "preview_sections", "draw_sheet", "picture", "clip_apex", "CLIP_SUFFIXES", "Section", "Tile", "DEFAULT_TILE",
           "DEFAULT_COLUMNS", "BACKDROP"]

#: The tile side (px) and the tiles per line unless told otherwise.
DEFAULT_TILE = 128
DEFAULT_COLUMNS = 8
#: What a transparent background is shown over (sRGB 0..1): a light grey, not the page's white.
BACKDROP = 0.8

_PAPER = (1.0, 1.0, 1.0)
_GREY_INK = (0.36, 0.36, 0.36)
_PREFIX = "factor."


@dataclass(frozen=True)
class Tile:
    """One image of the set: its id, its file (relative to the set) and the caption under it (one line per
    factor that varies in the set and is not a grouping factor: ``"intensity 0.5"``)."""

    id: str
    file: str
    caption: tuple[str, ...]


@dataclass(frozen=True)
class Section:
    """The images sharing one combination of the grouping factors' levels; ``title`` names them."""

    title: str
    tiles: tuple[Tile, ...]


def _level(value) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "-"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def preview_sections(frame, by: Sequence[str] = ()) -> list[Section]:
    """The sections of a manifest ``frame`` grouped by the factors ``by`` (names without ``factor.``), in
    design order of each combination's first image. A caption names the levels of every other factor that
    varies in the set. :class:`~stimuli.sets.manifest.ManifestError` for a factor the set does not have,
    listing those it has."""
    factors = [c[len(_PREFIX):] for c in frame.columns if c.startswith(_PREFIX)]
    unknown = [name for name in by if name not in factors]
    if unknown:
        raise mf.ManifestError(f"--by {','.join(unknown)}: the set has no such factor; its factors: "
                               f"{', '.join(factors) or 'none'}")
    frame = frame.sort_values("index", kind="stable")
    # a factor varies when two images have different levels (an image the factor does not apply to, such as
    # neutral's recipe set, does not count)
    varying = [f for f in factors if f not in by and frame[_PREFIX + f].map(_level, na_action="ignore").nunique() > 1]
    sections: dict[tuple, list[Tile]] = {}
    for row in frame.to_dict("records"):
        key = tuple(_level(row[_PREFIX + f]) for f in by)
        caption = tuple(f"{f} {_level(row[_PREFIX + f])}" for f in varying)
        sections.setdefault(key, []).append(Tile(str(row["id"]), str(row["file"]), caption))
    return [Section(", ".join(f"{f} {v}" for f, v in zip(by, key)) or "all images", tuple(tiles))
            for key, tiles in sections.items()]


#: The file suffixes of a set's clips.
CLIP_SUFFIXES = (".webm", ".mp4", ".mkv")


def clip_apex(path: Path) -> np.ndarray:
    """A clip's frame farthest from its first (the apex of a face moving from neutral), ``(h, w, 3)`` uint8;
    OSError when it cannot be decoded."""
    from ..output.clips import read_clip

    try:
        frames, _, _ = read_clip(path)
    except Exception as exc:  # PyAV's decoding errors: a damaged or foreign file
        raise OSError(f"cannot decode the clip: {exc}") from exc
    if not frames:
        raise OSError("the clip has no frames")
    first = frames[0].astype(np.int16)
    return max(frames, key=lambda f: int(np.abs(f.astype(np.int16) - first).sum()))


def picture(path: Path, tile: int) -> np.ndarray:
    """The image at ``path`` as opaque linear RGB ``(h, w, 3)`` float32 fitted into ``tile`` x ``tile``; for a
    clip (``.webm``, ``.mp4``, ``.mkv``) its frame farthest from the first, the apex."""
    import OpenImageIO as oiio

    try:
        pixels = clip_apex(path) if path.suffix.lower() in CLIP_SUFFIXES else read_image(path)[0]
    except OSError as exc:
        raise OutputError(f"cannot read the set's image {str(path)!r}: {exc}") from exc
    values = pixels.astype(np.float32)
    if pixels.dtype == np.uint8:
        values = srgb_to_linear(values / 255.0).astype(np.float32)
    elif pixels.dtype == np.uint16:
        values = srgb_to_linear(values / 65535.0).astype(np.float32)
    if values.shape[2] == 1:
        values = np.repeat(values, 3, axis=2)
    rgb = values[..., :3]
    if values.shape[2] == 4:  # straight alpha: over the backdrop
        alpha = values[..., 3:4]
        rgb = rgb * alpha + float(srgb_to_linear(BACKDROP)) * (1.0 - alpha)
    h, w = rgb.shape[:2]
    scale = tile / max(h, w)
    out_w, out_h = max(1, round(w * scale)), max(1, round(h * scale))
    src = oiio.ImageBuf(oiio.ImageSpec(w, h, 3, oiio.FLOAT))
    src.set_pixels(oiio.ROI(), np.ascontiguousarray(rgb, np.float32))
    dst = oiio.ImageBufAlgo.resize(src, roi=oiio.ROI(0, out_w, 0, out_h, 0, 1, 0, 3))
    return np.asarray(dst.get_pixels(oiio.FLOAT), np.float32).reshape(out_h, out_w, 3)


def draw_sheet(folder: Path, title: str, sections: list[Section], tile: int = DEFAULT_TILE,
               columns: int = DEFAULT_COLUMNS) -> tuple[np.ndarray, dict[str, tuple[int, int, int, int]]]:
    """The contact sheet of ``sections`` (images read from ``folder``): opaque linear RGBA ``(H, W, 4)``
    float32, and where each image sits on it, ``{id: (top, left, height, width)}``. The sheet is as wide as
    its longest section needs, up to ``columns`` tiles."""
    columns = max(1, min(columns, max((len(section.tiles) for section in sections), default=1)))
    big, small, gap = max(12, round(tile * 0.11)), max(9, round(tile * 0.075)), max(4, tile // 16)
    n_lines = 1 + max((len(t.caption) for section in sections for t in section.tiles), default=0)
    caption_h = n_lines * round(small * 1.25) + 6
    cell_w, cell_h = tile + gap, tile + caption_h + gap
    width = gap + columns * cell_w
    head_h = round(big * 1.25) + round(small * 1.25) + 12
    section_h = round(big * 1.25) + 8
    height = head_h + sum(section_h + -(-len(s.tiles) // columns) * cell_h for s in sections) + gap
    sheet = np.ones((height, width, 4), np.float32)
    boxes: dict[str, tuple[int, int, int, int]] = {}
    n = sum(len(s.tiles) for s in sections)
    sheet[:head_h] = text_block(width, head_h, [Line(title, big), Line(
        f"{n} images in {len(sections)} section{'s' if len(sections) != 1 else ''}; under each: its id and the "
        "levels of the other factors that vary", small, _GREY_INK)])
    y = head_h
    for section in sections:
        sheet[y:y + section_h] = text_block(width, section_h, [Line(f"{section.title}  ({len(section.tiles)})",
                                                                    big)])
        sheet[y + section_h - 2:y + section_h - 1, gap:width - gap, :3] = float(srgb_to_linear(0.8))
        y += section_h
        for i, t in enumerate(section.tiles):
            row, col = divmod(i, columns)
            top, left = y + row * cell_h, gap + col * cell_w
            image = picture(folder / t.file, tile)
            ph, pw = image.shape[:2]
            oy, ox = (tile - ph) // 2, (tile - pw) // 2
            sheet[top + oy:top + oy + ph, left + ox:left + ox + pw, :3] = image
            boxes[t.id] = (top + oy, left + ox, ph, pw)
            sheet[top + tile:top + tile + caption_h, left:left + tile] = text_block(
                tile, caption_h, [Line(t.id, small), *(Line(c, small, _GREY_INK) for c in t.caption)], pad=2)
        y += -(-len(section.tiles) // columns) * cell_h
    return sheet, boxes


def _page(folder: Path, out: Path, title: str, sections: list[Section], tile: int) -> str:
    """The HTML page: the same sections, the set's own images linked relative to the page."""
    base = Path(os.path.relpath(folder.resolve(), out.resolve().parent))
    parts = [f"<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
             "<style>body{font:14px system-ui,sans-serif;margin:1.5em}h2{font-size:1.1em;border-bottom:1px solid #ccc}"
             f"figure{{display:inline-block;margin:0 8px 12px 0;width:{tile}px;vertical-align:top}}"
             f"img,video{{width:{tile}px;height:{tile}px;object-fit:contain;background:#ccc}}"
             "figcaption{font-size:11px;color:#555;overflow-wrap:anywhere}code{color:#000}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    for section in sections:
        parts.append(f"<h2>{html.escape(section.title)} ({len(section.tiles)})</h2>")
        for t in section.tiles:
            src = html.escape((base / t.file).as_posix(), quote=True)
            media = (f"<video src=\"{src}\" muted loop autoplay playsinline></video>"
                     if Path(t.file).suffix.lower() in CLIP_SUFFIXES else
                     f"<img src=\"{src}\" alt=\"{html.escape(t.id)}\" loading=\"lazy\">")
            parts.append(f"<figure><a href=\"{src}\">{media}</a><figcaption><code>{html.escape(t.id)}</code><br>"
                         f"{'<br>'.join(html.escape(c) for c in t.caption)}</figcaption></figure>")
    parts.append("</body></html>\n")
    return "".join(parts)


def make_preview(folder: "str | os.PathLike", out: "str | os.PathLike", *, by: Sequence[str] = (),
                 tile: int = DEFAULT_TILE, columns: int = DEFAULT_COLUMNS) -> tuple[Path, int]:
    """Write the preview of the set in ``folder`` to ``out`` (``.html``, or an image file: ``.png``, ``.tif``);
    returns ``(out, number of images)``. ``by``: the factors that group the images (see
    :func:`preview_sections`); ``tile``: the tile side in px (16..1024); ``columns``: tiles per line (1..64).
    Raises :class:`~stimuli.sets.manifest.ManifestError` (no manifest, an unknown factor, an image the manifest
    lists missing) or :class:`~stimuli.errors.OutputError` (a bad output path), with nothing written."""
    folder, out = Path(folder), Path(out)
    if not 16 <= int(tile) <= 1024:
        raise OutputError(f"--tile must be 16..1024 px, got {tile}")
    if not 1 <= int(columns) <= 64:
        raise OutputError(f"--columns must be 1..64, got {columns}")
    as_html = out.suffix.lower() in (".html", ".htm")
    if not as_html:
        if out.suffix.lower() not in IMAGE_FORMATS or out.suffix.lower() == ".exr":
            raise OutputError(f"{str(out)!r}: the preview is an .html page or a .png or .tif image")
        check_output_path(out)
    frame = mf.read_manifest(folder)
    missing = [f for f in frame["file"] if not (folder / f).is_file()]
    if missing:
        raise mf.ManifestError(f"{len(missing)} image(s) the manifest of {str(folder)!r} lists are missing, e.g. "
                               f"{missing[0]!r}")
    sections = preview_sections(frame, by)
    hashes = sorted(set(frame["protocol_hash"])) if "protocol_hash" in frame else []
    title = f"{folder.resolve().name}: {len(frame)} images, protocol {', '.join(h[:12] for h in hashes) or '?'}"
    if by:
        title += f", by {', '.join(by)}"
    if as_html:
        text = _page(folder, out, title, sections, tile)
        write_atomically(out, lambda tmp: tmp.write_text(text, encoding="utf-8"), what="the preview ")
    else:
        write_image(out, draw_sheet(folder, title, sections, int(tile), int(columns))[0], alpha=False,
                    metadata={"software": "facsim preview", "set": str(folder), "by": list(by)})
    return out, len(frame)
