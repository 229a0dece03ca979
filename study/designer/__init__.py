"""The expression designer: the seed paper's domain control map, live in the browser.

A researcher moves a cursor over Alkawaz et al.'s (2015) control map (Algorithm 1), sets action units,
skin, tints, view and light, and watches the face re-render with the renderer that makes stimuli. A timeline
(rise, apex, offset, easing, fps, per-AU delays) makes the face dynamic: the page scrubs and plays frames the
server computes with :class:`stimuli.motion.Timeline`. "Save this face" gives the protocol item and the
``facsim render`` (and for a timeline ``facsim animate``) command for it, and the image with its metadata.

* :mod:`.state`: the page state, its URL and what "Save this face" gives;
* :mod:`.frames`: one render thread, latest frame wins;
* :mod:`.routes`: the web routes (standalone or behind the experimenter token);
* :mod:`.app` and :mod:`.commands`: ``facsim design``.
"""

from .state import DesignState, StateError

__all__ = ["DesignState", "StateError"]
