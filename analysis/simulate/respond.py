"""One simulated participant's answers to their own plan: the single source of the answers of ``facsim simulate``.

:class:`Respondent` answers the nodes of a participant's plan (as the server stored it, private parts
included: the stimulus, its factors, the instructed label of an attention check) from an observer file
(:mod:`analysis.simulate.observer_file`), a run seed and the participant's number. The same three always give
the same answers, whichever way they reach the store: ``--via direct`` writes them as records, ``--via browser``
hands them to the real client (``window.facsimObserver``), which passes them to jsPsych's simulation.

Every participant draws from their own streams (:func:`participant_streams`): the trial answers from one
(participant deviations, then the faces seen and the labels chosen, the attention checks, the RTs, each
rating, the free texts, in that order), the other nodes (instructions, breaks, demographics) from another,
so a protocol with a break more keeps the same trial answers. A stimulus's log-odds offset
(``[stimuli] logit_sd``) is drawn from the run seed and the stimulus id, shared by all participants.

An answer to a trial node (``Answer.hook()`` is what the client receives)::

    {"choice": 2,                # index into the node's choices (its button order)
     "rt": 812,                  # whole ms from the face's onset (the stored rt)
     "ratings": {"intensity": 64}, "rating_rts": {"intensity": 1350},
     "free_text": "fear" | None}

A masked face's RT is at least its ``stimulus_ms`` + 1: the answer buttons appear only with the mask.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .observer_file import ObserverFile

__all__ = ["Answer", "Respondent", "participant_streams", "plan_seed", "trial_frame", "SIMULATED_TEXT"]

#: The answer to a free-text demographic question.
SIMULATED_TEXT = "simulated"

_TRIAL_STREAM, _PLAN_STREAM, _OTHER_STREAM = 1, 0, 2
_NAMED = ("expression", "morph_from", "morph_to", "poles")


def plan_seed(seed: int, participant: int) -> int:
    """The plan seed of participant number ``participant`` (1, 2, ...) of a run seeded ``seed``: 63 bits."""
    state = np.random.SeedSequence([int(seed) & 0xFFFFFFFFFFFFFFFF, int(participant), _PLAN_STREAM])
    return int(state.generate_state(1, np.uint64)[0] >> np.uint64(1))


def participant_streams(seed: int, participant: int) -> tuple[np.random.Generator, np.random.Generator]:
    """``(trials, other nodes)``: participant ``participant``'s random streams of a run seeded ``seed``."""
    s = int(seed) & 0xFFFFFFFFFFFFFFFF
    return (np.random.default_rng(np.random.SeedSequence([s, int(participant), _TRIAL_STREAM])),
            np.random.default_rng(np.random.SeedSequence([s, int(participant), _OTHER_STREAM])))


def trial_frame(nodes: Sequence[Mapping]) -> pd.DataFrame:
    """The trial nodes of a plan (private parts included) as an observer's trial list: ``stimulus_id``,
    ``node_index``, ``phase`` and every ``factor.<name>`` of the node's private factors, in node order."""
    rows = []
    for node in nodes:
        if node.get("kind") != "trial":
            continue
        private = node.get("private") or {}
        row = {"stimulus_id": private.get("stimulus"), "node_index": int(node["index"]), "phase": node.get("phase")}
        for name, value in (private.get("factors") or {}).items():
            if name in _NAMED and value == "":
                value = None  # a map point or morph in a set that also has expressions
            row[f"factor.{name}"] = value
        rows.append(row)
    frame = pd.DataFrame(rows)
    if len(frame):
        for col in ("factor.intensity", "factor.map_x", "factor.map_y", "factor.morph_t"):
            if col in frame.columns:
                frame[col] = pd.to_numeric(frame[col], errors="coerce")
    return frame


@dataclass(frozen=True)
class Answer:
    """A trial node's answer: the ``label`` chosen and its ``choice`` index in the node's buttons, ``rt``
    (ms), ``ratings`` and ``rating_rts`` by name, ``free_text``; ``emotion`` and ``intensity``: what the face
    was seen as (the truth behind the ratings and RTs)."""

    node: int
    label: str
    choice: int
    rt: int
    ratings: dict = field(default_factory=dict)
    rating_rts: dict = field(default_factory=dict)
    free_text: "str | None" = None
    emotion: "str | None" = None
    intensity: float = float("nan")

    def hook(self) -> dict:
        """What ``window.facsimObserver`` returns for this node (see the module docstring)."""
        return {"choice": self.choice, "rt": self.rt, "ratings": dict(self.ratings),
                "rating_rts": dict(self.rating_rts), "free_text": self.free_text}


class Respondent:
    """The answers of an observer file's population among ``labels`` (the study's labels, in its order; k =
    their number). ``shown``: the emotions the faces show (each needs an ``[emotions.NAME]`` table)."""

    def __init__(self, spec: ObserverFile, labels: Sequence[str], *, seed: int, shown: Sequence[str] = ()):
        self.spec = spec
        self.labels = tuple(labels)
        self.seed = int(seed)
        self.observer = spec.observer(self.labels, shown)
        self._offsets: dict[str, float] = {}

    def stimulus_offset(self, stimulus_id: str) -> float:
        """The log-odds offset of a stimulus (0 without ``[stimuli] logit_sd``)."""
        sd = self.spec.stimulus_logit_sd
        if not sd:
            return 0.0
        if stimulus_id not in self._offsets:
            digest = int.from_bytes(hashlib.sha256(str(stimulus_id).encode()).digest()[:8], "big")
            rng = np.random.default_rng(np.random.SeedSequence([self.seed & 0xFFFFFFFFFFFFFFFF, digest, 3]))
            self._offsets[stimulus_id] = float(rng.normal(0.0, sd))
        return self._offsets[stimulus_id]

    # -------------------------------------------------------------------------------------------- trials
    def trial_answers(self, nodes: Sequence[Mapping], participant: int) -> dict[int, Answer]:
        """Participant ``participant``'s answer to every trial node of their plan ``nodes`` (node index ->
        :class:`Answer`)."""
        rng, _ = participant_streams(self.seed, participant)
        obs, spec = self.observer, self.spec
        trial_nodes = [n for n in nodes if n.get("kind") == "trial"]
        effects = obs.draw_participant(rng)
        speed = float(math.exp(rng.normal(0.0, spec.rt_sd))) if spec.rt_sd else 1.0
        rating_names = list(dict.fromkeys(r["name"] for n in trial_nodes for r in (n.get("ratings") or ())))
        rating_offset = {}
        for name in rating_names:
            sd = spec.rating(name).participant_sd
            rating_offset[name] = float(rng.normal(0.0, sd)) if sd else 0.0
        if not trial_nodes:
            return {}
        frame = trial_frame(trial_nodes)
        for column in obs.effects:  # effect levels are matched as text
            if column in frame.columns:
                frame[column] = frame[column].map(lambda v: None if v is None else _as_text(v)).astype(object)
        offsets = np.array([self.stimulus_offset(s) for s in frame["stimulus_id"]])
        drawn = obs.sample(frame, rng, participant=effects, logit_offsets=offsets)
        n = len(frame)
        response = drawn.response.copy()

        attention = np.array([n_.get("phase") == "attention" for n_ in trial_nodes], dtype=bool)
        passed = rng.random(n) < spec.attention_pass
        other_pick = rng.random(n)
        for i in np.flatnonzero(attention):
            instructed = (trial_nodes[i].get("private") or {}).get("instructed")
            if instructed not in self.labels:
                continue
            j = self.labels.index(instructed)
            if passed[i]:
                response[i] = j
            else:
                others = [m for m in range(len(self.labels)) if m != j]
                response[i] = others[min(int(other_pick[i] * len(others)), len(others) - 1)]

        label_names = np.array(self.labels, dtype=object)
        seen = [None if e < 0 else self.labels[e] for e in drawn.emotion]
        wrong = np.where(attention, ~passed, response != drawn.emotion)
        rt_model = spec.rt
        base = rt_model.base(rng, n) * speed
        shift = np.array([rt_model.shift.get(e, 0.0) if e is not None and not att else 0.0
                          for e, att in zip(seen, attention)])
        x = np.nan_to_num(drawn.intensity, nan=0.0)
        rts = base + shift + np.where(attention, 0.0, rt_model.intensity * x) + rt_model.error * wrong
        if obs.timing is not None:  # a clip's answer waits for part of the time to its apex (no draw: same streams)
            _, _, apex = obs._timeline(frame)
            rts = rts + obs.timing.rt_wait * np.nan_to_num(apex)
        rts = np.maximum(rts, rt_model.minimum)

        ratings: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for name in rating_names:
            model = spec.rating(name)
            noise = rng.normal(0.0, model.sd, n) if model.sd else np.zeros(n)
            r_rt = np.exp(rng.normal(math.log(model.rt_ms), model.rt_sigma, n)) if model.rt_sigma else np.full(
                n, model.rt_ms)
            frac = np.array([model.fraction(e or "", xi) for e, xi in zip(seen, x)]) + rating_offset[name] + noise
            ratings[name] = (np.clip(frac, 0.0, 1.0), r_rt)
        texts = rng.random(n) < spec.free_text_probability

        out: dict[int, Answer] = {}
        for i, node in enumerate(trial_nodes):
            label = str(label_names[response[i]])
            choices = [c.get("label") for c in node.get("choices") or ()]
            if label not in choices:
                raise ValueError(f"node {node['index']}: the observer chose {label!r}, which is not one of the "
                                 f"node's buttons ({', '.join(map(str, choices))})")
            rt = int(round(float(rts[i])))
            if node.get("after_stimulus") == "mask" and node.get("mask") and (node.get("stimulus_ms") or 0) > 0:
                rt = max(rt, int(node["stimulus_ms"]) + 1)
            values, value_rts = {}, {}
            for r in node.get("ratings") or ():
                frac, r_rt = ratings[r["name"]]
                low, high = float(r["min"]), float(r["max"])
                values[r["name"]] = int(round(low + (high - low) * float(frac[i])))
                value_rts[r["name"]] = max(1, int(round(float(r_rt[i]))))
            free = None
            if node.get("free_text") and texts[i]:
                text = next((c.get("text") for c in node["choices"] if c.get("label") == label), label)
                free = str(text).lower()
            out[int(node["index"])] = Answer(node=int(node["index"]), label=label, choice=choices.index(label),
                                             rt=rt, ratings=values, rating_rts=value_rts, free_text=free,
                                             emotion=seen[i], intensity=float(drawn.intensity[i]))
        return out

    # -------------------------------------------------------------------------------------------- other nodes
    def other_answers(self, nodes: Sequence[Mapping], participant: int) -> dict[int, dict]:
        """The record data of the participant's other recording nodes (consent accepted, the browser check
        passed, windowed, instructions read, breaks taken, demographics answered), as the client sends them
        under simulation; node index -> data. The browser and its window are those of a simulated 1280 x 800
        window (only ``--via direct`` writes these; the browser measures its own)."""
        _, rng = participant_streams(self.seed, participant)
        out: dict[int, dict] = {}
        for node in nodes:
            kind, i = node.get("kind"), int(node["index"])
            if kind == "consent":
                out[i] = {"consent": True}
            elif kind == "browser-check":
                out[i] = {"width": max(1280, int(node.get("min_width") or 0)),
                          "height": max(800, int(node.get("min_height") or 0)), "browser": "facsim-simulate",
                          "browser_version": None, "mobile": False, "os": None, "fullscreen": False,
                          "vsync_rate": 60, "passed": True}
            elif kind == "fullscreen":
                out[i] = {"fullscreen": False}
            elif kind == "instructions":
                views = [int(round(float(v))) for v in rng.normal(3000, 300, len(node.get("pages") or [""]))]
                views = [max(200, v) for v in views]
                out[i] = {"rt": sum(views), "view_history": [{"page_index": p, "viewing_time": v}
                                                             for p, v in enumerate(views)]}
            elif kind == "break":
                out[i] = {"rt": max(300, int(round(float(rng.normal(4000, 800)))))}
            elif kind == "demographics":
                out[i] = {"responses": self.demographics(node, rng)}
        return out

    def demographics(self, node: Mapping, rng: np.random.Generator) -> dict:
        """Answers to a demographics node's questions: an age from ``[demographics]``, a choice at random, a
        text ``"simulated"``."""
        dem = self.spec.demographics
        out = {}
        for q in node.get("questions") or ():
            if q.get("type") == "number":
                age = rng.normal(dem["age_mean"], dem["age_sd"])
                out[q["name"]] = int(round(min(max(age, dem["age_min"]), dem["age_max"])))
            elif q.get("type") == "choice" and q.get("choices"):
                out[q["name"]] = str(q["choices"][int(rng.integers(0, len(q["choices"])))])
            else:
                out[q["name"]] = SIMULATED_TEXT
        return out

    def hook_answers(self, nodes: Sequence[Mapping], participant: int) -> dict[str, dict]:
        """What ``window.facsimObserver`` returns for the plan ``nodes``: node index (as text) -> the
        answer of each trial node (:meth:`Answer.hook`) and ``{"responses": ...}`` of each demographics node."""
        out = {str(i): a.hook() for i, a in self.trial_answers(nodes, participant).items()}
        for i, data in self.other_answers(nodes, participant).items():
            if "responses" in data:
                out[str(i)] = {"responses": data["responses"]}
        return out


def _as_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and value.is_integer():
        return str(value)
    return str(value)
