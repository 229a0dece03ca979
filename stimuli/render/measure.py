"""What colour each region of a picture shows: the measurement recorded with every stimulus.

The region pass of :class:`~stimuli.render.renderer.FaceRenderer` tells, per pixel, which named regions it
lies in and how much linear colour the regional tints added there. From those and the final linear image this
module computes, per region, the CIELAB of the mean linear colour (what a colorimeter whose aperture covers
the region would read: light is averaged, then converted) with and without the tints, and their CIEDE2000
difference. Only whole boxes inside one surface count (the region pass runs at 1/4 of the image resolution from
512 px, 1/2 from 256 px: a box is 4x4 or 2x2 image pixels): boxes on the face's silhouette (alpha < 1) and on
the boundary of a region or material (any 4-neighbour with other region bits) are left out.

CIELAB is relative to the D65 white of the sRGB display (Y = 1 for linear RGB (1, 1, 1)), 2 degree observer.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..colour.cielab import delta_e_2000, linear_srgb_to_lab

__all__ = ["Measurement", "RegionColour", "measure_regions", "EYE_BIT", "MEASURED_REGIONS"]

#: regions the region pass can report (bit order of regions.frag.glsl); the eyes come from their material
MEASURED_REGIONS = ("brows", "upper_lids", "lower_lids", "lips", "cheeks", "forehead", "nose", "chin", "jaw", "neck",
                    "face")
EYE_BIT = 15


@dataclass(frozen=True)
class RegionColour:
    """One region's colour: image pixels measured, mean linear sRGB, CIELAB (tinted), CIELAB without the tints, and the
    CIEDE2000 difference between the two (0 when no tint is set)."""

    pixels: int
    linear_rgb: tuple[float, float, float]
    lab: tuple[float, float, float]
    lab_untinted: tuple[float, float, float]
    delta_e00: float

    def as_dict(self) -> dict:
        return {"pixels": self.pixels, "linear_rgb": [round(c, 6) for c in self.linear_rgb],
                "lab": [round(c, 3) for c in self.lab], "lab_untinted": [round(c, 3) for c in self.lab_untinted],
                "delta_e00": round(self.delta_e00, 3)}


@dataclass(frozen=True)
class Measurement:
    """Per-region colours of one frame (regions with no whole pixel in view are absent)."""

    regions: dict[str, RegionColour] = field(default_factory=dict)
    tinted: bool = False

    def as_dict(self) -> dict:
        return {"method": "CIELAB (D65, 2 deg) of the mean linear sRGB of the region's interior pixels; "
                          "CIEDE2000 against the same pixels without the tints",
                "tinted": self.tinted, "regions": {k: v.as_dict() for k, v in self.regions.items()}}


def _interior(bits: np.ndarray) -> np.ndarray:
    """Cells with region bits whose 4 neighbours (those inside the array) carry the same bits."""
    inside = bits != 0
    # each comparison computed once and applied to both cells it joins (the measurement runs after the colour
    # pass has flushed the caches, where every numpy call costs tens of microseconds: fewer calls, less time)
    same = bits[1:] == bits[:-1]
    inside[1:] &= same
    inside[:-1] &= same
    same = bits[:, 1:] == bits[:, :-1]
    inside[:, 1:] &= same
    inside[:, :-1] &= same
    return inside


def _box_means(image: np.ndarray, rows: np.ndarray, cols: np.ndarray, f: int) -> np.ndarray:
    """Mean RGBA of the f x f image-pixel boxes at region-grid cells (rows, cols): (P, 4).

    Gathered with one-dimensional ``take`` from the pixels' memory, a box row (f pixels, contiguous) at a time:
    f takes of 4f floats each rather than f*f takes of 4 (several times faster than indexing the 2-D array)."""
    h, w = image.shape[:2]
    if image.strides[0] < 0 and image[::-1].flags.c_contiguous:  # a flipped view: index the buffer itself
        buf, first, step = image[::-1], (h - 1 - rows * f) * w, -w
    else:
        buf, first, step = np.ascontiguousarray(image), rows * f * w, w
    first = first + cols * f
    if w % f == 0:  # every box row starts on a multiple of f pixels: view the buffer as rows of f pixels
        chunks = buf.reshape(-1, 4 * f)
        first //= f
        acc = chunks.take(first, axis=0).astype(np.float64)
        for dy in range(1, f):
            acc += chunks.take(first + dy * (step // f), axis=0)
    else:
        flat = buf.reshape(-1, 4)
        acc = np.zeros((len(rows), 4 * f), np.float64)
        for dy in range(f):
            for dx in range(f):
                acc[:, 4 * dx:4 * dx + 4] += flat.take(first + dy * step + dx, axis=0)
    # (P, 4f) -> (P, 4): the f pixels of each row summed by one small matrix product (a reduction over a
    # reshaped middle axis is several times slower)
    return acc if f == 1 else acc @ _row_summer(f)


@functools.lru_cache(maxsize=None)
def _row_summer(f: int) -> np.ndarray:
    """(4f, 4): sums the f RGBA pixels of a box row and divides by the box's f*f pixels."""
    return np.tile(np.eye(4), (f, 1)) / (f * f)


def measure_regions(image: np.ndarray, bits: np.ndarray, added: np.ndarray | None, scale: int = 1,
                    names: tuple[str, ...] | None = None) -> Measurement:
    """Measure a frame.

    image : (H, W, 4) float linear RGBA; bits : (H/scale, W/scale) unsigned region bits (bit i = ``names[i]``,
    bit 15 = eyes), one per ``scale`` x ``scale`` box of image pixels; added : (H/scale, W/scale, 4) float32
    linear colour the tints added (rgb; the fourth channel is not read), or None when no tint is set.
    """
    tinted = added is not None
    names = names or MEASURED_REGIONS
    if len(names) >= EYE_BIT:
        raise ValueError(f"at most {EYE_BIT - 1} named regions, got {len(names)}")
    idx = np.flatnonzero(_interior(bits))
    rows, cols = np.divmod(idx, bits.shape[1])
    box = _box_means(image, rows, cols, scale)
    # sums per distinct bit pattern (a few dozen occur), then per region: the eye bit moves next to the named
    # regions' bits so that the patterns index a small table; boxes with a silhouette pixel (alpha < 1) go to
    # pattern 0, which belongs to no region
    b = np.ascontiguousarray(bits).reshape(-1)[idx].astype(np.int64)
    eye = 1 << len(names)
    code = np.where(b & (1 << EYE_BIT), (b & ((1 << EYE_BIT) - 1)) | eye, b)
    code[box[:, 3] < 1.0 - 1e-6] = 0
    table = eye << 1
    per_pattern = [np.bincount(code, minlength=table)]
    per_pattern += [np.bincount(code, weights=box[:, c], minlength=table) for c in range(3)]
    if tinted:
        add = _box_means(added, rows, cols, 1)  # (one region-pass pixel per box)
        per_pattern += [np.bincount(code, weights=add[:, c], minlength=table) for c in range(3)]
    per_pattern = np.stack(per_pattern, axis=1)  # (table, 4 or 7): count, r, g, b (and the tints' r, g, b)
    used = np.flatnonzero(per_pattern[:, 0])
    member = ((used[:, None] >> np.arange(len(names) + 1)[None, :]) & 1).astype(np.float64)  # (U, R)
    per_region = member.T @ per_pattern[used]  # (R, 4 or 7)
    labels = list(names) + ["eyes"]
    present = np.flatnonzero(per_region[:, 0] > 0)
    counts = per_region[present, 0]
    mean = per_region[present, 1:4] / counts[:, None]
    if tinted:
        mean_base = np.clip(mean - per_region[present, 4:7] / counts[:, None], 0.0, None)
        both = linear_srgb_to_lab(np.concatenate([mean, mean_base]))
        lab, lab0 = both[:len(present)], both[len(present):]
        de = delta_e_2000(lab, lab0)
    else:
        lab = lab0 = linear_srgb_to_lab(mean)
        de = np.zeros(len(present))
    rows_out = zip(present.tolist(), counts.tolist(), mean.tolist(), lab.tolist(), lab0.tolist(), de.tolist())
    return Measurement({labels[r]: RegionColour(int(n) * scale * scale, tuple(m), tuple(c), tuple(c0), d)
                        for r, n, m, c, c0, d in rows_out}, tinted)
