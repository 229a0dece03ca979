"""The mouth of the hm08 head at rest: lips that meet, a tongue that lies low, incisors that show.

Three small changes to the neutral face, made once at build time (the targets' moves stay as they are):

* **The lips meet.** hm08's lips stand a fraction of a millimetre apart at rest, so a closed mouth showed a line
  of teeth and tongue between them. The lips' edges (seen from the front: the upper lip's lowest and the lower
  lip's highest edge at each point along the mouth) are moved together until they stand :data:`LIP_RESIDUAL_GAP`
  apart (0.15 mm: under a tenth of a pixel in a 512 px face, and the lips clear of each other), each by half and
  at most :data:`LIP_SHIFT_MAX`, fading out over :data:`LIP_FADE` from the edge. The move is kept with the rig (``lip_seal``): an identity whose fuller lips it would press
  through each other goes without it.
* **The tongue lies low.** hm08's tongue fills the mouth up to the palate, so an open mouth showed a wall of
  tongue. It is flattened toward its underside to :data:`TONGUE_HEIGHT` of its height and moved back by
  :data:`TONGUE_BACK`, which leaves the dark of the mouth above it when the jaw drops.
* **The upper incisors reach below the upper lip's edge when the jaw drops**, as they do on most faces: the upper
  arch is lowered by :data:`UPPER_TEETH_DROP` (1.5 mm; behind closed lips it stays hidden).

Units are base-mesh units (decimetres).
"""

from __future__ import annotations

import numpy as np

__all__ = ["LIP_RESIDUAL_GAP", "LIP_SHIFT_MAX", "LIP_FADE", "TONGUE_HEIGHT", "TONGUE_BACK", "UPPER_TEETH_DROP",
           "fit_mouth"]

LIP_RESIDUAL_GAP = 0.0015
LIP_FADE = 0.015
TONGUE_HEIGHT = 0.6
TONGUE_BACK = 0.03
UPPER_TEETH_DROP = 0.015
LIP_SHIFT_MAX = 0.004
_STEP = 0.004  # the lips' gap is measured every _STEP along the mouth


def _smoothstep(a, b, x):
    t = np.clip((x - a) / (b - a), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _envelope(p: np.ndarray, edges: np.ndarray, xs: np.ndarray, lowest: bool) -> np.ndarray:
    """The lowest (or highest) y of a set of mesh edges at each of ``xs`` (|x|: both sides of the mouth alike);
    nan where no edge spans an x."""
    x0, x1 = np.abs(p[edges[:, 0], 0]), np.abs(p[edges[:, 1], 0])
    y0, y1 = p[edges[:, 0], 1], p[edges[:, 1], 1]
    lo, hi = np.minimum(x0, x1)[:, None], np.maximum(x0, x1)[:, None]
    span = (lo <= xs[None, :]) & (xs[None, :] <= hi) & (hi > lo)
    t = (xs[None, :] - x0[:, None]) / np.where(hi > lo, (x1 - x0)[:, None], 1.0)
    y = y0[:, None] + t * (y1 - y0)[:, None]
    fill = np.inf if lowest else -np.inf
    env = np.where(span, y, fill)
    env = env.min(axis=0) if lowest else env.max(axis=0)
    return np.where(np.isfinite(env), env, np.nan)


def _lip_bands(p, triangles, vert_mat, materials, jaw_motion, seam):
    """The lips' edge bands: (upper, lower) vertex masks near ``seam``, each vertex's fade (1 on its lip's edge,
    0 from :data:`LIP_FADE` away), the gap between the lips at each vertex's place along the mouth, and the gap
    along it."""
    skin = vert_mat == materials.index("skin")
    near = skin & (np.abs(p[:, 0]) < 0.3) & (np.abs(p[:, 1] - seam[1]) < 0.04) & (p[:, 2] > seam[2] - 0.15)
    lower = near & (jaw_motion > 0.5 * jaw_motion[near].max())
    upper = near & ~lower
    tri = triangles.astype(np.int64)
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    # the gap between the lips along the mouth: the upper lip's lower edge less the lower lip's upper edge
    xs = np.arange(0.0, 0.3, _STEP)
    up_edge = _envelope(p, edges[upper[edges].all(axis=1)], xs, lowest=True)
    low_edge = _envelope(p, edges[lower[edges].all(axis=1)], xs, lowest=False)
    ok = np.isfinite(up_edge) & np.isfinite(low_edge)
    xs, up_edge, low_edge = xs[ok], up_edge[ok], low_edge[ok]
    x = np.abs(p[:, 0])
    fade = np.where(upper, 1.0 - _smoothstep(0.0, LIP_FADE, p[:, 1] - np.interp(x, xs, up_edge)),
                    1.0 - _smoothstep(0.0, LIP_FADE, np.interp(x, xs, low_edge) - p[:, 1]))
    gap = np.maximum(up_edge - low_edge, 0.0)
    return upper, lower, fade, np.interp(x, xs, gap), gap


def fit_mouth(neutral: np.ndarray, triangles: np.ndarray, vert_mat: np.ndarray, materials: tuple[str, ...],
              jaw_motion: np.ndarray, seam: np.ndarray, upper_teeth: np.ndarray) -> tuple[dict, np.ndarray]:
    """Apply the three changes to ``neutral`` (n, 3) in place; return a record of them and the lips' seal, the
    vertical move ``(n,) float32`` that closed them (stored with the rig as ``lip_seal``: an identity takes it
    back where its fuller lips would press through each other, :mod:`stimuli.identity.identities`).

    ``triangles`` the mesh; ``vert_mat`` per-vertex material indices into ``materials``; ``jaw_motion`` (n,) how
    far the jaw-open target moves each vertex (it tells the lower lip from the upper); ``seam`` the lip seam
    landmark; ``upper_teeth`` (n,) bool, the upper arch's vertices.
    """
    p = neutral
    upper, lower, fade, g, gap = _lip_bands(p, triangles, vert_mat, materials, jaw_motion, seam)
    half = np.clip((g - LIP_RESIDUAL_GAP) / 2, 0.0, LIP_SHIFT_MAX)
    seal = np.zeros(len(p), np.float32)
    seal[upper] = -(half * fade)[upper]
    seal[lower] = (half * fade)[lower]
    p[:, 1] += seal

    tongue = vert_mat == materials.index("tongue")
    bottom = p[tongue, 1].min()
    p[tongue, 1] = bottom + (p[tongue, 1] - bottom) * TONGUE_HEIGHT
    p[tongue, 2] -= TONGUE_BACK
    p[upper_teeth, 1] -= UPPER_TEETH_DROP
    record = {"lip_gap_median": round(float(np.median(gap)), 5), "lip_gap_max": round(float(gap.max()), 5),
              "lip_residual_gap": LIP_RESIDUAL_GAP, "lip_shift_max": LIP_SHIFT_MAX, "lip_fade": LIP_FADE,
              "tongue_height": TONGUE_HEIGHT, "tongue_back": TONGUE_BACK, "upper_teeth_drop": UPPER_TEETH_DROP}
    return record, seal
