"""Make docs/identities.png: every shipped identity x (neutral, happiness, anger, fear, sadness), frontal.

    python docs/identity_sheet.py [--size 192] [--recipes alkawaz2015] [--calibrate] [-o docs/identities.png]

Expressions at full intensity (E); one row per identity (base first), labelled with its name.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from contact_sheet import _label  # noqa: E402  (the same labelled tiles as the expression sheet)

from stimuli import FaceRig, FaceSpec, resolve  # noqa: E402
from stimuli.identity import identity_names, identity_rig  # noqa: E402
from stimuli.identity.calibration import calibration_factors  # noqa: E402
from stimuli.output import write_image  # noqa: E402
from stimuli.picture.image import render_pixels  # noqa: E402
from stimuli.picture.options import RenderOptions  # noqa: E402
from stimuli.render.renderer import FaceRenderer  # noqa: E402

EXPRESSIONS = ("neutral", "happiness", "anger", "fear", "sadness")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=192)
    ap.add_argument("--recipes", default="alkawaz2015")
    ap.add_argument("--calibrate", action="store_true", help="normalise AU intensity per identity")
    ap.add_argument("-o", "--output", type=Path, default=Path(__file__).with_name("identities.png"))
    args = ap.parse_args()
    base = FaceRig.default()
    rows = []
    for name in identity_names():
        rig = identity_rig(base, name)
        calibration = calibration_factors(base, name) if args.calibrate else None
        with FaceRenderer(rig, size=args.size) as r:
            tiles = []
            for expr in EXPRESSIONS:
                face = resolve(FaceSpec.parse(expression=expr, recipes=args.recipes), base, calibration=calibration)
                img, _ = render_pixels(face, RenderOptions(size=args.size), r)
                tiles.append(_label(img, f"{name}: {expr}", font_size=13))
        rows.append(tiles)
    sheet = np.concatenate([np.concatenate(t, axis=1) for t in rows], axis=0)
    write_image(args.output, sheet, dtype="uint8", alpha=False,
                metadata={"what": "facsim identity sheet", "recipes": args.recipes, "calibrate": args.calibrate})
    print(args.output)


if __name__ == "__main__":
    main()
