"""Geometric checks of a deformed face mesh: self-intersections, stretched (torn) edges, flipped triangles.

Used to prove that expressions stay clean on every identity (lips and lids at intensity E); plain numpy.

* :func:`self_intersections`: pairs of triangles of a subset that cross each other. Two triangles that share
  no vertex intersect (outside the coplanar case) exactly when an edge of one pierces the other, so every
  edge of the subset is tested against every triangle of the subset whose bounding box its own overlaps
  (a uniform grid of cells gives the candidates; Moller-Trumbore segment-triangle test).
* :func:`intersection_depth`: how deep each crossing pair interpenetrates (a graze of a few hundredths of a
  millimetre where pressed lips meet is invisible; a lid passing through the other lid is not).
* :func:`edge_stretch`: per edge, deformed length / rest length (a tear shows as a very long edge).
* :func:`flipped_triangles`: triangles whose normal turned by more than 90 degrees from the rest pose.
"""

from __future__ import annotations

import numpy as np

__all__ = ["self_intersections", "intersection_depth", "edge_stretch", "flipped_triangles", "unique_edges"]


def unique_edges(triangles: np.ndarray) -> np.ndarray:
    """``(e, 2) int64``: the undirected edges of ``triangles`` ``(m, 3)``, each once, sorted."""
    t = np.asarray(triangles, np.int64)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def edge_stretch(rest: np.ndarray, deformed: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(edges (e, 2) int64, ratio (e,) float64)``: deformed / rest length of every edge of ``triangles``."""
    e = unique_edges(triangles)
    r = np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1)
    d = np.linalg.norm(deformed[e[:, 0]] - deformed[e[:, 1]], axis=1)
    return e, d / np.maximum(r, 1e-12)


def flipped_triangles(rest: np.ndarray, deformed: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Indices of triangles whose normal points away (dot < 0) from its rest-pose normal."""
    def normals(p):
        t = p[np.asarray(triangles, np.int64)].astype(np.float64)
        return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])

    return np.flatnonzero(np.einsum("ij,ij->i", normals(rest), normals(deformed)) < 0.0)


def self_intersections(vertices: np.ndarray, triangles: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """``(k, 2) int64``: index pairs (into ``triangles``) of triangles that cross, each pair once (i < j).

    ``vertices`` ``(n, 3)``, ``triangles`` ``(m, 3)``; triangles sharing a vertex are never reported (they
    meet by construction). Cost: about (edges x nearby triangles); fine for a few thousand triangles.
    """
    p = np.asarray(vertices, np.float64)
    tri = np.asarray(triangles, np.int64)
    m = len(tri)
    if m < 2:
        return np.zeros((0, 2), np.int64)
    corners = p[tri]                                   # (m, 3, 3)
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    cell = float(np.median(hi - lo)) * 2.0 or 1.0
    origin = lo.min(axis=0)
    # triangle -> grid cells it overlaps
    c_lo = np.floor((lo - origin) / cell).astype(np.int64)
    c_hi = np.floor((hi - origin) / cell).astype(np.int64)
    buckets: dict[tuple, list[int]] = {}
    for i in range(m):
        for x in range(c_lo[i, 0], c_hi[i, 0] + 1):
            for y in range(c_lo[i, 1], c_hi[i, 1] + 1):
                for z in range(c_lo[i, 2], c_hi[i, 2] + 1):
                    buckets.setdefault((x, y, z), []).append(i)
    pairs = set()
    for members in buckets.values():
        if len(members) > 1:
            a = np.asarray(members)
            ii, jj = np.meshgrid(a, a, indexing="ij")
            keep = ii < jj
            pairs.update(zip(ii[keep].tolist(), jj[keep].tolist()))
    if not pairs:
        return np.zeros((0, 2), np.int64)
    cand = np.asarray(sorted(pairs), np.int64)
    # drop pairs that share a vertex or whose boxes do not overlap
    share = (tri[cand[:, 0]][:, :, None] == tri[cand[:, 1]][:, None, :]).any(axis=(1, 2))
    overlap = ((lo[cand[:, 0]] <= hi[cand[:, 1]]) & (lo[cand[:, 1]] <= hi[cand[:, 0]])).all(axis=1)
    cand = cand[~share & overlap]
    hit = np.zeros(len(cand), bool)
    for first, second in ((0, 1), (1, 0)):
        edges_of, faces_of = cand[:, first], cand[:, second]
        for k in range(3):
            s0 = corners[edges_of, k]
            s1 = corners[edges_of, (k + 1) % 3]
            hit |= _segment_hits_triangle(s0, s1, corners[faces_of], eps)
    return cand[hit]


def intersection_depth(vertices: np.ndarray, triangles: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """``(k,) float64``: for each crossing pair (rows of :func:`self_intersections`), the smaller of the two
    triangles' penetrations, each the lesser extent of its corners on either side of the other's plane
    (mesh units): about how far one must move along a normal to part them."""
    if len(pairs) == 0:
        return np.zeros(0)
    c = np.asarray(vertices, np.float64)[np.asarray(triangles, np.int64)]

    def into(a, b):
        n = np.cross(c[b, 1] - c[b, 0], c[b, 2] - c[b, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        dist = np.einsum("ikj,ij->ik", c[a] - c[b, :1], n)
        return np.minimum(np.clip(dist, 0, None).max(axis=1), np.clip(-dist, 0, None).max(axis=1))

    return np.minimum(into(pairs[:, 0], pairs[:, 1]), into(pairs[:, 1], pairs[:, 0]))


def _segment_hits_triangle(s0, s1, tri, eps):
    """Moller-Trumbore, vectorised: does the segment s0-s1 pierce triangle ``tri`` (strictly inside both)?"""
    d = s1 - s0
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(a) > eps
    f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
    s = s0 - tri[:, 0]
    u = f * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = f * np.einsum("ij,ij->i", d, q)
    t = f * np.einsum("ij,ij->i", e2, q)
    return ok & (u > eps) & (v > eps) & (u + v < 1 - eps) & (t > eps) & (t < 1 - eps)
