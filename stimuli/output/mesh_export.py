"""Where blended faces become mesh files: OBJ, PLY and glTF binary (GLB) through trimesh, atomically.

The vertex order is kept exactly (``process=False``: trimesh neither merges nor reorders vertices), so a
file's vertex ``i`` is the rig's vertex ``i`` and per-vertex data (regions, weights) lines up. Load with
``trimesh.load(path, process=False, maintain_order=True)`` to keep it on the way back (a GLB loads as a
scene holding one mesh; ``force='mesh'`` would drop the stored normals).

Metadata goes into each format's own place, as one JSON object (sorted keys, ASCII):

- ``.obj``: the first line, ``# facsim-metadata {...}``;
- ``.ply`` (binary little-endian): a header line ``comment facsim-metadata {...}``;
- ``.glb``: the mesh's glTF ``extras`` (trimesh reads it back into ``geometry.metadata``).

Files are written to a hidden temporary file beside the target and moved into place with :func:`os.replace`,
so a failure leaves no partial file and an existing file untouched; :func:`check_mesh_path` refuses a bad
extension or directory before any work.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import OutputError
from .files import write_atomically
from .images import _check_directory, jsonable, metadata_json

__all__ = ["MESH_FORMATS", "METADATA_TAG", "check_mesh_path", "export_mesh"]

#: The mesh file extensions :func:`export_mesh` writes (case-insensitive) and trimesh's name for each.
MESH_FORMATS: dict[str, str] = {".obj": "obj", ".ply": "ply", ".glb": "glb"}

#: The tag before the metadata JSON in OBJ comments and PLY header comments.
METADATA_TAG = "facsim-metadata"


def check_mesh_path(path: str | os.PathLike) -> Path:
    """Check that :func:`export_mesh` can write ``path``: a known extension and a writable directory.

    Raises :class:`~stimuli.errors.OutputError` naming the path, the reason and, for an unknown extension,
    the valid ones. Creates nothing that outlives the call.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in MESH_FORMATS:
        raise OutputError(
            f"cannot write mesh {str(p)!r}: unsupported extension {ext or '(none)'!r}; "
            f"valid extensions: {', '.join(MESH_FORMATS)}"
        )
    return _check_directory(p, "mesh")


def _arrays(vertices, triangles, normals) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    v = np.asarray(vertices)
    if v.ndim != 2 or v.shape[1] != 3 or v.dtype.kind not in "fiu":
        raise ValueError(f"vertices must be an (n, 3) float array, got shape {v.shape} dtype {v.dtype}")
    v = v.astype(np.float32, copy=False)
    if not np.isfinite(v).all():
        raise ValueError("vertices hold NaN or infinite values")
    t = np.asarray(triangles)
    if t.ndim != 2 or t.shape[1] != 3 or t.dtype.kind not in "iu":
        raise ValueError(f"triangles must be an (m, 3) integer array, got shape {t.shape} dtype {t.dtype}")
    if t.size and (t.min() < 0 or t.max() >= len(v)):
        raise ValueError(f"triangles index vertices 0..{len(v) - 1}, found {int(t.min())}..{int(t.max())}")
    n = None
    if normals is not None:
        n = np.asarray(normals, np.float32)
        if n.shape != v.shape:
            raise ValueError(f"normals must have the vertices' shape {v.shape}, got {n.shape}")
        if not np.isfinite(n).all():
            raise ValueError("normals hold NaN or infinite values")
    return v, t.astype(np.int64, copy=False), n


def _encode(kind: str, mesh, meta: dict, normals: bool) -> bytes:
    """The file's bytes, metadata included."""
    import trimesh.exchange.obj  # trimesh is heavy: loaded only when a mesh is written
    import trimesh.exchange.ply

    line = f"{METADATA_TAG} {metadata_json(meta)}" if meta else None
    if kind == "obj":
        # digits=9 round-trips every float32 to within half a unit in the 9th significant place
        text = trimesh.exchange.obj.export_obj(mesh, include_normals=normals, include_color=False,
                                               include_texture=False, digits=9, header=line)
        return text.encode("ascii")
    if kind == "ply":
        data = trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=normals)
        if line is None:
            return data
        head, sep, body = data.partition(b"end_header\n")
        lines = head.split(b"\n")
        # after "ply" and "format ...": PLY allows comments anywhere in the header
        lines.insert(2, f"comment {line}".encode("ascii"))
        return b"\n".join(lines) + sep + body
    mesh.metadata.update(meta)  # glTF extras
    return mesh.export(file_type="glb", include_normals=normals)


def export_mesh(
    path: str | os.PathLike,
    vertices,
    triangles,
    *,
    normals=None,
    metadata: dict | None = None,
) -> Path:
    """Write a triangle mesh to ``path`` (``.obj``, ``.ply`` or ``.glb``) and return the path.

    ``vertices``: ``(n, 3) float32`` (other real types are converted), ``triangles``: ``(m, 3) int``
    indices into ``vertices``, counter-clockwise from outside; ``normals``: optional ``(n, 3)`` per-vertex
    normals, written when given. ``metadata`` (a JSON-able dict; numpy values are converted) is embedded as
    the module docstring says. Raises :class:`~stimuli.errors.OutputError` for a bad path and
    :class:`ValueError` for bad arrays, before anything is written.

    >>> import tempfile, trimesh
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     written = export_mesh(Path(folder) / "tri.ply", v, [[0, 1, 2]])
    ...     trimesh.load(written, process=False).vertices.shape
    (3, 3)
    """
    p = check_mesh_path(path)
    v, t, n = _arrays(vertices, triangles, normals)
    meta = jsonable(metadata or {})
    if not isinstance(meta, dict):
        raise TypeError(f"metadata must be a dict, got {type(metadata).__name__}")

    import trimesh  # heavy: loaded only when a mesh is written

    mesh = trimesh.Trimesh(vertices=v, faces=t, vertex_normals=n, process=False, validate=False)
    data = _encode(MESH_FORMATS[p.suffix.lower()], mesh, meta, normals=n is not None)

    return write_atomically(p, lambda tmp: tmp.write_bytes(data), what="mesh ")
