"""Where faces move: timelines of AU and expression weights over time (issue 21, dynamic expressions).

:mod:`~stimuli.motion.easing` holds the curves, :mod:`~stimuli.motion.timing` the rise/apex/offset envelopes
and blinks, :mod:`~stimuli.motion.timeline` the :class:`Timeline` that turns them into a face per frame. This
layer sits above :mod:`stimuli.face` and below :mod:`stimuli.picture`, which draws the frames.
"""

from .easing import EASINGS, Easing, parse_easing
from .timeline import FPS_RANGE, KINDS, Frame, Timeline, map_path
from .timing import NATURAL_BLINK_RATE, Blinks, Phases, staggered

__all__ = ["Timeline", "Frame", "Phases", "Blinks", "Easing", "EASINGS", "KINDS", "FPS_RANGE", "parse_easing",
           "NATURAL_BLINK_RATE", "staggered", "map_path"]
