"""The face's parts other than skin, as the renderer draws them: material codes, lashes, and the eyes' openings.

* :func:`material_codes`: the shader's material code per vertex (``parts.glsl``'s constants), by material
  name, with the mouth cavity drawn as skin that fades into the mouth's inside (its own static weight).
* :class:`DrawOrder`: the skin's triangles, then the other opaque parts' (drawn by a second compile of the
  shader, so that the skin does not pay for their shading), then the lash cards', drawn with alpha blending,
  farthest first (sorted once per frame for the frame's view: a few hundred triangles).
* :class:`EyeOpenings`: where each eyelid's edge lies over its eyeball in this frame. Sampled at :data:`OPENING_SAMPLES` azimuths around the
  eye (in the eye's rest frame, which the head's turn does not change), it gives the upper and lower lid's
  elevation there. The eyes' shading reads them to darken the eyeball under the lids (a soft shadow band below
  the upper lid, contact shadow at the lower lid and the corners) and to place the caruncle at the inner corner.

Coordinates are rig units; azimuths and elevations are radians in an eye's rest frame: azimuth 0 straight
ahead (+z), positive toward the outer corner (the subject's left for the left eye), elevation positive up.
"""

from __future__ import annotations

import numpy as np

from ..rig.eyeballs import sphere_fit
from .triangle_order import cache_friendly_order

__all__ = ["MATERIAL_CODES", "PART_NAMES", "OPENING_SAMPLES", "OPENING_RANGE", "material_codes",
           "card_coordinates", "DrawOrder", "EyeOpenings"]

#: the shader's material codes (``surface.glsl`` and ``parts.glsl``); any other material is drawn as skin
MATERIAL_CODES = {"skin": 0, "eye": 1, "teeth": 2, "tongue": 3, "lash": 5}
#: what :meth:`~stimuli.render.renderer.FaceRenderer.render_parts` reports per pixel (index = code): the
#: background, skin, the eyes, teeth, tongue, the mouth's inside (the skin's cavity), a lash covering most of the
#: pixel, and skin inside an eyeball's sphere (the eye socket's inside, which a gap between lid and eye shows)
PART_NAMES = ("background", "skin", "eye", "teeth", "tongue", "mouth", "lash", "socket")
#: azimuths at which each eye's opening is sampled, evenly over :data:`OPENING_RANGE`
OPENING_SAMPLES = 24
OPENING_RANGE = (-1.2, 1.2)
# which draw each material's triangles go to (others: the skin's)
_DRAWN_AS = {"skin": "skin", "eye": "eyes", "teeth": "mouth", "tongue": "mouth", "mouth": "mouth", "lash": "lashes"}
# skin within this distance of an eyeball's surface may bound its opening; in a frame, skin deeper inside the
# ball than _INSIDE is the lids' inside, skin farther out than _OUTSIDE is off the eyeball (it shades it little);
# skin above _LID_SPLIT's rest elevation (radians) belongs to the upper lid
_NEAR_BALL = 0.04
_INSIDE = 0.012
_OUTSIDE = 0.025
_LID_SPLIT = -0.05


def material_codes(rig) -> tuple[np.ndarray, np.ndarray]:
    """``(code (n,) float32, cavity (n,) float32)``: each vertex's shader material code and whether it lies in
    the mouth cavity (drawn as skin with the cavity's weight, so that it blends into the lips' inside)."""
    names = rig.material_names
    table = np.array([MATERIAL_CODES.get(n, 0) for n in names], np.float32)
    cavity = (rig.vertex_material == names.index("mouth")) if "mouth" in names else np.zeros(rig.n_vertices, bool)
    return table[rig.vertex_material], cavity.astype(np.float32)


def card_coordinates(rig) -> np.ndarray:
    """``(n, 2) float32``: per vertex, the lash cards' card coordinates and the teeth's tooth coordinates (their
    UVs: :mod:`stimuli.rig.lashes`, :mod:`stimuli.rig.teeth`), zero elsewhere."""
    out = np.zeros((rig.n_vertices, 2), np.float32)
    for name in ("lash", "teeth"):
        if name in rig.material_names:
            tri = rig.triangle_material == rig.material_names.index(name)
            out[rig.triangles[tri].ravel()] = rig.uv_corners[tri].reshape(-1, 2)
    return out


class DrawOrder:
    """The order of a rig's triangles in the renderer's index buffer: the skin, then the other opaque parts (eyes,
    teeth, tongue and the mouth cavity's inner triangles: those whose corners all lie in it; the skin's
    triangles at its edge blend the two), each in a vertex-cache-friendly order, then the lashes, which
    :meth:`lashes_sorted` orders farthest first for a frame (blending needs it).

    ``triangles`` ``(m, 3) uint32`` in that order; ``skin``, ``eyes``, ``mouth`` (teeth, tongue and the cavity),
    ``lashes``: ``(first, count)`` ranges of it, in triangles, and ``parts`` the eyes' and the mouth's together
    (the renderer shades each range with a program of its own: llvmpipe pays for every branch a block of
    fragments takes). Built from the rig's own triangles, or from ``triangles`` (the same triangles in the same
    order over other vertex indices: the renderer's, split at UV seams).
    """

    def __init__(self, rig, triangles: np.ndarray | None = None):
        names = rig.material_names
        kind = np.array([_DRAWN_AS.get(n, "skin") for n in names])[rig.triangle_material]
        # ``triangles``: the rig's triangles over other vertices (the renderer's, split at UV seams), same order
        tris = rig.triangles if triangles is None else np.asarray(triangles)
        groups = [tris[kind == k] for k in ("skin", "eyes", "mouth", "lashes")]
        for k in (0, 1, 2):
            if len(groups[k]):
                groups[k] = groups[k][cache_friendly_order(groups[k])]
        self.triangles = np.ascontiguousarray(np.concatenate(groups), np.uint32)
        starts = np.cumsum([0] + [len(g) for g in groups])
        self.skin, self.eyes, self.mouth, self.lashes = ((int(starts[k]), len(groups[k])) for k in range(4))
        self.parts = (self.eyes[0], self.eyes[1] + self.mouth[1])

    def lashes_sorted(self, vertices: np.ndarray, view_model: np.ndarray) -> np.ndarray:
        """The lash triangles ``(k, 3) uint32`` by the depth of their centres through ``view @ model`` (4x4),
        farthest first."""
        first, count = self.lashes
        tri = self.triangles[first:first + count]
        centres = vertices[tri].mean(axis=1)
        # the camera looks down -z: the most negative view-space z is the farthest
        depth = centres @ view_model[2, :3] + view_model[2, 3]
        return tri[np.argsort(depth, kind="stable")]


class EyeOpenings:
    """Each eye's opening in a frame: the lids' elevations at :data:`OPENING_SAMPLES` azimuths.

    Built once per rig from its eyes (material ``eye``: a sphere per side, centre and radius from its
    vertices' least-squares sphere) and the skin near them: the edges of skin triangles within :data:`_NEAR_BALL` of an eyeball,
    each told to the upper or the lower lid by where it lies at rest. In a frame, the lid's edge seen from the
    eye's centre is the lowest point of the upper lid's skin (the highest of the lower lid's) at each azimuth,
    among the skin on or just outside the eyeball (what lies deeper is the lid's inside, hidden behind its
    edge; what lies farther out is off the eyeball). Near the corners, where the skin recedes around the
    eyeball, the line lies inside the visible opening: the eyeball there is in the corner's shade.
    :meth:`__call__` takes the frame's vertices.
    """

    def __init__(self, rig):
        names = rig.material_names
        self.ok = "eye" in names
        self.azimuths = np.linspace(*OPENING_RANGE, OPENING_SAMPLES)
        self._stacked = None
        if not self.ok:
            return
        p = rig.neutral.astype(np.float64)
        eye = rig.vertex_material == names.index("eye")
        skin_tri = rig.triangles[rig.triangle_material == names.index("skin")].astype(np.int64)
        edges = np.unique(np.sort(np.concatenate([skin_tri[:, [0, 1]], skin_tri[:, [1, 2]], skin_tri[:, [2, 0]]]),
                                  axis=1), axis=0)
        self.centres, self.radii, self.edges, self.upper, self.canthi = [], [], [], [], []
        card = card_coordinates(rig)
        lash = rig.vertex_material == names.index("lash") if "lash" in names else np.zeros(len(p), bool)
        for sign in (1.0, -1.0):
            # the inner canthus: where the upper and lower lash cards' roots begin (u 0 and 2, v 0)
            mine = lash & (np.sign(p[:, 0]) == sign) & (card[:, 1] == 0.0)
            ends = [np.flatnonzero(mine & (card[:, 0] == u)) for u in (0.0, 2.0)]
            self.canthi.append(np.concatenate(ends) if all(len(e) == 1 for e in ends) else None)
            ball = eye & (np.sign(p[:, 0]) == sign)
            self.ok &= bool(ball.any())
            c, r = sphere_fit(p[ball])
            d = p - c
            near = (np.abs(np.linalg.norm(d, axis=1) - r) < _NEAR_BALL) & (d[:, 2] > 0.0)
            mine = edges[near[edges].all(axis=1)]
            rest_el = np.arcsin(np.clip(d[mine, 1] / np.linalg.norm(d[mine], axis=2), -1.0, 1.0))
            upper = (rest_el > _LID_SPLIT).all(axis=1)
            lower = (rest_el < _LID_SPLIT).all(axis=1)
            self.centres.append(c)
            self.radii.append(r)
            self.edges.append(mine[upper | lower])
            self.upper.append(upper[upper | lower])

    def __call__(self, vertices: np.ndarray) -> np.ndarray:
        """``(2, OPENING_SAMPLES, 2) float32``: per eye (left, right) and azimuth, (upper, lower) lid elevation.
        Where the lids meet (beyond the corners, or a closed eye) both are the elevation they meet at."""
        out = np.zeros((2, OPENING_SAMPLES, 2), np.float32)
        if not self.ok:
            out[..., 0] = 1.5
            out[..., 1] = -1.5
            return out
        top, bottom = self._envelopes(vertices)
        for k in range(2):
            if not len(self.edges[k]):  # no skin near this eye: nothing shades it
                out[k, :, 0], out[k, :, 1] = OPENING_RANGE[1], OPENING_RANGE[0]
                continue
            open_ = np.isfinite(top[k]) & np.isfinite(bottom[k]) & (top[k] > bottom[k])
            if not open_.any():
                continue
            out[k, open_, 0], out[k, open_, 1] = top[k, open_], bottom[k, open_]
            # beyond the corners (and where the lids close) they meet: where the nearest open sample's are half-way
            idx = np.flatnonzero(open_)
            for j in np.flatnonzero(~open_):
                near = idx[np.argmin(np.abs(idx - j))]
                out[k, j] = (out[k, near, 0] + out[k, near, 1]) / 2
        return out

    def _envelopes(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per eye and sample azimuth, the upper lid's lowest and the lower lid's highest elevation (both eyes in
        one pass: numpy's per-call cost, not the arithmetic, is what a frame pays here)."""
        if self._stacked is None:
            edges = np.concatenate(self.edges)
            eye = np.repeat(np.arange(2), [len(e) for e in self.edges])
            # (a vertex near both eyes is not: the eyes are far apart)
            verts, ends = np.unique(edges, return_inverse=True)
            ends = ends.reshape(-1, 2)
            vert_eye = np.zeros(len(verts), np.int64)
            vert_eye[ends[:, 0]] = eye
            self._stacked = (verts, ends, np.concatenate(self.upper), eye, np.asarray(self.centres)[vert_eye],
                             np.asarray(self.radii)[vert_eye], np.where(vert_eye == 0, 1.0, -1.0))
        verts, ends, upper, eye, centre, radius, side = self._stacked
        d = v[verts].astype(np.float64) - centre  # each vertex once: (u, 3)
        dist = np.sqrt((d * d).sum(axis=1))
        ok = (dist > radius - _INSIDE) & (dist < radius + _OUTSIDE)
        vaz = np.arctan2(side * d[:, 0], d[:, 2])
        vel = np.arcsin(np.clip(d[:, 1] / dist, -1.0, 1.0))
        keep = ok[ends].all(axis=1)
        ends, upper, eye = ends[keep], upper[keep], eye[keep]
        az, el = vaz[ends], vel[ends]
        # each edge's elevation at the sample azimuths it spans (most edges span none or one)
        a0, step = self.azimuths[0], self.azimuths[1] - self.azimuths[0]
        lo, hi = az.min(axis=1), az.max(axis=1)
        k0 = np.ceil((lo - a0) / step).astype(np.int64)
        count = np.where(hi > lo, np.floor((hi - a0) / step).astype(np.int64) - k0 + 1, 0).clip(0)
        edge = np.repeat(np.arange(len(az)), count)
        k = np.repeat(k0, count) + np.arange(len(edge)) - np.repeat(np.cumsum(count) - count, count)
        inside = (k >= 0) & (k < OPENING_SAMPLES)
        edge, k = edge[inside], k[inside]
        t = (self.azimuths[k] - az[edge, 0]) / (az[edge, 1] - az[edge, 0])
        e = el[edge, 0] + t * (el[edge, 1] - el[edge, 0])
        slot = eye[edge] * OPENING_SAMPLES + k
        top = np.full(2 * OPENING_SAMPLES, np.inf)
        bottom = np.full(2 * OPENING_SAMPLES, -np.inf)
        up = upper[edge]
        np.minimum.at(top, slot[up], e[up])
        np.maximum.at(bottom, slot[~up], e[~up])
        return top.reshape(2, -1), bottom.reshape(2, -1)

    def closed(self, openings: np.ndarray) -> np.ndarray:
        """``(2,)``: per eye, 0 (open) to 1 (closed): how far its lids have met over the middle of the eye (an
        opening under 0.06 rad there is closed, over 0.25 rad open)."""
        mid = np.abs(self.azimuths) < 0.3
        height = (openings[:, mid, 0] - openings[:, mid, 1]).mean(axis=1)
        t = np.clip((0.25 - height) / (0.25 - 0.06), 0.0, 1.0)
        return t * t * (3 - 2 * t)

    def inner_corners(self, vertices: np.ndarray, openings: np.ndarray) -> np.ndarray:
        """``(2,)``: per eye, the azimuth of its inner corner in this frame: where its lash cards' roots begin
        (between the upper and the lower card's first root); without lashes, where, coming from the nose, the
        opening first reaches a third of its height (the corner's own skin leaves slivers lower than that)."""
        out = np.full(2, OPENING_RANGE[0])
        if not self.ok:
            return out
        for k, side in enumerate((1.0, -1.0)):
            if self.canthi[k] is not None:
                d = vertices[self.canthi[k]].astype(np.float64).mean(0) - self.centres[k]
                out[k] = np.arctan2(side * d[0], d[2])
                continue
            height = openings[k, :, 0] - openings[k, :, 1]
            if height.max() <= 0:
                continue
            i = int(np.argmax(height >= height.max() / 3))
            if i == 0:
                out[k] = self.azimuths[0]
                continue
            # between the two samples, where the height crosses the third
            h0, h1 = height[i - 1], height[i]
            t = (height.max() / 3 - h0) / (h1 - h0) if h1 != h0 else 1.0
            out[k] = self.azimuths[i - 1] + t * (self.azimuths[i] - self.azimuths[i - 1])
        return out
