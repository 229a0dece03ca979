"""Between-participant conditions: their names, the blocks each shows, and the condition of a new participant.

A protocol without ``[[presentation.conditions]]`` has one condition, ``main``, which shows
``presentation.blocks`` (default: every stimulus block, in file order). A new participant goes to the
condition with the fewest participants so far (ties to the first listed); once every condition has
``recruitment.target`` participants (when it is above 0), none is chosen and the study is full.
"""

from __future__ import annotations

from collections.abc import Mapping

from stimuli.protocol import protocol_model

from .errors import PlanError

__all__ = ["DEFAULT_CONDITION", "conditions", "choose_condition", "condition_blocks", "blocks_shown"]

#: The name of the one condition of a protocol that declares none.
DEFAULT_CONDITION = "main"


def conditions(protocol) -> list[str]:
    """The condition names, in protocol order (``["main"]`` when none is declared)."""
    declared = protocol_model(protocol).presentation.conditions
    return [c.name for c in declared] or [DEFAULT_CONDITION]


def choose_condition(protocol, counts: Mapping[str, int]) -> str | None:
    """The condition for a new participant: the least-filled of :func:`conditions` by ``counts`` (participants
    so far per condition; a missing name counts 0), ties to the first listed. ``None`` when
    ``recruitment.target`` is above 0 and every condition has reached it."""
    names = conditions(protocol)
    target = protocol_model(protocol).recruitment.target
    filled = {name: int(counts.get(name, 0)) for name in names}
    open_ = [name for name in names if target == 0 or filled[name] < target]
    if not open_:
        return None
    return min(open_, key=lambda name: filled[name])  # min keeps the first of equals


def condition_blocks(protocol, condition: str) -> list[str]:
    """The stimulus blocks ``condition`` shows, in protocol order: its ``blocks``, else
    ``presentation.blocks``, else every block of ``[stimuli]``. :class:`PlanError` for an unknown condition."""
    model = protocol_model(protocol)
    names = conditions(model)
    if condition not in names:
        raise PlanError(f"unknown condition {condition!r}; the conditions are {', '.join(names)}")
    for cond in model.presentation.conditions:
        if cond.name == condition:
            return list(cond.blocks)
    if model.presentation.blocks is not None:
        return list(model.presentation.blocks)
    return [block.name for block in model.stimuli.blocks]


def blocks_shown(protocol) -> list[str]:
    """Every block some condition shows, in ``[stimuli]`` order."""
    model = protocol_model(protocol)
    used = {b for name in conditions(model) for b in condition_blocks(model, name)}
    return [block.name for block in model.stimuli.blocks if block.name in used]
