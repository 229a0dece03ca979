"""What a frame is, before anything is drawn: its size range, the MSAA sample counts, the background and how
many tints it carries.

These rules are checked in one place: the renderer, the picture options and the protocol schema all use them.
"""

from __future__ import annotations

import numbers

__all__ = ["SIZE_RANGE", "SAMPLES", "MAX_TINTS", "check_size", "check_background"]

#: Image sides a frame may have, in pixels (inclusive).
SIZE_RANGE = (16, 8192)
#: MSAA sample counts a protocol may ask for (0 and 1 are off; the driver may cap the rest).
SAMPLES = (0, 1, 2, 4, 8, 16)
#: Regional tints a frame can carry at once (one vec4 vertex attribute holds their weights).
MAX_TINTS = 4


def check_size(size: object) -> int:
    """``size`` as an int when it is a whole number of pixels in :data:`SIZE_RANGE`.

    Raises
    ------
    ValueError
        Naming the value and the range.
    """
    lo, hi = SIZE_RANGE
    if isinstance(size, bool) or not isinstance(size, numbers.Integral) or not lo <= int(size) <= hi:
        raise ValueError(f"size must be an integer in {lo}..{hi}, got {size!r}")
    return int(size)


def check_background(bg) -> tuple[float, float, float, float]:
    """A background as linear RGBA: 3 or 4 numbers in 0..1, alpha 1 (opaque) or 0 (transparent).

    A transparent background comes back as zeros: over it the resolved MSAA colour is premultiplied by
    coverage.

    Raises
    ------
    ValueError
        Naming the value.
    """
    b = tuple(float(c) for c in bg)
    if len(b) == 3:
        b = b + (1.0,)
    if len(b) != 4 or not all(0.0 <= c <= 1.0 for c in b):
        raise ValueError(f"background must be 3 or 4 numbers in 0..1 (linear RGBA), got {bg!r}")
    if b[3] not in (0.0, 1.0):
        raise ValueError(f"background alpha must be 1 (opaque) or 0 (transparent), got {b[3]}")
    return (0.0, 0.0, 0.0, 0.0) if b[3] == 0.0 else b
