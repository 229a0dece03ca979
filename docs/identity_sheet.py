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
from stimuli.output import write_image  # noqa: E402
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
        rig = identity_rig(base, name, calibrate=args.calibrate)
        with FaceRenderer(rig, size=args.size) as r:
            tiles = []
            for expr in EXPRESSIONS:
                face = resolve(FaceSpec(expression=expr, recipes=args.recipes), rig)
                tiles.append(_label(r.render(face.shape_weights), f"{name}: {expr}", font_size=13))
        rows.append(tiles)
    sheet = np.concatenate([np.concatenate(t, axis=1) for t in rows], axis=0)
    write_image(args.output, sheet, dtype="uint8", alpha=False,
                metadata={"what": "facsim identity sheet", "recipes": args.recipes, "calibrate": args.calibrate})
    print(args.output)


if __name__ == "__main__":
    main()
