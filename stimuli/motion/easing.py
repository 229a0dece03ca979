"""Easing curves: how a movement's progress runs from 0 to 1 over its duration.

Each curve maps the elapsed fraction ``x`` of a phase (0..1) to the fraction of the way moved (0..1); all are
monotonic non-decreasing with ``f(0) = 0`` and ``f(1) = 1``, so a rise never dips and a fall never bounces.

- ``linear``: ``x`` (constant speed; jerks at both ends).
- ``smoothstep``: ``3x^2 - 2x^3`` (speed 0 at both ends).
- ``sigmoid``: the logistic ``1 / (1 + exp(-s (x - 1/2)))`` rescaled to reach 0 and 1 exactly; ``s`` (the
  slope, default 10, any value > 0) sets how much of the change is crowded into the middle.
- ``natural`` (the default): the minimum-jerk profile ``10x^3 - 15x^4 + 6x^5`` that Flash and Hogan (1985,
  J. Neurosci. 5:1688) found in unconstrained human movements: speed and acceleration 0 at both ends, a
  bell-shaped velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import UnknownNameError

__all__ = ["EASINGS", "Easing", "parse_easing"]

#: The easing curves by name, each with a one-line description.
EASINGS = {
    "natural": "minimum-jerk 10x^3 - 15x^4 + 6x^5 (Flash & Hogan 1985), the default",
    "linear": "constant speed",
    "smoothstep": "3x^2 - 2x^3",
    "sigmoid": "logistic with slope S (sigmoid:S, default 10), rescaled to 0..1",
}
DEFAULT_SLOPE = 10.0


@dataclass(frozen=True)
class Easing:
    """An easing curve by name (one of :data:`EASINGS`), with the sigmoid's slope.

    Parameters
    ----------
    name : str
        ``natural``, ``linear``, ``smoothstep`` or ``sigmoid`` (case-insensitive).
    slope : float
        The sigmoid's slope ``s`` (> 0, finite); ignored by the other curves.

    Raises
    ------
    stimuli.errors.UnknownNameError
        An unknown name (the message lists the valid ones).
    ValueError
        A slope that is not a finite number > 0.
    """

    name: str = "natural"
    slope: float = DEFAULT_SLOPE

    def __post_init__(self) -> None:
        name = str(self.name).strip().lower()
        if name not in EASINGS:
            raise UnknownNameError("easing", self.name, tuple(EASINGS))
        slope = float(self.slope)
        if not (math.isfinite(slope) and slope > 0):
            raise ValueError(f"the sigmoid's slope must be a finite number > 0, got {self.slope!r}")
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "slope", slope)

    def __call__(self, x: float) -> float:
        """The fraction moved after the fraction ``x`` (clipped to 0..1) of the phase; 0..1."""
        x = min(max(float(x), 0.0), 1.0)
        if self.name == "linear":
            return x
        if self.name == "smoothstep":
            return x * x * (3.0 - 2.0 * x)
        if self.name == "natural":
            return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
        s = self.slope
        lo, hi = _logistic(-s / 2), _logistic(s / 2)
        return min(max((_logistic(s * (x - 0.5)) - lo) / (hi - lo), 0.0), 1.0)

    def token(self) -> str:
        """The canonical text: ``NAME``, or ``sigmoid:SLOPE``."""
        return f"sigmoid:{self.slope!r}" if self.name == "sigmoid" else self.name


def _logistic(z: float) -> float:
    return 1.0 / (1.0 + math.exp(-z))


def parse_easing(text: str) -> Easing:
    """``NAME`` or ``sigmoid:SLOPE`` -> :class:`Easing` (raises as :class:`Easing` does)."""
    name, _, slope = str(text).partition(":")
    if slope and name.strip().lower() != "sigmoid":
        raise ValueError(f"only the sigmoid takes a slope (sigmoid:S), got {text!r}")
    try:
        value = float(slope) if slope else DEFAULT_SLOPE
    except ValueError:
        raise ValueError(f"the sigmoid's slope must be a number, got {text!r}") from None
    return Easing(name, value)
