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

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Measurement", "RegionColour", "measure_regions", "EYE_BIT"]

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
    same = np.ones(bits.shape, bool)
    same[1:] &= bits[1:] == bits[:-1]
    same[:-1] &= bits[:-1] == bits[1:]
    same[:, 1:] &= bits[:, 1:] == bits[:, :-1]
    same[:, :-1] &= bits[:, :-1] == bits[:, 1:]
    return same & (bits != 0)


def _box_means(image: np.ndarray, rows: np.ndarray, cols: np.ndarray, f: int) -> np.ndarray:
    """Mean RGBA of the f x f image-pixel boxes at region-grid cells (rows, cols): (P, 4).

    Gathered with one-dimensional ``take`` from the pixels' memory (six times faster than indexing the 2-D
    array): the renderer's image is a bottom-up buffer viewed top row first, which is read in place."""
    h, w = image.shape[:2]
    if image.strides[0] < 0 and image[::-1].flags.c_contiguous:  # a flipped view: index the buffer itself
        flat, first, step = image[::-1].reshape(-1, image.shape[2]), (h - 1 - rows * f) * w, -w
    else:
        flat, first, step = np.ascontiguousarray(image).reshape(-1, image.shape[2]), rows * f * w, w
    first = first + cols * f
    acc = np.zeros((len(rows), 4), np.float64)
    for dy in range(f):
        for dx in range(f):
            acc += flat.take(first + dy * step + dx, axis=0)
    return acc / (f * f)


def measure_regions(image: np.ndarray, bits: np.ndarray, added: np.ndarray | None, scale: int = 1,
                    names: tuple[str, ...] | None = None) -> Measurement:
    """Measure a frame.

    image : (H, W, 4) float linear RGBA; bits : (H/scale, W/scale) unsigned region bits (bit i = ``names[i]``,
    bit 15 = eyes), one per ``scale`` x ``scale`` box of image pixels; added : (H/scale, W/scale, 3) float32
    linear colour the tints added, or None when no tint is set.
    """
    tinted = added is not None
    from ..colour.cielab import delta_e_2000, linear_srgb_to_lab
    from .renderer import MEASURED_REGIONS

    names = names or MEASURED_REGIONS
    idx = np.flatnonzero(_interior(bits))
    rows, cols = np.divmod(idx, bits.shape[1])
    box = _box_means(image, rows, cols, scale)
    whole = box[:, 3] >= 1.0 - 1e-6  # no silhouette pixel in the box
    idx, box = idx[whole], box[whole]
    b = bits.reshape(-1)[idx].astype(np.uint32)
    labels = list(names) + ["eyes"]
    shifts = np.array(list(range(len(names))) + [EYE_BIT], np.uint32)
    member = ((b[:, None] >> shifts[None, :]) & 1).astype(np.float32)  # (P, R)
    counts = member.sum(axis=0)
    rgb = box[:, :3]
    sums = member.T @ rgb
    base = sums - member.T @ added.reshape(-1, 3)[idx] if tinted else sums
    present = counts > 0
    mean = sums[present] / counts[present, None]
    mean_base = base[present] / counts[present, None]
    lab = linear_srgb_to_lab(mean)
    lab0 = linear_srgb_to_lab(np.clip(mean_base, 0.0, None)) if tinted else lab
    de = delta_e_2000(lab, lab0) if tinted else np.zeros(len(lab))
    out = {}
    for j, r in enumerate(np.flatnonzero(present)):
        out[labels[r]] = RegionColour(int(counts[r]) * scale * scale, tuple(float(c) for c in mean[j]), tuple(float(c) for c in lab[j]),
                                      tuple(float(c) for c in lab0[j]), float(np.atleast_1d(de)[j]))
    return Measurement(out, tinted)
