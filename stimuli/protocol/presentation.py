"""The study app's tables of a protocol: ``[presentation]``, ``[responses]`` and ``[recruitment]``.

They say how the stimulus set is shown to each participant (blocks, order, practice, attention checks, breaks,
timing, consent, instructions, conditions counterbalanced across participants), what a participant answers
(forced choice among labels, ratings on sliders or Likert scales, free text) and where participants come from
(Prolific, SONA, MTurk, the lab, or an open link) with the completion code that ends a session. Every key has a
default, so a protocol without these tables is a valid study: a forced choice among the expressions shown, in
random order, with consent and one page of instructions.

The server expands these tables into one plan per participant (:mod:`study.plan`); the cross-table rules (block
names that exist, labels that cover the expressions shown, a completion code where the platform needs one) are
checked by :func:`check_study_sections` and reported with the file's other problems.
"""

from __future__ import annotations

import re
from typing import Annotated, Literal, Optional, Union

from pydantic import AfterValidator, Field

from ._base import Model, did_you_mean, name_text, unknown

__all__ = [
    "PLATFORMS",
    "PLATFORM_PARAMETERS",
    "DEMOGRAPHICS",
    "PresentationSection",
    "PracticeSection",
    "AttentionSection",
    "Condition",
    "ResponsesSection",
    "Rating",
    "RecruitmentSection",
    "check_study_sections",
    "default_labels",
]

#: The recruitment platforms, and the URL parameters each one adds to the study link: the first names the
#: participant (the key a returning participant is known by); the others are recorded with the session.
PLATFORM_PARAMETERS = {
    "none": ("participant",),
    "lab": ("participant",),
    "prolific": ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID"),
    "sona": ("id",),
    "mturk": ("workerId", "assignmentId", "hitId", "turkSubmitTo"),
}
PLATFORMS = tuple(PLATFORM_PARAMETERS)

#: Optional demographic questions, by name: (question, kind, choices).
DEMOGRAPHICS = {
    "age": ("Your age in years", "number", ()),
    "gender": ("Your gender", "choice", ("woman", "man", "non-binary", "prefer not to say", "self-described")),
    "handedness": ("Your handedness", "choice", ("right", "left", "both")),
    "vision": ("Do you have normal or corrected-to-normal vision?", "choice", ("yes", "no")),
    "language": ("Your first language", "text", ()),
    "country": ("The country you live in", "text", ()),
}

_IDENT = re.compile(r"^[a-z][a-z0-9_-]{0,31}$")
_PLACEHOLDER = re.compile(r"\{([A-Za-z_]+)\}")


def _identifier(value: str) -> str:
    if not _IDENT.match(value):
        raise ValueError(f"a name is 1-32 lower-case ASCII letters, digits, '_' or '-', starting with a letter; "
                         f"got {value!r}")
    return value


def _demographic(value: object) -> str:
    name = name_text(value, "a demographic question").lower()
    if name not in DEMOGRAPHICS:
        raise unknown("demographic question", name, DEMOGRAPHICS)
    return name


def _unique_names(values: list) -> list:
    seen = set()
    for v in values:
        key = v if isinstance(v, str) else v.name
        if key in seen:
            raise ValueError(f"{key!r} is listed twice")
        seen.add(key)
    return values


Identifier = Annotated[str, AfterValidator(_identifier)]
Text = Annotated[str, Field(max_length=20000)]
ShortText = Annotated[str, Field(min_length=1, max_length=200)]


class PracticeSection(Model):
    """``[presentation.practice]``: ``trials`` practice trials (0 = none) before the test phase, drawn at random
    (per participant) from the stimuli shown; with ``feedback`` each shows "correct" or the right answer for
    ``feedback_ms``. Practice trials are recorded (phase ``practice``) and never scored."""

    trials: Annotated[int, Field(ge=0, le=100)] = 0
    feedback: bool = True
    feedback_ms: Annotated[int, Field(ge=200, le=10000)] = 1200


class AttentionSection(Model):
    """``[presentation.attention]``: ``checks`` instructed-response trials (0 = none) at random positions of
    the test phase: a face with ``prompt`` naming the label to choose (``{label}`` is replaced by it), the
    label drawn at random per check. A check's outcome is recorded with it."""

    checks: Annotated[int, Field(ge=0, le=50)] = 0
    prompt: ShortText = "Attention check: whatever this face shows, please choose \u201c{label}\u201d."


class Condition(Model):
    """``[[presentation.conditions]]``: one between-participant condition: ``name`` and the stimulus
    ``blocks`` its participants see, in that order. New participants go to the condition with the fewest
    participants so far (least-filled, ties to the first)."""

    name: Identifier
    blocks: Annotated[list[ShortText], Field(min_length=1), AfterValidator(_unique_names)]


class PresentationSection(Model):
    """``[presentation]``: how the stimulus set is shown.

    ================ ================================================================== ===================
    key              meaning                                                            default
    ================ ================================================================== ===================
    blocks           stimulus blocks shown, in order (names from ``[[stimuli.blocks]]``) all, file order
    block_order      ``fixed`` (as listed) or ``random`` (per participant)              ``fixed``
    order            trial order within a block: ``random`` or ``fixed``                ``random``
    repetitions      times each stimulus is shown to each participant                   1
    break_every      a break after every N test trials (0: none)                        0
    break_text       the break screen's text
    fixation_ms      a fixation cross before each face (0: none)                        500
    stimulus_ms      0: the face stays until the response; else it is shown this long   0
    after_stimulus   with ``stimulus_ms``: ``blank`` or ``mask`` (a scrambled face)     ``blank``
    image_px         the face's height on screen, CSS pixels                            400
    response_during  clips: ``true``, the buttons work while the clip plays; ``false``,   ``true``
    _clip            they are enabled once it has played to its end
    fullscreen       ask for fullscreen; exits are counted and recorded                 true
    min_width        browser check: the smallest window width, px (0: no check)         800
    min_height       browser check: the smallest window height, px                      600
    consent          the consent text (plain text; blank lines separate paragraphs)     a generic text
    instructions     instruction pages (plain text each)                                one page
    demographics     optional questions: ``age``, ``gender``, ``handedness``,          none
                     ``vision``, ``language``, ``country``
    end_text         the last screen's text                                             a thank-you
    practice         :class:`PracticeSection`
    attention        :class:`AttentionSection`
    conditions       :class:`Condition` list (none: one condition, ``main``)
    ================ ================================================================== ===================
    """

    blocks: Optional[Annotated[list[ShortText], Field(min_length=1), AfterValidator(_unique_names)]] = None
    block_order: Literal["fixed", "random"] = "fixed"
    order: Literal["random", "fixed"] = "random"
    repetitions: Annotated[int, Field(ge=1, le=100)] = 1
    break_every: Annotated[int, Field(ge=0, le=10000)] = 0
    break_text: ShortText = "Time for a short break. Continue when you are ready."
    fixation_ms: Annotated[int, Field(ge=0, le=5000)] = 500
    stimulus_ms: Annotated[int, Field(ge=0, le=60000)] = 0
    after_stimulus: Literal["blank", "mask"] = "blank"
    image_px: Annotated[int, Field(ge=64, le=4096)] = 400
    response_during_clip: bool = True
    fullscreen: bool = True
    min_width: Annotated[int, Field(ge=0, le=8000)] = 800
    min_height: Annotated[int, Field(ge=0, le=8000)] = 600
    consent: Text = ("You are invited to take part in a study of how people perceive facial expressions. You "
                     "will see faces and answer questions about them; it takes about 10 to 20 minutes. Taking "
                     "part is voluntary and you may stop at any time. Your answers are stored without your name."
                     "\n\nDo you agree to take part?")
    instructions: Annotated[list[Text], Field(min_length=1, max_length=20)] = Field(default_factory=lambda: [
        "On each trial you will see a face. Choose the emotion it shows as quickly and accurately as you can."])
    demographics: Annotated[list[Annotated[str, AfterValidator(_demographic)]],
                            AfterValidator(_unique_names)] = Field(default_factory=list)
    end_text: Text = "Thank you for taking part. Your answers are saved."
    practice: PracticeSection = Field(default_factory=PracticeSection)
    attention: AttentionSection = Field(default_factory=AttentionSection)
    conditions: Annotated[list[Condition], AfterValidator(_unique_names)] = Field(default_factory=list)


class Rating(Model):
    """``[[responses.ratings]]``: one rating asked after the choice, on a ``slider`` (``min``..``max``,
    ``require_movement``, the thumb starting at ``start``: ``random`` (drawn per trial and recorded),
    ``middle`` or a number) or a ``likert`` scale of ``points`` points. ``anchors`` label the ends (slider)
    or every point (Likert: ``points`` labels, or two for the ends)."""

    name: Identifier
    prompt: ShortText
    scale: Literal["slider", "likert"] = "slider"
    min: int = 0
    max: int = 100
    start: Union[Literal["random", "middle"], int] = "random"
    require_movement: bool = True
    points: Annotated[int, Field(ge=2, le=11)] = 7
    anchors: Annotated[list[ShortText], Field(max_length=11)] = Field(default_factory=list)


class ResponsesSection(Model):
    """``[responses]``: what a participant answers for each face.

    * ``labels``: the forced-choice labels, expression names (default: the expressions the stimuli shown are
      made from, a morph's ends and a map point's poles included, ``neutral`` last when shown:
      :func:`default_labels`); ``label_text`` maps a label to its button text (default: capitalised);
    * ``other``: add a ``none`` choice shown as ``other_text``;
    * ``button_order``: ``fixed`` (as listed), ``participant`` (shuffled once per participant) or ``trial``
      (shuffled per trial); the order shown is recorded with every trial;
    * ``prompt``: the question above the buttons;
    * ``free_text``: ask for a free-text label after the choice (``free_text_prompt``);
    * ``ratings``: :class:`Rating` list, asked in order after the choice.
    """

    labels: Optional[Annotated[list[Annotated[str, AfterValidator(_identifier)]], Field(min_length=2, max_length=20),
                               AfterValidator(_unique_names)]] = None
    label_text: dict[Identifier, ShortText] = Field(default_factory=dict)
    other: bool = False
    other_text: ShortText = "None of these"
    button_order: Literal["fixed", "participant", "trial"] = "participant"
    prompt: ShortText = "Which emotion does this face show?"
    free_text: bool = False
    free_text_prompt: ShortText = "In your own words, what does the face express?"
    ratings: Annotated[list[Rating], Field(max_length=10), AfterValidator(_unique_names)] = Field(
        default_factory=list)


class RecruitmentSection(Model):
    """``[recruitment]``: where participants come from and how a session ends.

    * ``platform``: ``none`` (an open link; the browser keeps a random participant id), ``lab`` (the id is
      typed at a prompt), ``prolific``, ``sona`` or ``mturk``; the study link's parameters follow each
      platform's convention (:data:`PLATFORM_PARAMETERS`);
    * ``completion_code``: released only once every record of the session is stored (required for Prolific
      and MTurk);
    * ``redirect``: a URL to send a finished participant to; ``{code}`` and the platform's parameters
      (``{participant}``, ``{id}``, ``{PROLIFIC_PID}``...) are filled in (Prolific's default:
      ``https://app.prolific.com/submissions/complete?cc={code}``);
    * ``target``: participants per condition (0: no limit); once every condition is full, new participants
      see a "study full" page;
    * ``code_on_withdrawal``: a participant who withdraws (their records are then deleted) is still given the
      completion code and the redirect (default false: the withdrawal page only).
    """

    platform: Literal[PLATFORMS] = "none"
    completion_code: Annotated[str, Field(max_length=64, pattern=r"^[A-Za-z0-9_-]*$")] = ""
    redirect: Annotated[str, Field(max_length=2000)] = ""
    target: Annotated[int, Field(ge=0, le=1_000_000)] = 0
    code_on_withdrawal: bool = False


def check_study_sections(model) -> list[tuple[tuple, str]]:
    """The cross-table rules of ``[presentation]``, ``[responses]`` and ``[recruitment]``, as
    ``(key_path, message)`` pairs: block names exist, labels cover the expressions shown, ratings are
    well-formed, the platform has what it needs."""
    issues: list[tuple[tuple, str]] = []
    pres, resp, recr = model.presentation, model.responses, model.recruitment
    block_names = [b.name for b in model.stimuli.blocks]

    def known(names, path):
        for i, name in enumerate(names):
            if name not in block_names:
                issues.append((path + (i,), f"no stimulus block is named {name!r}; {did_you_mean(name, block_names)}"
                                            f"blocks: {', '.join(block_names)}"))

    if pres.blocks is not None:
        known(pres.blocks, ("presentation", "blocks"))
        if pres.conditions:
            issues.append((("presentation", "blocks"), "each condition lists the blocks it shows, so `blocks` "
                                                       "would be ignored: remove it, or the conditions"))
    for c, cond in enumerate(pres.conditions):
        known(cond.blocks, ("presentation", "conditions", c, "blocks"))
    if pres.after_stimulus == "mask" and pres.stimulus_ms == 0:
        issues.append((("presentation", "after_stimulus"),
                       "a mask follows a face shown for a fixed time: set `stimulus_ms` too"))

    if pres.attention.checks and "{label}" not in pres.attention.prompt:
        issues.append((("presentation", "attention", "prompt"),
                       "an attention check's prompt names the label to choose: write {label} where it goes"))

    if resp.labels is not None:
        shown = _expressions_shown(model)
        missing = [e for e in shown if e not in resp.labels]
        if missing:
            issues.append((("responses", "labels"),
                           f"the stimuli shown include {', '.join(missing)}, which no label names: add "
                           f"{'it' if len(missing) == 1 else 'them'} to `labels`, or every such face is scored wrong"))
    offered = resp.labels if resp.labels is not None else default_labels(model)
    for label in resp.label_text:
        if label not in offered and not (resp.other and label == "none"):
            which = "`labels`" if resp.labels is not None else "the labels (the expressions shown)"
            issues.append((("responses", "label_text", label),
                           f"{label!r} is not one of {which}; {did_you_mean(label, offered)}labels: "
                           f"{', '.join(offered) or 'none'}"))
    if resp.other and resp.labels is not None and "none" in resp.labels:
        issues.append((("responses", "labels"), "'none' is the label of the `other` choice: do not list it too"))
    for r, rating in enumerate(resp.ratings):
        path = ("responses", "ratings", r)
        if rating.scale == "slider":
            if rating.max <= rating.min:
                issues.append((path + ("max",), f"`max` ({rating.max}) must exceed `min` ({rating.min})"))
            elif isinstance(rating.start, int) and not rating.min <= rating.start <= rating.max:
                issues.append((path + ("start",), f"`start` {rating.start} lies outside {rating.min}..{rating.max}"))
            if len(rating.anchors) not in (0, 2):
                issues.append((path + ("anchors",), "a slider takes two anchors (its ends) or none"))
        elif len(rating.anchors) not in (0, 2, rating.points):
            issues.append((path + ("anchors",), f"a {rating.points}-point Likert scale takes {rating.points} "
                                                f"anchors, two (its ends) or none"))

    if recr.platform in ("prolific", "mturk") and not recr.completion_code:
        issues.append((("recruitment", "completion_code"),
                       f"platform {recr.platform!r} pays on a completion code: set `completion_code`"))
    allowed = {"code", "participant", *PLATFORM_PARAMETERS[recr.platform]}
    for name in _PLACEHOLDER.findall(recr.redirect):
        if name not in allowed:
            issues.append((("recruitment", "redirect"),
                           f"unknown placeholder {{{name}}}; with platform {recr.platform!r} the redirect may use "
                           f"{', '.join('{' + a + '}' for a in sorted(allowed))}"))
    if recr.redirect and not recr.redirect.startswith(("https://", "http://")):
        issues.append((("recruitment", "redirect"), "a redirect is an http(s) URL"))
    return issues


def _blocks_shown(model) -> list:
    """The stimulus blocks some condition shows (every condition's ``blocks``, else ``presentation.blocks``,
    else all), in ``[stimuli]`` order."""
    pres = model.presentation
    if pres.conditions:
        used = {name for cond in pres.conditions for name in cond.blocks}
    elif pres.blocks is not None:
        used = set(pres.blocks)
    else:
        return list(model.stimuli.blocks)
    return [b for b in model.stimuli.blocks if b.name in used]


def _expressions_shown(model) -> list[str]:
    """The expressions of the stimuli shown that have one (factorial blocks and list items), in first-use
    order."""
    out: list[str] = []
    for block in _blocks_shown(model):
        names = ()
        if block.design == "factorial":
            names = block.expressions
        elif block.design == "list":
            names = [i.expression for i in block.items if i.expression is not None and i.map is None
                     and i.morph is None]
        for name in names:
            if name not in out:
                out.append(name)
    return out


def default_labels(model) -> list[str]:
    """The forced-choice labels of a protocol without ``responses.labels``: the expressions the faces shown are
    made from, in first-use order, ``neutral`` last: a face's expression, a morph's two ends, a domain-map
    point's poles (:func:`study.plan.labels` finds the same in a rendered set's manifest)."""
    out: list[str] = []

    def add(*names) -> None:
        out.extend(n for n in names if n is not None and n not in out)

    for block in _blocks_shown(model):
        design = block.design
        if design == "factorial":
            add(*block.expressions)
        elif design == "domain-map":
            add(*block.poles)
        elif design == "continuum":
            for pair in block.pairs:
                add(*pair)
        else:
            for item in block.items:
                if item.map is not None:
                    add(*(item.poles or ()))
                elif item.morph is not None:
                    add(item.morph.from_, item.morph.to)
                else:
                    add(item.expression)
    if "neutral" in out:
        out.remove("neutral")
        out.append("neutral")
    return out
