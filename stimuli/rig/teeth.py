"""The teeth of the hm08 head: tooth coordinates on its two dental arches.

Each hm08 teeth helper (``helper-upper-teeth``, ``helper-lower-teeth``) is one quad strip along its arch, V-shaped
in cross-section: a labial (outer) face of two quad rows and a lingual (inner) face of one, meeting at the
incisal and occlusal edge. The renderer draws separate teeth, their gaps, the gums and the enamel on it
procedurally (``stimuli/render/shaders/parts.glsl``) from **tooth coordinates**, which the rig stores as the
teeth triangles' ``uv_corners`` in place of hm08's atlas UVs:

* ``u`` along the arch by arc length: 0 at the midline, 1 at the back end, negative on the subject's right;
* ``v`` across the strip: 0 on the biting edge, +1 at the labial face's far edge (toward the gums), -1 at the
  lingual face's.

The build tells the two arches apart by height; the upper arch's ``u`` is offset by +2 (2 at its midline, 1..3),
the lower's by -2 (-3..-1), so that one attribute also says which arch a point is on.
"""

from __future__ import annotations

import numpy as np

from .lashes import _boundary_chains

__all__ = ["TEETH_GROUPS", "ARCH_OFFSET", "tooth_coordinates"]

TEETH_GROUPS = ("helper-upper-teeth", "helper-lower-teeth")
#: ``u`` offset of the upper (+) and lower (-) arch
ARCH_OFFSET = 2.0


def tooth_coordinates(p: np.ndarray, quads: list[list[int]], upper: bool) -> dict[int, tuple[float, float]]:
    """Tooth coordinates ``{vertex: (u, v)}`` of one arch (see the module docstring).

    ``p`` (n, 3) positions (+x the subject's left, +z forward); ``quads`` the arch's faces as vertex lists.
    The strip's rows are found from its boundary: the two long sides are the faces' far edges; the row between
    them that lies farthest from the gums (lowest on the upper arch, highest on the lower) is the biting edge.
    """
    chains, nb = _boundary_chains(quads)
    long_sides = sorted(chains, key=len)[2:]
    # rows outward from one long side
    row = {i: 0 for i in long_sides[0]}
    frontier = list(long_sides[0])
    while frontier:
        nxt = []
        for i in frontier:
            for j in nb[i]:
                if j not in row:
                    row[j] = row[i] + 1
                    nxt.append(j)
        frontier = nxt
    n_rows = max(row.values()) + 1
    rows = [sorted((i for i in row if row[i] == r), key=lambda i: p[i, 0]) for r in range(n_rows)]
    mean_y = [float(np.mean(p[r, 1])) for r in rows]
    edge = int(np.argmin(mean_y) if upper else np.argmax(mean_y))
    # the labial face is the side of the edge row whose far edge lies forward (larger z at the midline)
    front = [float(np.max(p[r, 2])) for r in rows]
    labial_far = 0 if front[0] > front[-1] else n_rows - 1
    out: dict[int, tuple[float, float]] = {}
    offset = ARCH_OFFSET if upper else -ARCH_OFFSET
    # u by arc length along the edge row, from the midline; every column shares its edge vertex's u
    e = p[rows[edge]]
    seg = np.linalg.norm(np.diff(e, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    mid = np.interp(0.0, e[:, 0], s)
    half = max(s[-1] - mid, mid)
    u_edge = (s - mid) / half
    for r, verts in enumerate(rows):
        if len(verts) != len(rows[edge]):
            raise ValueError("a teeth helper is not a grid strip (rows of different lengths)")
        side = 1.0 if (labial_far - edge) * (r - edge) > 0 else -1.0
        span = abs(labial_far - edge) if side > 0 else abs((n_rows - 1 - labial_far) - edge)
        v = side * abs(r - edge) / max(span, 1)
        for k, i in enumerate(verts):
            out[i] = (float(u_edge[k]) + offset, float(v))
    return out
