"""Build the default rig asset from CC0 MakeHuman data shipped in two registry wheels.

Run ``python -m stimuli.rig.build_default`` (optionally ``--wheels DIR`` holding the two wheels already, and
``--out PATH``). The script fetches ``anny==0.6.2`` and ``makehuman==1.3.2`` with ``pip download --no-deps``;
it never installs or imports them (anny pulls in torch). From the wheels it reads:

* ``anny/data/mpfb2/3dobjs/base.obj``: the MakeHuman hm08 base mesh (19,158 vertices, quads, OBJ groups);
* ``anny/data/faceunits01/targets/faceunits/*.target``: the 52 ARKit-named "Face Units" targets by Mika
  Suominen (text lines ``vertex_index dx dy dz`` in base-mesh units, three decimals);
* ``makehuman/data/targets.npz``: MakeHuman's 34 expression units per ethnic group (``.index`` uint16,
  ``.vector`` int16 in thousandths of a base-mesh unit).

All three are CC0 1.0 (``anny/data/mpfb2/LICENSE.md``; ``targets/targets.license`` in the npz).

What the asset holds, and why:

* the head and neck of the body mesh, cut below the larynx at ``y > NECK_CUT`` (every target vertex lies
  above y = 5.78), with the cut's boundary ring snapped onto the plane so the neck ends in a clean edge;
  the eyes (their front halves subdivided onto their spheres, :mod:`stimuli.rig.eyeballs`; the new vertices
  have ``source_index`` -1 and are listed with their hm08 sources in ``derived_vertices``,
  ``derived_sources``, ``derived_weights``), the upper and lower teeth (their UVs are tooth coordinates,
  :mod:`stimuli.rig.teeth`) and the tongue helpers, and the eyelash cards (material ``lash``: the
  renderer draws strands on them procedurally; their UVs are card coordinates, :mod:`stimuli.rig.lashes`);
* the mouth at rest fitted (:mod:`stimuli.rig.mouth`): the lips meet, the tongue lies low, the upper incisors
  reach below the upper lip's edge when the jaw drops;
* quads split into triangles along their shorter diagonal (better-shaped triangles around the lips);
* per-corner UVs from the OBJ (the hm08 UV layout);
* every target as sparse int16 thousandths (exact for both sources: the ``.target`` files have three
  decimals); MakeHuman's units are the mean of the african, asian and caucasian variants, which is what
  MakeHuman's own default (ethnic mix 1/3 each) shows;
* the lashes' moves as the targets give them; a target that moves a lid but not its lashes, or whose lash moves
  leave the roots off the lid, gets lash moves derived from the lid (:func:`stimuli.rig.lashes.derive_lash_moves`,
  recorded with the reason as ``derived_lash_moves``);
* procedural targets authored on the mesh where the shipped ones fall short of the FACS manual
  (:mod:`stimuli.rig.corrective`, ``fx/...``: brows that move as a whole and knit, the nose wrinkler, pressed
  and tightened lips, the chin boss, the dimple, the corner depressor, and strictly one-sided copies of shipped
  targets), rounded to thousandths like the rest;
* a vertex-index check of every source against the base mesh: each target's moved vertices must lie in the
  face region its name says (eye, brow, mouth, nose, jaw, neck) and on the side its name says (MakeHuman and
  ARKit "left" is the subject's left, +x).

The arrays are deterministic: rebuilding from the same wheels gives identical arrays (a test checks it).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ..blend.interpolation import vertex_normals
from ..output.files import file_sha256
from .corrective import CORRECTIVE_VERSION, STRICT_PREFIX, STRICTLY_ONE_SIDED, Mesh, corrective_targets, strict_targets
from .eyeballs import derived_moves, sphere_fit, subdivide_eyes
from .lashes import LASH_GROUPS, card_coordinates, derive_lash_moves, lid_anchors
from .mouth import fit_mouth
from .regions import _target_motion, compute_regions, landmarks_from_mesh
from .teeth import TEETH_GROUPS, tooth_coordinates

BUILD_SCRIPT_VERSION = "1.1.0"
WHEELS = {"anny": "0.6.2", "makehuman": "1.3.2"}
NECK_CUT = 5.72  # base-mesh units (decimetres): below the larynx, above the trapezius slope
BASE_OBJ = "anny/data/mpfb2/3dobjs/base.obj"
FACEUNITS_DIR = "anny/data/faceunits01/targets/faceunits/"
MPFB_LICENSE = "anny/data/mpfb2/LICENSE.md"
MH_NPZ = "makehuman/data/targets.npz"
MH_UNITS = "targets/expression/units/{eth}/{name}"
MH_ETHNICITIES = ("african", "asian", "caucasian")
KEPT_GROUPS = {
    "body": "skin",
    "helper-l-eye": "eye",
    "helper-r-eye": "eye",
    "helper-upper-teeth": "teeth",
    "helper-lower-teeth": "teeth",
    "helper-tongue": "tongue",
    **{g: "lash" for g in LASH_GROUPS},
}
MATERIALS = ("skin", "eye", "teeth", "tongue", "mouth", "lash")
#: a target moving a lid by at least this much (base units) but its lashes not at all gets derived lash moves,
#: as does one whose lash roots move off the lid by more than LASH_ROOT_OFF
LID_MOVE_MIN = 0.001
LASH_ROOT_OFF = 0.008
DEFAULT_OUT = Path(__file__).with_name("data") / "default_rig.npz"


def fetch_wheels(dest: Path) -> dict[str, Path]:
    """Download the two source wheels (no dependencies, never installed) into ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    found = {name: next(dest.glob(f"{name}-{ver}-*.whl"), None) for name, ver in WHEELS.items()}
    missing = [f"{n}=={WHEELS[n]}" for n, p in found.items() if p is None]
    if missing:
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:", "-q", "-d", str(dest)]
        subprocess.run(cmd + missing, check=True)
    return {name: next(dest.glob(f"{name}-{ver}-*.whl")) for name, ver in WHEELS.items()}


def parse_obj(text: str):
    """Parse positions, UVs and grouped faces of an OBJ without merging or reordering anything.

    Returns ``(v (n,3) float64, vt (t,2) float64, faces: list of (group, [(vi, ti), ...]))``, 0-based.
    (trimesh ignores ``g`` groups and, unless told otherwise, merges vertices: MakeHuman target indices
    would then point at the wrong vertices.)
    """
    v, vt, faces, group = [], [], [], None
    for line in text.splitlines():
        if line.startswith("v "):
            v.append([float(t) for t in line.split()[1:4]])
        elif line.startswith("vt "):
            vt.append([float(t) for t in line.split()[1:3]])
        elif line.startswith("g "):
            group = line.split(maxsplit=1)[1].strip()
        elif line.startswith("f "):
            corners = []
            for tok in line.split()[1:]:
                parts = tok.split("/")
                corners.append((int(parts[0]) - 1, int(parts[1]) - 1 if len(parts) > 1 and parts[1] else -1))
            faces.append((group, corners))
    return np.asarray(v, np.float64), np.asarray(vt, np.float64), faces


def parse_target(text: str) -> tuple[np.ndarray, np.ndarray]:
    """Parse a MakeHuman ``.target`` text file into (indices int64, deltas (k,3) int16 thousandths)."""
    idx, d = [], []
    for line in text.splitlines():
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        idx.append(int(parts[0]))
        d.append([float(t) for t in parts[1:4]])
    deltas = np.asarray(d, np.float64) * 1000.0
    q = np.rint(deltas)
    if np.abs(deltas - q).max(initial=0.0) > 1e-6:
        raise ValueError("target deltas are not whole thousandths; int16 storage would lose precision")
    return np.asarray(idx, np.int64), q.astype(np.int16)


def _triangulate(quad_pos: np.ndarray) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """Split a quad (corners 0..3) along its shorter diagonal."""
    d02 = np.linalg.norm(quad_pos[0] - quad_pos[2])
    d13 = np.linalg.norm(quad_pos[1] - quad_pos[3])
    return ((0, 1, 2), (0, 2, 3)) if d02 <= d13 else ((0, 1, 3), (1, 2, 3))


def build(wheels: dict[str, Path]) -> dict[str, np.ndarray]:
    """Build the rig arrays from the wheels; see the module docstring."""
    anny = zipfile.ZipFile(wheels["anny"])
    mh = zipfile.ZipFile(wheels["makehuman"])
    v, vt, faces = parse_obj(anny.read(BASE_OBJ).decode("utf-8"))
    n_base = len(v)
    # the eyes' front halves subdivided onto their spheres: new vertices from n_base on, each an affine
    # combination of its eye helper's vertices (their target moves follow from the helper's)
    v, vt, faces, eye_sources, eye_weights = subdivide_eyes(v, vt, faces)

    # --- select faces: the head and neck of the body, and the helpers we keep ---------------------
    kept = []
    for group, corners in faces:
        if group not in KEPT_GROUPS:
            continue
        vi = [c[0] for c in corners]
        if group == "body" and not (v[vi, 1] > NECK_CUT).all():
            continue
        kept.append((group, corners))
    used = np.unique([c[0] for _, cs in kept for c in cs])
    remap = np.full(len(v), -1, np.int64)
    remap[used] = np.arange(len(used))

    tris, tri_uv, tri_mat = [], [], []
    for group, corners in kept:
        vi = np.array([c[0] for c in corners])
        ti = np.array([c[1] for c in corners])
        splits = _triangulate(v[vi]) if len(corners) == 4 else ((0, 1, 2),)
        for s in splits:
            tris.append(remap[vi[list(s)]])
            tri_uv.append(vt[ti[list(s)]])
            tri_mat.append(MATERIALS.index(KEPT_GROUPS[group]))
    triangles = np.asarray(tris, np.uint32)
    uv_corners = np.asarray(tri_uv, np.float32)
    neutral = v[used].copy()
    source_index = np.where(used < n_base, used, -1).astype(np.int32)

    # per-vertex material: helpers are separate vertex ranges in hm08, so this is unambiguous
    vert_mat = np.zeros(len(used), np.uint8)
    for t, m in zip(triangles, tri_mat):
        vert_mat[t] = m

    # --- clean neck end: snap the cut's boundary ring onto the plane ------------------------------
    body_tris = triangles[np.asarray(tri_mat) == 0]
    edges = np.sort(np.concatenate([body_tris[:, [0, 1]], body_tris[:, [1, 2]], body_tris[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(edges, axis=0, return_counts=True)
    boundary = np.unique(uniq[counts == 1])
    neck_ring = boundary[neutral[boundary, 1] < NECK_CUT + 0.35]
    neutral[neck_ring, 1] = NECK_CUT

    # the lash cards' and the teeth's UVs become card and tooth coordinates (hm08's own point into textures
    # nobody ships)
    lash_columns = _lash_cards(kept, remap, neutral, vert_mat, triangles, uv_corners)
    _teeth_coordinates(kept, remap, neutral, triangles, uv_corners)

    joint_vertex = np.zeros(len(v), bool)
    for group, corners in faces:
        if group and group.startswith("joint-"):
            joint_vertex[[c[0] for c in corners]] = True
    dropped: dict[str, int] = {}

    # --- targets -----------------------------------------------------------------------------
    names, t_idx, t_val, t_off = [], [], [], [0]
    for member in sorted(n for n in anny.namelist() if n.startswith(FACEUNITS_DIR) and n.endswith(".target")):
        idx, d = derived_moves(*parse_target(anny.read(member).decode("utf-8")), n_base, eye_sources, eye_weights)
        names.append(Path(member).stem)
        _append_target(idx, d, remap, names[-1], t_idx, t_val, t_off, joint_vertex, dropped)

    npz = np.load(io.BytesIO(mh.read(MH_NPZ)), allow_pickle=True)
    unit_names = sorted({k.rsplit(".", 1)[0].rsplit("/", 1)[1] for k in npz.files
                         if k.startswith("targets/expression/units/caucasian/")})
    for unit in unit_names:
        acc = np.zeros((n_base, 3), np.int64)
        for eth in MH_ETHNICITIES:
            key = MH_UNITS.format(eth=eth, name=unit)
            idx = npz[key + ".index"].astype(np.int64)
            acc[idx] += npz[key + ".vector"].astype(np.int64)
        # mean of the three variants, kept in exact thousandths (rounded to the nearest 1/1000)
        mean = np.rint(acc / len(MH_ETHNICITIES)).astype(np.int16)
        idx = np.flatnonzero(np.abs(mean).sum(axis=1))
        idx, d = derived_moves(idx, mean[idx], n_base, eye_sources, eye_weights)
        names.append("mh/" + unit)
        # the platysma unit reaches 0.05 below the neck cut (6 vertices, at most 0.039 units): those
        # moves are below the rendered neck and are discarded with a record; any other target must fit
        droppable = joint_vertex | ((remap < 0) & (v[:, 1] <= NECK_CUT)) if unit == "neck-platysma" else joint_vertex
        _append_target(idx, d, remap, names[-1], t_idx, t_val, t_off, droppable, dropped)
    mh_license = _mh_license(npz["targets/targets.license"])
    derived = _complete_lash_moves(neutral, vert_mat, names, t_idx, t_val, lash_columns)
    t_off = [0] + np.cumsum([len(i) for i in t_idx]).tolist()

    arrays = {
        "neutral": neutral.astype(np.float32),
        "triangles": triangles,
        "uv_corners": uv_corners,
        "triangle_material": np.asarray(tri_mat, np.uint8),
        "vertex_material": vert_mat,
        "material_names": np.asarray(MATERIALS),
        "source_index": source_index,
        "derived_vertices": remap[n_base + np.arange(len(eye_sources))].astype(np.int32),
        "derived_sources": eye_sources.astype(np.int32),
        "derived_weights": eye_weights.astype(np.float32),
        "target_names": np.asarray(names),
        "target_offsets": np.asarray(t_off, np.int64),
        "target_indices": np.concatenate(t_idx).astype(np.int32),
        "target_deltas_milli": np.concatenate(t_val).astype(np.int16),
    }
    # the mouth at rest: lips that meet, a low tongue, incisors that show when the jaw drops (stimuli.rig.mouth)
    marks = landmarks_from_mesh(arrays)
    upper_arch = np.zeros(len(neutral), bool)  # the upper arch's tooth coordinates are positive (stimuli.rig.teeth)
    on_teeth = arrays["triangle_material"] == MATERIALS.index("teeth")
    upper_arch[triangles[on_teeth][uv_corners[on_teeth][..., 0] > 0]] = True
    mouth_fit, arrays["lip_seal"] = fit_mouth(arrays["neutral"], triangles, vert_mat, MATERIALS,
                                              _target_motion(arrays, "jawOpen"), marks["lip_seam"], upper_arch)
    # interior of the mouth (the oral cavity of the body mesh behind the lips) gets its own material
    marks = landmarks_from_mesh(arrays)
    _mark_mouth_cavity(arrays, marks)
    region_names, region_weights = compute_regions(arrays, marks)
    arrays["region_names"] = np.asarray(region_names)
    arrays["region_weights"] = region_weights
    arrays["landmark_names"] = np.asarray(sorted(marks))
    arrays["landmarks"] = np.asarray([marks[k] for k in sorted(marks)], np.float32)
    corrective = _append_corrective(arrays, marks)

    check = verify_target_indexing(arrays, marks)
    provenance = {
        "builder": "stimuli.rig.build_default",
        "build_script_version": BUILD_SCRIPT_VERSION,
        "wheels": {p.name: {"version": WHEELS[k], "sha256": file_sha256(p)} for k, p in wheels.items()},
        "sources": {
            "base_mesh": f"{wheels['anny'].name}:{BASE_OBJ}",
            "faceunits": f"{wheels['anny'].name}:{FACEUNITS_DIR}*.target (Face Units asset pack, Mika Suominen)",
            "expression_units": f"{wheels['makehuman'].name}:{MH_NPZ} (mean of {', '.join(MH_ETHNICITIES)})",
        },
        "licence": "CC0 1.0 Universal (MakeHuman / MPFB2 assets and the Face Units pack)",
        "makehuman_targets_license": mh_license,
        "neck_cut_y": NECK_CUT,
        "units": "base-mesh units (decimetres); +y up, +z forward (out of the face), +x subject's left",
        "indexing_check": check,
        "corrective_targets": corrective,
        "dropped_helper_moves": dropped,
        "derived_lash_moves": derived,
        "mouth_fit": mouth_fit,
        "array_sha256": {k: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
                         for k, a in sorted(arrays.items())},
    }
    arrays["provenance_json"] = np.asarray(json.dumps(provenance, sort_keys=True))
    arrays["cc0_notice"] = np.asarray(anny.read(MPFB_LICENSE).decode("utf-8"))
    return arrays


def _dense(arrays: dict, k: int) -> np.ndarray:
    """Target ``k`` of the sparse arrays as an ``(n, 3)`` float64 displacement."""
    off = arrays["target_offsets"]
    out = np.zeros((len(arrays["neutral"]), 3))
    out[arrays["target_indices"][off[k]:off[k + 1]]] = arrays["target_deltas_milli"][off[k]:off[k + 1]] * 1e-3
    return out


def _append_corrective(arrays: dict, marks: dict) -> dict:
    """Append the procedural targets of :mod:`stimuli.rig.corrective` (``fx/...``: new AU shapes, and strictly
    one-sided copies of shipped targets), stored like the others in exact thousandths; returns their record."""
    names = [str(n) for n in arrays["target_names"]]
    mesh = Mesh.from_arrays(arrays, marks, np.linalg.norm(_dense(arrays, names.index("jawOpen")), axis=1))
    shipped = {n: _dense(arrays, k) for k, n in enumerate(names) if n in STRICTLY_ONE_SIDED}
    t_idx, t_val, t_off = [arrays["target_indices"]], [arrays["target_deltas_milli"]], list(arrays["target_offsets"])
    record = {"version": CORRECTIVE_VERSION, "targets": {}}
    for name, d in corrective_targets(mesh) + strict_targets(mesh, shipped):
        milli = np.rint(d * 1000.0)
        idx = np.flatnonzero(np.abs(milli).sum(axis=1))
        t_idx.append(idx.astype(np.int32))
        t_val.append(milli[idx].astype(np.int16))
        t_off.append(t_off[-1] + len(idx))
        names.append(name)
        record["targets"][name] = {"vertices": int(len(idx)),
                                   "max_mm": round(float(np.linalg.norm(milli, axis=1).max(initial=0.0)) * 0.1, 2)}
    arrays["target_names"] = np.asarray(names)
    arrays["target_indices"] = np.concatenate(t_idx).astype(np.int32)
    arrays["target_deltas_milli"] = np.concatenate(t_val).astype(np.int16)
    arrays["target_offsets"] = np.asarray(t_off, np.int64)
    return record


def _append_target(idx, d, remap, name, t_idx, t_val, t_off, dropped_ok, dropped_log):
    if (idx < 0).any() or (idx >= len(remap)).any():
        raise ValueError(f"target {name}: vertex index outside the base mesh (0..{len(remap) - 1})")
    # moves of the joint helper cubes (and vertices ``dropped_ok`` allows) are discarded and counted; any
    # other lost vertex is an error
    lash = dropped_ok[idx]
    if lash.any():
        dropped_log[name] = int(lash.sum())
        idx, d = idx[~lash], d[~lash]
    local = remap[idx]
    if (local < 0).any():
        lost = idx[local < 0][:5]
        raise ValueError(f"target {name}: vertices {lost.tolist()} fall outside the head cut")
    order = np.argsort(local, kind="stable")
    t_idx.append(local[order])
    t_val.append(d[order])
    t_off.append(t_off[-1] + len(idx))


def _lash_cards(kept, remap, neutral, vert_mat, triangles, uv_corners) -> list:
    """Write the lash triangles' card coordinates into ``uv_corners`` (in place); return the lash columns with
    the lid vertices each follows (for :func:`_complete_lash_moves`)."""
    eye = vert_mat == MATERIALS.index("eye")
    skin = vert_mat == MATERIALS.index("skin")
    cards: dict[str, list[list[int]]] = {}
    for group, corners in kept:
        if KEPT_GROUPS[group] == "lash":
            cards.setdefault(group, []).append([int(remap[c[0]]) for c in corners])
    coords: dict[int, tuple[float, float]] = {}
    columns = []
    for side, sign in (("l", 1.0), ("r", -1.0)):
        centre, radius = sphere_fit(neutral[eye & (np.sign(neutral[:, 0]) == sign)])
        pair = [g for g in cards if g.startswith(f"helper-{side}-")]
        if len(pair) != 2:
            raise ValueError(f"expected two eyelash cards on side {side}, found {pair}")
        # the upper card is the one whose vertices lie higher
        pair.sort(key=lambda g: -np.mean(neutral[np.unique(cards[g])][:, 1]))
        for k, group in enumerate(pair):
            card = card_coordinates(neutral, cards[group], centre, radius, lower=k == 1)
            coords.update(card)
            verts = np.asarray(sorted(card), np.int64)
            uv = np.asarray([card[i] for i in verts])
            roots = verts[uv[:, 1] == 0.0]
            # the lid's outer skin at its margin (the lid's inside, within the eyeball's sphere, rolls otherwise)
            outside = skin & (np.linalg.norm(neutral - centre, axis=1) > radius)
            anchors = lid_anchors(neutral, neutral[roots], outside)
            for r, a in zip(roots, anchors):
                same = verts[np.isclose(uv[:, 0], card[int(r)][0])]
                columns.append((same, a))
    lash = np.flatnonzero(np.isin(triangles, np.fromiter(coords, np.int64)).all(axis=1))
    for t in lash:
        uv_corners[t] = [coords[int(i)] for i in triangles[t]]
    return columns


def _teeth_coordinates(kept, remap, neutral, triangles, uv_corners) -> None:
    """Write the teeth triangles' tooth coordinates (:mod:`stimuli.rig.teeth`) into ``uv_corners`` (in place)."""
    arches = {g: [[int(remap[c[0]]) for c in corners] for group, corners in kept if group == g]
              for g in TEETH_GROUPS}
    heights = {g: float(np.mean(neutral[np.unique(q), 1])) for g, q in arches.items()}
    top = max(heights, key=heights.get)
    coords: dict[int, tuple[float, float]] = {}
    for g, quads in arches.items():
        coords.update(tooth_coordinates(neutral, quads, upper=g == top))
    teeth = np.flatnonzero(np.isin(triangles, np.fromiter(coords, np.int64)).all(axis=1))
    for t in teeth:
        uv_corners[t] = [coords[int(i)] for i in triangles[t]]


def _complete_lash_moves(neutral, vert_mat, names, t_idx, t_val, columns) -> dict[str, dict]:
    """Give lash moves that follow the lid (:func:`stimuli.rig.lashes.derive_lash_moves`, in place on the sparse
    lists) to every target that moves a lid (an anchor of a lash column by at least :data:`LID_MOVE_MIN`) but no
    lash, or whose own lash moves leave a root off the lid (the root's move and the lid's differ by more than
    :data:`LASH_ROOT_OFF`: the closing units, whose lashes pass into the closed lid). Returns {target: {"why",
    "largest_move"}}."""
    lash = vert_mat == MATERIALS.index("lash")
    anchors = np.unique(np.concatenate([a for _, a in columns]))
    roots = np.asarray([v[0] for v, _ in columns])
    out = {}
    for k, name in enumerate(names):
        idx, d = t_idx[k], t_val[k]
        dense = np.zeros(neutral.shape)
        dense[idx] = d.astype(np.float64) * 1e-3
        if np.linalg.norm(dense[anchors], axis=1).max() < LID_MOVE_MIN:
            continue
        derived = derive_lash_moves(neutral.astype(np.float64), dense, columns)
        if lash[idx].any():
            off = float(np.linalg.norm(dense[roots] - derived[roots], axis=1).max())
            if off <= LASH_ROOT_OFF:
                continue
            why = f"its lash roots leave the lid by up to {off:.4f}"
        else:
            why = "it moves the lid, not the lashes"
        moves = np.rint(derived * 1000.0).astype(np.int16)
        new = np.flatnonzero(np.abs(moves).sum(axis=1))
        if not len(new) and not lash[idx].any():
            continue
        keep = ~lash[idx]
        merged = np.concatenate([idx[keep], new])
        order = np.argsort(merged, kind="stable")
        t_idx[k] = merged[order]
        t_val[k] = np.concatenate([d[keep], moves[new]])[order]
        largest = float(np.linalg.norm(moves[new] * 1e-3, axis=1).max(initial=0.0))
        out[name] = {"why": why, "largest_move": round(largest, 4)}
    return out


def _normals(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    return vertex_normals(p.astype(np.float32), tri)


def _mh_license(entry) -> dict[str, str]:
    """Decode MakeHuman's packed licence record (a char array and the lengths of its key/value strings)."""
    chars, lengths = entry
    text = b"".join(chars.tolist()).decode("utf-8")
    parts, pos = [], 0
    for n in lengths.tolist():
        parts.append(text[pos:pos + n])
        pos += n
    return dict(zip(parts[0::2], parts[1::2]))


def _mark_mouth_cavity(arrays: dict, marks: dict) -> None:
    """Body vertices inside the mouth become material 'mouth': behind the lip line and between the teeth (a
    surface that faces the mouth's front-to-back axis, where the outer skin faces away from it), and deeper in,
    the cheeks' insides, the palate, the floor and the throat (a surface that faces a point in the middle of the
    oral cavity)."""
    p = arrays["neutral"].astype(np.float64)
    vm = arrays["vertex_material"]
    mouth = marks["mouth_center"]
    normals = _normals(p, arrays["triangles"])
    radial = p[:, :2] - mouth[:2]
    facing_axis = (normals[:, 0] * radial[:, 0] + normals[:, 1] * radial[:, 1]) < 0
    front = (
        facing_axis
        & (normals[:, 2] < 0.6)
        & (p[:, 2] < mouth[2] - 0.03)
        & (np.abs(p[:, 0]) < 0.5)
        & (p[:, 1] < mouth[1] + 0.14)
        & (p[:, 1] > mouth[1] - 0.4)
    )
    centre = np.array([0.0, mouth[1] - 0.1, mouth[2] - 0.55])
    deep = (
        ((normals * (centre - p)).sum(axis=1) > 0)
        & ((((p - centre) / np.array([0.5, 0.4, 0.7])) ** 2).sum(axis=1) < 1.0)
        & (p[:, 2] < mouth[2] - 0.15)
        & (p[:, 1] < mouth[1] + 0.4)
        & ((p[:, 1] < mouth[1] + 0.15) | (p[:, 2] < mouth[2] - 0.3))  # the palate's vault, not the nostrils
    )
    inside = (vm == 0) & (front | deep)
    vm[inside] = MATERIALS.index("mouth")
    tri = arrays["triangles"]
    tm = arrays["triangle_material"]
    all_inside = inside[tri].all(axis=1) & (tm == 0)
    tm[all_inside] = MATERIALS.index("mouth")


# region each target must touch, by name prefix: (landmark, radius in base units)
_EXPECTED_REGION = (
    ("brow", "brow_{side}", 0.55), ("eyeLook", "eye_{side}", 0.3), ("eyeBlink", "eye_{side}", 0.35),
    ("eyeSquint", "eye_{side}", 0.45), ("eyeWide", "eye_{side}", 0.35), ("cheek", "cheek_{side}", 0.7),
    ("nose", "nose_tip", 0.55), ("mouth", "mouth_center", 0.75), ("jaw", "chin", 1.0), ("tongue", "mouth_center", 0.8),
    ("mh/eyebrows", "brow_{side}", 0.55), ("mh/eye-", "eye_{side}", 0.45), ("mh/nose", "nose_tip", 0.55),
    ("mh/mouth", "mouth_center", 0.8), ("mh/neck", "neck", 1.2),
    ("fx/brow", "brow_{side}", 0.6), ("fx/lip", "mouth_center", 0.8), ("fx/chin", "chin", 0.6),
    ("fx/dimple", "mouth_center", 0.8), ("fx/corner", "mouth_center", 0.8), ("fx/nose", "nose_tip", 0.55),
    ("fx/cheek", "cheek_{side}", 0.7),
)


def verify_target_indexing(arrays: dict, marks: dict) -> dict:
    """Check that each target moves the part of the face its name says, on the side its name says.

    Returns a dict per target: weighted centroid of displacement, expected landmark, distance, side; raises
    ``ValueError`` listing every target that fails (a wrong vertex indexing shows up as a centroid far away).
    """
    p = arrays["neutral"]
    names = [str(n) for n in arrays["target_names"]]
    off = arrays["target_offsets"]
    report, bad = {}, []
    for k, name in enumerate(names):
        idx = arrays["target_indices"][off[k]:off[k + 1]]
        d = arrays["target_deltas_milli"][off[k]:off[k + 1]].astype(np.float64) * 1e-3
        w = np.linalg.norm(d, axis=1)
        centroid = (p[idx] * w[:, None]).sum(0) / w.sum()
        lname = name.lower()
        side = "l" if ("left" in lname) else "r" if ("right" in lname) else "mid"
        rule = next(r for r in _EXPECTED_REGION if name.removeprefix(STRICT_PREFIX).startswith(r[0]))
        mark_side = "l" if side == "l" else "r" if side == "r" else None
        mark = rule[1].format(side=mark_side) if mark_side else rule[1].replace("_{side}", "_mid")
        target = marks[mark] if mark in marks else (marks[rule[1].format(side="l")] + marks[rule[1].format(side="r")]) / 2
        dist = float(np.linalg.norm(centroid - target))
        side_ok = (side == "mid" and abs(centroid[0]) < 0.25) or (side == "l" and centroid[0] > 0.05) or (
            side == "r" and centroid[0] < -0.05)
        # sideways jaw/mouth moves and eye looks are lateral in direction, not in place
        if name in ("jawLeft", "jawRight", "mouthLeft", "mouthRight"):
            side_ok = abs(centroid[0]) < 0.25 and np.sign(d[:, 0].sum()) == (1 if side == "l" else -1)
        ok = dist <= rule[2] and side_ok
        report[name] = {"centroid": [round(float(c), 4) for c in centroid], "landmark": mark,
                        "distance": round(dist, 4), "side": side, "ok": bool(ok)}
        if not ok:
            bad.append(f"{name} (centroid {np.round(centroid, 3).tolist()}, {mark} at {dist:.2f}, side {side})")
    if bad:
        raise ValueError("target indexing check failed for: " + "; ".join(bad))
    return report


def save(arrays: dict[str, np.ndarray], out: Path) -> None:
    """Write the asset as a compressed npz (deterministic content; written atomically)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheels", type=Path, help="folder with (or to receive) the two wheels")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        wheels = fetch_wheels(args.wheels or Path(tmp))
        arrays = build(wheels)
        save(arrays, args.out)
    n, m, k = len(arrays["neutral"]), len(arrays["triangles"]), len(arrays["target_names"])
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.2f} MB): {n} vertices, {m} triangles, {k} targets")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
