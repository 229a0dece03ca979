"""Where a completed session's timing is checked against what a person in a browser can do: the plausibility
flags (:data:`stimuli.protocol.analysis.SESSION_FLAGS`).

A script can post every record of a plan in one request and ask for the completion code at once; the client's
own fields (``rt``, ``duration``, ``client_time``) can be made up too. What cannot be made up is the server's
clock: when the session opened (``created_at``), when each record arrived (``server_time``: the records of one
request share it) and when the session completed. The plan says the least time each node takes, its *fixed
duration* (:func:`fixed_ms`): a trial's fixation cross, its face when a mask follows it (the buttons come with
the mask), its practice feedback; the client never shows them shorter (timers never fire early), so:

``too_fast_session``
    completed sooner after it opened than the fixed durations of its recorded nodes, less
    :data:`SESSION_SLACK` (5 %) and :data:`SESSION_SLACK_S` (0.5 s);
``burst_submit``
    a record arrived sooner after the session opened than the fixed durations of the plan up to its node allow
    (same slack): records made up and posted at once;
``clock_mismatch``
    the records of one request come from one browser's outbox, all made after the session opened, so their
    client times cannot span more than the session has existed on the server (plus 1 % and
    :data:`CLOCK_SLACK_S`, 2 s), nor be closer together than the fixed durations of the nodes between them
    (less 5 % and 0.25 s);
``rt_too_short``
    a masked trial answered before its buttons were shown (``rt`` shorter than ``stimulus_ms`` by more than
    :data:`FRAME_SLACK_MS`, 20 ms), or at least :data:`TRIAL_SHARE` (10 %) of the trials answered within
    :data:`MIN_RT_MS` (100 ms) of the face's onset;
``display_mismatch``
    at least :data:`TRIAL_SHARE` of the trials shown for a set time have no measured duration, or one shorter
    than asked by more than :data:`FRAME_SLACK_MS` and a frame (unmasked: the face leaves at the click when it
    comes first), or longer by more than :data:`DISPLAY_OVER_MS` (1 s).

The margins are what a real participant never reaches: the client takes a face off by frame count, up to half
a frame early (:mod:`study.web.client` ``timing.js``), a loaded machine only makes everything later, and the
browser tests (headless Chromium on a slow, shared machine) pass them with room to spare. A returning
participant on another device sends from another clock, but never in the same request, so no check compares
client times of different requests. ``duplicate_fingerprint`` is not decided here but when a session opens
(:meth:`study.store.flags.FlagStore.note_fingerprint`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["check_session", "fixed_ms", "CHECKED", "SESSION_SLACK", "SESSION_SLACK_S", "CLOCK_SLACK_S",
           "FRAME_SLACK_MS", "MIN_RT_MS", "TRIAL_SHARE", "DISPLAY_OVER_MS"]

#: The flags :func:`check_session` decides (a check run again replaces what these found before).
CHECKED = ("too_fast_session", "burst_submit", "clock_mismatch", "rt_too_short", "display_mismatch")
#: The share of the plan's fixed durations a session or record may come early by, and the seconds besides.
SESSION_SLACK, SESSION_SLACK_S = 0.05, 0.5
#: The seconds (besides 1 %) by which client times sent together may span more than the session existed.
CLOCK_SLACK_S = 2.0
#: The ms by which a face may be on screen shorter than asked (taken off by frame count: half a frame early).
FRAME_SLACK_MS = 20.0
#: Response times (ms from the face's onset) under this are anticipations, not responses to the face.
MIN_RT_MS = 100.0
#: The share of a session's trials that must fail a trial check before the session is flagged.
TRIAL_SHARE = 0.1
#: The ms by which a face may stay longer than asked (late frames on a loaded machine, a hidden tab's backstop).
DISPLAY_OVER_MS = 1000.0
_NAMED = 3  # nodes named in a reason


def _masked(node: Mapping) -> bool:
    """Whether a mask with the buttons follows the face (as the client decides it, trial.js)."""
    return _num(node.get("stimulus_ms")) > 0 and node.get("after_stimulus") == "mask" and bool(node.get("mask"))


def _num(value: Any) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return float(value) if ok else 0.0


def _value(value: Any) -> float | None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return float(value) if ok else None


def fixed_ms(node: Mapping) -> float:
    """The least time (ms) the client takes over a plan node, whatever the participant does: for a trial its
    ``fixation_ms``, its ``stimulus_ms`` less :data:`FRAME_SLACK_MS` when a mask follows the face, and its
    feedback's ``ms``; 0 for every other kind (a person may click through them as fast as they like)."""
    if node.get("kind") != "trial":
        return 0.0
    total = _num(node.get("fixation_ms"))
    if _masked(node):
        total += max(0.0, _num(node.get("stimulus_ms")) - FRAME_SLACK_MS)
    feedback = node.get("feedback")
    if isinstance(feedback, Mapping):
        total += _num(feedback.get("ms")) or 1000.0
    return total


def _nodes(indices: Sequence[int]) -> str:
    shown = ", ".join(str(i) for i in indices[:_NAMED])
    return shown + (f" and {len(indices) - _NAMED} more" if len(indices) > _NAMED else "")


def _early(seconds: float, need_s: float) -> bool:
    return seconds < need_s * (1 - SESSION_SLACK) - SESSION_SLACK_S


def check_session(plan: Sequence[Mapping], records: Sequence[Mapping], *, created_at: float,
                  completed_at: float) -> dict[str, str]:
    """The plausibility flags of a session (module docstring): flag name -> reason, for the flags of
    :data:`CHECKED` that it fails (empty: none).

    ``plan``: the session's plan nodes (dicts, private parts or not); ``records``: its stored records as
    :meth:`study.store.Store.iter_records` gives them (``node_index``, ``kind``, ``payload``, ``client_time``
    in epoch ms or None, ``server_time`` in epoch s); ``created_at`` and ``completed_at``: epoch seconds on the
    server's clock."""
    nodes = {int(n["index"]): n for n in plan if isinstance(n, Mapping) and isinstance(n.get("index"), int)}
    recs = sorted((r for r in records if r.get("node_index") in nodes), key=lambda r: r["node_index"])
    fixed = {i: fixed_ms(node) / 1000 for i, node in nodes.items()}
    found: dict[str, str] = {}

    # the session, and each record's arrival, against the plan's fixed durations up to it
    need = sum(fixed[r["node_index"]] for r in recs)
    elapsed = completed_at - created_at
    if _early(elapsed, need):
        found["too_fast_session"] = (f"completed {elapsed:.1f} s after it opened; the fixed durations of its "
                                     f"{len(recs)} records take at least {need:.1f} s")
    early, so_far = [], 0.0
    for r in recs:
        so_far += fixed[r["node_index"]]
        arrived = _num(r.get("server_time")) - created_at
        if _early(arrived, so_far):
            early.append((r["node_index"], arrived, so_far))
    if early:
        node, arrived, need_s = early[0]
        found["burst_submit"] = (f"{len(early)} record(s) arrived sooner than the plan allows (nodes "
                                 f"{_nodes([e[0] for e in early])}): node {node} {arrived:.1f} s after the session "
                                 f"opened, its fixed durations up to it take at least {need_s:.1f} s")

    # the client's times, request by request (the records of one request share their server time)
    requests: dict[float, list[Mapping]] = {}
    for r in recs:
        if _value(r.get("client_time")) is not None:
            requests.setdefault(_num(r.get("server_time")), []).append(r)
    clock: list[str] = []
    for server_time, sent in sorted(requests.items()):
        times = [_num(r["client_time"]) / 1000 for r in sent]
        span, existed = max(times) - min(times), server_time - created_at
        if span > existed * 1.01 + CLOCK_SLACK_S:
            clock.append(f"records {_nodes([r['node_index'] for r in sent])}, sent together, were made over "
                         f"{span:.1f} s by the browser's clock, but the session had existed for {existed:.1f} s")
        for before, after in zip(sent, sent[1:]):
            gap = (_num(after["client_time"]) - _num(before["client_time"])) / 1000
            between = sum(fixed[i] for i in range(before["node_index"] + 1, after["node_index"] + 1) if i in fixed)
            if gap < between * (1 - SESSION_SLACK) - 0.25:
                clock.append(f"node {after['node_index']} was made {gap:.2f} s after node {before['node_index']} by "
                             f"the browser's clock; the plan's fixed durations between them take {between:.2f} s")
    if clock:
        found["clock_mismatch"] = "; ".join(clock[:_NAMED]) + (f"; and {len(clock) - _NAMED} more"
                                                              if len(clock) > _NAMED else "")

    # each trial's response time and display
    trials = [(r, nodes[r["node_index"]], r.get("payload") if isinstance(r.get("payload"), Mapping) else {})
              for r in recs if nodes[r["node_index"]].get("kind") == "trial"]
    rts = [(r["node_index"], node, _value(data.get("rt"))) for r, node, data in trials]
    answered = [(i, node, rt) for i, node, rt in rts if rt is not None]
    blind = [i for i, node, rt in answered if _masked(node) and rt < _num(node.get("stimulus_ms")) - FRAME_SLACK_MS]
    fast = [i for i, _, rt in answered if rt < MIN_RT_MS]
    why = []
    if blind:
        why.append(f"{len(blind)} masked trial(s) answered before the buttons were shown (nodes {_nodes(blind)})")
    if fast and len(fast) >= TRIAL_SHARE * len(answered):
        why.append(f"{len(fast)} of {len(answered)} trials answered within {MIN_RT_MS:g} ms of the face's onset "
                   f"(nodes {_nodes(fast)})")
    if why:
        found["rt_too_short"] = "; ".join(why)

    shown = [(r["node_index"], node, data) for r, node, data in trials if _num(node.get("stimulus_ms")) > 0]
    off = []
    for i, node, data in shown:
        asked = _num(node.get("stimulus_ms"))
        rt = _value(data.get("rt"))
        expected = asked if _masked(node) or rt is None or rt >= asked else max(rt, 0.0)
        duration = _value(data.get("duration"))
        frame = min(_value(data.get("frame_interval")) or 0.0, 50.0)
        if duration is None:
            off.append((i, "no measured duration"))
        elif duration < expected - FRAME_SLACK_MS - frame or duration > expected + DISPLAY_OVER_MS:
            off.append((i, f"{duration:.0f} ms for {expected:.0f} ms"))
    if off and len(off) >= TRIAL_SHARE * len(shown):
        detail = ", ".join(f"node {i}: {what}" for i, what in off[:_NAMED])
        found["display_mismatch"] = (f"{len(off)} of {len(shown)} trials shown for a set time were not shown as "
                                     f"asked ({detail}{' ...' if len(off) > _NAMED else ''})")
    return found
