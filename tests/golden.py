"""The golden faces: neutral and every recipe of both sets, frontal, small.

Regenerate (only after a change that is meant to alter the pictures, and look at them first):
    python -m tests.golden
"""

from __future__ import annotations

from pathlib import Path

GOLDEN_DIR = Path(__file__).with_name("golden_images")
GOLDEN_SIZE = 96
GOLDEN_FACES = [("alkawaz2015", e) for e in ("neutral", "anger", "fear", "happiness", "sadness")] + [
    ("emfacs", e) for e in ("happiness", "sadness", "surprise", "fear", "anger", "disgust", "contempt")]


def golden_name(recipes: str, expression: str) -> str:
    return f"{recipes}_{expression}.png"


def golden_frame(renderer, recipes: str, expression: str):
    """The golden face as ``facsim render`` draws it (the default skin, calibrated), linear float RGBA."""
    from stimuli import FaceSpec, resolve
    from stimuli.picture.image import render_pixels
    from stimuli.picture.options import RenderOptions

    face = resolve(FaceSpec.parse(expression=expression, recipes=recipes), renderer.rig)
    return render_pixels(face, RenderOptions(size=GOLDEN_SIZE), renderer)[0]


def main() -> None:
    from stimuli import FaceRig
    from stimuli.output import write_image
    from stimuli.render.renderer import FaceRenderer

    GOLDEN_DIR.mkdir(exist_ok=True)
    with FaceRenderer(FaceRig.default(), size=GOLDEN_SIZE) as r:
        for recipes, expression in GOLDEN_FACES:
            path = GOLDEN_DIR / golden_name(recipes, expression)
            write_image(path, golden_frame(r, recipes, expression), dtype="uint8", alpha=False,
                        metadata={"golden": [recipes, expression]})
            print(path)


if __name__ == "__main__":
    main()
