"""Render vertices for a rig whose texture coordinates are per triangle corner: split at the UV seams.

GL draws indexed vertices whose attributes are all per vertex, but a rig's UVs are per corner
(:attr:`~stimuli.rig.facerig.FaceRig.uv_corners`): a rig vertex on a seam has two or more UVs. The renderer
therefore draws one vertex per distinct (rig vertex, UV) pair and gathers every per-rig-vertex array (positions,
normals, weights) onto them through one index.
"""

from __future__ import annotations

import numpy as np

__all__ = ["split_at_uv_seams"]


def split_at_uv_seams(triangles: np.ndarray, uv_corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One render vertex per distinct (rig vertex, UV) pair.

    Parameters
    ----------
    triangles : (m, 3) int
        Rig vertex indices.
    uv_corners : (m, 3, 2) float32
        The UV of each triangle corner (corners of one vertex that share a UV have bit-identical values, as the
        source mesh's shared UV indices give them).

    Returns
    -------
    gather : (r,) int64
        The rig vertex of each render vertex. Render vertex ``i < n`` is rig vertex ``i`` (with the UV of its
        first corner); the seams' extra copies follow, in order of first appearance.
    render_triangles : (m, 3) uint32
        The triangles over the render vertices (same order and winding).
    uv : (r, 2) float32
        Each render vertex's UV.

    Every rig vertex must be used by a triangle (:class:`~stimuli.rig.facerig.FaceRig` checks it).

    Examples
    --------
    >>> tri = np.array([[0, 1, 2], [2, 1, 3]])
    >>> uv = np.array([[[0, 0], [1, 0], [0, 1]], [[0, 1], [1, 0], [1, 1]]], np.float32)
    >>> g, t, u = split_at_uv_seams(tri, uv)
    >>> g.tolist(), t.tolist()
    ([0, 1, 2, 3], [[0, 1, 2], [2, 1, 3]])
    >>> uv[1, 0] = (0.5, 1.0)   # vertex 2 gets a second UV in the second triangle: a seam
    >>> g, t, u = split_at_uv_seams(tri, uv)
    >>> g.tolist(), t.tolist()
    ([0, 1, 2, 3, 2], [[0, 1, 2], [4, 1, 3]])
    """
    tri = np.asarray(triangles, np.int64).reshape(-1)
    uv = np.ascontiguousarray(uv_corners, np.float32).reshape(-1, 2)
    n = int(tri.max()) + 1
    bits = uv.view(np.uint32).astype(np.int64)
    keys = np.column_stack([tri, bits[:, 0], bits[:, 1]])
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    key_vertex = tri[first]
    # each rig vertex keeps its number for the key of its first corner; later keys (seam copies) follow
    order = np.argsort(first, kind="stable")
    ids = np.empty(len(first), np.int64)
    seen = np.zeros(n, bool)
    extra = n
    for k in order:
        v = key_vertex[k]
        if seen[v]:
            ids[k] = extra
            extra += 1
        else:
            ids[k] = v
            seen[v] = True
    gather = np.empty(extra, np.int64)
    gather[ids] = key_vertex
    out_uv = np.empty((extra, 2), np.float32)
    out_uv[ids] = uv[first]
    return gather, ids[inverse].reshape(-1, 3).astype(np.uint32), out_uv
