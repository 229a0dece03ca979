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
from .face import Expression, FaceSpec, parse_map_point, parse_morph, parse_poles, resolve
from .facs.au_table import AU_TABLE
from .facs.notation import parse_au
from .facs import AUMapping, format_au_table, format_expressions
from .identity import identity_rig
from .identity.calibration import calibration_factors
from .motion import NATURAL_BLINK_RATE, Blinks, Phases, Timeline, parse_easing
from .motion.timing import to_ms
from .output.images import SAMPLE_TYPES
from .picture.options import RenderOptions, parse_background
from .render.camera import VIEWS, view_yaw
from .render.lights import LIGHTS
from .rig import FaceRig

__all__ = ["register", "add_face_options", "add_picture_options", "face_spec", "face_rig", "render_options",
           "argument_type"]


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
    add_face_source_options(g)


def add_face_source_options(g) -> None:
    """The face options ``render`` and ``animate`` share: the map's poles, the rig, the identity and its
    intensity calibration (``--recipes`` is added with the expression options)."""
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
                         background=args.background, mask=args.mask, dtype=getattr(args, "dtype", "uint8"),
                         skin=args.skin, tints=tuple(args.tint))


def add_picture_options(p: argparse.ArgumentParser) -> None:
    """The options that say how to picture a face (``render`` and ``animate``)."""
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


def register(sub) -> None:
    """Add ``render``, ``mesh``, ``au``, ``expressions`` and ``skin`` to the ``facsim`` sub-commands."""
    p = sub.add_parser("render", help="render one face to an image file (.png, .tif, .exr)")
    add_face_options(p)
    add_picture_options(p)
    p.add_argument("--dtype", default="uint8", choices=SAMPLE_TYPES,
                   help="stored samples: sRGB uint8/uint16 or linear float (TIFF, EXR)")
    p.add_argument("--sidecar", action="store_true", help="also write the parameters as JSON beside the image")
    p.add_argument("-o", "--output", required=True, type=Path)
    p.set_defaults(func=_cmd_render)

    add_animate_command(sub)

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


def _ms(text: str):
    try:
        return to_ms(text.strip(), "a duration")
    except ValueError as exc:
        raise FacsimError(str(exc)) from None


def _easing(text: str):
    try:
        return parse_easing(text)
    except ValueError as exc:
        raise FacsimError(str(exc)) from None


def parse_au_timing(text: str) -> tuple[int, dict]:
    """``CODE:key=MS,...`` (keys ``delay``, ``rise``, ``apex``, ``offset``) -> ``(code, {key: Fraction})``."""
    code, sep, rest = text.partition(":")
    try:
        code_n = int(code.strip().upper().removeprefix("AU"))
    except ValueError:
        raise FacsimError(f"expected CODE:delay=MS,rise=MS,... (e.g. 6:delay=150), got {text!r}") from None
    if code_n not in AU_TABLE:
        raise FacsimError(f"unknown AU code {code_n} in {text!r} (see 'facsim au list')")
    values = {}
    for item in filter(None, (t.strip() for t in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or key.strip() not in ("delay", "rise", "apex", "offset"):
            raise FacsimError(f"{item!r}: the keys are delay, rise, apex and offset (in ms), in {text!r}")
        values[key.strip()] = _ms(value)
    if not sep or not values:
        raise FacsimError(f"expected CODE:delay=MS,rise=MS,... (e.g. 6:delay=150), got {text!r}")
    return code_n, values


def parse_path(text: str) -> tuple:
    """``X,Y@MS;X,Y@MS;...`` -> ``((x, y, ms), ...)``."""
    points = []
    for item in filter(None, (t.strip() for t in text.split(";"))):
        xy, at, ms = item.partition("@")
        if not at:
            raise FacsimError(f"a path is X,Y@MS;X,Y@MS;... (map points and their times), got {item!r}")
        x, y = parse_map_point(xy)
        points.append((x, y, _ms(ms)))
    if not points:
        raise FacsimError("a path needs at least one point X,Y@MS")
    return tuple(points)


def parse_blink(text: str):
    """``MS`` (a blink then) or ``natural[:RATE]`` (blinks a minute) -> a number of ms or ``('natural', rate)``."""
    t = text.strip().lower()
    if t.startswith("natural"):
        _, _, rate = t.partition(":")
        try:
            value = float(rate) if rate else NATURAL_BLINK_RATE
        except ValueError:
            raise FacsimError(f"natural:RATE takes blinks a minute, got {text!r}") from None
        if not 0 < value <= 60:
            raise FacsimError(f"the blink rate must be in (0, 60] a minute, got {text!r}")
        return ("natural", value)
    return _ms(t)


def _parse_pair(text: str) -> tuple[str, str]:
    parts = [t.strip() for t in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise FacsimError(f"a morph over time is A,B (two expressions; the position follows the timing), got {text!r}")
    return parts[0], parts[1]


def add_animate_command(sub) -> None:
    """Add ``animate``: a face moving over time to a clip."""
    p = sub.add_parser("animate", help="a dynamic expression to a clip (.webm, .mp4, .mkv, .apng, .gif, PNG frames)",
                       description="Render a face moving over time (neutral -> expression -> neutral, a morph "
                                   "A -> B, or a path over the domain control map), every frame as 'facsim render' "
                                   "draws it, to a clip with its full parameter record.")
    g = p.add_argument_group("face")
    g.add_argument("--expression", "-e", help="NAME[:INTENSITY] at the apex, e.g. fear:E or happiness:0.8")
    g.add_argument("--recipes", default="alkawaz2015", help="recipe set (alkawaz2015, emfacs); default alkawaz2015")
    g.add_argument("--au", action="append", default=[], metavar="AU",
                   help="an action unit moving with the face, repeatable: 12C, L14A, 25:0.4; head codes 51-58 "
                        "move the head")
    g.add_argument("--morph", type=argument_type(_parse_pair, "--morph"), metavar="A,B",
                   help="expression A -> B along the morph continuum: rise A to B, apex at B, offset back to A")
    g.add_argument("--path", type=argument_type(parse_path, "--path"), metavar="X,Y@MS;...",
                   help="a path over the domain control map: points (x,y in -1..1) and the ms they are reached")
    add_face_source_options(g)
    g = p.add_argument_group("timing (ms)")
    g.add_argument("--rise", type=argument_type(_ms, "--rise"), default=500, metavar="MS",
                   help="onset: neutral to apex (default 500)")
    g.add_argument("--apex", type=argument_type(_ms, "--apex"), default=1000, metavar="MS",
                   help="apex hold (default 1000)")
    g.add_argument("--offset", type=argument_type(_ms, "--offset"), default=500, metavar="MS",
                   help="offset: apex back to neutral (default 500; 0 ends the clip at the apex)")
    g.add_argument("--delay", type=argument_type(_ms, "--delay"), default=0, metavar="MS",
                   help="rest before the onset (default 0)")
    g.add_argument("--easing", type=argument_type(_easing, "--easing"), default=parse_easing("natural"),
                   metavar="CURVE", help="natural (minimum jerk, the default), linear, smoothstep or sigmoid[:SLOPE]")
    g.add_argument("--au-timing", type=argument_type(parse_au_timing, "--au-timing"), action="append", default=[],
                   metavar="CODE:KEY=MS,...", help="one AU's own timing, repeatable: 6:delay=150,rise=600 "
                                                   "(keys delay, rise, apex, offset; the rest from the main timing)")
    g.add_argument("--blink", type=argument_type(parse_blink, "--blink"), action="append", default=[],
                   metavar="MS|natural[:RATE]", help="a blink (AU45) starting at MS, repeatable, or blinks at a "
                                                     f"natural rate (default {NATURAL_BLINK_RATE:g} a minute)")
    g.add_argument("--seed", type=int, default=0, help="the seed of natural blinks (default 0)")
    g.add_argument("--duration", type=argument_type(_ms, "--duration"), metavar="MS",
                   help="the clip's length (default: when the last movement ends)")
    g.add_argument("--fps", type=int, default=30, help="frames a second, 1..120 (default 30)")
    add_picture_options(p)
    p.add_argument("-o", "--output", required=True, type=Path,
                   help=".webm (VP9, default choice), .mp4 (H.264), .mkv (FFV1, lossless), .apng, .gif, or a "
                        "name without suffix for a folder of PNG frames")
    p.set_defaults(func=_cmd_animate)


def animate_timeline(args) -> Timeline:
    """The :class:`~stimuli.motion.Timeline` of parsed ``animate`` options."""
    phases = Phases(rise=args.rise, apex=args.apex, offset=args.offset, delay=args.delay, easing=args.easing)
    au_phases = {}
    for code, values in args.au_timing:
        if code in au_phases:
            raise FacsimError(f"--au-timing: AU{code} is timed twice")
        au_phases[code] = phases.replace(**values)
    times = [b for b in args.blink if not isinstance(b, tuple)]
    rates = [b[1] for b in args.blink if isinstance(b, tuple)]
    if len(rates) > 1:
        raise FacsimError("--blink: natural is given twice")
    blinks = Blinks(times=tuple(times), rate=rates[0] if rates else None, seed=args.seed) if args.blink else None
    aus = tuple(parse_au(t) for t in args.au)
    poles = args.poles or DEFAULT_POLES
    kinds = [k for k, v in (("--expression", args.expression), ("--morph", args.morph), ("--path", args.path)) if v]
    if len(kinds) > 1:
        raise FacsimError(f"{' and '.join(kinds)} cannot be combined: give one kind of movement")
    try:
        if args.morph:
            a, b = (Expression.parse(t) for t in args.morph)
            return Timeline.morph(a, b, phases, recipes=args.recipes, aus=aus, au_phases=au_phases, blinks=blinks,
                                  duration=args.duration)
        if args.path:
            return Timeline.path(args.path, easing=args.easing, recipes=args.recipes, poles=poles, aus=aus,
                                 phases=phases, au_phases=au_phases, blinks=blinks, duration=args.duration)
        face = FaceSpec.parse(expression=args.expression, recipes=args.recipes, aus=args.au, poles=poles)
        return Timeline.expression(face, phases, au_phases=au_phases, blinks=blinks, duration=args.duration)
    except FacsimError as exc:
        if args.au_timing and "own timing" in str(exc):
            raise FacsimError(f"--au-timing: {exc}") from None
        raise


def _cmd_animate(args) -> int:
    from .output.clips import check_clip_path
    from .picture.clip import render_clip  # the renderer and the codecs: only for the command that draws

    timeline = animate_timeline(args)
    timeline.frame_times(args.fps)
    options = render_options(args)
    options.validate()
    check_clip_path(args.output, alpha=options.background[3] == 0.0 or options.mask)
    rig, calibration = face_rig(args)
    record = render_clip(timeline, args.output, options, fps=args.fps, rig=rig, calibration=calibration)
    for w in record["warnings"]:
        print(f"facsim: warning: {w}", file=sys.stderr)
    print(args.output)
    return 0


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
