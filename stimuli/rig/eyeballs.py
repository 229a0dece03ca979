"""Finer eyeballs for the hm08 head: its eye helpers' front halves subdivided onto their spheres.

hm08's eye helper is a sphere of eight segments around the gaze axis (72 vertices, rings at 11.25 to 168.75
degrees from it). Between its vertices the facets lie inside the sphere by up to 7.6 % of its radius, more than
the lids' inner surface leaves between itself and the eyeball, so a lid could show a sliver of the socket
behind a facet. :func:`subdivide_eyes` splits every helper quad of the front half (up to the 90-degree ring)
into ``n`` x ``n`` quads whose new vertices lie on the helper's sphere; the rear half, always inside the head,
keeps hm08's quads.

Each new vertex is an **affine combination of its eye's helper vertices** (weights summing to one): the
sphere's centre (their mean) plus a fixed multiple of a point on a helper facet. Any motion the targets or an
identity give the helper that is affine (a turn of the eye, a shift, a scale) carries the new vertices with
it exactly, so their moves are the same combination of the helper's moves (:func:`derived_moves`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["EYE_GROUPS", "SUBDIVISIONS", "sphere_fit", "subdivide_eyes", "derived_moves"]

EYE_GROUPS = ("helper-l-eye", "helper-r-eye")
#: each front quad of a helper eye becomes SUBDIVISIONS x SUBDIVISIONS quads (8 segments -> 24 around the gaze)
SUBDIVISIONS = 3
# quads whose corners all lie within this angle of the gaze axis (radians) are subdivided
_FRONT = np.radians(90.5)


def sphere_fit(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The least-squares sphere through ``points`` (k, 3): ``(centre (3,) float64, radius)``. An eyeball's
    centre, whatever the spread of its vertices (the mean would lean toward a finer front). Points that fit
    no sphere well (fewer than four, or a flat or lopsided part whose fitted centre lies outside the points'
    bounding box) give their mean and mean distance from it."""
    p = np.asarray(points, np.float64)
    if len(p) >= 4:
        a = np.column_stack([2.0 * p, np.ones(len(p))])
        sol = np.linalg.lstsq(a, (p * p).sum(axis=1), rcond=None)[0]
        centre = sol[:3]
        if np.isfinite(sol).all() and (centre >= p.min(0)).all() and (centre <= p.max(0)).all():
            return centre, float(np.sqrt(max(sol[3] + centre @ centre, 0.0)))
    centre = p.mean(0) if len(p) else np.zeros(3)
    return centre, float(np.linalg.norm(p - centre, axis=1).mean()) if len(p) else 0.0


def subdivide_eyes(v: np.ndarray, vt: np.ndarray, faces: list, n: int = SUBDIVISIONS):
    """Subdivide the eye helpers' front quads of an hm08 OBJ.

    ``v`` (N, 3) positions and ``vt`` (T, 2) UVs of the OBJ, ``faces`` its ``(group, [(vi, ti), ...])`` list.
    Returns ``(v2, vt2, faces2, sources, weights)``: the positions and UVs with the new vertices appended
    (their indices start at ``len(v)``, ``len(vt)``), the faces with each subdivided quad replaced by its
    ``n * n`` quads (in place of the original, winding kept), and per new vertex ``sources`` (d, 72) hm08
    vertex indices and ``weights`` (d, 72) float64, the affine combination that gives it.
    """
    v = np.asarray(v, np.float64)
    new_v, new_vt, new_src, new_w = [], [], [], []
    edge_points: dict[tuple, list[tuple[int, int]]] = {}
    out = []
    balls = {}
    for g in EYE_GROUPS:
        idx = np.unique([c[0] for grp, cs in faces if grp == g for c in cs])
        centre = v[idx].mean(0)
        balls[g] = (idx, centre, float(np.linalg.norm(v[idx] - centre, axis=1).mean()))

    def add(group, corners_v, corners_t, bary):
        """A new vertex on the sphere over the flat point sum(bary * corners): its (vi, ti)."""
        idx, centre, radius = balls[group]
        flat = bary @ v[corners_v]
        sigma = radius / np.linalg.norm(flat - centre)
        w = np.full(len(idx), (1.0 - sigma) / len(idx))
        for c, b in zip(corners_v, bary):
            w[np.searchsorted(idx, c)] += sigma * b
        new_v.append(w @ v[idx])
        new_vt.append(bary @ vt[corners_t])
        new_src.append(idx)
        new_w.append(w)
        return len(v) + len(new_v) - 1, len(vt) + len(new_vt) - 1

    def edge(group, a, b, k):
        """The k-th of the n-1 inner points of edge (a, b), counted from a (shared with the neighbour quad)."""
        key = (min(a[0], b[0]), max(a[0], b[0]))
        if key not in edge_points:
            lo, hi = (a, b) if a[0] < b[0] else (b, a)
            edge_points[key] = [add(group, [lo[0], hi[0]], [lo[1], hi[1]], np.array([1 - j / n, j / n]))
                                for j in range(1, n)]
        pts = edge_points[key]
        return pts[k - 1] if a[0] < b[0] else pts[n - 1 - k]

    for group, corners in faces:
        if group not in balls or len(corners) != 4:
            out.append((group, corners))
            continue
        idx, centre, radius = balls[group]
        d = v[[c[0] for c in corners]] - centre
        polar = np.arccos(np.clip(d[:, 2] / np.linalg.norm(d, axis=1), -1.0, 1.0))
        if (polar > _FRONT).any():
            out.append((group, corners))
            continue
        q = corners
        grid = [[None] * (n + 1) for _ in range(n + 1)]  # grid[i][j]: i along q0->q1, j along q0->q3
        grid[0][0], grid[n][0], grid[n][n], grid[0][n] = q[0], q[1], q[2], q[3]
        for k in range(1, n):
            grid[k][0] = edge(group, q[0], q[1], k)
            grid[n][k] = edge(group, q[1], q[2], k)
            grid[n - k][n] = edge(group, q[2], q[3], k)
            grid[0][n - k] = edge(group, q[3], q[0], k)
        cv, ct = [c[0] for c in q], [c[1] for c in q]
        for i in range(1, n):
            for j in range(1, n):
                s, t = i / n, j / n
                bary = np.array([(1 - s) * (1 - t), s * (1 - t), s * t, (1 - s) * t])
                grid[i][j] = add(group, cv, ct, bary)
        for i in range(n):
            for j in range(n):
                out.append((group, [grid[i][j], grid[i + 1][j], grid[i + 1][j + 1], grid[i][j + 1]]))
    v2 = np.concatenate([v, np.asarray(new_v).reshape(-1, 3)])
    vt2 = np.concatenate([vt, np.asarray(new_vt).reshape(-1, 2)])
    return v2, vt2, out, np.asarray(new_src, np.int64), np.asarray(new_w, np.float64)


def derived_moves(idx: np.ndarray, d: np.ndarray, n_base: int, sources: np.ndarray, weights: np.ndarray):
    """A sparse target ``(idx into the hm08 vertices, d (k, 3) int16 thousandths)`` extended by the moves of the
    subdivided eyes' new vertices (indices ``n_base + j``), rounded to thousandths; only non-zero moves."""
    if not len(sources):
        return idx, d
    dense = np.zeros((n_base, 3))
    dense[idx] = d
    moves = np.einsum("jk,jkc->jc", weights, dense[sources])
    q = np.rint(moves).astype(np.int16)
    new = np.flatnonzero(np.abs(q).sum(axis=1))
    return np.concatenate([idx, n_base + new]), np.concatenate([d, q[new]])
