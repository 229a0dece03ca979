"""The eyelash cards of the hm08 head: their card coordinates, and moves that follow the lids.

hm08 carries two eyelash cards per eye (``helper-l/r-eyelashes-2`` on the upper lid, ``-1`` on the lower):
quad strips five vertices deep, from a root row on the lid margin out to the tips, meant for an alpha-textured
lash strip. The default rig keeps them as the material ``lash``; the renderer draws strands on them
procedurally (``stimuli/render/shaders/parts.glsl``) from **card coordinates**, which the rig stores as the
lash triangles' ``uv_corners`` in place of hm08's atlas UVs (they point into a lash texture nobody ships):

* ``u`` along the lid, 0 at the inner canthus to 1 at the outer one on an upper card, 2 to 3 on a lower card;
* ``v`` from the root (0) to the tip (1), by arc length along each column of the strip.

The shape targets move the cards with the lids. Where a target moves a lid but not its lashes, or moves the
lashes so that their roots leave the lid (the closing units: the upper lashes pass into the closed lid), the
lashes' moves are derived from the lid: each column of a card follows the best rigid motion (Kabsch) of the lid
vertices nearest its root, and the build records which targets got derived moves, and why.

Coordinates are base-mesh units (decimetres): +y up, +z out of the face, +x the subject's left.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

__all__ = ["LASH_GROUPS", "card_coordinates", "lid_anchors", "derive_lash_moves"]

#: hm08 groups of the eyelash cards (``-2`` upper lid, ``-1`` lower lid; the build checks which is which)
LASH_GROUPS = ("helper-l-eyelashes-1", "helper-l-eyelashes-2", "helper-r-eyelashes-1", "helper-r-eyelashes-2")
#: lid vertices whose motion a lash column follows (the nearest skin vertices to its root)
ANCHORS_PER_ROOT = 8


def _boundary_chains(quads: list[list[int]]) -> tuple[list[list[int]], dict[int, set[int]]]:
    """The boundary of a quad strip split at its four corners into chains (each from corner to corner), and
    the vertex adjacency of the strip."""
    nb: dict[int, set[int]] = defaultdict(set)
    count: dict[tuple[int, int], int] = defaultdict(int)
    for q in quads:
        for a, b in zip(q, q[1:] + q[:1]):
            nb[a].add(b)
            nb[b].add(a)
            count[(min(a, b), max(a, b))] += 1
    bnb: dict[int, list[int]] = defaultdict(list)
    for (a, b), k in count.items():
        if k == 1:
            bnb[a].append(b)
            bnb[b].append(a)
    corners = sorted(i for i in nb if len(nb[i]) == 2)
    if len(corners) != 4 or any(len(n) != 2 for n in bnb.values()):
        raise ValueError(f"an eyelash card is not a simple quad strip ({len(corners)} corners)")
    # walk the boundary loop once, from the first corner, cutting it at every corner
    loop, prev, cur = [corners[0]], None, corners[0]
    while True:
        nxt = next(n for n in bnb[cur] if n != prev) if prev is not None else bnb[cur][0]
        if nxt == corners[0]:
            break
        loop.append(nxt)
        prev, cur = cur, nxt
    cuts = [k for k, i in enumerate(loop) if i in corners] + [len(loop)]
    chains = [loop[cuts[k]:cuts[k + 1] + 1] if k < 3 else loop[cuts[k]:] + [loop[0]] for k in range(4)]
    return chains, nb


def card_coordinates(p: np.ndarray, quads: list[list[int]], eye_centre: np.ndarray, eye_radius: float,
                     lower: bool) -> dict[int, tuple[float, float]]:
    """Card coordinates ``{vertex: (u, v)}`` of one eyelash card (see the module docstring).

    ``p`` (n, 3) positions; ``quads`` the card's faces as vertex lists; the root row is the long boundary
    side nearest the eyeball (``eye_centre``, ``eye_radius``); ``u`` runs from the end nearer the midline.
    """
    chains, nb = _boundary_chains(quads)
    long_sides = sorted(chains, key=len)[2:]
    gap = [float(np.mean(np.abs(np.linalg.norm(p[c] - eye_centre, axis=1) - eye_radius))) for c in long_sides]
    root = long_sides[int(np.argmin(gap))]
    if abs(p[root[0], 0]) > abs(p[root[-1], 0]):
        root = root[::-1]
    seg = np.linalg.norm(np.diff(p[root], axis=0), axis=1)
    u_root = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    # walk each column from its root outwards: in a grid strip every vertex has one neighbour a row further out
    row = {i: 0 for i in root}
    frontier = list(root)
    depth = 0
    while frontier:
        depth += 1
        nxt = []
        for i in frontier:
            for j in nb[i]:
                if j not in row:
                    row[j] = depth
                    nxt.append(j)
        frontier = nxt
    out: dict[int, tuple[float, float]] = {}
    for k, r in enumerate(root):
        column = [r]
        while True:
            up = [j for j in nb[column[-1]] if row[j] == row[column[-1]] + 1]
            if len(up) != 1:
                break
            column.append(up[0])
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[column], axis=0), axis=1))])
        for i, s in zip(column, length / length[-1]):
            out[i] = (float(u_root[k]) + (2.0 if lower else 0.0), float(s))
    if len(out) != len(row):
        raise ValueError("an eyelash card's columns do not cover it (not a grid strip)")
    return out


def lid_anchors(p: np.ndarray, roots: np.ndarray, skin: np.ndarray, k: int = ANCHORS_PER_ROOT) -> np.ndarray:
    """``(len(roots), k)`` indices of the skin vertices nearest each root position (the lid a column follows)."""
    idx = np.flatnonzero(skin)
    d = np.linalg.norm(p[idx][None, :, :] - roots[:, None, :], axis=2)
    return idx[np.argsort(d, axis=1, kind="stable")[:, :k]]


def _rigid(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rotation R and centroids (ca, cb) of the least-squares rigid motion a -> b (Kabsch)."""
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, ca, cb


def derive_lash_moves(p: np.ndarray, delta: np.ndarray, columns: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Lash moves that follow the lid: ``(n, 3)`` deltas, non-zero on lash vertices only.

    ``delta`` (n, 3) a target's moves of every vertex; ``columns`` per lash column (its vertices, the lid
    anchors of its root): the column moves with the rigid motion that best carries its anchors from ``p`` to
    ``p + delta``.
    """
    out = np.zeros_like(p)
    for verts, anchors in columns:
        a = p[anchors]
        if not np.abs(delta[anchors]).any():
            continue
        rot, ca, cb = _rigid(a, a + delta[anchors])
        out[verts] = (p[verts] - ca) @ rot.T + cb - p[verts]
    return out
