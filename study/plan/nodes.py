"""The nodes of a plan: one constructor per kind, each a JSON-able dict.

Every node is ``{"index", "kind", "record", "rerun", ...public fields..., "private": {...}}``: ``index`` is
its position in the plan (set by :func:`number`), ``record`` says whether the client sends a record for it
(the session is complete once every such record is stored), ``rerun`` whether a resumed page shows it again
even though it was done (fullscreen, preloading). ``private`` holds what only the server may know (the
stimulus id, the correct label, the factors); :meth:`study.plan.Plan.public` drops it.

A node with ``gate`` is a gate: ``gate`` names the boolean field of its record that lets the participant
through (the consent's ``consent``, the browser check's ``passed``). The server stores a record of a later
node only once every gate before it is stored with that field true, so a declined consent or a failed check
ends what a session can store, whatever a client sends (:mod:`study.server.participant`).

========================  ======  =====  =========================================================================
kind                      record  rerun  public fields
========================  ======  =====  =========================================================================
``consent``               yes     no     ``paragraphs``, ``accept_text``, ``decline_text``; ``gate``: ``consent``
``browser-check``         yes     no     ``min_width``, ``min_height``; ``gate``: ``passed``
``fullscreen``            yes     yes    ``message``
``instructions``          yes     no     ``pages``
``demographics``          yes     no     ``questions``: ``{"name", "prompt", "type", "choices"}`` each
``preload``               no      yes    ``images``: every image URL the trials use; ``videos``: every clip URL
``trial``                 yes     no     ``phase``, ``block``, ``trial``, ``image``, ``image_px``,
                                         ``fixation_ms``, ``stimulus_ms``, ``after_stimulus``, ``mask``,
                                         ``prompt``, ``choices``, ``feedback``, ``ratings``, ``free_text``,
                                         ``clip`` (``None`` for an image; for a clip, whose URL ``image``
                                         is: ``fps``, ``frames``, ``duration_ms``, ``apex_onset_ms``,
                                         ``response_during``)
``break``                 yes     no     ``text``
``end``                   no      no     ``text``
========================  ======  =====  =========================================================================
"""

from __future__ import annotations

import re

from stimuli.protocol.presentation import DEMOGRAPHICS

__all__ = ["KINDS", "PHASES", "GATES", "ACCEPT_TEXT", "DECLINE_TEXT", "FULLSCREEN_MESSAGE", "PRACTICE_OVER",
           "consent", "browser_check", "fullscreen", "instructions", "demographics", "preload", "trial",
           "pause", "end", "number"]

KINDS = ("consent", "browser-check", "fullscreen", "instructions", "demographics", "preload", "trial", "break",
         "end")
PHASES = ("practice", "test", "attention")
#: The gates of the plan, by kind: the field of the record that must be true to go on past the node.
GATES = {"consent": "consent", "browser-check": "passed"}
ACCEPT_TEXT = "I agree"
DECLINE_TEXT = "I do not agree"
FULLSCREEN_MESSAGE = "The study runs in fullscreen. Press the button to switch to fullscreen and continue."
PRACTICE_OVER = "The practice is over. The real trials start now."


def _node(kind: str, *, record: bool, rerun: bool = False, private: dict | None = None, **public) -> dict:
    return {"index": None, "kind": kind, "record": record, "rerun": rerun, **public, "private": private or {}}


def consent(text: str) -> dict:
    """The consent page: ``text`` split into paragraphs on blank lines."""
    paragraphs = [p.strip() for p in re.split(r"\n[ \t]*\n", text.strip()) if p.strip()]
    return _node("consent", record=True, gate=GATES["consent"], paragraphs=paragraphs, accept_text=ACCEPT_TEXT,
                 decline_text=DECLINE_TEXT)


def browser_check(min_width: int, min_height: int) -> dict:
    return _node("browser-check", record=True, gate=GATES["browser-check"], min_width=int(min_width),
                 min_height=int(min_height))


def fullscreen(message: str = FULLSCREEN_MESSAGE) -> dict:
    return _node("fullscreen", record=True, rerun=True, message=message)


def instructions(pages: list[str]) -> dict:
    return _node("instructions", record=True, pages=list(pages))


def demographics(names: list[str]) -> dict:
    """The demographic questions ``names`` (keys of :data:`stimuli.protocol.presentation.DEMOGRAPHICS`)."""
    questions = [{"name": name, "prompt": DEMOGRAPHICS[name][0], "type": DEMOGRAPHICS[name][1],
                  "choices": list(DEMOGRAPHICS[name][2])} for name in names]
    return _node("demographics", record=True, questions=questions)


def preload(images: list[str], videos: list[str] = ()) -> dict:
    return _node("preload", record=False, rerun=True, images=list(dict.fromkeys(images)),
                 videos=list(dict.fromkeys(videos)))


def trial(*, phase: str, block: str | None, number: int, image: str, image_px: int, fixation_ms: int,
          stimulus_ms: int, after_stimulus: str, mask: str | None, prompt: str, choices: list[dict],
          feedback: dict | None, ratings: list[dict], free_text: str | None, private: dict,
          clip: dict | None = None) -> dict:
    """One face and its questions (see the module table)."""
    if phase not in PHASES:
        raise ValueError(f"phase is one of {', '.join(PHASES)}, got {phase!r}")
    return _node("trial", record=True, private=private, phase=phase, block=block, trial=int(number), image=image,
                 image_px=int(image_px), fixation_ms=int(fixation_ms), stimulus_ms=int(stimulus_ms),
                 after_stimulus=after_stimulus, mask=mask, prompt=prompt, choices=choices, feedback=feedback,
                 ratings=ratings, free_text=free_text, clip=clip)


def pause(text: str) -> dict:
    """A break screen (kind ``break``)."""
    return _node("break", record=True, text=text)


def end(text: str) -> dict:
    return _node("end", record=False, text=text)


def number(nodes: list[dict]) -> list[dict]:
    """``nodes`` with ``index`` set to each one's position."""
    for i, node in enumerate(nodes):
        node["index"] = i
    return nodes
