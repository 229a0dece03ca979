"""The order in which the renderer hands a rig's triangles to GL: one that reuses shaded vertices.

llvmpipe (like a GPU) keeps recently shaded vertices in a small cache while it walks an indexed draw, so a
triangle order in which neighbours follow each other shades each vertex fewer times and bins neighbouring
triangles together. :func:`cache_friendly_order` is the "tipsify" algorithm of Sander, Nehab & Barczak
(2007, "Fast triangle reordering for vertex locality and reduced overdraw", ACM TOG 26(3):89): it fans
around one vertex at a time, emitting its remaining triangles, then moves to the neighbour that is still in
the cache and has the fewest triangles left (or, at a dead end, to the most recently emitted vertex that
still has some). It runs in time linear in the mesh.

The order changes no pixel (each triangle rasterises the same wherever it comes in the draw; the depth test
keeps the nearest fragment), only the vertex work (``bench/README.md`` has what it saves).
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["cache_friendly_order", "average_cache_miss_ratio"]

#: vertices the ordering assumes the cache holds (llvmpipe's is larger; a smaller assumption still suits it)
CACHE_SIZE = 24

_ORDERS: dict[str, np.ndarray] = {}


def cache_friendly_order(triangles: np.ndarray, cache_size: int = CACHE_SIZE) -> np.ndarray:
    """A permutation of ``triangles`` ``(m, 3)`` (indices into it, ``(m,) int64``) for vertex-cache reuse.

    Every triangle appears exactly once; each keeps its own vertex order (so its winding, and culling, are
    unchanged). Results are remembered per mesh, so renderers built on the same rig pay once.
    """
    tris = np.ascontiguousarray(triangles, np.int64)
    if tris.ndim != 2 or tris.shape[1] != 3:
        raise ValueError(f"triangles must have shape (m, 3), got {tris.shape}")
    key = hashlib.blake2b(tris.tobytes() + cache_size.to_bytes(4, "little"), digest_size=16).hexdigest()
    if key not in _ORDERS:
        _ORDERS[key] = _tipsify(tris, cache_size)
    return _ORDERS[key].copy()


def _tipsify(tris: np.ndarray, k: int) -> np.ndarray:
    m = len(tris)
    if m == 0:
        return np.zeros(0, np.int64)
    n = int(tris.max()) + 1
    # vertex -> its triangles, as CSR arrays
    flat = tris.reshape(-1)
    by_vertex = np.argsort(flat, kind="stable") // 3
    start = np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=n))]).tolist()
    adjacency = by_vertex.tolist()
    corners = tris.tolist()
    live = np.bincount(flat, minlength=n).tolist()  # triangles not yet emitted, per vertex
    stamp = [0] * n  # "time" a vertex last entered the cache
    emitted = [False] * m
    dead_end: list[int] = []
    order: list[int] = []
    clock, cursor, fan = k + 1, 0, 0
    while fan >= 0:
        ring = []
        for t in adjacency[start[fan]:start[fan + 1]]:
            if emitted[t]:
                continue
            emitted[t] = True
            order.append(t)
            for v in corners[t]:
                dead_end.append(v)
                ring.append(v)
                live[v] -= 1
                if clock - stamp[v] > k:  # not in the cache: it enters now
                    stamp[v] = clock
                    clock += 1
        # the next fan: among the ring's vertices still in the cache after fanning around them, the one that
        # entered it earliest; else the most recent dead end with triangles left; else the next such vertex
        fan, best = -1, -1
        for v in ring:
            if live[v] > 0:
                priority = clock - stamp[v] if clock - stamp[v] + 2 * live[v] <= k else 0
                if priority > best:
                    fan, best = v, priority
        if fan < 0:
            while dead_end:
                d = dead_end.pop()
                if live[d] > 0:
                    fan = d
                    break
        if fan < 0:
            while cursor < n and live[cursor] == 0:
                cursor += 1
            fan = cursor if cursor < n else -1
    return np.asarray(order, np.int64)


def average_cache_miss_ratio(triangles: np.ndarray, cache_size: int = CACHE_SIZE) -> float:
    """Vertices shaded per triangle through a FIFO cache of ``cache_size`` (the ACMR: 3 with no reuse, about
    0.5 at best on a large closed mesh)."""
    tris = np.asarray(triangles)
    queue: list[int] = []
    held: set[int] = set()
    misses = 0
    for v in tris.reshape(-1).tolist():
        if v in held:
            continue
        misses += 1
        queue.append(v)
        held.add(v)
        if len(queue) > cache_size:
            held.discard(queue.pop(0))
    return misses / max(len(tris), 1)
