"""How much an AU changes the picture, and where: difference maps and their share per named rig region.

**The difference map** of an AU picture against the neutral one (same view, size, light and look) is, per
pixel, the mean over R, G and B of ``|AU - neutral|`` in 8-bit sRGB code values (0..255): what a viewer sees
change. Both pictures come from the same deterministic renderer, so a face that does not move gives a map of
exact zeros.

**Regions.** Each pixel of the *neutral* picture is given the region weights of the rig vertex it shows:
the nearest visible vertex in the image (the rig's soft per-vertex weights, ``FaceRig.region``), among
vertices that face the camera and are not hidden behind nearer ones (a depth test on the projected vertices).
A change is counted for the region the neutral face shows at that pixel, so a brow that rises counts for the
brows it leaves and the forehead it moves onto. Pixels off the neutral head belong to no region.

**The numbers** (:class:`Change`): the mean of the map over the face (the rig's ``face`` region and the
eyes, weight 0.5 or more), the weighted mean in each of :data:`ATLAS_REGIONS` the rig has, and the region
with the largest mean (regions covering less than :data:`MIN_REGION_SHARE` of the frame are left out). An AU
that barely moves shows a small largest region mean: a region mean is not diluted by the rest of the face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter
from scipy.spatial import cKDTree

from ..blend.interpolation import vertex_normals

__all__ = ["ATLAS_REGIONS", "MIN_REGION_SHARE", "Change", "RegionMap", "difference_map", "region_map",
           "measure_change"]

#: The named rig regions an atlas reports, where the rig has them (``face`` and ``lips_inner`` are left out:
#: the first holds all the others, the second is a shading detail of the lips).
ATLAS_REGIONS = ("brows", "upper_lids", "lower_lids", "eyes", "lips", "cheeks", "forehead", "nose", "chin", "jaw",
                 "neck")
#: A region's mean counts when its (weighted) pixels in view cover this share of the frame (33 px at 256 px).
MIN_REGION_SHARE = 1 / 2000
_DEPTH_WINDOW = 5  # px: a vertex is hidden when a nearer vertex projects within this window ...
_DEPTH_TOLERANCE = 0.08  # ... and lies more than this nearer (rig units, decimetres: 8 mm)


def difference_map(picture: np.ndarray, neutral: np.ndarray) -> np.ndarray:
    """``|picture - neutral|`` per pixel, averaged over R, G and B.

    Parameters
    ----------
    picture, neutral : (H, W, C) uint8
        sRGB code values; the first three channels are compared.

    Returns
    -------
    (H, W) float32
        0..255 (sRGB code values).
    """
    a = np.asarray(picture)[..., :3].astype(np.int16)
    b = np.asarray(neutral)[..., :3].astype(np.int16)
    if a.shape != b.shape:
        raise ValueError(f"the pictures differ in shape: {a.shape} and {b.shape}")
    return np.abs(a - b).mean(axis=-1, dtype=np.float32)


@dataclass(frozen=True)
class RegionMap:
    """The region weights of every pixel of a neutral picture.

    Attributes
    ----------
    names : tuple of str
        The regions (:data:`ATLAS_REGIONS` that the rig has).
    weights : (R, H*W) float64
        Each pixel's weight in each region, 0..1 (0 off the head).
    face : (H*W,) bool
        The pixels of the face (the ``face`` region or the eyes, weight 0.5 or more).
    """

    names: tuple[str, ...]
    weights: np.ndarray
    face: np.ndarray


def _projected(renderer, vertices: np.ndarray, view: str):
    """Pixel coordinates ``(n, 2)`` (x, y; top row first), camera distances ``(n,)`` and whether each vertex
    faces the camera ``(n,)``, for ``vertices`` drawn by ``renderer`` in ``view``."""
    cam, size = renderer.camera, renderer.size
    model = renderer.model_matrix(view)
    world = vertices.astype(np.float64) @ model[:3, :3].T + model[:3, 3]
    eye = world @ cam.view[:3, :3].T + cam.view[:3, 3]
    clip = np.c_[eye, np.ones(len(eye))] @ cam.proj.T
    ndc = clip[:, :2] / clip[:, 3:4]
    xy = np.column_stack([(ndc[:, 0] + 1.0) * 0.5 * size, (1.0 - ndc[:, 1]) * 0.5 * size])
    normals = vertex_normals(vertices, renderer.rig.triangles) @ model[:3, :3].T
    facing = np.einsum("ij,ij->i", normals, cam.eye - world) > 0.0
    return xy, -eye[:, 2], facing


def _visible(xy: np.ndarray, depth: np.ndarray, facing: np.ndarray, size: int) -> np.ndarray:
    """The vertices not hidden by nearer ones: a depth buffer of the projected front-facing vertices."""
    col, row = np.floor(xy[:, 0]).astype(np.int64), np.floor(xy[:, 1]).astype(np.int64)
    candidate = facing & (col >= 0) & (col < size) & (row >= 0) & (row < size)
    nearest = np.full((size, size), np.inf)
    np.minimum.at(nearest, (row[candidate], col[candidate]), depth[candidate])
    nearest = minimum_filter(nearest, size=_DEPTH_WINDOW, mode="constant", cval=np.inf)
    visible = np.zeros(len(xy), bool)
    visible[candidate] = depth[candidate] <= nearest[row[candidate], col[candidate]] + _DEPTH_TOLERANCE
    return visible


def region_map(renderer, view: str, coverage: np.ndarray) -> RegionMap:
    """The :class:`RegionMap` of the rig's neutral face as ``renderer`` draws it in ``view``.

    Parameters
    ----------
    renderer : FaceRenderer
        The renderer that drew the neutral picture (its rig, camera and size).
    view : str
        The picture's view.
    coverage : (H, W) float
        The neutral picture's alpha (0..1): pixels of 0.5 or more are the head.
    """
    rig, size = renderer.rig, renderer.size
    xy, depth, facing = _projected(renderer, rig.neutral, view)
    visible = np.flatnonzero(_visible(xy, depth, facing, size))
    names = tuple(n for n in ATLAS_REGIONS if n in rig.region_names)
    weights = np.zeros((len(names), size * size), np.float64)
    face = np.zeros(size * size, bool)
    head = np.flatnonzero(np.asarray(coverage).reshape(-1) >= 0.5)
    if len(visible) and len(head):
        rows, cols = np.divmod(head, size)
        _, k = cKDTree(xy[visible]).query(np.column_stack([cols + 0.5, rows + 0.5]))
        shown = visible[k]
        for i, name in enumerate(names):
            weights[i, head] = rig.region(name)[shown]
        face_weight = rig.region("face")[shown]
        if "eyes" in rig.region_names:
            face_weight = np.maximum(face_weight, rig.region("eyes")[shown])
        face[head] = face_weight >= 0.5
    return RegionMap(names, weights, face)


@dataclass(frozen=True)
class Change:
    """What a difference map says, in sRGB code values (0..255).

    Attributes
    ----------
    face_mean : float
        The map's mean over the face's pixels.
    regions : dict of str to float or None
        The weighted mean in each region (None: less than :data:`MIN_REGION_SHARE` of the frame in view).
    top_region : str or None
        The region with the largest mean (None when no region is in view or nothing changed).
    """

    face_mean: float
    regions: dict
    top_region: str | None

    @property
    def top_mean(self) -> float:
        """The mean in :attr:`top_region` (0.0 when there is none)."""
        return float(self.regions[self.top_region]) if self.top_region else 0.0

    def as_dict(self) -> dict:
        """JSON-ready, rounded to 0.01 code values."""
        return {"face_mean": round(self.face_mean, 2), "top_region": self.top_region,
                "top_region_mean": round(self.top_mean, 2),
                "regions": {k: None if v is None else round(v, 2) for k, v in self.regions.items()}}


def measure_change(diff: np.ndarray, regions: RegionMap) -> Change:
    """The :class:`Change` of a difference map ``(H, W)`` over the pixels of ``regions``."""
    flat = np.asarray(diff, np.float64).reshape(-1)
    face_mean = float(flat[regions.face].mean()) if regions.face.any() else 0.0
    area = regions.weights.sum(axis=1)
    sums = regions.weights @ flat
    least = MIN_REGION_SHARE * flat.size
    means = {name: float(s / a) if a >= least else None for name, s, a in zip(regions.names, sums, area)}
    shown = {name: m for name, m in means.items() if m is not None and m > 0.0}
    top = max(shown, key=shown.get) if shown else None
    return Change(face_mean, means, top)
