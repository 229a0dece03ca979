"""The rig as glTF: default rig -> GLB -> import gives the same rig; trimesh reads the base mesh; bad files are
refused naming the accessor or the problem."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from stimuli.errors import RigError
from stimuli.rig.gltf import FACSIM_VERTEX, glb_bytes, read_gltf, write_glb
from stimuli.rig.importing import import_rig


@pytest.fixture(scope="module")
def glb(rig, tmp_path_factory):
    return write_glb(rig, tmp_path_factory.mktemp("glb") / "face.glb")


def split_glb(data: bytes) -> tuple[dict, bytes]:
    length = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + length]), data[20 + length + 8:]


def join_glb(doc: dict, binary: bytes) -> bytes:
    text = json.dumps(doc).encode()
    text += b" " * ((-len(text)) % 4)
    total = 12 + 8 + len(text) + 8 + len(binary)
    return (struct.pack("<III", 0x46546C67, 2, total) + struct.pack("<II", len(text), 0x4E4F534A) + text
            + struct.pack("<II", len(binary), 0x004E4942) + binary)


def test_round_trip_gives_the_same_rig(rig, glb):
    imported = import_rig(glb)
    back = imported.rig
    assert imported.warnings == []
    # float32-exact: positions and deltas are written as float32, deltas re-quantised to the same thousandths
    assert np.array_equal(back.neutral, rig.neutral)
    assert np.array_equal(back.triangles, rig.triangles)
    assert back.target_names == rig.target_names
    assert np.array_equal(back.deltas, rig.deltas)
    # glTF flips v (1 - v): float32 rounding of the flip, at most 2^-25
    assert np.abs(back.uv_corners - rig.uv_corners).max() <= 2.0 ** -25
    assert np.array_equal(back.vertex_material, rig.vertex_material)
    assert np.array_equal(back.triangle_material, rig.triangle_material)
    assert back.material_names == rig.material_names and back.region_names == rig.region_names
    assert np.array_equal(back.region_weights, rig.region_weights)
    assert all(np.array_equal(back.landmarks[k], rig.landmarks[k]) for k in rig.landmarks)
    assert back.version == rig.version and back.cc0_notice == rig.cc0_notice and back.au_mapping_toml == ""
    assert back.provenance["importer_version"] and back.provenance["exported_rig_version"] == rig.version


def test_file_layout_is_standard_gltf(rig, glb):
    doc, _ = split_glb(glb.read_bytes())
    mesh = doc["meshes"][0]
    assert mesh["extras"]["targetNames"] == list(rig.target_names)
    assert len(mesh["weights"]) == rig.n_targets
    prim = mesh["primitives"][0]
    assert {"POSITION", "NORMAL", "TEXCOORD_0", FACSIM_VERTEX} <= set(prim["attributes"])
    assert len(prim["targets"]) == rig.n_targets and set(prim["targets"][0]) == {"POSITION"}
    assert [m["name"] for m in doc["materials"]] == list(rig.material_names)
    assert doc["extras"]["facsim"]["rig_version"] == rig.version
    pos = doc["accessors"][prim["attributes"]["POSITION"]]
    assert pos["min"] == pytest.approx(rig.neutral.min(0).tolist()) and pos["componentType"] == 5126


def test_trimesh_reads_the_base_mesh(rig, glb):
    scene = trimesh.load(glb, process=False)
    meshes = list(scene.geometry.values())
    assert sum(len(m.faces) for m in meshes) == len(rig.triangles)
    v = meshes[0].vertices
    # every glTF vertex is a rig vertex (split at UV seams only)
    doc, _ = split_glb(glb.read_bytes())
    vmap = read_gltf(glb).facsim_vertex
    assert np.allclose(v, rig.neutral[vmap], atol=1e-6)
    assert len(v) < 1.1 * rig.n_vertices


def test_a_plain_gltf_from_another_tool_imports_with_defaults(rig, glb, tmp_path):
    """Without facsim's extras and vertex map (what Blender writes back): seams are welded, materials come from
    the material names, landmarks and regions are estimated."""
    doc, binary = split_glb(glb.read_bytes())
    doc.pop("extras")
    for prim in doc["meshes"][0]["primitives"]:
        prim["attributes"].pop(FACSIM_VERTEX)
    path = tmp_path / "plain.glb"
    path.write_bytes(join_glb(doc, binary))
    imported = import_rig(path)
    back = imported.rig
    assert back.n_vertices == rig.n_vertices and len(back.triangles) == len(rig.triangles)
    assert any("joined again" in w for w in imported.warnings)
    assert any("landmarks estimated" in w for w in imported.warnings)
    # the same shapes, vertex for vertex once matched by position
    order = np.lexsort(rig.neutral.T)
    order_b = np.lexsort(back.neutral.T)
    assert np.array_equal(back.neutral[order_b], rig.neutral[order])
    assert np.array_equal(back.deltas[:, order_b], rig.deltas[:, order])
    for name in ("eye_l", "eye_r", "chin", "head_top", "nose_tip"):
        assert np.linalg.norm(back.landmarks[name] - rig.landmarks[name]) < 0.05, name
    assert back.material_names == rig.material_names
    assert (back.vertex_material == rig.material_names.index("eye")).sum() == (
        rig.vertex_material == rig.material_names.index("eye")).sum()


def _damaged(glb, tmp_path, change) -> "Path":
    doc, binary = split_glb(glb.read_bytes())
    binary = change(doc, bytearray(binary)) or binary
    path = tmp_path / "bad.glb"
    path.write_bytes(join_glb(doc, bytes(binary)))
    return path


def _nan_in_target(doc, binary):
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["targets"][3]["POSITION"]]
    view = doc["bufferViews"][acc["bufferView"]]
    struct.pack_into("<f", binary, view["byteOffset"] + 12 * 7, float("nan"))
    return binary


@pytest.mark.parametrize("change, message", [
    (_nan_in_target, "target 3 'browOuterUpLeft' POSITION) holds 1 NaN or infinite values"),
    (lambda d, b: d["accessors"][0].update(count=10**7), "needs 120000000 bytes of bufferView"),
    (lambda d, b: d["accessors"][0].update(componentType=5123), "has componentType 5123, expected 5126"),
    (lambda d, b: d["accessors"][0].update(type="VEC2"), "has type 'VEC2', expected VEC3"),
    (lambda d, b: d["bufferViews"][0].update(byteLength=10**9), "past the end of buffer 0"),
    (lambda d, b: d["accessors"][0].update(max=[0.0, 0.0, 0.0]), "outside its declared max"),
    (lambda d, b: d.update(extensionsRequired=["KHR_draco_mesh_compression"]), "KHR_draco_mesh_compression"),
    (lambda d, b: d["meshes"][0]["extras"].update(targetNames=["a"]), "extras.targetNames must list 132 names"),
    (lambda d, b: d["meshes"][0]["primitives"][0].update(mode=0), "only triangle lists"),
])
def test_bad_accessors_are_named(glb, tmp_path, change, message):
    path = _damaged(glb, tmp_path, change)
    with pytest.raises(RigError) as err:
        read_gltf(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_truncated_and_foreign_files(glb, tmp_path):
    data = glb.read_bytes()
    cut = tmp_path / "cut.glb"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(RigError, match="truncated"):
        read_gltf(cut)
    not_glb = tmp_path / "x.glb"
    not_glb.write_bytes(b"PK\x03\x04 not a glb")
    with pytest.raises(RigError, match="not a GLB file"):
        read_gltf(not_glb)


def test_gltf_json_with_a_data_uri_reads_like_the_glb(rig, tmp_path):
    import base64

    doc, binary = split_glb(glb_bytes(rig))
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(binary).decode()
    path = tmp_path / "face.gltf"
    path.write_text(json.dumps(doc))
    back = import_rig(path).rig
    assert np.array_equal(back.neutral, rig.neutral) and np.array_equal(back.deltas, rig.deltas)


def _plain(doc: dict) -> dict:
    doc.pop("extras")
    for prim in doc["meshes"][0]["primitives"]:
        prim["attributes"].pop(FACSIM_VERTEX)
    return doc


def test_node_transforms_and_sparse_targets_are_read(rig, tmp_path):
    """A file in metres, placed by its node (scale 0.1, moved), one target stored as a sparse accessor."""
    doc, binary = split_glb(glb_bytes(rig))
    doc = _plain(doc)
    doc["nodes"] = [{"name": "root", "children": [1], "translation": [0.0, 1.0, 0.0]},
                    {"name": "head", "mesh": 0, "scale": [0.1, 0.1, 0.1]}]
    doc["scenes"] = [{"nodes": [0]}]
    k = rig.target_index("jawOpen")
    acc_index = doc["meshes"][0]["primitives"][0]["targets"][k]["POSITION"]
    dense = read_gltf_accessor(doc, binary, acc_index)
    moved = np.flatnonzero(np.abs(dense).sum(axis=1))
    extra = moved.astype(np.uint32).tobytes() + dense[moved].astype(np.float32).tobytes()
    offset = len(binary)
    binary = binary + extra
    doc["buffers"][0]["byteLength"] = len(binary)
    doc["bufferViews"] += [{"buffer": 0, "byteOffset": offset, "byteLength": 4 * len(moved)},
                           {"buffer": 0, "byteOffset": offset + 4 * len(moved), "byteLength": 12 * len(moved)}]
    nv = len(doc["bufferViews"])
    doc["accessors"][acc_index] = {"componentType": 5126, "type": "VEC3", "count": len(dense),
                                   "sparse": {"count": int(len(moved)),
                                              "indices": {"bufferView": nv - 2, "componentType": 5125},
                                              "values": {"bufferView": nv - 1}}}
    path = tmp_path / "metres.glb"
    path.write_bytes(join_glb(doc, binary))
    imported = import_rig(path)
    back = imported.rig
    assert any("look like metres: rescaled by 10" in w for w in imported.warnings)
    # vertex for vertex by nearest position (sorting by coordinates would pair wrongly where two vertices' z
    # differ by one float step, which the rounding below can swap)
    from scipy.spatial import cKDTree

    dist, match = cKDTree(rig.neutral + [0, 10.0, 0]).query(back.neutral)
    assert len(np.unique(match)) == rig.n_vertices
    # scaled by 0.1 then 10 and moved by 1 dm in y: float rounding, well under a micrometre
    assert dist.max() < 1e-5
    assert np.abs(back.deltas - rig.deltas[:, match]).max() < 1e-3 + 1e-6
    assert np.abs(back.deltas[k]).max() > 0.1


def read_gltf_accessor(doc, binary, index) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    start = view["byteOffset"] + acc.get("byteOffset", 0)
    return np.frombuffer(binary, np.float32, acc["count"] * 3, start).reshape(-1, 3)
