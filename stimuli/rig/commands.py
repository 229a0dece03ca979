"""``facsim rig import PATH -o RIG.npz`` and ``facsim rig export RIG -o face.glb``: your own rig in and out.

``import`` reads an OBJ folder (``neutral.obj`` plus one ``<targetName>.obj`` per target) or a ``.glb``/``.gltf``
with morph targets, checks it (:func:`stimuli.rig.importing.import_rig`), prints each warning and writes the
rig ``.npz`` that ``--rig`` takes everywhere. ``--mapping FILE.toml`` gives the AU mapping for target names
that are not ARKit-52 names; ``--write-mapping-template FILE.toml`` writes a starting file for one instead of
importing. ``export`` writes a rig (a ``.npz`` or ``default``) as a GLB with its morph targets and AU
mapping (:mod:`stimuli.rig.gltf`). Errors end the command with exit status 2 and one line.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import RigError
from ..output.files import write_atomically
from .facerig import FaceRig
from .gltf import write_glb
from .importing import import_rig, mapping_template, save_rig

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``rig import`` and ``rig export`` to the ``facsim`` command line."""
    p = subparsers.add_parser("rig", help="import your own rig (OBJ folder, glTF) or export one as glTF")
    s = p.add_subparsers(dest="rig_command", required=True)
    q = s.add_parser(
        "import", help="check and convert an OBJ folder or a .glb/.gltf with morph targets into a rig .npz",
        description="Import a rig: an OBJ folder (neutral.obj plus one <targetName>.obj per shape target, same "
                    "vertices and faces) or a .glb/.gltf with morph targets. ARKit-52 target names map to AUs "
                    "automatically; other names need --mapping (write a template with --write-mapping-template).")
    q.add_argument("source", type=Path, metavar="PATH", help="an OBJ folder, a .glb or a .gltf file")
    q.add_argument("-o", "--output", type=Path, metavar="RIG.npz", help="the rig file to write")
    q.add_argument("--mapping", type=Path, metavar="FILE.toml", help="the AU mapping of the rig's target names")
    q.add_argument("--write-mapping-template", type=Path, metavar="FILE.toml",
                   help="write a mapping file listing the rig's targets and every AU, to fill in (imports nothing)")
    q.set_defaults(func=_cmd_import)
    q = s.add_parser("export", help="write a rig as a .glb with its morph targets and AU mapping",
                     description="Export RIG (a .npz file, or 'default' for the packaged head) as glTF binary: "
                                 "one mesh with a morph target per shape (names in extras.targetNames, read by "
                                 "Blender, Unity and three.js) and facsim's data in extras. Units: decimetres.")
    q.add_argument("rig", metavar="RIG", help="a rig .npz file or 'default'")
    q.add_argument("-o", "--output", required=True, type=Path, metavar="face.glb")
    q.set_defaults(func=_cmd_export)


def _cmd_import(args) -> int:

    if args.write_mapping_template is not None:
        if args.output is not None or args.mapping is not None:
            raise RigError("--write-mapping-template writes a template and imports nothing: leave out -o and "
                           "--mapping")
        text = mapping_template(args.source)
        _write_text(args.write_mapping_template, text)
        print(f"{args.write_mapping_template}: mapping template for {args.source}; fill it in, then run "
              f"'facsim rig import {args.source} --mapping {args.write_mapping_template} -o RIG.npz'")
        return 0
    if args.output is None:
        raise RigError("facsim rig import needs -o RIG.npz (or --write-mapping-template FILE.toml)")
    if args.output.suffix.lower() != ".npz":
        raise RigError(f"{args.output}: the rig file must end in .npz")
    imported = import_rig(args.source, mapping=args.mapping)
    for w in imported.warnings:
        print(f"facsim: warning: {w}", file=sys.stderr)
    save_rig(imported, args.output)
    rig = imported.rig
    print(f"{args.output}: {rig.n_vertices} vertices, {len(rig.triangles)} triangles, {rig.n_targets} targets, "
          f"version {rig.version}")
    return 0


def _cmd_export(args) -> int:
    rig = FaceRig.default() if str(args.rig).lower() == "default" else FaceRig.load(args.rig)
    write_glb(rig, args.output)
    print(f"{args.output}: {rig.n_vertices} vertices, {rig.n_targets} morph targets (units: decimetres)")
    return 0


def _write_text(path: Path, text: str) -> None:
    write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
