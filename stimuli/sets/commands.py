"""``facsim stimuli PROTOCOL -o DIR``, ``facsim manifest merge PART_DIR... -o DIR`` and ``facsim preview SET -o
SHEET``.

``facsim stimuli`` validates the protocol (every problem is reported and nothing is written when there is
one), expands its design, refuses a folder that holds another protocol's set unless ``--replace`` says to
replace it (then the images the design still has are kept and the others' files removed), asks for ``--yes``
when the design is larger than ``--max-images`` (a prompt on a terminal, a refusal elsewhere), and renders
what the folder lacks (:func:`stimuli.sets.render_set.render_set`).
Ctrl-C or SIGTERM stops it cleanly after the images in progress (exit status 130; a second Ctrl-C stops at
once); running it again resumes.

``facsim manifest merge`` checks that each part's images are complete (file present, SHA-256 as listed),
joins the parts' manifests (:func:`stimuli.sets.manifest.merge`) and gathers their images and sidecars into
one folder (hard links where possible, else copies, each moved into place atomically).

``facsim preview`` draws a set as a contact sheet or an HTML page, grouped by factors
(:mod:`stimuli.sets.preview`).
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
from pathlib import Path

from ..output.files import file_sha256, write_atomically
from ..rig import FaceRig

__all__ = ["register", "DEFAULT_MAX_IMAGES"]

DEFAULT_MAX_IMAGES = 2000


def register(subparsers) -> None:
    """Add ``stimuli``, ``manifest`` and ``preview`` to the ``facsim`` command line."""
    p = subparsers.add_parser(
        "stimuli", help="render a protocol's stimulus set into a folder with its manifest (resumable)",
        description="Render the stimulus set of PROTOCOL into DIR: images named by opaque id, a manifest "
                    "(CSV + Parquet) listing only complete images, a JSON sidecar per image. Running it again "
                    "renders only what is missing or changed.")
    p.add_argument("protocol", type=Path, metavar="PROTOCOL", help="the protocol file (.toml)")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="DIR", help="the stimulus-set folder")
    p.add_argument("-j", "--jobs", type=int, default=1, metavar="N",
                   help="worker processes, each with its own EGL context (default 1; 0 = one per CPU core)")
    p.add_argument("--shard", metavar="I/N",
                   help="render part I of N (0 <= I < N: stimuli I, I+N, I+2N, ...); join the parts with "
                        "'facsim manifest merge'")
    p.add_argument("--rig", type=Path, metavar="PATH",
                   help="a rig .npz file (from 'facsim rig import'; default: the packaged CC0 head)")
    p.add_argument("--replace", action="store_true",
                   help="DIR holds another protocol's set (or images no longer in this design): replace it, "
                        "keeping the images this design still has and removing the others' files")
    p.add_argument("--yes", action="store_true", help="render a design larger than --max-images without asking")
    p.add_argument("--max-images", type=int, default=DEFAULT_MAX_IMAGES, metavar="N",
                   help=f"ask for --yes above this many images (default {DEFAULT_MAX_IMAGES})")
    p.add_argument("--manifest-every", type=float, default=5.0, metavar="SECONDS",
                   help="rewrite the manifest this often while rendering (default 5; it is always written at the "
                        "end, and a killed run loses at most this much work)")
    p.set_defaults(func=_cmd_stimuli)

    p = subparsers.add_parser("manifest", help="stimulus-set manifests")
    s = p.add_subparsers(dest="manifest_command", required=True)
    q = s.add_parser("merge", help="join the shards of one stimulus set into one folder",
                     description="Join the folders written by 'facsim stimuli --shard I/N' into DIR: one "
                                 "manifest, every image and sidecar.")
    q.add_argument("parts", nargs="+", type=Path, metavar="PART_DIR")
    q.add_argument("-o", "--output", required=True, type=Path, metavar="DIR")
    q.set_defaults(func=_cmd_merge)

    p = subparsers.add_parser(
        "preview", help="a contact sheet of a stimulus set (PNG or HTML), grouped by factors, with the ids",
        description="Draw every image of the stimulus set in SET as a tile with its id and the levels of the "
                    "factors that vary, in sections grouped by the factors of --by, into a PNG (or TIFF) sheet or "
                    "an HTML page that shows the set's own files: for checking a set before a study runs it.")
    p.add_argument("set", type=Path, metavar="SET", help="the stimulus-set folder (made by 'facsim stimuli')")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="SHEET",
                   help="sheet.png (or .tif) for one image, sheet.html for a page beside the set")
    p.add_argument("--by", type=_factor_list, default=None, metavar="FACTOR,...",
                   help="group by these factors, e.g. expression or view,intensity (default: expression when the "
                        "set has it; '' for one section)")
    p.add_argument("--tile", type=int, default=128, metavar="PX", help="tile side in pixels (default 128)")
    p.add_argument("--columns", type=int, default=8, metavar="N", help="tiles per line on the sheet (default 8)")
    p.set_defaults(func=_cmd_preview)


# ------------------------------------------------------------------------------------------------ stimuli


def _print_problems(exc) -> None:
    problems = exc.problems
    if not problems:
        print(f"facsim: error: {exc}", file=sys.stderr)
        return
    for problem in problems:  # FILE:LINE: key: message
        print(problem, file=sys.stderr)
    print(f"facsim: error: the protocol has {len(problems)} problem{'s' if len(problems) != 1 else ''}; "
          "nothing was rendered", file=sys.stderr)


def _refuse_another_set(plan, replace: bool) -> None:
    """Stop before anything is written when the folder holds images of another protocol's set that this design
    does not have, unless ``--replace``: rendering would drop them from the manifest and leave their files
    behind, unlisted. (A grown design of the same study keeps every earlier image and is not refused.)"""
    from .render_set import StimulusSetError

    others = plan.other_protocols
    if replace or not others or not plan.stale:
        return
    n = len(plan.stale)
    raise StimulusSetError(
        f"{plan.folder} holds the stimulus set of another protocol (protocol_hash "
        f"{', '.join(h[:12] for h in others)}), {n} of whose images this design does not have; choose a new "
        f"folder, or pass --replace to replace that set (those {n} images are removed); nothing was written")


def _confirm(plan, limit: int, yes: bool) -> None:
    from .render_set import StimulusSetError  # the renderer (moderngl) comes with it: only when planning

    if yes or plan.n_planned <= limit:
        return
    i, n = plan.shard
    part = "" if n == 1 else f" (shard {i}/{n} of a {plan.n_design:,}-image design)"
    size = (f"{plan.n_planned:,} images{part}, {len(plan.todo):,} to render, "
            f"more than --max-images {limit:,}")
    if sys.stdin.isatty() and sys.stderr.isatty():
        print(f"facsim stimuli: {size}.", file=sys.stderr)
        try:
            answer = input(f"Render them into {plan.folder}? [y/N] ")
        except EOFError:
            answer = ""
        if answer.strip().lower() in ("y", "yes"):
            return
        raise StimulusSetError("not confirmed; nothing was rendered (pass --yes to skip the question)")
    raise StimulusSetError(f"the stimulus set has {size}; run again with --yes to render it "
                           "(nothing was rendered)")


def _cmd_stimuli(args) -> int:
    # the command's work (the renderer, pydantic, pandas) is imported when it runs, so `facsim --help` stays light
    from ..protocol import ProtocolError, expand, load_protocol
    from .render_set import parse_shard, render_set

    shard = parse_shard(args.shard)
    jobs = args.jobs if args.jobs > 0 else (os.cpu_count() or 1)
    if args.max_images < 0:
        print(f"facsim: error: --max-images must be 0 or more, got {args.max_images}", file=sys.stderr)
        return 2
    rig = FaceRig.load(args.rig) if args.rig else None
    try:
        proto = load_protocol(args.protocol, rig=rig)
    except ProtocolError as exc:
        _print_problems(exc)
        return 2
    requests = expand(proto)
    try:
        # SIGTERM (a batch scheduler's stop) is handled like Ctrl-C: finish the images in progress, stop
        result = render_set(requests, args.output, protocol_hash=proto.hash, jobs=jobs, shard=shard,
                            on_plan=lambda plan: (_refuse_another_set(plan, args.replace),
                                                  _confirm(plan, args.max_images, args.yes)),
                            manifest_every=args.manifest_every, rig=rig, remove_stale=args.replace,
                            stop_signals=(signal.SIGINT, signal.SIGTERM))
    except KeyboardInterrupt:  # before rendering began (planning, the question), or a second Ctrl-C
        print("facsim stimuli: interrupted; the manifest lists only complete images", file=sys.stderr)
        return 130
    manifest = args.output / "manifest.csv"
    if result.stale and args.replace:
        print(f"facsim stimuli: {len(result.stale)} image(s) of the earlier set were removed with their "
              "sidecars", file=sys.stderr)
    elif result.stale:
        print(f"facsim stimuli: {len(result.stale)} image(s) of an earlier design are no longer in the manifest "
              f"(their files are left in {args.output / 'images'}; --replace removes them)", file=sys.stderr)
    if result.interrupted:
        print(f"facsim stimuli: interrupted; {result.n_complete} of {result.n_planned} images are complete and "
              f"listed in {manifest}; run the same command again to render the rest", file=sys.stderr)
        return 130
    print(f"{result.n_complete} images in {args.output} ({result.n_rendered} rendered, {result.n_kept} already "
          f"complete); manifest {manifest}")
    return 0


# ------------------------------------------------------------------------------------------------ preview


def _factor_list(text: str) -> tuple[str, ...]:
    return tuple(name.strip().removeprefix("factor.") for name in text.split(",") if name.strip())


def _cmd_preview(args) -> int:
    from . import manifest as mf  # pandas and OpenImageIO: only for this command
    from .preview import make_preview

    by = args.by
    if by is None:
        columns = mf.read_manifest(args.set).columns
        by = ("expression",) if "factor.expression" in columns else ()
    out, n = make_preview(args.set, args.output, by=by, tile=args.tile, columns=args.columns)
    print(f"{out}: {n} images of {args.set}" + (f" by {', '.join(by)}" if by else ""))
    return 0


# ------------------------------------------------------------------------------------------------ merge


def _verified(folder: Path):
    from . import manifest as mf  # pandas: only for the command that reads manifests

    frame = mf.read_manifest(folder)
    bad = []
    for file, sha in zip(frame["file"], frame["sha256"]):
        p = folder / file
        if not p.is_file():
            bad.append(f"{file} is missing")
        elif file_sha256(p) != sha:
            bad.append(f"{file} does not match its SHA-256 in the manifest")
        elif not (folder / mf.sidecar_file(file)).is_file():
            bad.append(f"{mf.sidecar_file(file)} is missing")
    if bad:
        shown = bad[:10] + ([f"... and {len(bad) - 10} more"] if len(bad) > 10 else [])
        raise mf.ManifestError(f"the part {str(folder)!r} is not consistent:\n  " + "\n  ".join(shown))
    return frame


def _place(src: Path, dst: Path) -> None:
    """Put a copy of ``src`` at ``dst`` atomically (a hard link when both are on one file system)."""
    if dst.exists() and os.path.samefile(src, dst):
        return
    dst.parent.mkdir(exist_ok=True)  # clips/ exists only in a set that has clips

    def put(tmp: Path) -> None:
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copyfile(src, tmp)

    write_atomically(dst, put)


def _cmd_merge(args) -> int:
    from . import manifest as mf  # pandas and the renderer: only for this command
    from .render_set import _Lock, _check_folder

    frames = [_verified(part) for part in args.parts]
    merged = mf.merge(frames)
    out: Path = args.output
    _check_folder(out)
    with _Lock(out):
        for part, frame in zip(args.parts, frames):
            for file in frame["file"]:
                for name in (file, mf.sidecar_file(file)):
                    _place(part / name, out / name)
        for file, sha in zip(merged["file"], merged["sha256"]):
            if file_sha256(out / file) != sha:
                raise mf.ManifestError(f"{str(out / file)!r} does not match its SHA-256 after copying")
        mf.write_manifest(merged, out)
    print(f"{len(merged)} images from {len(frames)} parts in {out}; manifest {out / mf.CSV_NAME}")
    return 0
