"""``facsim render``, ``facsim mesh``, ``facsim au list``, ``facsim au atlas``, ``facsim expressions list`` and
``facsim skin list``: one face to a file, the lists a researcher picks from, and the atlas that checks a rig.

The face options (``--expression``, ``--au``, ``--map``, ``--morph``, ``--poles``, ``--rig``, ``--identity``,
``--calibrate-intensity``) are read here into a typed :class:`~stimuli.face.FaceSpec`, the only place the
command line's text becomes a face; the designer's URL uses the same readers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable

from .atlas.rows import DEFAULT_SIZE, DEFAULT_VIEWS, parse_codes
from .blend.domain_map import DEFAULT_POLES
from .colour import format_skin_presets
from .errors import FacsimError
from .face import FaceSpec, parse_map_point, parse_morph, parse_poles, resolve
from .facs import AUMapping, format_au_table, format_expressions
from .identity import identity_rig
from .identity.calibration import calibration_factors
from .output.images import SAMPLE_TYPES
from .picture.options import RenderOptions, parse_background
from .render.camera import VIEWS, view_yaw
from .render.lights import LIGHTS
from .rig import FaceRig

__all__ = ["register", "add_face_options", "face_spec", "face_rig", "render_options", "argument_type"]


def argument_type(parse: Callable, option: str) -> Callable:
    """An argparse ``type=`` from a reader that raises :class:`FacsimError`: the message names ``option``."""
    def read(text: str):
        try:
            return parse(text)
        except FacsimError as exc:
            raise argparse.ArgumentTypeError(f"{option}: {exc}") from None

    read.__name__ = parse.__name__
    return read


def add_face_options(p: argparse.ArgumentParser) -> None:
    """The options that say which face to make."""
    g = p.add_argument_group("face")
    g.add_argument("--expression", "-e", help="NAME[:INTENSITY] from the recipe set, e.g. happiness:0.8 or fear:C")
    g.add_argument("--recipes", default="alkawaz2015", help="recipe set (alkawaz2015, emfacs); default alkawaz2015")
    g.add_argument("--au", action="append", default=[], metavar="AU",
                   help="an extra action unit, repeatable: 12C, L14A, R12, 25:0.4")
    g.add_argument("--map", type=argument_type(parse_map_point, "--map"), metavar="X,Y",
                   help="a domain-control-map point (Algorithm 1): x,y in -1..1 (+y happy, -y anger, +x sad, -x fear)")
    g.add_argument("--morph", type=argument_type(parse_morph, "--morph"), metavar="A,B,T",
                   help="a point on the morph continuum from expression A to B (Eq. 1), T in 0..1")
    g.add_argument("--poles", type=argument_type(parse_poles, "--poles"), metavar="E1,E2,E3,E4",
                   help="the map's pole expressions at +y, -y, +x, -x (default happiness,anger,sadness,fear)")
    g.add_argument("--rig", type=Path, metavar="PATH", help="a rig .npz file (default: the packaged CC0 head)")
    g.add_argument("--identity", metavar="NAME", default="base",
                   help="a face identity (see 'facsim identities list'; default base, the rig's own neutral)")
    g.add_argument("--calibrate-intensity", action="store_true",
                   help="scale AU weights per identity so that an AU moves every identity's face by the same "
                        "relative amount as the base face (see README, Identities)")


def face_spec(args) -> FaceSpec:
    """The :class:`FaceSpec` of parsed face options."""
    return FaceSpec.parse(expression=args.expression, recipes=args.recipes, aus=args.au, map_point=args.map,
                          poles=args.poles or DEFAULT_POLES, morph=args.morph)


def face_rig(args):
    """``(rig, calibration)``: the rig of ``--rig`` with ``--identity``, and the identity's intensity
    calibration when ``--calibrate-intensity`` asks for it (else None)."""
    base = FaceRig.load(args.rig) if args.rig else FaceRig.default()
    calibration = calibration_factors(base, args.identity) if args.calibrate_intensity else None
    return identity_rig(base, args.identity), calibration


def render_options(args):
    """The :class:`~stimuli.picture.options.RenderOptions` of parsed ``render`` options."""
    return RenderOptions(size=args.size, samples=args.samples, view=args.view, light=args.light,
                         background=args.background, mask=args.mask, dtype=args.dtype, skin=args.skin,
                         tints=tuple(args.tint))


def register(sub) -> None:
    """Add ``render``, ``mesh``, ``au``, ``expressions`` and ``skin`` to the ``facsim`` sub-commands."""
    p = sub.add_parser("render", help="render one face to an image file (.png, .tif, .exr)")
    add_face_options(p)
    p.add_argument("--view", default="frontal", help=f"one of: {', '.join(VIEWS)}")
    p.add_argument("--light", default="neutral", help=f"light preset: {', '.join(LIGHTS)}")
    p.add_argument("--size", type=int, default=512, help="image width = height in pixels (default 512)")
    p.add_argument("--samples", type=int, default=4, help="MSAA samples (default 4; 0 = off)")
    p.add_argument("--background", type=argument_type(parse_background, "--background"), default=(0.5, 0.5, 0.5, 1.0),
                   help="transparent, #RRGGBB or a grey level 0..255, sRGB (default 188 = linear 0.5)")
    p.add_argument("--mask", action="store_true", help="an oval mask around the face")
    p.add_argument("--skin", help="preset:NAME (see 'facsim skin list'), L=..,a=..,b=.. (CIELAB target) or "
                                  "melanin=..,haemoglobin=.. (default preset:ita-intermediate)")
    p.add_argument("--tint", action="append", default=[], metavar="TINT",
                   help="regional tint, repeatable: anger-flush:0.6, cheeks:da=+8, face:haemoglobin=-0.004, "
                        "...@expression couples the strength to the expression's weight")
    p.add_argument("--dtype", default="uint8", choices=SAMPLE_TYPES,
                   help="stored samples: sRGB uint8/uint16 or linear float (TIFF, EXR)")
    p.add_argument("--sidecar", action="store_true", help="also write the parameters as JSON beside the image")
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("mesh", help="export the blended face mesh (.obj, .ply, .glb)")
    add_face_options(p)
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=_cmd_mesh)

    p = sub.add_parser("au", help="the action units")
    s = p.add_subparsers(dest="au_command", required=True)
    q = s.add_parser("list", help="every FACS code with its name, laterality and the rig's shapes")
    q.add_argument("--rig", type=Path, metavar="PATH", help="a rig .npz file (default: the packaged CC0 head)")
    q.set_defaults(func=_cmd_au_list)
    q = s.add_parser("atlas", help="every AU the rig shows at C and E next to neutral, with difference maps: "
                                   "an HTML page, a PNG sheet and a JSON record",
                     description="Render every AU the rig's mapping supports at FACS intensities C and E beside "
                                 "the neutral face, with |AU - neutral| heat maps and the region where each "
                                 "changes most, into DIR: atlas.html, atlas.png, atlas.json and images/.")
    q.add_argument("-o", "--output", required=True, type=Path, metavar="DIR",
                   help="the atlas folder (absent, empty, or an earlier atlas, which is replaced)")
    q.add_argument("--rig", type=Path, metavar="PATH", help="a rig .npz file (default: the packaged CC0 head)")
    q.add_argument("--identity", metavar="NAME", default="base",
                   help="a face identity (see 'facsim identities list'; default base)")
    q.add_argument("--calibrate-intensity", action="store_true",
                   help="scale AU weights for the identity as 'facsim render --calibrate-intensity' does")
    q.add_argument("--views", type=argument_type(_parse_views, "--views"), default=DEFAULT_VIEWS,
                   metavar="VIEW,...", help=f"views, left to right (default {','.join(DEFAULT_VIEWS)}; "
                                            f"any of {', '.join(VIEWS)})")
    q.add_argument("--size", type=int, default=DEFAULT_SIZE, help=f"picture side in pixels (default {DEFAULT_SIZE})")
    q.add_argument("--aus", type=argument_type(parse_codes, "--aus"), metavar="CODES",
                   help="only these FACS codes, e.g. 1,4,12 (default: every code the rig shows)")
    q.set_defaults(func=_cmd_au_atlas)

    p = sub.add_parser("expressions", help="the expression recipes")
    s = p.add_subparsers(dest="expr_command", required=True)
    q = s.add_parser("list", help="recipe sets with citations and AU codes")
    q.add_argument("--recipes", help="only this set")
    q.set_defaults(func=_cmd_expressions_list)

    p = sub.add_parser("skin", help="skin colour presets")
    s = p.add_subparsers(dest="skin_command", required=True)
    s.add_parser("list", help="presets with their CIELAB and ITA").set_defaults(func=_cmd_skin_list)


def _resolved(args):
    rig, calibration = face_rig(args)
    return rig, resolve(face_spec(args), rig, calibration=calibration)


def _warn(record: dict) -> None:
    for w in record["face"]["warnings"]:
        print(f"facsim: warning: {w}", file=sys.stderr)


def _cmd_render(args) -> int:
    from .picture.image import render_image  # the renderer (moderngl): only for the command that draws

    rig, face = _resolved(args)
    _warn(render_image(face, args.output, render_options(args), rig=rig, sidecar=args.sidecar))
    print(args.output)
    return 0


def _cmd_mesh(args) -> int:
    from .picture.image import export_face_mesh  # trimesh and the picture layer: only for this command

    rig, face = _resolved(args)
    _warn(export_face_mesh(face, args.output, rig=rig))
    print(args.output)
    return 0


def _cmd_au_list(args) -> int:
    print(format_au_table(AUMapping.for_rig(FaceRig.load(args.rig) if args.rig else FaceRig.default())))
    return 0


def _parse_views(text: str) -> tuple[str, ...]:
    views = tuple(v.strip().lower() for v in text.split(",") if v.strip())
    for view in views or (text,):
        view_yaw(view)
    return views


def _cmd_au_atlas(args) -> int:
    import time

    from .atlas.build import WEAK_CHANGE, make_atlas  # the renderer (moderngl): only for the command that draws

    start = time.perf_counter()
    rig, calibration = face_rig(args)
    record = make_atlas(args.output, rig, identity=args.identity, calibration=calibration, views=args.views,
                        size=args.size, codes=args.aus)
    weak = [row["key"] for row in record["rows"] if row["barely_moves"]]
    print(f"{args.output / 'atlas.html'}: {len(record['rows'])} rows, {len(record['unsupported'])} codes not shown, "
          f"{time.perf_counter() - start:.1f} s")
    if weak:
        print(f"barely moves (at E under {WEAK_CHANGE:g} sRGB code values in every region and view): "
              f"{', '.join(weak)}")
    return 0


def _cmd_expressions_list(args) -> int:
    print(format_expressions(args.recipes))
    return 0


def _cmd_skin_list(args) -> int:
    print(format_skin_presets())
    return 0
