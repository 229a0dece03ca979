"""Phase timing: how one weight rises, holds and falls, and when the eyes blink.

A :class:`Phases` is the envelope of one movement, in milliseconds: ``delay`` at rest, ``rise`` (onset) from
0 to 1 along an easing curve (:mod:`stimuli.motion.easing`), ``apex`` held at 1, ``offset`` back to 0, then
rest. Durations are exact :class:`fractions.Fraction` values so that frame times ``k / fps`` compare exactly
with phase boundaries (the apex frames are exactly 1, not 0.9999999).

A :class:`Blinks` schedule gives blink (AU45) start times: listed, or drawn at a natural rate from a seeded
generator. A blink closes in 100 ms, stays closed 50 ms and opens in 150 ms (300 ms in all; blinks last about
100-400 ms with the opening slower than the closing, VanderWerf et al. 2003, J. Neurophysiol. 89:2784). The
natural rate defaults to 17 a minute, the mean spontaneous rate at rest of Bentivoglio et al. (1997, Mov.
Disord. 12:1028); intervals are exponential with a 1 s refractory minimum, so blinks never overlap.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from fractions import Fraction
from numbers import Real

from .easing import Easing

__all__ = ["Phases", "Blinks", "staggered", "to_ms", "BLINK_CLOSE_MS", "BLINK_CLOSED_MS", "BLINK_OPEN_MS", "NATURAL_BLINK_RATE"]

BLINK_CLOSE_MS, BLINK_CLOSED_MS, BLINK_OPEN_MS = 100, 50, 150
#: Blinks a minute of the natural schedule (Bentivoglio et al. 1997, at rest).
NATURAL_BLINK_RATE = 17.0
_REFRACTORY_MS = 1000
_MAX_MS = 10 * 60 * 1000  # ten minutes: far beyond any stimulus clip, a guard against typos


def to_ms(value, what: str) -> Fraction:
    """A duration or time in ms as an exact :class:`Fraction` (>= 0, finite, at most ten minutes).

    Raises :class:`ValueError` naming ``what`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (Real, Fraction, str)):
        raise ValueError(f"{what} must be a number of ms, got {value!r}")
    try:
        f = Fraction(value) if not isinstance(value, float) else Fraction(repr(value))
    except (ValueError, ZeroDivisionError):
        raise ValueError(f"{what} must be a number of ms, got {value!r}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {value!r}")
    if f < 0:
        raise ValueError(f"{what} must be >= 0 ms, got {value!r}")
    if f > _MAX_MS:
        raise ValueError(f"{what} must be at most {_MAX_MS} ms, got {value!r}")
    return f


@dataclass(frozen=True)
class Phases:
    """The envelope of one movement: rest for ``delay``, rise, hold at the apex, fall (all in ms, >= 0).

    Parameters
    ----------
    rise, apex, offset, delay : number
        Onset, apex hold, offset and start delay in ms (ints, floats read by their repr, Fractions or
        decimal strings; stored as exact Fractions).
    easing : Easing
        The curve of the rise and (mirrored) of the fall.

    Raises
    ------
    ValueError
        A negative, non-finite or absurd (> 10 min) duration, naming it.
    """

    rise: Fraction = Fraction(500)
    apex: Fraction = Fraction(1000)
    offset: Fraction = Fraction(500)
    delay: Fraction = Fraction(0)
    easing: Easing = Easing()

    def __post_init__(self) -> None:
        for name in ("rise", "apex", "offset", "delay"):
            object.__setattr__(self, name, to_ms(getattr(self, name), name))
        if not isinstance(self.easing, Easing):
            raise ValueError(f"easing must be an Easing, got {self.easing!r}")

    @property
    def end(self) -> Fraction:
        """When the movement is over (ms): delay + rise + apex + offset."""
        return self.delay + self.rise + self.apex + self.offset

    def value(self, t_ms) -> float:
        """The envelope at ``t_ms`` (ms, exact or float): 0 before and after, 1 over the apex, the easing
        between; 0..1. A zero-length rise jumps to 1 at ``delay``; the apex includes both its ends."""
        t = Fraction(t_ms)
        t0 = t - self.delay
        if t0 < 0:
            return 0.0
        if t0 < self.rise:
            return self.easing(t0 / self.rise)
        t1 = t0 - self.rise
        if t1 <= self.apex:
            return 1.0
        t2 = t1 - self.apex
        if t2 < self.offset:
            return 1.0 - self.easing(t2 / self.offset)
        return 0.0

    def replace(self, **changes) -> "Phases":
        """A copy with some durations changed (``rise=``, ``apex=``, ``offset=``, ``delay=``, ``easing=``)."""
        values = {k: getattr(self, k) for k in ("rise", "apex", "offset", "delay", "easing")}
        values.update(changes)
        return Phases(**values)

    def as_dict(self) -> dict:
        """JSON-ready: durations as ms numbers (ints where whole), the easing token."""
        return {k: _number(getattr(self, k)) for k in ("delay", "rise", "apex", "offset")} | {
            "easing": self.easing.token()}


def _number(f: Fraction):
    return int(f) if f.denominator == 1 else float(f)


@dataclass(frozen=True)
class Blinks:
    """When the eyes blink (AU45).

    Parameters
    ----------
    times : tuple of number
        Blink start times in ms (each blink lasts :data:`BLINK_CLOSE_MS` + :data:`BLINK_CLOSED_MS` +
        :data:`BLINK_OPEN_MS`).
    rate : float or None
        Blinks a minute drawn at random over the clip (in (0, 60]); ``None`` for listed times only.
    seed : int
        The generator's seed for ``rate`` (the same seed and clip length give the same blinks).

    Raises
    ------
    ValueError
        A negative time, or a rate outside (0, 60].
    """

    times: tuple = ()
    rate: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "times", tuple(sorted(to_ms(t, "blink time") for t in self.times)))
        if self.rate is not None:
            rate = float(self.rate)
            if not (math.isfinite(rate) and 0 < rate <= 60):
                raise ValueError(f"the blink rate must be in (0, 60] a minute, got {self.rate!r}")
            object.__setattr__(self, "rate", rate)
        object.__setattr__(self, "seed", int(self.seed))

    def starts(self, duration_ms) -> tuple[Fraction, ...]:
        """The blink start times (ms) within a clip of ``duration_ms``: the listed ones, then for a rate the
        drawn ones (whole ms; a drawn blink that would overlap a listed one, or run past the end, is left out)."""
        starts = list(self.times)
        if self.rate is not None:
            rng = random.Random(self.seed)
            mean = 60000.0 / self.rate
            t = rng.expovariate(1.0 / mean)
            length = BLINK_CLOSE_MS + BLINK_CLOSED_MS + BLINK_OPEN_MS
            while t + length <= duration_ms:
                start = Fraction(round(t))
                if all(abs(start - s) >= length for s in self.times):
                    starts.append(start)
                t += max(_REFRACTORY_MS, rng.expovariate(1.0 / mean))
        return tuple(sorted(starts))

    @staticmethod
    def phases(start) -> Phases:
        """The envelope of one blink starting at ``start`` ms (the natural easing both ways)."""
        return Phases(rise=BLINK_CLOSE_MS, apex=BLINK_CLOSED_MS, offset=BLINK_OPEN_MS, delay=start)

    def as_dict(self) -> dict:
        """JSON-ready: listed times, rate and seed."""
        return {"times": [_number(t) for t in self.times], "rate": self.rate, "seed": self.seed}


def staggered(phases: Phases, delays) -> tuple[Phases, dict]:
    """The envelopes of a movement whose AUs start at different times but leave the apex together.

    ``phases`` is the movement as a protocol or the designer states it (``delay`` 0) and ``delays`` the
    ``(AU code, ms)`` onset delays of some AUs. Every AU rises over ``phases.rise`` after its delay; with ``D``
    the longest delay, the apex hold ``phases.apex`` is the time when every AU is at its apex, so an AU with
    delay ``d`` holds ``D - d`` ms longer, and all of them fall together at ``D + rise + apex``.

    Returns
    -------
    tuple
        ``(main, own)``: the envelope of every AU without a delay, and ``{code: envelope}`` of the delayed ones
        (:meth:`stimuli.motion.Timeline.expression`'s ``phases`` and ``au_phases``).
    """
    delays = [(int(code), to_ms(ms, f"the delay of AU{code}")) for code, ms in delays]
    longest = max((ms for _, ms in delays), default=Fraction(0))
    main = phases.replace(apex=phases.apex + longest)
    own = {code: phases.replace(apex=phases.apex + longest - ms, delay=ms) for code, ms in delays}
    return main, own
