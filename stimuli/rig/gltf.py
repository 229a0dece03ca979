"""Where a rig becomes a glTF 2.0 file with morph targets, and where a glTF file's meshes are read back.

glTF 2.0 (Khronos, https://registry.khronos.org/glTF/specs/2.0/glTF-2.0.html) is JSON plus binary buffers; a
``.glb`` holds both in one file (a 12-byte header, a JSON chunk, a BIN chunk). trimesh reads the base mesh but
not morph targets, so both directions are written here.

**What** :func:`write_glb` **writes** (read by Blender, three.js, Unity's glTF importers):

* one node, one mesh, one primitive per rig material (``skin``, ``eye``, ...: a named glTF material each, so
  other tools colour the parts apart), all primitives sharing one set of vertex accessors;
* vertices: the rig's vertices split at UV seams (glTF has one UV per vertex, the rig one per triangle
  corner). The attribute ``_FACSIM_VERTEX`` (FLOAT, exact integers) gives each glTF vertex its rig vertex;
* ``POSITION`` (float32, with min/max), ``NORMAL`` (the neutral's vertex normals), ``TEXCOORD_0`` (``u, 1 - v``:
  glTF's texture origin is the top left, the rig's (OBJ's) the bottom left);
* one morph target per rig target: ``POSITION`` deltas (float32), ``mesh.weights`` all 0 and the names in
  ``mesh.extras.targetNames`` (the convention Blender and three.js read);
* the rest of the rig in the root ``extras.facsim``: ``format``, ``rig_version``, ``material_names``,
  ``region_names``, ``landmarks``, ``provenance``, ``au_mapping_toml`` (the rig's own AU mapping text or ``""``),
  ``cc0_notice`` (the licence notice the default head carries)
  and accessor indices of ``vertex_material`` (uint8, n), ``triangle_material`` (uint8, m),
  ``triangle_order`` (uint32, m: the rig index of each written triangle) and ``region_weights`` (uint8,
  R * n, row-major, 0..255).

Units and axes are the rig's (decimetres, +y up, +z out of the face); glTF means metres, so other tools show
the head ten times life size unless told (Blender: scale 0.1 on import).

**What** :func:`read_gltf` **reads**: a ``.glb``, or a ``.gltf`` with its buffers in files beside it or in
``data:`` URIs. Every node with a mesh in the default scene (or, with no scenes, every root node) is placed
by its node transforms and merged into one triangle soup; morph targets are matched across meshes by name
(a mesh without names gets ``target_0``, ``target_1``, ...). Accessors are checked before use: index, type
and component type for their role, byte ranges inside their buffer views and buffers, alignment, declared
min/max, NaN and inf; every error names the file, the accessor and its role (mesh, primitive, target name).
Sparse accessors and normalized integer texture coordinates are read; compressed or quantized meshes (the
``KHR_draco_mesh_compression``, ``EXT_meshopt_compression``, ``KHR_mesh_quantization`` extensions) are refused.
"""

from __future__ import annotations

import base64
import json
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from ..blend.interpolation import vertex_normals
from ..errors import OutputError, RigError
from ..output.files import write_atomically
from ..versions import facsim_version

__all__ = ["GltfMesh", "FACSIM_VERTEX", "FORMAT_VERSION", "write_glb", "glb_bytes", "read_gltf"]

#: The application-specific vertex attribute holding each glTF vertex's rig vertex index.
FACSIM_VERTEX = "_FACSIM_VERTEX"
#: Version of the ``extras.facsim`` layout.
FORMAT_VERSION = 1

_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942
_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_NORMALIZE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_TYPES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_UNSUPPORTED_EXTENSIONS = ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_mesh_quantization")
# base colours (linear) so that other tools show the parts apart; facsim's renderer ignores them
_MATERIAL_COLOURS = {"skin": (0.62, 0.40, 0.31), "eye": (0.85, 0.85, 0.85), "teeth": (0.85, 0.82, 0.72),
                     "tongue": (0.55, 0.20, 0.20), "mouth": (0.30, 0.10, 0.10)}


# ---------------------------------------------------------------------------------------------------- writing


class _Builder:
    """Accumulates one binary buffer and its buffer views and accessors."""

    def __init__(self):
        self.chunks: list[bytes] = []
        self.size = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, data: np.ndarray, component: int, kind: str, *, target: int | None = None,
            bounds: bool = False) -> int:
        """Append ``data`` as one accessor (its own buffer view, 4-byte aligned); returns the accessor index."""
        raw = np.ascontiguousarray(data, _COMPONENTS[component]).tobytes()
        view = {"buffer": 0, "byteOffset": self.size, "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        pad = (-len(raw)) % 4
        self.chunks.append(raw + b"\0" * pad)
        self.size += len(raw) + pad
        n = _TYPES[kind]
        acc = {"bufferView": len(self.views) - 1, "componentType": component, "count": int(data.size // n),
               "type": kind}
        if bounds:
            flat = np.asarray(data, np.float32).reshape(-1, n)
            acc["min"] = [float(c) for c in flat.min(0)]
            acc["max"] = [float(c) for c in flat.max(0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def glb_bytes(rig) -> bytes:
    """The bytes of the GLB file :func:`write_glb` writes for ``rig`` (a :class:`~stimuli.rig.FaceRig`)."""
    tri = rig.triangles.astype(np.int64)
    m = len(tri)
    # one glTF vertex per distinct (rig vertex, UV) pair: split at seams only
    corner_vertex = tri.reshape(-1)
    corner_uv = rig.uv_corners.reshape(-1, 2).astype(np.float32)
    keys = np.concatenate([corner_vertex[:, None].astype(np.float64), corner_uv.astype(np.float64)], axis=1)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    vmap = uniq[:, 0].astype(np.int64)  # glTF vertex -> rig vertex
    uv = uniq[:, 1:].astype(np.float32)
    gl_tri = inverse.reshape(m, 3).astype(np.uint32)

    b = _Builder()
    pos = rig.neutral[vmap].astype(np.float32)
    normals = vertex_normals(rig.neutral, rig.triangles)[vmap]
    attributes = {
        "POSITION": b.add(pos, _FLOAT, "VEC3", target=34962, bounds=True),
        "NORMAL": b.add(normals, _FLOAT, "VEC3", target=34962),
        "TEXCOORD_0": b.add(np.column_stack([uv[:, 0], np.float32(1.0) - uv[:, 1]]), _FLOAT, "VEC2", target=34962),
        FACSIM_VERTEX: b.add(vmap.astype(np.float32), _FLOAT, "SCALAR", target=34962),
    }
    targets = [{"POSITION": b.add(rig.deltas[k][vmap], _FLOAT, "VEC3", target=34962, bounds=True)}
               for k in range(rig.n_targets)]
    order = np.argsort(rig.triangle_material, kind="stable")
    primitives, materials = [], []
    for mat_index, name in enumerate(rig.material_names):
        sel = order[rig.triangle_material[order] == mat_index]
        if not len(sel):
            continue
        colour = _MATERIAL_COLOURS.get(name, (0.6, 0.6, 0.6))
        materials.append({"name": name, "pbrMetallicRoughness": {"baseColorFactor": [*colour, 1.0],
                                                                 "metallicFactor": 0.0, "roughnessFactor": 0.6}})
        primitives.append({"attributes": attributes, "targets": targets, "mode": 4,
                           "indices": b.add(gl_tri[sel], _UINT, "SCALAR", target=34963),
                           "material": len(materials) - 1})
    region_u8 = np.rint(np.clip(rig.region_weights, 0, 1) * 255).astype(np.uint8)
    facsim = {
        "format": FORMAT_VERSION,
        "rig_version": rig.version,
        "vertex_attribute": FACSIM_VERTEX,
        "material_names": list(rig.material_names),
        "region_names": list(rig.region_names),
        "landmarks": {k: [float(c) for c in v] for k, v in sorted(rig.landmarks.items())},
        "provenance": rig.provenance,
        "au_mapping_toml": rig.au_mapping_toml,
        "cc0_notice": rig.cc0_notice,
        "units": "decimetres (facsim rig units); +y up, +z out of the face, +x the subject's left",
        "accessors": {
            "vertex_material": b.add(rig.vertex_material, _UBYTE, "SCALAR"),
            "triangle_material": b.add(rig.triangle_material, _UBYTE, "SCALAR"),
            "triangle_order": b.add(order.astype(np.uint32), _UINT, "SCALAR"),
            "region_weights": b.add(region_u8.reshape(-1), _UBYTE, "SCALAR"),
        },
    }
    doc = {
        "asset": {"version": "2.0", "generator": f"facsim {facsim_version()} (stimuli.rig.gltf)"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "facsim-face", "mesh": 0}],
        "meshes": [{"name": "face", "primitives": primitives, "weights": [0.0] * rig.n_targets,
                    "extras": {"targetNames": list(rig.target_names)}}],
        "materials": materials,
        "buffers": [{"byteLength": b.size}],
        "bufferViews": b.views,
        "accessors": b.accessors,
        "extras": {"facsim": facsim},
    }
    text = json.dumps(doc, separators=(",", ":"), sort_keys=True, allow_nan=False).encode("utf-8")
    text += b" " * ((-len(text)) % 4)
    binary = b"".join(b.chunks)
    total = 12 + 8 + len(text) + 8 + len(binary)
    return b"".join([struct.pack("<III", _GLB_MAGIC, 2, total), struct.pack("<II", len(text), _JSON_CHUNK), text,
                     struct.pack("<II", len(binary), _BIN_CHUNK), binary])


def write_glb(rig, path: "str | os.PathLike") -> Path:
    """Write ``rig`` as a GLB file (see the module docstring), atomically; returns the path.

    Raises :class:`~stimuli.errors.OutputError` when the file cannot be written.
    """
    p = Path(path)
    if p.suffix.lower() != ".glb":
        raise OutputError(f"cannot write {str(p)!r}: a rig exports to a .glb file")
    data = glb_bytes(rig)
    return write_atomically(p, lambda tmp: tmp.write_bytes(data))


# ---------------------------------------------------------------------------------------------------- reading


@dataclass
class GltfMesh:
    """The meshes of a glTF file merged into one triangle soup (rig axes and units are not checked here).

    Attributes
    ----------
    positions : (v, 3) float32
        Vertex positions, node transforms applied.
    triangles : (m, 3) int64
        Indices into ``positions`` (counter-clockwise seen from outside, as glTF requires).
    uv : (v, 2) float32 or None
        Texture coordinates with the origin at the bottom left (``v`` flipped from glTF); ``None`` when no
        primitive has ``TEXCOORD_0``.
    target_names : tuple of K str
    deltas : (K, v, 3) float32
        Morph-target ``POSITION`` displacements (transformed like the positions).
    triangle_material : (m,) int64; material_names : tuple of str
        The glTF material of each triangle (an index into ``material_names``; ``""`` for none).
    facsim : dict
        The root ``extras.facsim`` of a file facsim wrote (else empty), with ``facsim_arrays`` its accessors.
    facsim_vertex : (v,) int64 or None
        The ``_FACSIM_VERTEX`` attribute (rig vertex of each glTF vertex), when every primitive has it.
    """

    positions: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray | None
    target_names: tuple[str, ...]
    deltas: np.ndarray
    triangle_material: np.ndarray
    material_names: tuple[str, ...]
    facsim: dict = field(default_factory=dict)
    facsim_arrays: dict = field(default_factory=dict)
    facsim_vertex: np.ndarray | None = None


class _Reader:
    def __init__(self, path: Path):
        self.path = path
        self.doc, self.buffers = _load_document(path)
        self.cache: dict[int, np.ndarray] = {}

    def fail(self, message: str) -> RigError:
        return RigError(f"{self.path}: {message}")

    def _list(self, key: str) -> list:
        value = self.doc.get(key, [])
        if not isinstance(value, list):
            raise self.fail(f"'{key}' must be a list")
        return value

    def _item(self, key: str, index, what: str) -> dict:
        items = self._list(key)
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
            raise self.fail(f"{what} refers to {key}[{index!r}], but the file has {len(items)}")
        item = items[index]
        if not isinstance(item, dict):
            raise self.fail(f"{key}[{index}] must be an object")
        return item

    def accessor(self, index, role: str, kinds: tuple[str, ...], components: tuple[int, ...],
                 normalized_ok: bool = False) -> np.ndarray:
        """Accessor ``index`` as a ``(count, ncomp)`` float32/int array after every check (errors name ``role``)."""
        acc = self._item("accessors", index, role)
        what = f"accessor {index} ({role})"
        kind, comp, count = acc.get("type"), acc.get("componentType"), acc.get("count")
        if kind not in kinds:
            raise self.fail(f"{what} has type {kind!r}, expected {' or '.join(kinds)}")
        if comp not in components:
            raise self.fail(f"{what} has componentType {comp!r}, expected {' or '.join(map(str, components))}")
        normalized = bool(acc.get("normalized", False))
        if normalized and (not normalized_ok or comp == _FLOAT):
            raise self.fail(f"{what} is normalized, which is not allowed here")
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise self.fail(f"{what} has count {count!r}, expected an integer >= 1")
        ncomp = _TYPES[kind]
        dtype = np.dtype(_COMPONENTS[comp])
        if "bufferView" in acc:
            data = self._view_data(acc["bufferView"], acc.get("byteOffset", 0), count, ncomp, dtype, what)
        else:
            data = np.zeros((count, ncomp), dtype)
        if "sparse" in acc:
            data = self._sparse(acc["sparse"], data.copy(), ncomp, dtype, what)
        out = data.astype(np.float32) / np.float32(_NORMALIZE[comp]) if normalized else data
        if normalized and comp in (5120, 5122):
            out = np.maximum(out, np.float32(-1.0))
        if out.dtype.kind == "f":
            bad = ~np.isfinite(out)
            if bad.any():
                first = int(np.flatnonzero(bad.any(axis=1))[0])
                raise self.fail(f"{what} holds {int(bad.any(axis=1).sum())} NaN or infinite values "
                                f"(first at element {first})")
            for key, test in (("min", np.less), ("max", np.greater)):
                if key in acc and "sparse" not in acc:
                    bound = acc[key]
                    if not isinstance(bound, list) or len(bound) != ncomp:
                        raise self.fail(f"{what}: '{key}' must list {ncomp} numbers")
                    lim = np.asarray(bound, np.float64)
                    slack = 1e-5 * max(1.0, float(np.abs(lim).max()))
                    over = test(out, lim + (-slack if key == "min" else slack))
                    if over.any():
                        raise self.fail(f"{what} holds values outside its declared {key} {bound} (the accessor's "
                                        "bounds are wrong or the data are corrupt)")
        return out

    def _view_data(self, view_index, offset, count, ncomp, dtype, what) -> np.ndarray:
        view = self._item("bufferViews", view_index, what)
        buf_index = view.get("buffer")
        self._item("buffers", buf_index, f"bufferView {view_index}")
        buf = self.buffers[buf_index]
        start, length = view.get("byteOffset", 0), view.get("byteLength")
        if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in (start, length or 0, offset)) \
                or length is None:
            raise self.fail(f"bufferView {view_index} (for {what}) has a bad byteOffset/byteLength")
        if start + length > len(buf):
            raise self.fail(f"bufferView {view_index} (for {what}) ends at byte {start + length}, past the end of "
                            f"buffer {buf_index} ({len(buf)} bytes)")
        elem = ncomp * dtype.itemsize
        stride = view.get("byteStride") or elem
        if stride < elem or stride % dtype.itemsize:
            raise self.fail(f"bufferView {view_index} (for {what}) has byteStride {stride}, too small or misaligned "
                            f"for {ncomp} x {dtype.itemsize}-byte components")
        if (start + offset) % dtype.itemsize:
            raise self.fail(f"{what} starts at byte {start + offset}, not a multiple of its component size "
                            f"{dtype.itemsize}")
        end = offset + stride * (count - 1) + elem
        if end > length:
            raise self.fail(f"{what} needs {end} bytes of bufferView {view_index}, which has {length}")
        arr = np.ndarray((count, ncomp), dtype.newbyteorder("<"), buffer=buf, offset=start + offset,
                         strides=(stride, dtype.itemsize))
        return np.array(arr, dtype)

    def _sparse(self, sparse, data, ncomp, dtype, what) -> np.ndarray:
        if not isinstance(sparse, dict) or not isinstance(sparse.get("indices"), dict) or \
                not isinstance(sparse.get("values"), dict):
            raise self.fail(f"{what}: 'sparse' must hold 'count', 'indices' and 'values'")
        n = sparse.get("count")
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= len(data):
            raise self.fail(f"{what}: sparse count {n!r} must be 1..{len(data)}")
        ind, val = sparse["indices"], sparse["values"]
        comp = ind.get("componentType")
        if comp not in (_UBYTE, _USHORT, _UINT):
            raise self.fail(f"{what}: sparse indices have componentType {comp!r}, expected 5121, 5123 or 5125")
        idx = self._view_data(ind.get("bufferView"), ind.get("byteOffset", 0), n, 1, np.dtype(_COMPONENTS[comp]),
                              f"{what} sparse indices")[:, 0].astype(np.int64)
        if (np.diff(idx) <= 0).any() or idx[-1] >= len(data):
            raise self.fail(f"{what}: sparse indices must increase strictly and stay below {len(data)}")
        data[idx] = self._view_data(val.get("bufferView"), val.get("byteOffset", 0), n, ncomp, dtype,
                                    f"{what} sparse values")
        return data


def _load_document(path: Path) -> tuple[dict, list[bytes]]:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise RigError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    glb_bin = None
    if raw[:4] == b"glTF":
        if len(raw) < 20:
            raise RigError(f"{path}: truncated GLB header ({len(raw)} bytes)")
        _, version, total = struct.unpack_from("<III", raw, 0)
        if version != 2:
            raise RigError(f"{path}: GLB container version {version}; facsim reads glTF 2.0")
        if total != len(raw):
            raise RigError(f"{path}: the GLB header says {total} bytes, the file has {len(raw)} (truncated?)")
        chunks, pos = [], 12
        while pos < len(raw):
            if pos + 8 > len(raw):
                raise RigError(f"{path}: truncated GLB chunk header at byte {pos}")
            length, kind = struct.unpack_from("<II", raw, pos)
            if pos + 8 + length > len(raw):
                raise RigError(f"{path}: GLB chunk at byte {pos} runs past the end of the file")
            chunks.append((kind, raw[pos + 8:pos + 8 + length]))
            pos += 8 + length + ((-length) % 4 if pos + 8 + length < len(raw) else 0)
        if not chunks or chunks[0][0] != _JSON_CHUNK:
            raise RigError(f"{path}: the first GLB chunk is not JSON")
        text = chunks[0][1]
        glb_bin = next((data for kind, data in chunks[1:] if kind == _BIN_CHUNK), None)
    elif path.suffix.lower() == ".glb":
        raise RigError(f"{path}: not a GLB file (no 'glTF' magic)")
    else:
        text = raw
    try:
        doc = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RigError(f"{path}: the glTF JSON cannot be parsed ({exc})") from exc
    if not isinstance(doc, dict):
        raise RigError(f"{path}: the glTF JSON must be an object")
    version = str(doc.get("asset", {}).get("version", ""))
    if not version.startswith("2."):
        raise RigError(f"{path}: asset.version is {version!r}; facsim reads glTF 2.0")
    required = [str(e) for e in doc.get("extensionsRequired", [])]
    if required:
        hint = ("export again without mesh compression or quantization"
                if set(required) & set(_UNSUPPORTED_EXTENSIONS) else "export again without them")
        raise RigError(f"{path}: the file requires the extension(s) {', '.join(required)}, which facsim does not "
                       f"read; {hint}")
    buffers = []
    for i, buf in enumerate(doc.get("buffers", [])):
        uri = buf.get("uri") if isinstance(buf, dict) else None
        if uri is None:
            if i != 0 or glb_bin is None:
                raise RigError(f"{path}: buffer {i} has no uri and no GLB binary chunk")
            data = glb_bin
        elif uri.startswith("data:"):
            try:
                data = base64.b64decode(uri.split(",", 1)[1], validate=True)
            except (IndexError, ValueError) as exc:
                raise RigError(f"{path}: buffer {i} has a bad data URI ({exc})") from exc
        else:
            file = path.parent / unquote(uri)
            try:
                data = file.read_bytes()
            except OSError as exc:
                raise RigError(f"{path}: buffer {i} file {str(file)!r} cannot be read "
                               f"({exc.strerror or exc})") from exc
        length = buf.get("byteLength")
        if not isinstance(length, int) or isinstance(length, bool) or length > len(data):
            raise RigError(f"{path}: buffer {i} declares byteLength {length!r}, but holds {len(data)} bytes")
        buffers.append(data)
    return doc, buffers


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T  # column-major
    t = np.asarray(node.get("translation", [0, 0, 0]), np.float64)
    x, y, z, w = np.asarray(node.get("rotation", [0, 0, 0, 1]), np.float64)
    s = np.asarray(node.get("scale", [1, 1, 1]), np.float64)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r * s[None, :]
    m[:3, 3] = t
    return m


def _mesh_instances(rd: _Reader) -> list[tuple[int, np.ndarray]]:
    """(mesh index, world matrix) of every node with a mesh in the default scene."""
    nodes = rd._list("nodes")
    scenes = rd._list("scenes")
    if scenes:
        scene = rd._item("scenes", rd.doc.get("scene", 0), "'scene'")
        roots = scene.get("nodes", [])
    else:
        children = {c for n in nodes if isinstance(n, dict) for c in n.get("children", [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    out, stack, seen = [], [(r, np.eye(4)) for r in roots], set()
    while stack:
        index, parent = stack.pop()
        if index in seen:
            raise rd.fail(f"node {index} appears twice in the scene graph (a cycle or a shared child)")
        seen.add(index)
        node = rd._item("nodes", index, "the scene")
        world = parent @ _node_matrix(node)
        if "mesh" in node:
            out.append((node["mesh"], world))
        stack.extend((c, world) for c in node.get("children", []))
    if not out:
        raise rd.fail("the scene holds no mesh")
    return sorted(out, key=lambda t: t[0])


def read_gltf(path: "str | os.PathLike") -> GltfMesh:
    """Read the meshes of a ``.glb``/``.gltf`` file with their morph targets (see the module docstring).

    Raises :class:`~stimuli.errors.RigError` naming the file and the accessor, primitive or target at fault.
    """
    rd = _Reader(Path(path))
    float_only = (_FLOAT,)
    positions, uvs, tris, tri_mat, vmaps = [], [], [], [], []
    has_uv, all_vmap = False, True
    material_names: list[str] = []
    per_vertex_targets: list[dict[str, np.ndarray]] = []
    names_order: list[str] = []
    base = 0
    for mesh_index, world in _mesh_instances(rd):
        mesh = rd._item("meshes", mesh_index, "a node")
        prims = mesh.get("primitives")
        if not isinstance(prims, list) or not prims:
            raise rd.fail(f"mesh {mesh_index} has no primitives")
        n_targets = len(prims[0].get("targets", []))
        names = (mesh.get("extras") or {}).get("targetNames") if isinstance(mesh.get("extras"), dict) else None
        if names is None:
            names = [f"target_{k}" for k in range(n_targets)]
        if not isinstance(names, list) or len(names) != n_targets or not all(isinstance(n, str) for n in names):
            raise rd.fail(f"mesh {mesh_index}: extras.targetNames must list {n_targets} names (one per morph target)")
        if len(set(names)) != len(names):
            raise rd.fail(f"mesh {mesh_index}: extras.targetNames holds duplicate names")
        for n in names:
            if n not in names_order:
                names_order.append(n)
        linear, shift = world[:3, :3], world[:3, 3]
        flip = np.linalg.det(linear) < 0
        # an identity placement is skipped, not multiplied out: that keeps every float32 bit (-0.0 included)
        placed = not np.array_equal(world, np.eye(4))
        shared: dict[str, tuple[int, int]] = {}  # primitives sharing one attribute set share their vertices
        for prim_index, prim in enumerate(prims):
            where = f"mesh {mesh_index} primitive {prim_index}"
            if prim.get("mode", 4) != 4:
                raise rd.fail(f"{where} has mode {prim.get('mode')}; only triangle lists (mode 4) make a face")
            attrs = prim.get("attributes", {})
            if "POSITION" not in attrs:
                raise rd.fail(f"{where} has no POSITION attribute")
            targets = prim.get("targets", [])
            if len(targets) != n_targets:
                raise rd.fail(f"{where} has {len(targets)} morph targets, primitive 0 has {n_targets}")
            key = json.dumps([attrs, targets], sort_keys=True)
            if key in shared:
                start, nv = shared[key]
            else:
                p = rd.accessor(attrs["POSITION"], f"{where} POSITION", ("VEC3",), float_only)
                nv = len(p)
                start = base
                shared[key] = (start, nv)
                positions.append((p.astype(np.float64) @ linear.T + shift).astype(np.float32) if placed else p)
                if "TEXCOORD_0" in attrs:
                    uv = rd.accessor(attrs["TEXCOORD_0"], f"{where} TEXCOORD_0", ("VEC2",),
                                     (_FLOAT, _UBYTE, _USHORT), normalized_ok=True)
                    if len(uv) != nv:
                        raise rd.fail(f"{where}: TEXCOORD_0 has {len(uv)} elements, POSITION {nv}")
                    uvs.append(np.column_stack([uv[:, 0], np.float32(1.0) - uv[:, 1]]).astype(np.float32))
                    has_uv = True
                else:
                    uvs.append(np.zeros((nv, 2), np.float32))
                if FACSIM_VERTEX in attrs:
                    vm = rd.accessor(attrs[FACSIM_VERTEX], f"{where} {FACSIM_VERTEX}", ("SCALAR",), float_only)
                    if len(vm) != nv or (vm != np.rint(vm)).any() or vm.min() < 0:
                        raise rd.fail(f"{where}: {FACSIM_VERTEX} must hold {nv} whole numbers >= 0")
                    vmaps.append(vm[:, 0].astype(np.int64))
                else:
                    all_vmap = False
                block = {}
                for k, target in enumerate(targets):
                    if "POSITION" in target:
                        d = rd.accessor(target["POSITION"], f"{where} target {k} '{names[k]}' POSITION", ("VEC3",),
                                        float_only)
                        if len(d) != nv:
                            raise rd.fail(f"{where} target {k} '{names[k]}': POSITION has {len(d)} elements, "
                                          f"the primitive's POSITION {nv}")
                        block[names[k]] = (d.astype(np.float64) @ linear.T).astype(np.float32) if placed else d
                per_vertex_targets.append(block)
                base += nv
            if "indices" in prim:
                idx = rd.accessor(prim["indices"], f"{where} indices", ("SCALAR",), (_UBYTE, _USHORT, _UINT))
                idx = idx[:, 0].astype(np.int64)
            else:
                idx = np.arange(nv, dtype=np.int64)
            if len(idx) % 3:
                raise rd.fail(f"{where}: {len(idx)} indices is not a whole number of triangles")
            if len(idx) and idx.max() >= nv:
                raise rd.fail(f"{where}: index {int(idx.max())} is past the primitive's {nv} vertices")
            t = idx.reshape(-1, 3) + start
            tris.append(t[:, ::-1] if flip else t)
            mat = prim.get("material")
            mname = ""
            if mat is not None:
                mname = str(rd._item("materials", mat, f"{where} material").get("name", f"material_{mat}"))
            if mname not in material_names:
                material_names.append(mname)
            tri_mat.append(np.full(len(t), material_names.index(mname), np.int64))
    pos = np.concatenate(positions)
    deltas = np.zeros((len(names_order), len(pos), 3), np.float32)
    for block, start in zip(per_vertex_targets, _starts(positions)):
        for name, d in block.items():
            deltas[names_order.index(name), start:start + len(d)] = d
    facsim = rd.doc.get("extras", {}).get("facsim", {}) if isinstance(rd.doc.get("extras"), dict) else {}
    arrays = {}
    if isinstance(facsim, dict):
        for name, index in (facsim.get("accessors") or {}).items():
            arrays[name] = rd.accessor(index, f"extras.facsim {name}", ("SCALAR",), (_UBYTE, _UINT))[:, 0]
    else:
        facsim = {}
    return GltfMesh(
        positions=pos,
        triangles=np.concatenate(tris) if tris else np.zeros((0, 3), np.int64),
        uv=np.concatenate(uvs) if has_uv else None,
        target_names=tuple(names_order),
        deltas=deltas,
        triangle_material=np.concatenate(tri_mat),
        material_names=tuple(material_names),
        facsim=facsim,
        facsim_arrays=arrays,
        facsim_vertex=np.concatenate(vmaps) if all_vmap and vmaps else None,
    )


def _starts(blocks: list[np.ndarray]) -> list[int]:
    out, s = [], 0
    for b in blocks:
        out.append(s)
        s += len(b)
    return out
