"""Where a picture gets its oval: the mask that shows the whole face, hairline to below the chin, in any view.

Published stimulus sets crop faces to an upright oval that holds the face from the hairline to below the chin
and from cheek to cheek, leaving out the hair, the ears and the neck. :func:`face_oval` finds that oval for a
rig seen through a camera: it projects :func:`oval_points` (the face's midline from the top of the forehead
to under the chin, also with the jaw dropped by :data:`JAW_DROP`, and the face between the brows and the
mouth) with the view's model matrix, and takes the least-area upright ellipse around them, widened by
:data:`MARGIN`. It depends on the rig, the view and the head pose only, never on the expression, so every
picture of one view of a set has the same oval. A rig that names none of the face's regions gets the
frame-fixed :data:`FALLBACK_OVAL`.

Ovals are in fractions of the frame: ``centre_x`` from the left, ``centre_y`` from the top, ``width`` and
``height`` the full axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Oval", "face_oval", "oval_points", "oval_mask", "apply_mask", "project", "hairline_point", "MARGIN",
           "JAW_DROP", "FACE_PARTS", "FALLBACK_OVAL"]

#: How much wider and taller than the tightest ellipse around the face the oval is (a fraction of its axes):
#: a thin rim of background around the face's outline, as in cropped stimulus sets.
MARGIN = 0.06


@dataclass(frozen=True)
class Oval:
    """An upright ellipse in fractions of the frame (x from the left, y from the top)."""

    centre_x: float
    centre_y: float
    width: float
    height: float

    def as_dict(self) -> dict:
        """JSON-ready, rounded to 1e-6 of the frame."""
        return {k: round(float(v), 6) for k, v in vars(self).items()}


#: The oval of a rig without a ``face`` region: fixed in the frame.
FALLBACK_OVAL = Oval(0.5, 0.47, 0.62, 0.86)


def project(points: np.ndarray, camera, model: np.ndarray) -> np.ndarray:
    """``(n, 2)`` frame fractions (x from the left, y from the top) of ``points`` ``(n, 3)`` in rig units seen
    by ``camera`` (:class:`~stimuli.render.camera.Camera`) with the head placed by ``model`` (4x4)."""
    p = np.c_[np.asarray(points, np.float64), np.ones(len(points))]
    clip = (camera.proj @ camera.view @ model @ p.T).T
    ndc = clip[:, :2] / clip[:, 3:4]
    return np.c_[(ndc[:, 0] + 1.0) / 2.0, (1.0 - ndc[:, 1]) / 2.0]


#: The rig regions that make the face an oval crop shows (not the ears, the neck or the back of the head).
FACE_PARTS = ("forehead", "brows", "upper_lids", "lower_lids", "eyes", "nose", "cheeks", "lips", "chin", "jaw")
#: The jaw drop the oval makes room for (``jawOpen`` weight): an open mouth's chin stays inside.
JAW_DROP = 0.5


def _inside(rig, names) -> np.ndarray:
    inside = np.zeros(rig.n_vertices, bool)
    for name in names:
        if name in rig.region_names:
            inside |= rig.region(name) > 0.5
    return inside


def oval_points(rig) -> np.ndarray | None:
    """``(n, 3)`` the points the oval must hold (rig units), or None for a rig that names no face region:
    the face's midline strip from the hairline to under the chin (its outline in a profile: forehead, nose,
    lips, chin), also with the jaw dropped by :data:`JAW_DROP`, and the whole face between the brows and the
    mouth (the cheeks)."""
    inside = _inside(rig, FACE_PARTS)
    if not inside.any():
        return None
    v = np.asarray(rig.neutral, np.float64)
    width = float(np.ptp(v[inside, 0]))
    midline = inside & (np.abs(v[:, 0]) <= 0.08 * width)
    marks = rig.landmarks
    band = inside & (v[:, 1] >= float(marks["mouth_center"][1])) & (v[:, 1] <= float(marks["brow_mid"][1]))
    points = [v[midline], v[band]]
    if "jawOpen" in rig.target_names:
        delta = np.asarray(rig.deltas[rig.target_names.index("jawOpen")], np.float64)
        points.append(v[midline] + JAW_DROP * delta[midline])
    return np.concatenate(points)


def face_oval(rig, camera, model: np.ndarray, margin: float = MARGIN) -> Oval:
    """The oval that holds the face of ``rig`` as ``camera`` sees it with the head placed by ``model``: the
    upright ellipse of least area, centred on the bounding box of :func:`oval_points` as projected, that holds
    them all, with both axes widened by ``margin``. The temples and the jaw's corners, which are not among the
    points, may be cut, as an oval crop cuts them."""
    points = oval_points(rig)
    if points is None or not len(points):
        return FALLBACK_OVAL
    xy = project(points, camera, model)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    centre, half = (lo + hi) / 2.0, np.maximum((hi - lo) / 2.0, 1e-6)
    d = np.abs(xy - centre)
    best = None
    for stretch in np.linspace(1.0, 2.0, 201):  # the height, from the points' own; the width that it needs
        half_h = half[1] * stretch
        t = np.clip(1.0 - (d[:, 1] / half_h) ** 2, 1e-9, None)
        half_w = float((d[:, 0] / np.sqrt(t)).max())
        if best is None or half_w * half_h < best[0] * best[1]:
            best = (half_w, half_h)
    half_w, half_h = best
    return Oval(float(centre[0]), float(centre[1]), 2.0 * half_w * (1.0 + margin), 2.0 * half_h * (1.0 + margin))


def hairline_point(rig) -> np.ndarray:
    """``(3,)`` the hairline on the midline: the top of the rig's ``forehead`` region there (the highest
    forehead vertex within 8 % of the face's width of the midline)."""
    v = np.asarray(rig.neutral, np.float64)
    width = float(np.ptp(v[_inside(rig, FACE_PARTS), 0]))
    forehead = v[(rig.region("forehead") > 0.5) & (np.abs(v[:, 0]) <= 0.08 * width)]
    return forehead[np.argmax(forehead[:, 1])]


def oval_mask(size: int, oval: Oval = FALLBACK_OVAL) -> np.ndarray:
    """``(size, size) float32`` coverage of ``oval``, antialiased over ~1 px."""
    c = (np.arange(size, dtype=np.float32) + 0.5) / size
    yy, xx = np.meshgrid(c, c, indexing="ij")
    r = np.sqrt(((xx - oval.centre_x) / (oval.width / 2)) ** 2 + ((yy - oval.centre_y) / (oval.height / 2)) ** 2)
    px = 1.0 / (size * min(oval.width, oval.height) / 2)
    return np.clip((1.0 - r) / px + 0.5, 0.0, 1.0).astype(np.float32)


def apply_mask(rgba: np.ndarray, background, oval: Oval = FALLBACK_OVAL) -> np.ndarray:
    """Composite a linear float RGBA image over ``background`` outside ``oval``."""
    m = oval_mask(rgba.shape[0], oval)[..., None]
    bg = np.asarray(background, np.float32).reshape(1, 1, 4)
    return (rgba * m + bg * (1.0 - m)).astype(np.float32)
