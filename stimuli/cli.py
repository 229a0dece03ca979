"""The ``facsim`` command line.

Sub-commands of the stimulus side live here; the study and analysis packages add theirs as they arrive.
Every error facsim raises on bad input ends the command with exit status 2 and one line that names the
bad value (and the valid ones, where there is a closed set); nothing is written then.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import importlib

from .errors import FacsimError

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

# Other parts of facsim add their sub-commands through a module with ``register(subparsers)``, listed here.
COMMAND_MODULES: tuple[str, ...] = ("stimuli.sets.commands", "stimuli.protocol.commands", "stimuli.identity.commands",
                                     "study.commands", "analysis.simulate.commands", "analysis.demo",
                                     "analysis.commands",
                                     "study.designer.commands", "stimuli.rig.commands")


def _map_point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--map takes X,Y (two numbers in -1..1), got {text!r}") from None
    return x, y


def _morph(text: str) -> tuple[str, str, float]:
    parts = [t.strip() for t in text.split(",")]
    try:
        a, b, t = parts
        return a, b, float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--morph takes A,B,T (two expressions and a number in 0..1), got {text!r}") from None


def _poles(text: str) -> tuple[str, str, str, str]:
    names = tuple(t.strip() for t in text.split(","))
    if len(names) != 4 or not all(names):
        raise argparse.ArgumentTypeError(f"--poles takes four expression names E1,E2,E3,E4, got {text!r}")
    return names


def _background(text: str) -> tuple[float, float, float, float]:
    """``transparent``, ``#RRGGBB`` (sRGB) or ``grey`` 0..255 (sRGB), returned as linear RGBA."""
    from .output.colour_encoding import srgb_to_linear

    t = text.strip().lower()
    if t == "transparent":
        return (0.0, 0.0, 0.0, 0.0)
    try:
        if t.startswith("#") and len(t) == 7:
            rgb = [int(t[i:i + 2], 16) / 255 for i in (1, 3, 5)]
        else:
            rgb = [int(t) / 255] * 3
            if not 0 <= int(t) <= 255:
                raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--background takes 'transparent', '#RRGGBB' or a grey level 0..255 (sRGB), got {text!r}") from None
    lin = [float(c) for c in srgb_to_linear(rgb)]
    return (lin[0], lin[1], lin[2], 1.0)


def _add_face_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("face")
    g.add_argument("--expression", "-e", help="NAME[:INTENSITY] from the recipe set, e.g. happiness:0.8 or fear:C")
    g.add_argument("--recipes", default="alkawaz2015", help="recipe set (alkawaz2015, emfacs); default alkawaz2015")
    g.add_argument("--au", action="append", default=[], metavar="AU",
                   help="an extra action unit, repeatable: 12C, L14A, R12, 25:0.4")
    g.add_argument("--map", type=_map_point, metavar="X,Y",
                   help="a domain-control-map point (Algorithm 1): x,y in -1..1 (+y happy, -y anger, +x sad, -x fear)")
    g.add_argument("--morph", type=_morph, metavar="A,B,T",
                   help="a point on the morph continuum from expression A to B (Eq. 1), T in 0..1")
    g.add_argument("--poles", type=_poles, metavar="E1,E2,E3,E4",
                   help="the map's pole expressions at +y, -y, +x, -x (default happiness,anger,sadness,fear)")
    g.add_argument("--rig", type=Path, metavar="PATH", help="a rig .npz file (default: the packaged CC0 head)")
    g.add_argument("--identity", metavar="NAME", default="base",
                   help="a face identity (see 'facsim identities list'; default base, the rig's own neutral)")
    g.add_argument("--calibrate-intensity", action="store_true",
                   help="scale AU weights per identity so that an AU moves every identity's face by the same "
                        "relative amount as the base face (see README, Identities)")


def _face_spec(args):
    from .face import FaceSpec

    from .blend.domain_map import DEFAULT_POLES

    return FaceSpec(expression=args.expression, recipes=args.recipes, aus=tuple(args.au), map_point=args.map,
                    poles=args.poles or DEFAULT_POLES, morph=args.morph)


def build_parser() -> argparse.ArgumentParser:
    from .render.camera import VIEWS
    from .render.lights import LIGHTS

    ap = argparse.ArgumentParser(prog="facsim", description="FACS-controlled avatar faces for perception studies.")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("render", help="render one face to an image file (.png, .tif, .exr)")
    _add_face_options(p)
    p.add_argument("--view", default="frontal", help=f"one of: {', '.join(VIEWS)}")
    p.add_argument("--light", default="neutral", help=f"light preset: {', '.join(LIGHTS)}")
    p.add_argument("--size", type=int, default=512, help="image width = height in pixels (default 512)")
    p.add_argument("--samples", type=int, default=4, help="MSAA samples (default 4; 0 = off)")
    p.add_argument("--background", type=_background, default=(0.5, 0.5, 0.5, 1.0),
                   help="transparent, #RRGGBB or a grey level 0..255, sRGB (default 188 = linear 0.5)")
    p.add_argument("--mask", action="store_true", help="an oval mask around the face")
    p.add_argument("--skin", help="preset:NAME (see 'facsim skin list'), L=..,a=..,b=.. (CIELAB target) or "
                                  "melanin=..,haemoglobin=.. (default preset:ita-intermediate)")
    p.add_argument("--tint", action="append", default=[], metavar="TINT",
                   help="regional tint, repeatable: anger-flush:0.6, cheeks:da=+8, face:haemoglobin=-0.004, "
                        "...@expression couples the strength to the expression's weight")
    p.add_argument("--dtype", default="uint8", choices=["uint8", "uint16", "float"],
                   help="stored samples: sRGB uint8/uint16 or linear float (TIFF, EXR)")
    p.add_argument("--sidecar", action="store_true", help="also write the parameters as JSON beside the image")
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("mesh", help="export the blended face mesh (.obj, .ply, .glb)")
    _add_face_options(p)
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=_cmd_mesh)

    p = sub.add_parser("au", help="the action units")
    s = p.add_subparsers(dest="au_command", required=True)
    q = s.add_parser("list", help="every FACS code with its name, laterality and the rig's shapes")
    q.add_argument("--rig", type=Path, metavar="PATH", help="a rig .npz file (default: the packaged CC0 head)")
    q.set_defaults(func=_cmd_au_list)

    p = sub.add_parser("expressions", help="the expression recipes")
    s = p.add_subparsers(dest="expr_command", required=True)
    q = s.add_parser("list", help="recipe sets with citations and AU codes")
    q.add_argument("--recipes", help="only this set")
    q.set_defaults(func=_cmd_expressions_list)

    p = sub.add_parser("skin", help="skin colour presets")
    s = p.add_subparsers(dest="skin_command", required=True)
    s.add_parser("list", help="presets with their CIELAB and ITA").set_defaults(func=_cmd_skin_list)

    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return ap


def _rig(args):
    from .rig import FaceRig

    rig = FaceRig.load(args.rig) if args.rig else FaceRig.default()
    if args.identity.strip().lower() == "base" and not args.calibrate_intensity:
        return rig
    from .identity import identity_rig

    return identity_rig(rig, args.identity, calibrate=args.calibrate_intensity)


def _render_options(args):
    from .picture import RenderOptions

    return RenderOptions(size=args.size, samples=args.samples, view=args.view, light=args.light,
                         background=args.background, mask=args.mask, dtype=args.dtype, skin=args.skin,
                         tints=tuple(args.tint))


def _cmd_render(args) -> int:
    from .picture import render_image

    record = render_image(_face_spec(args), args.output, _render_options(args), rig=_rig(args), sidecar=args.sidecar)
    for w in record["face"]["warnings"]:
        print(f"facsim: warning: {w}", file=sys.stderr)
    print(args.output)
    return 0


def _cmd_mesh(args) -> int:
    from .picture import export_face_mesh

    record = export_face_mesh(_face_spec(args), args.output, rig=_rig(args))
    for w in record["face"]["warnings"]:
        print(f"facsim: warning: {w}", file=sys.stderr)
    print(args.output)
    return 0


def _cmd_au_list(args) -> int:
    from .facs import AUMapping, format_au_table
    from .rig import FaceRig

    print(format_au_table(AUMapping.for_rig(FaceRig.load(args.rig) if args.rig else FaceRig.default())))
    return 0


def _cmd_expressions_list(args) -> int:
    from .facs import format_expressions

    print(format_expressions(args.recipes))
    return 0


def _cmd_skin_list(args) -> int:
    from .colour import format_skin_presets

    print(format_skin_presets())
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except FacsimError as exc:
        print(f"facsim: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # option values checked by the library (size, view, map point...)
        print(f"facsim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
