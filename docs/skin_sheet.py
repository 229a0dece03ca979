"""Make docs/skin_sheet.png: every skin preset x (no tint, anger flush, fear pallor), neutral face, frontal.

    python docs/skin_sheet.py [--size 384] [-o docs/skin_sheet.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stimuli import FaceRig, FaceSpec, resolve
from stimuli.picture.look import resolve_look
from stimuli.colour import SKIN_PRESETS
from stimuli.output import write_image
from stimuli.render.renderer import FaceRenderer

from contact_sheet import _label  # noqa: E402  (the same labelling as the expression sheet)

COLUMNS = (("no tint", ()), ("anger-flush", ("anger-flush",)), ("fear-pallor", ("fear-pallor",)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=384)
    ap.add_argument("-o", "--output", type=Path, default=Path(__file__).with_name("skin_sheet.png"))
    args = ap.parse_args()
    rig = FaceRig.default()
    face = resolve(FaceSpec(), rig)
    rows = []
    with FaceRenderer(rig, size=args.size) as r:
        for name in SKIN_PRESETS:
            tiles = []
            for label, tints in COLUMNS:
                look = resolve_look(f"preset:{name}", tints, rig, face)
                r.set_appearance(look.appearance)
                r.set_tints(look.tints)
                img = r.render(face.shape_weights, measure=True)
                cheeks = r.last_measurement.regions["cheeks"]
                text = f"{name}, {label}: cheeks L*a*b* {cheeks.lab[0]:.0f} {cheeks.lab[1]:.0f} {cheeks.lab[2]:.0f}"
                if tints:
                    text += f", dE00 {cheeks.delta_e00:.1f}"
                tiles.append(_label(img, text, 13))
            rows.append(np.concatenate(tiles, axis=1))
    write_image(args.output, np.concatenate(rows, axis=0), dtype="uint8", alpha=False,
                metadata={"what": "facsim skin presets x tints"})
    print(args.output)


if __name__ == "__main__":
    main()
