"""Where someone else's face becomes a facsim rig: an OBJ folder or a glTF file, checked, in rig conventions.

Sources (:func:`import_rig`):

* **an OBJ folder**: ``neutral.obj`` (the neutral face) and one ``<targetName>.obj`` per shape target, each
  with the neutral's vertices in the same order and the same faces (the target's name is the file name
  without ``.obj``, e.g. ``jawOpen.obj``). Polygons are split into triangles (quads along the shorter
  diagonal); ``vt`` texture coordinates are kept; ``usemtl``/``g``/``o`` names give materials (below).
  Other files in the folder are ignored.
* **a .glb or .gltf file** with morph targets (:func:`stimuli.rig.gltf.read_gltf`); the target names come from
  ``mesh.extras.targetNames``. Vertices split at UV or normal seams are joined again where their position
  and every target's delta agree. A file written by ``facsim rig export`` comes back whole: the same
  neutral, triangles (in order), per-corner UVs, target deltas, materials, regions, landmarks and AU mapping.

Checks, each failing with a :class:`~stimuli.errors.RigError` that names the file and says what to fix:

* the neutral exists; every target has the neutral's vertex count (the message gives both counts) and faces;
* no NaN or infinite coordinate (file, count, first vertex);
* **scale**: the head's height (its y extent) says the unit: 1.2-6 is decimetres (the rig unit), 0.12-0.6
  metres, 12-60 centimetres, 120-600 millimetres; the last three are rescaled to decimetres with a warning,
  anything else is refused;
* **orientation** (+y up, the face toward +z, +x the subject's left): from the targets the AU mapping puts
  on the eyes and the mouth, the eyes must lie above the mouth (+y), the mouth in front of the head's centre
  (+z), and ``...Left`` targets at +x of ``...Right`` ones; the error names the axis found and the rotation
  that fixes it. A head off the x = 0 midline is moved onto it (a warning).

Target names: ARKit-52 names (:data:`~stimuli.facs.mapping.ARKIT52_TARGETS`) map to AUs through
``stimuli/facs/data/arkit52.toml``, stored in the rig; other names need ``mapping`` (a TOML mapping file whose
every target the rig must have). :func:`mapping_template` writes a starting file listing the rig's targets
and every AU.

Defaults for what a source lacks, each with a warning: materials from part names (a facsim material name
``skin``/``eye``/``teeth``/``tongue``/``mouth`` as it is; else containing ``eye``/``iris``/
``cornea``/``sclera`` -> eye, ``teeth``/``tooth`` -> teeth, ``tongue`` -> tongue, else skin); landmarks (eye
centres, brows, nose tip, mouth, chin, cheeks, head top, neck) from the eye parts or the eye targets'
motion, the mouth targets' motion and the front-most surface points; regions computed from those
landmarks as for the default head (:func:`stimuli.rig.regions.compute_regions`), else one whole-mesh
``face`` region. Target deltas are stored, like the default rig's, in thousandths of a rig unit
(0.1 mm; rounding moves a vertex by at most 0.05 mm).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import FACSError, OutputError, RigError
from ..facs.au_table import AU_TABLE
from ..facs.mapping import ARKIT52_TARGETS, AUMapping, target_side
from ..output.files import file_sha256
from ..versions import facsim_version
from .build_default import MATERIALS, _triangulate, save
from .eyeballs import sphere_fit
from .facerig import FaceRig
from .gltf import read_gltf
from .regions import compute_regions

__all__ = ["IMPORTER_VERSION", "ImportedRig", "import_rig", "read_source", "mapping_template", "save_rig"]

IMPORTER_VERSION = "1.0.0"
NEUTRAL_FILE = "neutral.obj"

# head height (y extent) in each unit -> factor to decimetres; the ranges do not overlap
_UNITS = (("decimetres", 1.2, 6.0, 1.0), ("metres", 0.12, 0.6, 10.0), ("centimetres", 12.0, 60.0, 0.1),
          ("millimetres", 120.0, 600.0, 0.01))
_MATERIAL_WORDS = (("eye", ("eye", "iris", "cornea", "sclera", "pupil")), ("teeth", ("teeth", "tooth")),
                   ("tongue", ("tongue",)))
# AU codes whose shapes sit on the eyes and on the mouth (for the orientation check and the landmarks)
_EYE_CODES = (43, 45, 5, 7, 41, 42)
_MOUTH_CODES = (12, 26, 27, 25, 15, 20, 22, 18, 24, 28)
_JAW_CODES = (26, 27)  # on the mouth, but their largest motion is the chin's: not used to place the lips


@dataclass
class _Source:
    """What a reader found, before any check: positions ``(n, 3) float64``, ``triangles (m, 3) int64``,
    ``uv_corners (m, 3, 2)`` or None, ``deltas (K, n, 3) float64``, part names per triangle."""

    path: Path
    kind: str
    positions: np.ndarray
    triangles: np.ndarray
    uv_corners: np.ndarray | None
    target_names: tuple[str, ...]
    deltas: np.ndarray
    triangle_part: np.ndarray
    part_names: tuple[str, ...]
    files: dict = field(default_factory=dict)  # name -> sha256 of every file read
    facsim: dict = field(default_factory=dict)
    facsim_arrays: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


@dataclass
class ImportedRig:
    """The result of :func:`import_rig`: the rig's arrays (the ``.npz`` layout), the rig, and the warnings."""

    arrays: dict
    rig: FaceRig
    warnings: list[str]


# ------------------------------------------------------------------------------------------------ OBJ folder


def _read_obj(path: Path) -> tuple[np.ndarray, list, np.ndarray, list[str]]:
    """``(v (n,3) float64, faces [(part, [(vi, ti), ...])], vt (t,2) float64, part names)``, 0-based."""
    v, vt, faces = [], [], []
    part, parts = "", [""]
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise RigError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    for number, line in enumerate(text.splitlines(), 1):
        tok = line.split()
        if not tok:
            continue
        try:
            if tok[0] == "v":
                v.append([float(t) for t in tok[1:4]])
            elif tok[0] == "vt":
                vt.append([float(t) for t in tok[1:3]])
            elif tok[0] in ("usemtl", "g", "o") and len(tok) > 1:
                # usemtl names a material, g/o an object: the latest one names the part
                part = " ".join(tok[1:])
                if part not in parts:
                    parts.append(part)
            elif tok[0] == "f":
                corners = []
                for c in tok[1:]:
                    bits = c.split("/")
                    vi = int(bits[0])
                    ti = int(bits[1]) if len(bits) > 1 and bits[1] else 0
                    # OBJ indices are 1-based, negative ones count back from the latest; no texture index -> -1
                    corners.append((vi - 1 if vi > 0 else len(v) + vi,
                                    ti - 1 if ti > 0 else (len(vt) + ti if ti else -1)))
                if len(corners) < 3:
                    raise ValueError("a face needs 3 or more corners")
                faces.append((parts.index(part), corners))
        except (ValueError, IndexError) as exc:
            raise RigError(f"{path}: line {number} cannot be read ({exc}): {line.strip()[:60]!r}") from None
    if not v:
        raise RigError(f"{path}: no vertices ('v' lines)")
    pos = np.asarray(v, np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise RigError(f"{path}: every 'v' line needs x y z")
    return pos, faces, np.asarray(vt, np.float64).reshape(-1, 2), parts


def _check_finite(path, what: str, arr: np.ndarray) -> None:
    bad = ~np.isfinite(arr).all(axis=-1)
    if bad.any():
        raise RigError(f"{path}: {int(bad.sum())} {what} hold NaN or infinite coordinates "
                       f"(first: vertex {int(np.flatnonzero(bad)[0])})")


def _read_obj_folder(folder: Path) -> _Source:
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".obj" and not p.name.startswith("."))
    neutral = next((p for p in files if p.name.lower() == NEUTRAL_FILE), None)
    if neutral is None:
        found = ", ".join(p.name for p in files[:8]) or "no .obj files"
        raise RigError(f"{folder}: no {NEUTRAL_FILE} (the neutral face) in the folder (found: {found}); an OBJ rig "
                       f"is {NEUTRAL_FILE} plus one <targetName>.obj per shape target")
    pos, faces, vt, parts = _read_obj(neutral)
    _check_finite(neutral, "vertices", pos)
    n = len(pos)
    for _, corners in faces:
        bad = [vi for vi, _ in corners if not 0 <= vi < n]
        if bad:
            raise RigError(f"{neutral}: a face uses vertex {bad[0] + 1}, but the file has {n} vertices")
    tris, uvc, part = [], [], []
    has_uv = bool(len(vt)) and all(ti >= 0 for _, cs in faces for _, ti in cs)
    for p_index, corners in faces:
        vi = np.array([c[0] for c in corners])
        ti = np.array([c[1] for c in corners])
        if len(corners) == 4:
            splits = _triangulate(pos[vi])
        else:  # a fan (faces of more than 4 corners are rare in face meshes)
            splits = tuple((0, k, k + 1) for k in range(1, len(corners) - 1))
        for s in splits:
            tris.append(vi[list(s)])
            uvc.append(vt[ti[list(s)]] if has_uv else np.zeros((3, 2)))
            part.append(p_index)
    targets = [p for p in files if p is not neutral]
    if not targets:
        raise RigError(f"{folder}: {NEUTRAL_FILE} is the only .obj file; add one <targetName>.obj per shape target")
    reference = [[c[0] for c in cs] for _, cs in faces]
    deltas = np.zeros((len(targets), n, 3))
    shas = {neutral.name: file_sha256(neutral)}
    for k, path in enumerate(targets):
        tpos, tfaces, _, _ = _read_obj(path)
        if len(tpos) != n:
            diff = len(tpos) - n
            raise RigError(f"{path}: {len(tpos)} vertices, but {NEUTRAL_FILE} has {n} ({abs(diff)} "
                           f"{'more' if diff > 0 else 'fewer'}); every target must be the neutral mesh with moved "
                           "vertices, in the same order")
        _check_finite(path, "vertices", tpos)
        if len(tfaces) != len(faces):
            raise RigError(f"{path}: {len(tfaces)} faces, but {NEUTRAL_FILE} has {len(faces)}; the topology must be "
                           "the same")
        for i, (_, cs) in enumerate(tfaces):
            if [c[0] for c in cs] != reference[i]:
                raise RigError(f"{path}: face {i + 1} uses vertices {[c[0] + 1 for c in cs]}, {NEUTRAL_FILE} "
                               f"{[v + 1 for v in reference[i]]}; the topology must be the same")
        deltas[k] = tpos - pos
        shas[path.name] = file_sha256(path)
    notes = [] if has_uv else [f"{neutral.name} has no texture coordinates on every face: UVs are set to 0"]
    return _Source(folder, "obj-folder", pos, np.asarray(tris, np.int64).reshape(-1, 3),
                   np.asarray(uvc, np.float32).reshape(-1, 3, 2), tuple(p.stem for p in targets), deltas,
                   np.asarray(part, np.int64), tuple(parts), files=shas, notes=notes)


# ------------------------------------------------------------------------------------------------ glTF


def _read_gltf_file(path: Path) -> _Source:
    g = read_gltf(path)
    if not g.target_names:
        raise RigError(f"{path}: the mesh has no morph targets (shape keys); export them with the mesh")
    tri_gl = g.triangles
    uv_corners = g.uv[tri_gl].astype(np.float32) if g.uv is not None else None
    notes = [] if g.uv is not None else [f"{path.name} has no TEXCOORD_0: UVs are set to 0"]
    if g.facsim_vertex is not None:
        vmap = g.facsim_vertex
        n = int(vmap.max()) + 1
        pos = np.zeros((n, 3), np.float64)
        pos[vmap] = g.positions
        deltas = np.zeros((len(g.target_names), n, 3))
        deltas[:, vmap] = g.deltas
        # every copy of a split vertex must agree (else the file was edited after facsim wrote it)
        if not (np.array_equal(pos[vmap], g.positions) and np.array_equal(deltas[:, vmap], g.deltas)):
            raise RigError(f"{path}: the copies of a vertex split at a UV seam ({'_FACSIM_VERTEX'}) disagree; "
                           "the file was edited after facsim wrote it: delete the _FACSIM_VERTEX attribute")
        tris = vmap[tri_gl]
        if "triangle_order" in g.facsim_arrays and len(g.facsim_arrays["triangle_order"]) == len(tris):
            order = g.facsim_arrays["triangle_order"].astype(np.int64)
            if np.array_equal(np.sort(order), np.arange(len(order))):
                restored = np.empty_like(tris)
                restored[order] = tris
                tris = restored
                if uv_corners is not None:
                    uvr = np.empty_like(uv_corners)
                    uvr[order] = uv_corners
                    uv_corners = uvr
                tri_part = np.empty_like(g.triangle_material)
                tri_part[order] = g.triangle_material
            else:
                tri_part = g.triangle_material
        else:
            tri_part = g.triangle_material
    else:
        # weld the copies tools make at UV and normal seams: same position and same delta in every target
        rows = np.concatenate([g.positions, g.deltas.transpose(1, 0, 2).reshape(len(g.positions), -1)], axis=1)
        uniq, first, inverse = np.unique(rows, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1)
        # keep the file's vertex order (by first appearance)
        rank = np.argsort(np.argsort(first))
        new = rank[inverse]
        n = len(uniq)
        pos = np.zeros((n, 3))
        pos[new] = g.positions
        deltas = np.zeros((len(g.target_names), n, 3))
        deltas[:, new] = g.deltas
        tris = new[tri_gl]
        tri_part = g.triangle_material
        if n < len(g.positions):
            notes.append(f"{len(g.positions) - n} vertices split at UV or normal seams were joined again")
    facsim = g.facsim
    if g.facsim_vertex is None and facsim:
        # another tool kept facsim's extras but not its vertex map: only the AU mapping still fits the mesh
        notes.append("extras.facsim without the _FACSIM_VERTEX attribute: only its AU mapping is used")
        facsim = {"au_mapping_toml": facsim.get("au_mapping_toml", "")}
    return _Source(path, "gltf", pos, tris.astype(np.int64), uv_corners, tuple(g.target_names), deltas,
                   tri_part.astype(np.int64), tuple(g.material_names), files={path.name: file_sha256(path)},
                   facsim=facsim, facsim_arrays=g.facsim_arrays, notes=notes)


def read_source(path: "str | os.PathLike") -> _Source:
    """Read an OBJ folder or a glTF file (no checks beyond the file format and topology)."""
    p = Path(path)
    if p.is_dir():
        return _read_obj_folder(p)
    if not p.exists():
        raise RigError(f"{p}: no such file or folder (give an OBJ folder, a .glb or a .gltf file)")
    if p.suffix.lower() in (".glb", ".gltf"):
        return _read_gltf_file(p)
    if p.suffix.lower() == ".obj":
        raise RigError(f"{p}: a single OBJ holds no shape targets; give the folder holding {NEUTRAL_FILE} and one "
                       "<targetName>.obj per target")
    raise RigError(f"{p}: unsupported rig source {p.suffix or '(no extension)'!r}; give an OBJ folder, .glb or .gltf")


# ------------------------------------------------------------------------------------------------ checks


def _clean_topology(src: _Source, warnings: list[str]) -> None:
    tri = src.triangles
    degenerate = (tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2])
    if degenerate.any():
        warnings.append(f"{int(degenerate.sum())} degenerate triangles (a repeated vertex) were dropped")
        keep = ~degenerate
        src.triangles, src.triangle_part = tri[keep], src.triangle_part[keep]
        if src.uv_corners is not None:
            src.uv_corners = src.uv_corners[keep]
    if not len(src.triangles):
        raise RigError(f"{src.path}: the mesh has no triangles")
    used = np.zeros(len(src.positions), bool)
    used[src.triangles.ravel()] = True
    if not used.all():
        if src.facsim:
            raise RigError(f"{src.path}: {int((~used).sum())} vertices are in no triangle")
        warnings.append(f"{int((~used).sum())} vertices in no triangle were dropped")
        remap = np.cumsum(used) - 1
        src.positions, src.deltas = src.positions[used], src.deltas[:, used]
        src.triangles = remap[src.triangles]


def _unit_factor(src: _Source, warnings: list[str]) -> tuple[str, float]:
    height = float(np.ptp(src.positions[:, 1]))
    for unit, lo, hi, factor in _UNITS:
        if lo <= height <= hi:
            if factor != 1.0:
                warnings.append(f"the head is {height:.4g} units tall, so the units look like {unit}: rescaled by "
                                f"{factor:g} to decimetres (the rig unit)")
            return unit, factor
    raise RigError(
        f"{src.path}: the head is {height:.4g} units tall (its y extent), which fits no unit facsim accepts "
        "(a head with neck is about 2-3 dm: 1.2-6 dm, 0.12-0.6 m, 12-60 cm or 120-600 mm); scale the model to "
        "life size in one of those units (or check that +y is up)")


def _motion(deltas: np.ndarray, idx: list[int]) -> np.ndarray:
    """Per-vertex displacement length summed over the targets ``idx``."""
    if not idx:
        return np.zeros(deltas.shape[1])
    return np.linalg.norm(deltas[idx], axis=2).sum(axis=0)


def _centroid(p: np.ndarray, w: np.ndarray) -> np.ndarray | None:
    if w.sum() <= 0:
        return None
    # the most-moved vertices only: a target's long faint tail would pull the centroid toward the head's centre
    w = np.where(w >= 0.25 * w.max(), w, 0.0)
    return (p * w[:, None]).sum(0) / w.sum()


def _groups(mapping, names: tuple[str, ...]) -> dict[str, list[int]]:
    """Target indices the mapping puts on the eyes, the mouth, and on each side."""
    out = {"eyes": set(), "mouth": set(), "lips": set(), "left": set(), "right": set()}
    for code in mapping.supported_codes():
        e = mapping.entry(code)
        if e.pose is not None:
            continue
        group = "eyes" if code in _EYE_CODES else "mouth" if code in _MOUTH_CODES else None
        if group:
            out[group].update(t for t, _ in e.both)
        if group == "mouth" and code not in _JAW_CODES:
            out["lips"].update(t for t, _ in e.both)
        # gaze (61-66) and jaw-sideways (30) codes move toward a side, they do not act on one
        if e.left is not None and code < 61 and code != 30:
            out["left"].update(t for t, _ in e.left)
            out["right"].update(t for t, _ in e.right or ())
    return {k: sorted(names.index(t) for t in v if t in names) for k, v in out.items()}


def _axis(v: np.ndarray) -> str:
    i = int(np.argmax(np.abs(v)))
    return ("+" if v[i] > 0 else "-") + "xyz"[i]


_UP_FIX = {"+z": "rotate it -90 degrees about x (the file is z-up; in Blender export with 'Y up')",
           "-z": "rotate it +90 degrees about x", "-y": "rotate it 180 degrees about z (it is upside down)",
           "+x": "rotate it +90 degrees about z", "-x": "rotate it -90 degrees about z"}
_FRONT_FIX = {"-z": "turn it 180 degrees about y", "+x": "turn it -90 degrees about y",
              "-x": "turn it +90 degrees about y"}


def _check_orientation(src: _Source, p: np.ndarray, groups: dict, warnings: list[str]) -> None:
    eyes = _centroid(p, _motion(src.deltas, groups["eyes"]))
    mouth = _centroid(p, _motion(src.deltas, groups["mouth"]))
    if eyes is None or mouth is None:
        warnings.append("orientation not checked: the AU mapping puts no moving target on the eyes or on the mouth "
                        "(the rig must be +y up with the face toward +z)")
        return
    up = _axis(eyes - mouth)
    if up != "+y":
        raise RigError(f"{src.path}: the eyes lie toward {up} of the mouth (from the eye and mouth targets), but a "
                       f"rig is +y up; {_UP_FIX.get(up, '')}, face toward +z")
    centre = (p.min(0) + p.max(0)) / 2
    ahead = (mouth - centre) * np.array([1.0, 0.0, 1.0])
    front = _axis(ahead)
    if front != "+z":
        raise RigError(f"{src.path}: the face looks toward {front} (the mouth targets move vertices on that side of "
                       f"the head), but a rig's face looks toward +z; {_FRONT_FIX.get(front, '')}")
    left = _centroid(p, _motion(src.deltas, groups["left"]))
    right = _centroid(p, _motion(src.deltas, groups["right"]))
    if left is not None and right is not None and left[0] <= right[0]:
        raise RigError(f"{src.path}: the targets of the subject's left side (e.g. "
                       f"{src.target_names[groups['left'][0]]}) move the -x side, but +x is the subject's left; the "
                       "mesh is mirrored (scale x by -1) or its Left and Right target names are swapped")


# ------------------------------------------------------------------------------------------------ mapping


def _arkit_text() -> str:
    return resources.files("stimuli.facs").joinpath("data", "arkit52.toml").read_text(encoding="utf-8")


def _choose_mapping(src: _Source, mapping, warnings: list[str]) -> tuple[str, object]:
    """The mapping text to store in the rig (``""`` when a shipped mapping covers it) and the mapping."""
    names = src.target_names
    if mapping is not None:
        path = Path(mapping)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise RigError(f"{path}: cannot read the AU mapping ({exc.strerror or exc})") from exc
        try:
            m = AUMapping.from_toml(text, origin=str(path)).for_targets(names)
        except FACSError as exc:
            raise RigError(f"{path}: the AU mapping does not fit the rig {src.path.name}: {exc}") from exc
        if not m.supported_codes():
            warnings.append(f"the AU mapping {path.name} supports no AU yet (fill in its entries)")
        return text, m
    stored = src.facsim.get("au_mapping_toml", "") if src.facsim else ""
    if isinstance(stored, str) and stored:
        origin = f"{src.path} extras.facsim.au_mapping_toml"
        return stored, AUMapping.from_toml(stored, origin=origin).for_targets(names)
    hm08 = AUMapping.default()
    if hm08.targets() <= set(names):
        return "", hm08
    unknown = [n for n in names if n not in ARKIT52_TARGETS]
    if unknown:
        shown = ", ".join(unknown[:15]) + (f" and {len(unknown) - 15} more" if len(unknown) > 15 else "")
        raise RigError(
            f"{src.path}: {len(unknown)} target name(s) are not ARKit-52 names, so facsim cannot tell which AUs they "
            f"show: {shown}. Write a mapping template with 'facsim rig import {src.path} --write-mapping-template "
            f"MAP.toml', fill it in, and import with '--mapping MAP.toml'")
    text = _arkit_text()
    m = AUMapping.from_toml(text, origin="arkit52.toml").for_targets(names)
    missing = sorted(set(ARKIT52_TARGETS) - set(names))
    warnings.append(f"ARKit-52 target names: AUs mapped with arkit52.toml ({len(names)} of 52 shapes"
                    + (f"; the AUs needing the {len(missing)} missing shapes are unsupported" if missing else "")
                    + f"; supported AUs: {', '.join(map(str, m.supported_codes()))})")
    return text, m


def mapping_template(path: "str | os.PathLike") -> str:
    """The text of a mapping file for the rig source at ``path``: the rig's target names and every AU.

    Entries whose ARKit shapes the rig has are filled in from ``arkit52.toml``; head codes 51-58 are poses;
    every other AU is ``unsupported = "not mapped yet"`` with empty ``both``/``left``/``right`` tables in
    comments, to fill in (a filled entry drops its ``unsupported`` line).
    """
    src = read_source(path)
    names = src.target_names
    arkit = AUMapping.from_toml(_arkit_text(), origin="arkit52.toml").for_targets(names)
    lines = [
        f"# AU mapping for the rig {Path(path).name}: fill in the shapes of each AU, then import with",
        f"#   facsim rig import {path} --mapping THIS_FILE.toml -o RIG.npz",
        "# Format: stimuli/facs/mapping.py (module docstring). Per AU give 'both' (a bilateral AU), and 'left' and",
        "# 'right' (L/R, the SUBJECT's left and right) as { targetName = coefficient in (0, 1] }, or leave it",
        "# 'unsupported' with the reason. Entries filled from arkit52.toml say so.",
        "#",
        f"# The rig's {len(names)} targets (side read from the name):",
    ]
    for n in names:
        lines.append(f"#   {n!r}: {({'L': 'left', 'R': 'right'}).get(target_side(n) or '', 'midline')}")
    lines += ["", "schema = 1", f'name = "{Path(path).stem}"', 'description = "AU mapping written by facsim rig import '
              '--write-mapping-template"', "", "[sources]",
              'author = "The rig author\'s notes on what each target does (replace with a citation)."']

    def table(shapes) -> str:
        return "{ " + ", ".join(f"{json.dumps(t)} = {c:g}" for t, c in shapes) + " }"

    for code, unit in AU_TABLE.items():
        lines += ["", f"[au.{code}]", f"name = {json.dumps(unit.name)}"]
        e = arkit._entries.get(code)
        if e is not None and e.supported:
            if e.pose is not None:
                lines.append(f"pose = {{ axis = {json.dumps(e.pose[0])}, amount = {e.pose[1]:g} }}")
            else:
                if e.left is not None:
                    lines += [f"left = {table(e.left)}", f"right = {table(e.right or ())}"]
                    if unit.laterality != "required" and e.both:
                        lines.append(f"both = {table(e.both)}")
                else:
                    lines.append(f"both = {table(e.both)}")
                if e.approximation:
                    lines.append(f"approximation = {json.dumps(e.approximation)}")
                if e.unilateral_approximation:
                    lines.append(f"unilateral_approximation = {json.dumps(e.unilateral_approximation)}")
            lines += ['sources = ["author"]', 'decision = "Filled from arkit52.toml (ARKit shapes of the same name)."']
            continue
        if unit.kind == "head":
            lines.append("# pose = { axis = \"yaw\" | \"pitch\" | \"roll\" | \"forward\", amount = ... }")
        else:
            if unit.laterality != "required":
                lines.append("# both = { }")
            if unit.lateral:
                lines += ["# left = { }", "# right = { }"]
        lines.append('unsupported = "not mapped yet"')
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------------ defaults


def _materials(src: _Source, n: int, warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    part_material = []
    for name in src.part_names:
        low = name.strip().lower()
        found = low if low in MATERIALS else next(
            (mat for mat, words in _MATERIAL_WORDS if any(w in low for w in words)), "skin")
        part_material.append(MATERIALS.index(found))
    tri_mat = np.asarray(part_material, np.uint8)[src.triangle_part]
    vert_mat = np.zeros(n, np.uint8)
    vert_mat[src.triangles.ravel()] = np.repeat(tri_mat, 3)
    used = sorted({MATERIALS[i] for i in np.unique(tri_mat)})
    if used == ["skin"]:
        warnings.append("materials: no part is named for the eyes, teeth or tongue (eye*, iris, cornea, sclera, "
                        "teeth, tooth, tongue), so the whole mesh is shaded as skin")
    else:
        warnings.append(f"materials from part names: {', '.join(used)}")
    return tri_mat, vert_mat


def _front_point(p: np.ndarray, mask: np.ndarray, x: float, y: float, r: float = 0.06) -> np.ndarray:
    """The most forward vertex of ``mask`` near (x, y) in the frontal view (the nearest ones if none is within r)."""
    idx = np.flatnonzero(mask)
    d = np.hypot(p[idx, 0] - x, p[idx, 1] - y)
    near = idx[d <= max(r, float(d.min()) + 0.02)]
    return p[near[np.argmax(p[near, 2])]].copy()


def _landmarks(p: np.ndarray, deltas: np.ndarray, groups: dict, vert_mat: np.ndarray,
               warnings: list[str]) -> dict[str, np.ndarray]:
    skin = vert_mat == MATERIALS.index("skin")
    eye_mat = vert_mat == MATERIALS.index("eye")
    m: dict[str, np.ndarray] = {}
    how = []
    if (eye_mat & (p[:, 0] > 0)).any() and (eye_mat & (p[:, 0] < 0)).any():
        m["eye_l"], m["eye_r"] = sphere_fit(p[eye_mat & (p[:, 0] > 0)])[0], sphere_fit(p[eye_mat & (p[:, 0] < 0)])[0]
        how.append("eyes from the eye parts")
    else:
        w = _motion(deltas, groups["eyes"])
        left = _centroid(p, np.where(p[:, 0] > 0, w, 0.0))
        right = _centroid(p, np.where(p[:, 0] < 0, w, 0.0))
        if left is not None and right is not None:
            m["eye_l"], m["eye_r"] = left, right
            how.append("eyes from the eye targets' motion")
    mouth = _centroid(p, _motion(deltas, groups["lips"] or groups["mouth"]))
    top = p[np.argmax(np.where(skin, p[:, 1], -np.inf))]
    front = p[np.argmax(np.where(skin, p[:, 2], -np.inf))]
    if "eye_l" not in m:
        # proportions of the default head, from the most forward point (the nose tip): eyes 0.375 dm above it,
        # 0.31 dm either side of the midline, 0.44 dm behind it
        base = front if mouth is None else np.array([0.0, mouth[1] + 0.23, front[2]])
        m["eye_l"] = base + np.array([0.31, 0.375, -0.44])
        m["eye_r"] = base + np.array([-0.31, 0.375, -0.44])
        how.append("eyes guessed from the nose tip (default-head proportions)")
    m["eye_mid"] = (m["eye_l"] + m["eye_r"]) / 2
    ey = m["eye_mid"][1]
    mouth_y = float(mouth[1]) if mouth is not None else ey - 0.6
    how.append("mouth from the mouth targets' motion" if mouth is not None else "mouth guessed below the eyes")
    mid = skin & (np.abs(p[:, 0]) < 0.06)
    if not mid.any():
        mid = skin & (np.abs(p[:, 0]) <= np.abs(p[skin, 0]).min() + 0.06)
    band = mid & (p[:, 1] > mouth_y + 0.1) & (p[:, 1] < ey)
    m["nose_tip"] = p[np.flatnonzero(band)[np.argmax(p[band, 2])]] if band.any() else front.copy()
    m["mouth_center"] = _front_point(p, mid, 0.0, mouth_y, 0.08)
    band = mid & (p[:, 1] < mouth_y - 0.2) & (p[:, 1] > mouth_y - 0.7)
    if band.any():
        m["chin"] = p[np.flatnonzero(band)[np.argmax(p[band, 2])]]
    else:
        low = mid & (p[:, 1] < mouth_y)
        m["chin"] = p[np.flatnonzero(low)[np.argmin(p[low, 1])]] if low.any() else m["mouth_center"] - [0, 0.35, 0]
        how.append("chin at the lowest midline point (the mesh ends near the chin)")
    for s, sign in (("l", 1.0), ("r", -1.0)):
        e = m[f"eye_{s}"]
        m[f"brow_{s}"] = _front_point(p, skin, e[0] + 0.02 * sign, e[1] + 0.26)
        m[f"cheek_{s}"] = _front_point(p, skin, sign * (abs(m["eye_l"][0]) + 0.08),
                                       (e[1] + m["nose_tip"][1]) / 2 - 0.12)
    m["brow_mid"] = (m["brow_l"] + m["brow_r"]) / 2
    m["cheek_mid"] = (m["cheek_l"] + m["cheek_r"]) / 2
    m["neck"] = _front_point(p, skin, 0.0, float(m["chin"][1]) - 0.35, 0.12)
    m["head_top"] = top.copy()
    warnings.append("landmarks estimated (" + "; ".join(how) + "); check the framing of a test render")
    return {k: np.asarray(v, np.float32) for k, v in m.items()}


def _regions(p: np.ndarray, vert_mat: np.ndarray, marks: dict, warnings: list[str]):
    arrays = {"neutral": p.astype(np.float32), "vertex_material": vert_mat, "material_names": np.asarray(MATERIALS)}
    try:
        with np.errstate(all="ignore"):
            names, weights = compute_regions(arrays, marks)
        if not np.isfinite(weights).all():
            raise ValueError("non-finite weights")
        warnings.append("regions computed from the estimated landmarks (default-head proportions)")
        return names, weights
    except (ValueError, KeyError, IndexError) as exc:
        warnings.append(f"regions could not be computed ({exc}): one whole-mesh region 'face'")
        return ("face",), np.full((1, len(p)), 255, np.uint8)


# ------------------------------------------------------------------------------------------------ import


def _sparse_milli(deltas: np.ndarray, names: tuple[str, ...], path, warnings: list[str]):
    milli = np.rint(deltas * 1000.0)
    if np.abs(milli).max(initial=0) > np.iinfo(np.int32).max:
        raise RigError(f"{path}: a target moves a vertex by more than 2e6 rig units")
    dtype = np.int16 if np.abs(milli).max(initial=0) <= np.iinfo(np.int16).max else np.int32
    idx, val, off = [], [], [0]
    still = []
    for k in range(len(names)):
        moved = np.flatnonzero(np.abs(milli[k]).sum(axis=1))
        if not len(moved):
            still.append(names[k])
        idx.append(moved)
        val.append(milli[k][moved])
        off.append(off[-1] + len(moved))
    if still:
        warnings.append(f"{len(still)} target(s) move no vertex by 0.0005 dm or more: {', '.join(still[:10])}")
    return (np.asarray(off, np.int64), np.concatenate(idx).astype(np.int32),
            np.concatenate(val).reshape(-1, 3).astype(dtype))


def import_rig(path: "str | os.PathLike", mapping: "str | os.PathLike | None" = None) -> ImportedRig:
    """Import a rig from an OBJ folder or a glTF file (see the module docstring for both layouts and the checks).

    Parameters
    ----------
    path : an OBJ folder (``neutral.obj`` + ``<targetName>.obj``), or a ``.glb``/``.gltf`` file.
    mapping : a TOML AU-mapping file; needed when the target names are not ARKit-52 names (and not a facsim
        export, which carries its own).

    Returns
    -------
    ImportedRig
        ``arrays`` (the ``.npz`` layout :meth:`FaceRig.from_arrays` reads), ``rig`` and ``warnings`` (str).

    Raises
    ------
    RigError
        Naming the file and the problem (missing neutral, vertex counts, topology, NaN, scale, orientation,
        unknown target names).
    """
    warnings: list[str] = []
    src = read_source(path)
    warnings.extend(src.notes)
    for k, name in enumerate(src.target_names):
        if not np.isfinite(src.deltas[k]).all():
            raise RigError(f"{src.path}: target {name!r} holds NaN or infinite coordinates")
    _clean_topology(src, warnings)
    own = bool(src.facsim) and src.facsim.get("format") == 1
    unit, factor = ("decimetres", 1.0) if own else _unit_factor(src, warnings)
    p = src.positions * factor
    deltas = src.deltas * factor
    src.deltas = deltas
    text, mapping_obj = _choose_mapping(src, mapping, warnings)
    groups = _groups(mapping_obj, src.target_names)
    shift = 0.0
    if not own:
        _check_orientation(src, p, groups, warnings)
        shift = float((p[:, 0].min() + p[:, 0].max()) / 2)
        if abs(shift) > 0.01:
            p = p - np.array([shift, 0.0, 0.0])
            warnings.append(f"the head's midline was at x = {shift:.3f} dm: moved onto x = 0")
        else:
            shift = 0.0
    neutral = p.astype(np.float32)
    n = len(neutral)
    if own:
        fa, fx = src.facsim_arrays, src.facsim
        materials = tuple(fx["material_names"])
        tri_mat = fa["triangle_material"].astype(np.uint8)
        order = fa.get("triangle_order")
        vert_mat = fa["vertex_material"].astype(np.uint8)
        regions = tuple(fx["region_names"])
        region_weights = fa["region_weights"].astype(np.uint8).reshape(len(regions), -1)
        marks = {k: np.asarray(v, np.float32) for k, v in fx["landmarks"].items()}
        if len(tri_mat) != len(src.triangles) or len(vert_mat) != n or region_weights.shape[1] != n or order is None:
            raise RigError(f"{src.path}: extras.facsim arrays do not match the mesh (edited after export?)")
    else:
        materials = MATERIALS
        tri_mat, vert_mat = _materials(src, n, warnings)
        marks = _landmarks(neutral.astype(np.float64), deltas, groups, vert_mat, warnings)
        regions, region_weights = _regions(neutral, vert_mat, marks, warnings)
    off, idx, val = _sparse_milli(deltas, src.target_names, src.path, warnings)
    uv = src.uv_corners if src.uv_corners is not None else np.zeros((len(src.triangles), 3, 2), np.float32)
    provenance = {
        "builder": "stimuli.rig.importing",
        "importer_version": IMPORTER_VERSION,
        "facsim_version": facsim_version(),
        "source": {"name": src.path.name, "kind": src.kind, "files_sha256": src.files},
        "units": "decimetres (facsim rig units); +y up, +z out of the face, +x the subject's left",
        "source_units": unit,
        "scale_to_decimetres": factor,
        "x_shift_dm": round(-shift, 6),
        "au_mapping": "own" if text else "shipped (hm08)",
        "licence": (src.facsim.get("provenance", {}) or {}).get("licence", "as given by the source's author")
        if own else "as given by the source's author",
        "warnings": list(warnings),
    }
    if own:
        provenance["exported_rig_provenance"] = src.facsim.get("provenance", {})
        provenance["exported_rig_version"] = src.facsim.get("rig_version")
    arrays = {
        "neutral": neutral,
        "triangles": src.triangles.astype(np.uint32),
        "uv_corners": uv.astype(np.float32),
        "triangle_material": tri_mat,
        "vertex_material": vert_mat,
        "material_names": np.asarray(materials),
        "target_names": np.asarray(src.target_names),
        "target_offsets": off,
        "target_indices": idx,
        "target_deltas_milli": val,
        "region_names": np.asarray(regions),
        "region_weights": region_weights,
        "landmark_names": np.asarray(sorted(marks)),
        "landmarks": np.asarray([marks[k] for k in sorted(marks)], np.float32).reshape(-1, 3),
        "provenance_json": np.asarray(json.dumps(provenance, sort_keys=True)),
    }
    if text:
        arrays["au_mapping_toml"] = np.asarray(text)
    if own and isinstance(src.facsim.get("cc0_notice"), str) and src.facsim["cc0_notice"]:
        arrays["cc0_notice"] = np.asarray(src.facsim["cc0_notice"])
    rig = FaceRig.from_arrays(arrays, source=str(src.path))
    return ImportedRig(arrays, rig, warnings)


def save_rig(imported: ImportedRig, out: "str | os.PathLike") -> Path:
    """Write an imported rig as the ``.npz`` :meth:`FaceRig.load` reads (atomically); returns the path."""
    p = Path(out)
    if p.suffix.lower() != ".npz":
        raise OutputError(f"cannot write {str(p)!r}: a rig is saved as a .npz file")
    try:
        save(imported.arrays, p)
    except OSError as exc:
        raise OutputError(f"cannot write {str(p)!r}: {exc.strerror or exc}") from exc
    return p

