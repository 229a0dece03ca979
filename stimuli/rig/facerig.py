"""The :class:`FaceRig` type: a neutral mesh with shape targets, regions and materials.

A rig is plain arrays. The packaged default (``data/default_rig.npz``) is built from CC0 MakeHuman data by
:mod:`stimuli.rig.build_default`; any file with the same arrays loads the same way, so other rigs can follow.

Units are the source mesh's (for the default: MakeHuman base-mesh units, decimetres). Axes: +y up, +z out of
the face, +x the subject's left.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import FACSError, RigError, UnknownNameError
from ..facs.mapping import AUMapping
from .asset_file import read_arrays

__all__ = ["FaceRig", "DEFAULT_RIG_PATH"]

DEFAULT_RIG_PATH = Path(str(resources.files("stimuli.rig") / "data" / "default_rig.npz"))

# name -> (dtype kind, ndim) of every array a rig file must hold
_REQUIRED = {
    "neutral": ("f", 2),
    "triangles": ("u", 2),
    "uv_corners": ("f", 3),
    "triangle_material": ("u", 1),
    "vertex_material": ("u", 1),
    "material_names": ("U", 1),
    "target_names": ("U", 1),
    "target_offsets": ("i", 1),
    "target_indices": ("i", 1),
    "target_deltas_milli": ("i", 2),
    "region_names": ("U", 1),
    "region_weights": ("u", 2),
    "landmark_names": ("U", 1),
    "landmarks": ("f", 2),
    "provenance_json": ("U", 0),
}


@dataclass(frozen=True, eq=False)
class FaceRig:
    """A blend-shape face.

    Attributes
    ----------
    neutral : (n, 3) float32
        Neutral vertex positions.
    triangles : (m, 3) uint32
        Vertex indices, counter-clockwise seen from outside.
    uv_corners : (m, 3, 2) float32
        Texture coordinates per triangle corner (the source mesh's UV layout; seams are kept).
    triangle_material, vertex_material : (m,) and (n,) uint8
        Index into ``material_names`` (``skin, eye, teeth, tongue, mouth`` for the default rig).
    material_names : tuple of str
        The materials' names, in index order.
    target_names : tuple of K str
        Shape-target names (ARKit names, ``mh/...`` for MakeHuman expression units).
    deltas : (K, n, 3) float32
        Target minus neutral, in mesh units (dense; built from the sparse stored form).
    region_names : tuple of R str; region_weights : (R, n) float32 in 0..1
        Soft named regions (brows, lids, lips, cheeks, ...).
    landmarks : dict str -> (3,) float32
        Eye centres, brow, nose tip, mouth centre, chin, ... on the neutral face.
    provenance : dict
        Where the rig came from (source wheels and their sha256, build script version, licence; for an
        imported rig the source file's sha256 and the importer version).
    source : str
        The file the rig was loaded from (``"<arrays>"`` or ``"?"`` when it was built in memory).
    cc0_notice : str
        The licence notice the source assets carry (``""`` when there is none).
    source_index : (n,) int or None
        For each vertex, its index in the source mesh (-1 for vertices the source mesh does not have, see
        ``derived``); ``None`` for rigs without one (identities need it).
    derived : (vertices (d,) int, sources (d, k) int, weights (d, k) float32) or None
        Vertices the source mesh does not have (``source_index`` -1: the default head's finer eyeballs), each
        an affine combination of source-mesh vertices (``sources`` index the source mesh, as ``source_index``
        does); what moves the source mesh moves them by the same combination (identities use it). Stored as
        the optional arrays ``derived_vertices``, ``derived_sources``, ``derived_weights``.
    lip_seal : (n,) float32 or None
        The vertical move of the lips' edges that closed them at rest in the build (the default head's; optional
        array ``lip_seal``): an identity whose fuller lips it would press through each other goes without it.
    au_mapping_toml : str
        The rig's own AU mapping (the text of a mapping file, see :mod:`stimuli.facs.mapping`), or ``""``
        when the rig has none (then :meth:`~stimuli.facs.mapping.AUMapping.for_rig` picks a shipped one).
        Stored as the optional array ``au_mapping_toml``; checked against ``target_names`` on load.

    Examples
    --------
    >>> rig = FaceRig.default()
    >>> rig.neutral.shape[1], rig.deltas.shape[0] == len(rig.target_names)
    (3, True)
    """

    neutral: np.ndarray
    triangles: np.ndarray
    uv_corners: np.ndarray
    triangle_material: np.ndarray
    vertex_material: np.ndarray
    material_names: tuple[str, ...]
    target_names: tuple[str, ...]
    deltas: np.ndarray
    region_names: tuple[str, ...]
    region_weights: np.ndarray
    landmarks: dict[str, np.ndarray]
    provenance: dict = field(repr=False)
    source: str = "?"
    cc0_notice: str = field(default="", repr=False)
    source_index: np.ndarray | None = field(default=None, repr=False)
    au_mapping_toml: str = field(default="", repr=False)
    derived: tuple | None = field(default=None, repr=False)
    lip_seal: np.ndarray | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ loading
    @classmethod
    def default(cls) -> "FaceRig":
        """The packaged default head (CC0 MakeHuman hm08 head, 52 ARKit + 34 MakeHuman targets).

        Loaded once per process and shared: its ``neutral``, ``triangles``, ``deltas`` and ``region_weights``
        arrays are read-only (copy before changing them).

        Returns
        -------
        FaceRig
            Vertices in mesh units (decimetres; +y up, +z out of the face, +x the subject's left).

        Raises
        ------
        stimuli.errors.RigError
            The packaged rig file is missing or corrupt (the message names the file or array).
        """
        return _load_cached(str(DEFAULT_RIG_PATH))

    @classmethod
    def load(cls, path: "str | Path") -> "FaceRig":
        """Load and validate a rig ``.npz``; raises :class:`RigError` naming the array and the problem."""
        arrays = read_arrays(path, "rig", missing="file not found")
        return cls.from_arrays(arrays, source=str(Path(path)))

    @classmethod
    def from_arrays(cls, a: dict, source: str = "<arrays>") -> "FaceRig":
        """Validate stored arrays (the ``.npz`` layout) and build a rig."""
        where = source
        for name, (kind, ndim) in _REQUIRED.items():
            if name not in a:
                raise RigError(f"{where}: array '{name}' is missing")
            arr = a[name]
            if arr.dtype.kind != kind:
                raise RigError(f"{where}: array '{name}' has dtype {arr.dtype}, expected kind '{kind}'")
            if arr.ndim != ndim:
                raise RigError(f"{where}: array '{name}' has {arr.ndim} dimensions, expected {ndim}")
        neutral = a["neutral"]
        n = len(neutral)
        if neutral.shape[1] != 3 or n < 3:
            raise RigError(f"{where}: array 'neutral' has shape {neutral.shape}, expected (n>=3, 3)")
        if not np.isfinite(neutral).all():
            raise RigError(f"{where}: array 'neutral' holds NaN or infinite values")
        tri = a["triangles"]
        m = len(tri)
        if tri.shape[1] != 3 or m == 0:
            raise RigError(f"{where}: array 'triangles' has shape {tri.shape}, expected (m>0, 3)")
        if tri.max() >= n:
            raise RigError(f"{where}: array 'triangles' indexes vertex {int(tri.max())}, but there are {n}")
        if (tri[:, 0] == tri[:, 1]).any() or (tri[:, 1] == tri[:, 2]).any() or (tri[:, 0] == tri[:, 2]).any():
            raise RigError(f"{where}: array 'triangles' holds degenerate triangles (a repeated vertex)")
        unused = np.setdiff1d(np.arange(n), tri.ravel())
        if len(unused):
            raise RigError(f"{where}: array 'triangles' leaves {len(unused)} vertices unused (first {unused[0]})")
        _check_shape(where, "uv_corners", a["uv_corners"], (m, 3, 2))
        if not np.isfinite(a["uv_corners"]).all():
            raise RigError(f"{where}: array 'uv_corners' holds NaN or infinite values")
        materials = tuple(str(s) for s in a["material_names"])
        _check_shape(where, "triangle_material", a["triangle_material"], (m,))
        _check_shape(where, "vertex_material", a["vertex_material"], (n,))
        for name in ("triangle_material", "vertex_material"):
            if a[name].max() >= len(materials):
                raise RigError(f"{where}: array '{name}' names material {int(a[name].max())}, "
                               f"but 'material_names' has {len(materials)}")
        names = tuple(str(s) for s in a["target_names"])
        k = len(names)
        if len(set(names)) != k:
            raise RigError(f"{where}: array 'target_names' holds duplicate names")
        off, idx, dm = a["target_offsets"], a["target_indices"], a["target_deltas_milli"]
        _check_shape(where, "target_offsets", off, (k + 1,))
        if off[0] != 0 or (np.diff(off) < 0).any() or off[-1] != len(idx):
            raise RigError(f"{where}: array 'target_offsets' is not a monotone 0..{len(idx)} offset table")
        _check_shape(where, "target_deltas_milli", dm, (len(idx), 3))
        if len(idx) and (idx.min() < 0 or idx.max() >= n):
            raise RigError(f"{where}: array 'target_indices' points outside 0..{n - 1}")
        deltas = np.zeros((k, n, 3), np.float32)
        for t in range(k):
            sl = slice(off[t], off[t + 1])
            deltas[t, idx[sl]] = dm[sl].astype(np.float32) * np.float32(1e-3)
        regions = tuple(str(s) for s in a["region_names"])
        _check_shape(where, "region_weights", a["region_weights"], (len(regions), n))
        lm_names = [str(s) for s in a["landmark_names"]]
        _check_shape(where, "landmarks", a["landmarks"], (len(lm_names), 3))
        try:
            provenance = json.loads(str(a["provenance_json"]))
        except json.JSONDecodeError as exc:
            raise RigError(f"{where}: array 'provenance_json' is not valid JSON ({exc})") from exc
        for need in ("eye_l", "eye_r", "mouth_center", "chin", "head_top"):
            if need not in lm_names:
                raise RigError(f"{where}: array 'landmark_names' lacks '{need}' (needed for camera framing)")
        if not np.isfinite(a["landmarks"]).all():
            raise RigError(f"{where}: array 'landmarks' holds NaN or infinite values")
        mapping_text = ""
        if "au_mapping_toml" in a:
            arr = a["au_mapping_toml"]
            if arr.dtype.kind != "U" or arr.ndim != 0:
                raise RigError(f"{where}: array 'au_mapping_toml' must be one string (dtype {arr.dtype}, "
                               f"{arr.ndim} dimensions)")
            mapping_text = str(arr)
            _check_mapping(where, mapping_text, names)
        derived = None
        if "derived_vertices" in a:
            dv, ds, dw = (a.get(k) for k in ("derived_vertices", "derived_sources", "derived_weights"))
            if ds is None or dw is None or ds.shape != dw.shape or ds.ndim != 2 or len(dv) != len(ds):
                raise RigError(f"{where}: arrays 'derived_vertices', 'derived_sources' and 'derived_weights' "
                               "must come together, with (d,), (d, k) and (d, k) shapes")
            if len(dv) and (dv.min() < 0 or dv.max() >= n):
                raise RigError(f"{where}: array 'derived_vertices' points outside 0..{n - 1}")
            derived = (dv.astype(np.int64), ds.astype(np.int64), dw.astype(np.float32))
        lip_seal = None
        if "lip_seal" in a:
            lip_seal = a["lip_seal"]
            if lip_seal.shape != (n,) or lip_seal.dtype.kind != "f" or not np.isfinite(lip_seal).all():
                raise RigError(f"{where}: array 'lip_seal' must be ({n},) finite floats, got {lip_seal.shape}")
            lip_seal = lip_seal.astype(np.float32)
        return cls(
            neutral=np.ascontiguousarray(neutral, np.float32),
            triangles=np.ascontiguousarray(tri, np.uint32),
            uv_corners=a["uv_corners"].astype(np.float32),
            triangle_material=a["triangle_material"].astype(np.uint8),
            vertex_material=a["vertex_material"].astype(np.uint8),
            material_names=materials,
            target_names=names,
            deltas=deltas,
            region_names=regions,
            region_weights=a["region_weights"].astype(np.float32) / np.float32(
                255.0 if a["region_weights"].dtype == np.uint8 else 1.0),
            landmarks={nm: a["landmarks"][i].astype(np.float32) for i, nm in enumerate(lm_names)},
            provenance=provenance,
            source=source,
            cc0_notice=str(a["cc0_notice"]) if "cc0_notice" in a else "",
            source_index=a.get("source_index"),
            au_mapping_toml=mapping_text,
            derived=derived,
            lip_seal=lip_seal,
        )

    # ------------------------------------------------------------------ derived data
    @property
    def n_vertices(self) -> int:
        return len(self.neutral)

    @property
    def n_targets(self) -> int:
        return len(self.target_names)

    @cached_property
    def deltas_flat(self) -> np.ndarray:
        """``(K, 3n) float32`` view of :attr:`deltas` for matrix blending."""
        return self.deltas.reshape(self.n_targets, -1)

    def target_index(self, name: str) -> int:
        """Index of a target by name (raises :class:`~stimuli.errors.UnknownNameError`)."""
        try:
            return self.target_names.index(name)
        except ValueError:
            raise UnknownNameError("shape target", name, self.target_names) from None

    def region(self, name: str) -> np.ndarray:
        """``(n,) float32`` soft weight of a named region."""
        if name not in self.region_names:
            raise UnknownNameError("region", name, self.region_names)
        return self.region_weights[self.region_names.index(name)]

    def material_mask(self, name: str) -> np.ndarray:
        """``(n,) bool``: the vertices of one material."""
        return self.vertex_material == self.material_names.index(name)

    @cached_property
    def version(self) -> str:
        """A short content hash of the rig's arrays, recorded with every output."""
        h = hashlib.sha256()
        for arr in (self.neutral, self.triangles, self.deltas):
            h.update(np.ascontiguousarray(arr).tobytes())
        # a rig's own AU mapping changes its pictures too (the default rig has none: its version is unchanged)
        if self.au_mapping_toml:
            h.update(self.au_mapping_toml.encode("utf-8"))
        return h.hexdigest()[:16]


def _check_mapping(where: str, text: str, target_names: tuple[str, ...]) -> None:
    """The rig's own AU mapping must parse and name only targets the rig has (or declare missing ones
    unsupported)."""
    try:
        AUMapping.from_toml(text, origin=f"{where} [au_mapping_toml]").for_targets(target_names)
    except FACSError as exc:
        raise RigError(f"{where}: array 'au_mapping_toml' is not a usable AU mapping: {exc}") from exc


def _check_shape(where: str, name: str, arr: np.ndarray, shape: tuple) -> None:
    if arr.shape != shape:
        raise RigError(f"{where}: array '{name}' has shape {arr.shape}, expected {shape}")


_CACHE: dict[str, FaceRig] = {}


def _load_cached(path: str) -> FaceRig:
    # the default rig is immutable data; load it once per process
    if path not in _CACHE:
        rig = FaceRig.load(path)
        for arr in (rig.neutral, rig.triangles, rig.deltas, rig.region_weights):
            arr.setflags(write=False)
        _CACHE[path] = rig
    return _CACHE[path]
