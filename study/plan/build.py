"""One participant's plan: the protocol's presentation expanded from a seed into the nodes the browser runs.

:func:`build_plan` is a pure function of the protocol, the stimulus set (:class:`study.catalogue.Catalogue`),
the seed and the condition: the same four give the same plan, node for node, on any machine (every draw comes
from :class:`random.Random` seeded with a string made of the seed and the part drawn, so the block order, the
trial order, the practice sample, the attention checks, the button orders and the slider starts are drawn
from independent streams: changing the number of attention checks leaves the trial order as it was).

The order of the nodes::

    consent, browser-check*, fullscreen*, instructions, demographics*, preload,
    practice trials*, instructions ("The practice is over...")*,
    test trials with attention checks and breaks, end                        (* only when asked for)

* **Test trials.** The condition's blocks (:func:`study.plan.conditions.condition_blocks`), in protocol order
  or shuffled (``block_order = "random"``). Each block shows its stimuli (the manifest rows whose
  ``factor.block`` is the block) ``presentation.repetitions`` times: with ``order = "fixed"`` as passes over
  the block in manifest order (a b c a b c), with ``order = "random"`` all of them shuffled within the block.
* **Practice.** ``practice.trials`` stimuli drawn from the condition's stimuli, without replacement (with
  replacement when more are asked for than there are); block ``None``; ``feedback`` names the correct
  label where the face has one.
* **Attention checks.** ``attention.checks`` trials at distinct random positions of the test phase, never the
  first; each shows a face drawn from the condition's stimuli and asks for a label drawn from the labels
  (``{label}`` of the prompt is that label's button text). Its ``block`` is that of the test trial before it;
  its private ``correct`` is the instructed label (a check is passed when it is chosen).
* **Breaks.** After every ``break_every`` test trials (attention checks not counted), not after the last.
* **Buttons.** ``button_order``: ``fixed`` as listed, ``participant`` one shuffle for the whole plan,
  ``trial`` a new shuffle per trial; the ``other`` choice is always last.

* **Clips.** A stimulus that is a clip (a ``.webm`` or ``.mp4`` row of the set) makes a trial with ``clip``:
  its frame rate, frame count, length and apex onset (the manifest's ``clip.*`` columns), which the client
  needs to time the frames and find the apex, and ``response_during`` (``presentation.response_during_clip``);
  the preload node lists clips under ``videos``.

A trial's private part holds the stimulus id, the correct label (the face's ``factor.expression``; ``None``
for a face that has none, such as a domain-map point or a morph) and its ``factor.*`` columns.
"""

from __future__ import annotations

import copy
import math
import random
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from stimuli.protocol import protocol_model

from . import nodes as N
from .choices import button_text, choice_list, labels, order_choices, other_choice, rating_nodes
from .conditions import condition_blocks, conditions
from .errors import PlanError

__all__ = ["Plan", "build_plan"]


@dataclass
class Plan:
    """A participant's plan: the ``seed`` and ``condition`` it was made from, and its ``nodes`` (JSON-able
    dicts, ``nodes[i]["index"] == i``; see :mod:`study.plan.nodes`)."""

    seed: int
    condition: str
    nodes: list[dict] = field(default_factory=list)

    def public(self) -> list[dict]:
        """The nodes for the browser: each without its ``private`` part."""
        return [{k: copy.deepcopy(v) for k, v in node.items() if k != "private"} for node in self.nodes]

    @property
    def expected(self) -> list[int]:
        """The indices of the nodes that send a record (``record`` true): the session is complete once every
        one is stored."""
        return [node["index"] for node in self.nodes if node["record"]]

    def to_json(self) -> list[dict]:
        """The nodes, private parts included, as JSON-able data (a deep copy) to store with the session."""
        return copy.deepcopy(self.nodes)

    @classmethod
    def from_json(cls, seed: int, condition: str, nodes: list[dict]) -> "Plan":
        """The plan stored with :meth:`to_json`. :class:`PlanError` when ``nodes`` is not a plan's node list."""
        if not isinstance(nodes, list):
            raise PlanError(f"a plan's nodes are a list, got {type(nodes).__name__}")
        for i, node in enumerate(nodes):
            if not isinstance(node, Mapping):
                raise PlanError(f"node {i} of the plan is not an object")
            missing = [k for k in ("index", "kind", "record", "rerun", "private") if k not in node]
            if missing:
                raise PlanError(f"node {i} of the plan lacks {', '.join(missing)}")
            if node["index"] != i:
                raise PlanError(f"node {i} of the plan has index {node['index']!r}")
            if node["kind"] not in N.KINDS:
                raise PlanError(f"node {i} of the plan has the unknown kind {node['kind']!r}")
        return cls(int(seed), str(condition), copy.deepcopy([dict(node) for node in nodes]))


def _rng(seed: int, part: str) -> random.Random:
    # a str seed is hashed with SHA-512 by random.Random: the same on every machine and every run
    return random.Random(f"facsim-plan:{seed}:{part}")


def _jsonable(value: Any) -> Any:
    """A manifest cell as plain JSON: numpy scalars to Python ones, NaN (and pandas' missing values) to None."""
    if value is None:
        return None
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if not isinstance(value, (str, int, float, bool)):
        try:
            import pandas as pd  # only for a value that may be a pandas missing value (heavy to import)

            if pd.isna(value):
                return None
        except (TypeError, ValueError):
            pass
        return str(value)
    return value


@dataclass(frozen=True)
class _Stimulus:
    id: str
    block: str
    correct: str | None
    factors: dict
    clip: dict | None = None


def _clip(record: dict) -> dict | None:
    """A manifest row's clip figures for the client (see the module docstring), or ``None`` for an image."""
    frames, fps = _jsonable(record.get("clip.frames")), _jsonable(record.get("clip.fps"))
    if frames is None or fps is None:
        return None
    apex = _jsonable(record.get("clip.apex_onset_ms"))
    duration = _jsonable(record.get("clip.duration_ms"))
    return {"fps": int(fps), "frames": int(frames),
            "duration_ms": float(duration) if duration is not None else 1000.0 * frames / fps,
            "apex_onset_ms": float(apex) if apex is not None else 0.0}


def _stimuli(manifest, block_names: list[str]) -> dict[str, list[_Stimulus]]:
    """The stimuli of each block, in manifest (design) order."""
    factor_columns = [c for c in manifest.columns if c.startswith("factor.")]
    clip_columns = [c for c in manifest.columns if c.startswith("clip.")]
    if "factor.block" not in factor_columns:
        raise PlanError("the stimulus set's manifest has no factor.block column: render it again with this facsim")
    wanted = set(block_names)
    out: dict[str, list[_Stimulus]] = {name: [] for name in block_names}
    for record in manifest[["id", "format", *factor_columns, *clip_columns]].to_dict("records"):
        block = record["factor.block"]
        if block not in wanted:
            continue
        factors = {c[len("factor."):]: _jsonable(record[c]) for c in factor_columns}
        expression = factors.get("expression")
        correct = expression if isinstance(expression, str) and expression else None
        clip = _clip(record) if record["format"] != "png" else None
        out[block].append(_Stimulus(str(record["id"]), block, correct, factors, clip))
    empty = [name for name, items in out.items() if not items]
    if empty:
        raise PlanError(f"the stimulus set has no stimuli of block{'s' if len(empty) > 1 else ''} "
                        f"{', '.join(map(repr, empty))}: it was rendered from another protocol; render it again")
    return out


def build_plan(protocol, catalogue, *, seed: int, condition: str) -> Plan:
    """The plan of one participant in ``condition`` (one of :func:`study.plan.conditions`), drawn from
    ``seed`` (an integer): see the module docstring. ``protocol`` is a :class:`~stimuli.protocol.Protocol`
    (or its model); ``catalogue`` a :class:`~study.catalogue.Catalogue` of the set rendered from it.

    Raises :class:`PlanError` for an unknown condition, a block the set lacks, or too few labels."""
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise PlanError(f"a plan's seed is an integer, got {seed!r}")
    model = protocol_model(protocol)
    if condition not in conditions(model):
        raise PlanError(f"unknown condition {condition!r}; the conditions are {', '.join(conditions(model))}")
    pres, resp = model.presentation, model.responses
    manifest = catalogue.manifest

    block_names = condition_blocks(model, condition)
    by_block = _stimuli(manifest, block_names)
    shown = [s for name in block_names for s in by_block[name]]
    label_names = labels(model, manifest)
    base_choices = choice_list(model, label_names)

    # -- what is drawn, each part from its own stream
    order = list(block_names)
    if pres.block_order == "random":
        _rng(seed, "blocks").shuffle(order)
    trial_rng = _rng(seed, "trials")
    test: list[_Stimulus] = []
    for name in order:
        sequence = by_block[name] * pres.repetitions
        if pres.order == "random":
            trial_rng.shuffle(sequence)
        test.extend(sequence)

    practice_rng = _rng(seed, "practice")
    k = pres.practice.trials
    practice = practice_rng.sample(shown, k) if k <= len(shown) else practice_rng.choices(shown, k=k)

    attention_rng = _rng(seed, "attention")
    n_checks = pres.attention.checks
    positions = sorted(attention_rng.sample(range(1, len(test) + n_checks), n_checks))
    checks = [(attention_rng.choice(shown), attention_rng.choice(label_names)) for _ in range(n_checks)]

    button_rng = _rng(seed, "buttons")
    participant_order = order_choices(model, base_choices, button_rng)
    fixed_order = base_choices + other_choice(model)
    rating_rng = _rng(seed, "ratings")

    mask = catalogue.mask_url if pres.after_stimulus == "mask" and pres.stimulus_ms > 0 else None

    def choices() -> list[dict]:
        if resp.button_order == "fixed":
            return copy.deepcopy(fixed_order)
        if resp.button_order == "participant":
            return copy.deepcopy(participant_order)
        return order_choices(model, base_choices, button_rng)

    def trial(stim: _Stimulus, *, phase: str, block: str | None, number: int, prompt: str | None = None,
              feedback: bool = False, instructed: str | None = None) -> dict:
        private = {"stimulus": stim.id, "correct": stim.correct, "factors": dict(stim.factors)}
        if instructed is not None:
            private["correct"] = instructed
            private["instructed"] = instructed
        shown_feedback = None
        if feedback and stim.correct is not None and stim.correct in label_names:
            shown_feedback = {"correct": stim.correct, "text": button_text(model, stim.correct),
                              "ms": pres.practice.feedback_ms}
        return N.trial(phase=phase, block=block, number=number, image=catalogue.url(stim.id),
                       image_px=pres.image_px, fixation_ms=pres.fixation_ms, stimulus_ms=pres.stimulus_ms,
                       after_stimulus=pres.after_stimulus, mask=mask, prompt=prompt or resp.prompt,
                       choices=choices(), feedback=shown_feedback, ratings=rating_nodes(model, rating_rng),
                       free_text=resp.free_text_prompt if resp.free_text else None, private=private,
                       clip=None if stim.clip is None else {**stim.clip,
                                                            "response_during": pres.response_during_clip})

    # -- the nodes, in order
    out = [N.consent(pres.consent)]
    if pres.min_width > 0 or pres.min_height > 0:
        out.append(N.browser_check(pres.min_width, pres.min_height))
    if pres.fullscreen:
        out.append(N.fullscreen())
    out.append(N.instructions(pres.instructions))
    if pres.demographics:
        out.append(N.demographics(pres.demographics))
    urls = [(catalogue.url(s.id), s.clip is not None) for s in (*practice, *test, *(stim for stim, _ in checks))]
    out.append(N.preload([u for u, clip in urls if not clip] + ([mask] if mask else []),
                         [u for u, clip in urls if clip]))

    for i, stim in enumerate(practice, 1):
        out.append(trial(stim, phase="practice", block=None, number=i, feedback=pres.practice.feedback))
    if practice:
        out.append(N.instructions([N.PRACTICE_OVER]))

    main: list[tuple[str, _Stimulus, str | None]] = [("test", s, None) for s in test]
    for position, (stim, label) in zip(positions, checks):
        main.insert(position, ("attention", stim, label))
    counts = {"test": 0, "attention": 0}
    block = None
    for phase, stim, label in main:
        counts[phase] += 1
        if phase == "test":
            block = stim.block
            out.append(trial(stim, phase="test", block=block, number=counts["test"]))
            if pres.break_every and counts["test"] % pres.break_every == 0 and counts["test"] < len(test):
                out.append(N.pause(pres.break_text))
        else:
            prompt = pres.attention.prompt.replace("{label}", button_text(model, label))
            out.append(trial(stim, phase="attention", block=block, number=counts["attention"], prompt=prompt,
                             instructed=label))
    out.append(N.end(pres.end_text))
    return Plan(seed, condition, N.number(out))
