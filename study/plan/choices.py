"""What a participant answers: the forced-choice labels and their buttons, and the ratings after the choice.

The labels are ``responses.labels``, else the expressions the faces shown are made from, in the set's order,
``neutral`` last: a face's ``expression``, a morph's two ends and a domain-map point's four poles (so a set of
continua or map points has labels too). The stimuli shown are those of every condition's blocks, so all
conditions choose among the same labels. A label's button says ``responses.label_text[label]``, else the
label capitalised (``_`` as a space); the ``other`` choice has the label ``none``.
"""

from __future__ import annotations

import random
from typing import TYPE_CHECKING

from stimuli.protocol import protocol_model

from .conditions import blocks_shown
from .errors import PlanError

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["OTHER_LABEL", "labels", "button_text", "choice_list", "order_choices", "rating_nodes"]

#: The label of the ``other`` ("none of these") choice.
OTHER_LABEL = "none"


def _present(value: object) -> bool:
    return isinstance(value, str) and value != ""


def labels(protocol, manifest: "pd.DataFrame") -> list[str]:
    """The forced-choice labels (see the module docstring). :class:`PlanError` when the stimuli shown name
    fewer than two expressions and ``responses.labels`` is not set."""
    model = protocol_model(protocol)
    if model.responses.labels is not None:
        return list(model.responses.labels)
    shown = set(blocks_shown(model))
    rows = manifest[manifest["factor.block"].isin(shown)] if "factor.block" in manifest else manifest.iloc[:0]
    found: list[str] = []

    def add(name: object) -> None:
        if _present(name) and name not in found:
            found.append(name)

    columns = [c for c in ("factor.expression", "factor.morph_from", "factor.morph_to", "factor.poles")
               if c in rows]
    for record in rows[columns].to_dict("records"):
        add(record.get("factor.expression"))
        add(record.get("factor.morph_from"))
        add(record.get("factor.morph_to"))
        poles = record.get("factor.poles")
        for pole in (poles.split(",") if _present(poles) else ()):
            add(pole.strip())
    if "neutral" in found:
        found.remove("neutral")
        found.append("neutral")
    if len(found) < 2:
        raise PlanError(f"the stimuli shown name {len(found)} expression{'s' if len(found) != 1 else ''} "
                        f"({', '.join(found) or 'none'}), too few for a forced choice: list the choices in "
                        "[responses] labels")
    return found


def button_text(protocol, label: str) -> str:
    """The text of ``label``'s button."""
    resp = protocol_model(protocol).responses
    if label in resp.label_text:
        return resp.label_text[label]
    if label == OTHER_LABEL and resp.other:
        return resp.other_text
    return label.replace("_", " ").capitalize()


def choice_list(protocol, names: list[str]) -> list[dict]:
    """``[{"label", "text"}]`` for ``names``, as listed."""
    return [{"label": name, "text": button_text(protocol, name)} for name in names]


def order_choices(protocol, choices: list[dict], rng: random.Random) -> list[dict]:
    """``choices`` shuffled by ``rng``, then the ``other`` choice (always last) when ``responses.other``."""
    shuffled = list(choices)
    rng.shuffle(shuffled)
    return shuffled + other_choice(protocol)


def other_choice(protocol) -> list[dict]:
    """``[{"label": "none", "text": other_text}]`` with ``responses.other``, else ``[]``."""
    return choice_list(protocol, [OTHER_LABEL]) if protocol_model(protocol).responses.other else []


def rating_nodes(protocol, rng: random.Random) -> list[dict]:
    """One trial's ratings, each ``{"name", "prompt", "scale", "min", "max", "start", "require_movement",
    "points", "anchors"}``. A slider's ``start`` is concrete: ``random`` draws an integer in ``min..max``
    from ``rng`` (so it is recorded with the plan), ``middle`` is ``(min + max) // 2``. A Likert scale has
    ``min`` 1, ``max`` = ``points`` and ``start`` ``None``."""
    out = []
    for rating in protocol_model(protocol).responses.ratings:
        if rating.scale == "slider":
            low, high = rating.min, rating.max
            if rating.start == "random":
                start = rng.randint(low, high)
            elif rating.start == "middle":
                start = (low + high) // 2
            else:
                start = int(rating.start)
        else:
            low, high, start = 1, rating.points, None
        out.append({"name": rating.name, "prompt": rating.prompt, "scale": rating.scale, "min": low, "max": high,
                    "start": start, "require_movement": rating.require_movement, "points": rating.points,
                    "anchors": list(rating.anchors)})
    return out
