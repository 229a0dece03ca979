"""Build the identity asset from MakeHuman's CC0 identity targets, restricted to the default rig's vertices.

Run ``python -m stimuli.identity.build`` (optionally ``--wheels DIR`` holding the wheels already, and
``--out PATH``). The wheels are fetched by :func:`stimuli.rig.build_default.fetch_wheels` (``pip download
--no-deps``; never installed or imported). From ``makehuman==1.3.2``'s ``makehuman/data/targets.npz`` it
reads (``.index`` uint16 hm08 vertex indices, ``.vector`` int16 thousandths of a base-mesh unit):

* the **macro targets** of adults (:mod:`stimuli.identity.macro`): ``universal-{female,male}-{young,old}-
  {min,average,max}muscle-{min,average,max}weight`` (the ``averagemuscle-averageweight`` ones are empty in
  MakeHuman and are kept, empty, so every name the interpolation gives exists) and
  ``{african,asian,caucasian}-{female,male}-{young,old}``. Baby and child targets are left out: the
  default rig is an adult head (age 25..90 years, age value 0.5..1), and a child's head would need other
  framing and proportions (eyes, teeth) than this rig's helpers;
* **face-shape targets** (:data:`SHAPE_TARGETS`): MakeHuman's head shape, nose, mouth, chin and cheek
  modifiers, each an ``-decr``/``-incr`` pair (or a single shape such as ``head-oval``).

Only the rig's vertices are kept (through the rig's ``source_index``), and only non-zero moves: the moves of
body vertices below the neck cut are discarded and counted per target (``dropped_moves`` in the provenance).
The rig's own vertices (its finer eyeballs, :attr:`~stimuli.rig.facerig.FaceRig.derived`) move by their
combination of the source vertices' moves. The values stay MakeHuman's exact int16 thousandths. The neck's cut
ring (the rig's snapped boundary, :data:`neck_ring`) is stored so that an identity can keep the neck end flat.

The arrays are deterministic: rebuilding from the same wheel and rig gives identical arrays (a test checks it).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ..output.files import file_sha256
from ..rig.build_default import MH_NPZ, NECK_CUT, WHEELS, _mh_license, fetch_wheels, save
from ..rig.facerig import FaceRig
from .macro import GENDERS, LEVELS, RACES, race_name, universal_name

__all__ = ["BUILD_SCRIPT_VERSION", "DEFAULT_OUT", "SHAPE_TARGETS", "ADULT_AGES", "build", "save", "main"]

BUILD_SCRIPT_VERSION = "1.1.0"
DEFAULT_OUT = Path(__file__).with_name("data") / "hm08_identity.npz"
MACRO_DIR = "targets/macrodetails/"
#: ages of the stored macro targets (adults only; see the module docstring)
ADULT_AGES = ("young", "old")
_PAIR = ("decr", "incr")
#: the face-shape targets kept, as ``group/name`` under ``targets/`` (a ``{d}`` is each of decr, incr)
SHAPE_TARGETS = (
    "head/head-age-{d}", "head/head-fat-{d}", "head/head-scale-horiz-{d}", "head/head-scale-vert-{d}",
    "head/head-scale-depth-{d}", "head/head-oval", "head/head-round", "head/head-square", "head/head-triangular",
    "head/head-invertedtriangular", "head/head-diamond", "head/head-rectangular",
    "nose/nose-scale-horiz-{d}", "nose/nose-scale-vert-{d}", "nose/nose-scale-depth-{d}",
    "nose/nose-point-width-{d}", "nose/nose-nostrils-width-{d}", "nose/nose-hump-{d}",
    "mouth/mouth-scale-horiz-{d}", "mouth/mouth-upperlip-volume-{d}", "mouth/mouth-lowerlip-volume-{d}",
    "chin/chin-width-{d}", "chin/chin-height-{d}", "chin/chin-prominent-{d}",
    "cheek/l-cheek-bones-{d}", "cheek/r-cheek-bones-{d}",
)


def _shape_names() -> list[str]:
    out = []
    for t in SHAPE_TARGETS:
        out.extend(t.format(d=d) for d in _PAIR) if "{d}" in t else out.append(t)
    return out


def _macro_names() -> list[str]:
    names = [universal_name(g, a, m, w) for g in GENDERS for a in ADULT_AGES for m in LEVELS for w in LEVELS]
    names += [race_name(r, g, a) for r in RACES for g in GENDERS for a in ADULT_AGES]
    return ["macro/" + n for n in names]


def build(wheels: dict[str, Path], rig: FaceRig | None = None) -> dict[str, np.ndarray]:
    """Build the identity arrays from the makehuman wheel for ``rig`` (default: the packaged head)."""
    rig = rig or FaceRig.default()
    if rig.source_index is None:
        raise ValueError(f"{rig.source}: the rig has no 'source_index' (rig vertex -> hm08 vertex)")
    mh = zipfile.ZipFile(wheels["makehuman"])
    npz = np.load(io.BytesIO(mh.read(MH_NPZ)), allow_pickle=True)
    n_base = int(max(int(npz[k].max()) for k in npz.files if k.endswith(".index") and len(npz[k])) + 1)
    src = rig.source_index.astype(np.int64)
    remap = np.full(max(n_base, int(src.max()) + 1), -1, np.int64)
    remap[src[src >= 0]] = np.flatnonzero(src >= 0)
    derived = rig.derived

    names, t_idx, t_val, t_off, dropped = [], [], [], [0], {}
    for name in _macro_names() + _shape_names():
        key = MACRO_DIR + name[len("macro/"):] if name.startswith("macro/") else "targets/" + name
        if key + ".index" not in npz.files:
            raise ValueError(f"{wheels['makehuman'].name}:{MH_NPZ}: target '{key}' is missing")
        idx = npz[key + ".index"].astype(np.int64)
        d = npz[key + ".vector"].astype(np.int16).reshape(-1, 3)
        keep = np.abs(d).sum(axis=1) > 0
        idx, d = idx[keep], d[keep]
        local = np.where(idx < len(remap), remap[np.minimum(idx, len(remap) - 1)], -1)
        lost = local < 0
        if lost.any():
            dropped[name] = int(lost.sum())
        local, d = local[~lost], d[~lost]
        if derived is not None:
            # the rig's own vertices (its finer eyeballs) move by their combination of the source vertices' moves
            dense = np.zeros((len(remap), 3))
            dense[idx] = npz[key + ".vector"].astype(np.float64).reshape(-1, 3)[keep]
            q = np.rint(np.einsum("jk,jkc->jc", derived[2].astype(np.float64), dense[derived[1]])).astype(np.int16)
            moved = np.flatnonzero(np.abs(q).sum(axis=1))
            local, d = np.concatenate([local, derived[0][moved]]), np.concatenate([d, q[moved]])
        order = np.argsort(local, kind="stable")
        names.append(name)
        t_idx.append(local[order])
        t_val.append(d[order])
        t_off.append(t_off[-1] + len(local))

    ring = np.flatnonzero((rig.neutral[:, 1] == np.float32(NECK_CUT)) & rig.material_mask("skin"))
    arrays = {
        "target_names": np.asarray(names),
        "target_offsets": np.asarray(t_off, np.int64),
        "target_indices": np.concatenate(t_idx).astype(np.uint16),
        "target_deltas_milli": np.concatenate(t_val).astype(np.int16),
        "neck_ring": ring.astype(np.uint16),
    }
    provenance = {
        "builder": "stimuli.identity.build",
        "build_script_version": BUILD_SCRIPT_VERSION,
        "wheel": {wheels["makehuman"].name: {"version": WHEELS["makehuman"],
                                             "sha256": file_sha256(wheels["makehuman"])}},
        "source": f"{wheels['makehuman'].name}:{MH_NPZ} (targets/macrodetails/, targets/{{head,nose,mouth,"
                  f"chin,cheek}}/)",
        "rig_version": rig.version,
        "n_rig_vertices": rig.n_vertices,
        "licence": "CC0 1.0 Universal (MakeHuman targets)",
        "makehuman_targets_license": _mh_license(npz["targets/targets.license"]),
        "units": "thousandths of a base-mesh unit (decimetres); +y up, +z forward, +x subject's left",
        "dropped_moves": dropped,
        "array_sha256": {k: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
                         for k, a in sorted(arrays.items())},
    }
    arrays["provenance_json"] = np.asarray(json.dumps(provenance, sort_keys=True))
    arrays["cc0_notice"] = np.asarray(rig.cc0_notice)
    return arrays


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheels", type=Path, help="folder with (or to receive) the source wheels")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        arrays = build(fetch_wheels(args.wheels or Path(tmp)))
        save(arrays, args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.2f} MB): {len(arrays['target_names'])} targets, "
          f"{len(arrays['target_indices'])} moves")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
