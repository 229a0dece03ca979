"""Make docs/contact_sheet.png: neutral and every expression of both recipe sets, 512 px, frontal.

    python docs/contact_sheet.py [--size 512] [-o docs/contact_sheet.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stimuli import FaceRig, FaceSpec, resolve
from stimuli.facs.recipes import expression_names
from stimuli.output import write_image
from stimuli.picture.image import render_pixels
from stimuli.picture.options import RenderOptions
from stimuli.render.renderer import FaceRenderer


def _label(img: np.ndarray, text: str, font_size: int = 18) -> np.ndarray:
    """Burn a label under a tile with OpenImageIO's text renderer (falls back to no label without fonts)."""
    import OpenImageIO as oiio

    h, w = img.shape[:2]
    band = 28
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h + band, 4, oiio.FLOAT))
    oiio.ImageBufAlgo.fill(buf, (1.0, 1.0, 1.0, 1.0))
    buf.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, 4), img.astype(np.float32))
    oiio.ImageBufAlgo.render_text(buf, 8, h + 20, text, font_size, "", (0.0, 0.0, 0.0, 1.0))
    return buf.get_pixels(oiio.FLOAT)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("-o", "--output", type=Path, default=Path(__file__).with_name("contact_sheet.png"))
    args = ap.parse_args()
    rig = FaceRig.default()
    rows = []
    options = RenderOptions(size=args.size)
    with FaceRenderer(rig, size=args.size) as r:
        for recipes in ("alkawaz2015", "emfacs"):
            tiles = []
            for name in ["neutral"] + [e for e in expression_names(recipes) if e != "neutral"]:
                face = resolve(FaceSpec.parse(expression=name, recipes=recipes), rig)
                tiles.append(_label(render_pixels(face, options, r)[0], f"{recipes}: {name}"))
            rows.append(tiles)
    width = max(len(t) for t in rows)
    blank = np.ones_like(rows[0][0])
    sheet = np.concatenate([np.concatenate(t + [blank] * (width - len(t)), axis=1) for t in rows], axis=0)
    write_image(args.output, sheet, dtype="uint8", alpha=False, metadata={"what": "facsim contact sheet"})
    print(args.output)


if __name__ == "__main__":
    main()
