"""Make docs/au_atlas.png: the AU atlas sheet of the default head (every AU it shows, at C and E, frontal and
three-quarter-left, beside neutral, with the difference maps).

    python docs/au_atlas.py [--size 96] [-o docs/au_atlas.png]

It is the sheet ``facsim au atlas -o DIR --size 96`` writes as ``DIR/atlas.png``: the atlas is made in a
temporary folder and only its sheet is kept (the page and the full-size pictures are left out of the docs).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from stimuli.atlas.build import make_atlas
from stimuli.output.files import write_atomically


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("-o", "--output", type=Path, default=Path(__file__).with_name("au_atlas.png"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        atlas = Path(folder) / "atlas"
        make_atlas(atlas, size=args.size)
        write_atomically(args.output, lambda tmp: shutil.copyfile(atlas / "atlas.png", tmp))
    print(args.output)


if __name__ == "__main__":
    main()
