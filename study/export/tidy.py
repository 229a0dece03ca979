"""Where stored rows become the tidy table: one row per face shown, every column documented.

:func:`tidy_table` joins each trial record (practice, test and attention trials) with the plan node it
answers, which the server stored with the session: the browser sends only the index of the button pressed,
so the label chosen is decoded here from the button order in the plan, and the correct label, the stimulus
id and the factors come from the node's private part, which the browser never saw. Session-level facts (the
browser check, the screen, the demographic answers, the fullscreen exits of the whole session) are repeated
on every row of the session, and so are its plausibility flags (``flag_<name>``, from the store's ``flags``
table). Columns and their meaning: :mod:`study.export.columns`.

:func:`raw_records` and :func:`raw_sessions` give the stored rows as they are, JSON-able, for the raw JSONL
files of the export: the button index as the browser sent it, nothing derived, nothing dropped but the
session's key hash.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import pandas as pd

from .columns import DTYPES, FLAGS, LEADING, RATING_PARTS, RESPONSE, TRAILING

__all__ = ["tidy_table", "raw_records", "raw_sessions", "records_of", "session_flags", "Table", "TRIAL_KIND"]

#: The kind of the plan nodes (and records) that become rows of the tidy table.
TRIAL_KIND = "trial"

_SESSION_FIELDS = ("id", "study", "protocol_hash", "participant", "platform", "params", "condition", "seed",
                   "status", "client", "created_at", "updated_at", "completed_at", "n_expected", "plan")


# ------------------------------------------------------------------------------------------------ raw rows
def raw_sessions(store) -> Iterator[dict]:
    """Every session of ``store`` (a :class:`study.store.Store`) by creation time, as a JSON-able dict:
    ``id, study, protocol_hash, participant, platform, params, condition, seed, status, client, created_at,
    updated_at, completed_at, n_expected, plan`` (the full plan, private parts included) and ``flags`` (its
    plausibility flags: name -> reason)."""
    flagged = session_flags(store)
    for row in store.iter_sessions():
        yield {**_session_dict(row), "flags": flagged.get(row.id, {})}


def raw_records(store) -> Iterator[dict]:
    """Every record of ``store`` as a JSON-able dict: ``session, node_index, kind, phase, payload,
    client_time, server_time, protocol_hash``; sessions by creation time, then node index."""
    for row in store.iter_sessions():
        yield from records_of(store, row.id)


def records_of(store, session_id: str) -> list[dict]:
    """The records of one session as :func:`raw_records` gives them, by node index."""
    recs = [_record_dict(rec) for rec in store.iter_records(session_id=session_id)]
    recs.sort(key=lambda rec: rec["node_index"])
    return recs


def _session_dict(row) -> dict:
    return {name: getattr(row, name) for name in _SESSION_FIELDS}


def _record_dict(rec: Mapping) -> dict:
    return {"session": rec["session_id"], "node_index": rec["node_index"], "kind": rec["kind"],
            "phase": rec["phase"], "payload": _payload(rec["payload"]), "client_time": rec["client_time"],
            "server_time": rec["server_time"], "protocol_hash": rec["protocol_hash"]}


def _payload(value: Any) -> dict:
    if isinstance(value, str):  # a store that hands the stored text back undecoded
        value = json.loads(value)
    return value if isinstance(value, dict) else {}


# ------------------------------------------------------------------------------------------------ the table
def tidy_table(store, study: str | None = None) -> pd.DataFrame:
    """The tidy table of ``store``'s trial records (of ``study`` only, if given): one row per face shown.

    Rows are ordered by session creation, then node index. Columns, in order (see
    :data:`study.export.columns.COLUMNS` for each one's meaning, type and unit)::

        study protocol_hash participant session condition status seed phase block trial node_index
        stimulus_id  factor.<name>...  response_label response_text correct_label correct button_position
        n_buttons button_order rt_ms onset_ms offset_ms duration_ms frame_interval_ms rt_apex_ms apex_onset_ms
        frames_presented frames_dropped frames_repeated timing_source stimulus_ms
        rating.<name> rating.<name>.start rating.<name>.moved rating.<name>.rt_ms ...  free_text
        attention_passed browser browser_version os mobile screen_width screen_height window_width
        window_height fullscreen_exits fullscreen_exits_total simulated client_time_us server_time_us
        flag_<name>... flag_reasons demographic.<name>...

    ``factor.``, ``rating.`` and ``demographic.`` columns are the union over the rows, in order of first
    appearance (missing where a row lacks them). Dtypes are pandas' nullable ones (``string``, ``Int64``,
    ``Float64``, ``boolean``), the same for an empty table."""
    table = Table()
    flagged = session_flags(store, study)
    for session in store.iter_sessions() if study is None else store.iter_sessions(study):
        table.add(session, records_of(store, session.id), flagged.get(session.id))
    return table.frame()


def session_flags(store, study: str | None = None) -> dict[str, dict[str, str]]:
    """The plausibility flags of ``store``'s sessions (of ``study``, if given): session id -> {flag: reason}
    (:meth:`study.store.flags.FlagStore.flags_by_session`; empty for a store without flags)."""
    reader = getattr(store, "flags_by_session", None)
    return reader(study) if reader is not None else {}


class Table:
    """The tidy table, built one session at a time (so a large export holds one plan at a time):
    :meth:`add` each session with its records (as :func:`records_of` gives them), in row order, then
    :meth:`frame`."""

    def __init__(self) -> None:
        self.rows: list[dict] = []
        self._factors: dict[str, None] = {}
        self._ratings: dict[str, None] = {}
        self._demographics: dict[str, None] = {}

    def add(self, session, records: list[dict], flags: Mapping[str, str] | None = None) -> None:
        """Add the trial rows of ``session`` (a :class:`study.store.SessionRow`) from its ``records``, with its
        plausibility ``flags`` (flag name -> reason; None: none)."""
        recs = sorted(records, key=lambda r: r["node_index"])
        flag_part = _flag_part(flags or {})
        for row in _session_rows(session, recs, self._factors, self._ratings, self._demographics):
            row.update(flag_part)
            self.rows.append(row)

    def frame(self) -> pd.DataFrame:
        """The table so far, with the columns and dtypes of :func:`tidy_table`."""
        return _frame(self.rows, list(self._factors), list(self._ratings), list(self._demographics))


def _flag_part(flags: Mapping[str, str]) -> dict:
    """The ``flag_`` cells of a session's rows."""
    part: dict[str, Any] = {name: name[len("flag_"):] in flags for name in FLAGS if name != "flag_reasons"}
    part["flag_reasons"] = " | ".join(f"{name}: {reason}" for name, reason in sorted(flags.items())) or None
    return part


def _node(plan: list, index: int) -> dict:
    if 0 <= index < len(plan) and isinstance(plan[index], Mapping):
        return plan[index]
    return {}


def _session_rows(session, recs: list[dict], factor_names: dict, rating_names: dict,
                  demographic_names: dict) -> Iterator[dict]:
    plan = session.plan if isinstance(session.plan, list) else []
    client = session.client if isinstance(session.client, Mapping) else {}
    check: dict = {}
    demographics: dict[str, Any] = {}
    trials: list[tuple[dict, dict, dict]] = []
    for rec in recs:
        payload = _payload(rec["payload"])
        node = _node(plan, rec["node_index"])
        kind = rec["kind"]
        if kind == "browser-check" and not check:
            check = payload
        elif kind == "demographics":
            for question in node.get("questions") or ():
                if isinstance(question, Mapping) and "name" in question:
                    demographic_names.setdefault(str(question["name"]), None)
            responses = payload.get("responses")
            if isinstance(responses, Mapping):
                for name, value in responses.items():
                    demographic_names.setdefault(str(name), None)
                    demographics[str(name)] = value
        elif kind == TRIAL_KIND:
            trials.append((rec, payload, node))
    total_exits = sum(_int(payload.get("fullscreen_exits")) or 0 for _, payload, _ in trials)
    session_part = {
        "browser": check.get("browser"), "browser_version": check.get("browser_version"), "os": check.get("os"),
        "mobile": check.get("mobile"), "screen_width": client.get("screen_width"),
        "screen_height": client.get("screen_height"),
        "window_width": check.get("width") if check.get("width") is not None else client.get("window_width"),
        "window_height": check.get("height") if check.get("height") is not None else client.get("window_height"),
        "fullscreen_exits_total": total_exits,
    }
    for rec, payload, node in trials:
        yield _trial_row(session, rec, payload, node, session_part, demographics, factor_names, rating_names)


def _trial_row(session, rec: dict, payload: dict, node: Mapping, session_part: dict, demographics: dict,
               factor_names: dict, rating_names: dict) -> dict:
    private = node.get("private") if isinstance(node.get("private"), Mapping) else {}
    phase = node.get("phase") or rec.get("phase")
    choices = [c for c in (node.get("choices") or ()) if isinstance(c, Mapping)]
    choice = _int(payload.get("choice"))
    chosen = choices[choice] if choice is not None and 0 <= choice < len(choices) else None
    response_label = None if chosen is None else chosen.get("label")
    correct_label = private.get("instructed") if phase == "attention" and private.get("instructed") is not None \
        else private.get("correct")
    correct = None if correct_label is None else response_label == correct_label
    row: dict[str, Any] = {
        "study": session.study, "protocol_hash": session.protocol_hash, "participant": session.participant,
        "session": session.id, "condition": session.condition, "status": session.status, "seed": session.seed,
        "phase": phase, "block": node.get("block"), "trial": node.get("trial"), "node_index": rec["node_index"],
        "stimulus_id": private.get("stimulus"),
    }
    factors = private.get("factors") if isinstance(private.get("factors"), Mapping) else {}
    for name, level in factors.items():
        factor_names.setdefault(str(name), None)
        row[f"factor.{name}"] = level
    row.update({
        "response_label": response_label, "response_text": None if chosen is None else chosen.get("text"),
        "correct_label": correct_label, "correct": correct, "button_position": choice,
        "n_buttons": len(choices), "button_order": "|".join(str(c.get("label")) for c in choices),
        "rt_ms": payload.get("rt"), "onset_ms": payload.get("onset"), "offset_ms": payload.get("offset"),
        "duration_ms": payload.get("duration"), "frame_interval_ms": payload.get("frame_interval"),
        "rt_apex_ms": payload.get("rt_apex"), "apex_onset_ms": payload.get("apex_onset"),
        "frames_presented": payload.get("frames_presented"), "frames_dropped": payload.get("frames_dropped"),
        "frames_repeated": payload.get("frames_repeated"), "timing_source": payload.get("timing_source"),
        "stimulus_ms": node.get("stimulus_ms"),
    })
    asked = {str(r["name"]): r for r in (node.get("ratings") or ()) if isinstance(r, Mapping) and "name" in r}
    given = payload.get("ratings") if isinstance(payload.get("ratings"), Mapping) else {}
    for name in [*asked, *(str(n) for n in given if str(n) not in asked)]:
        rating_names.setdefault(name, None)
        got = given.get(name) if isinstance(given.get(name), Mapping) else {}
        start = got.get("start")
        if start is None:
            start = asked.get(name, {}).get("start")
        row[f"rating.{name}"] = got.get("value")
        row[f"rating.{name}.start"] = start
        row[f"rating.{name}.moved"] = got.get("moved")
        row[f"rating.{name}.rt_ms"] = got.get("rt")
    row.update({
        "free_text": payload.get("free_text"),
        "attention_passed": correct if phase == "attention" else None,
        **session_part,
        "fullscreen_exits": _int(payload.get("fullscreen_exits")) or 0,
        "simulated": bool(payload.get("simulated", False)),
        "client_time_us": _microseconds(rec.get("client_time"), 1e3),
        "server_time_us": _microseconds(rec.get("server_time"), 1e6),
    })
    for name, value in demographics.items():
        row[f"demographic.{name}"] = value
    return row


def _microseconds(value: Any, per_unit: float) -> int | None:
    """A stored time (``per_unit`` microseconds a unit: 1e3 for the client's epoch ms, 1e6 for the server's
    epoch s) as whole epoch microseconds: an integer, which no CSV writer rounds (the stored float's own
    resolution at today's epoch is about 0.24 µs, so nothing it holds is lost)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
        return None
    return round(value * per_unit)


def _int(value: Any) -> int | None:
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return None


# ------------------------------------------------------------------------------------------------ dtypes
def _frame(rows: list[dict], factors: list[str], ratings: list[str], demographics: list[str]) -> pd.DataFrame:
    typed: list[tuple[str, str | None]] = [(name, DTYPES[kind]) for name, (kind, _) in LEADING.items()]
    typed += [(f"factor.{name}", None) for name in factors]
    typed += [(name, DTYPES[kind]) for name, (kind, _) in RESPONSE.items()]
    typed += [(f"rating.{name}{part}", DTYPES[kind]) for name in ratings for part, (kind, _) in RATING_PARTS.items()]
    typed += [(name, DTYPES[kind]) for name, (kind, _) in TRAILING.items()]
    typed += [(name, DTYPES[kind]) for name, (kind, _) in FLAGS.items()]
    typed += [(f"demographic.{name}", None) for name in demographics]
    data = {}
    for name, dtype in typed:
        values = [row.get(name) for row in rows]
        data[name] = _series(values, dtype or _infer(values))
    return pd.DataFrame(data, index=pd.RangeIndex(len(rows)))


def _infer(values: Iterable[Any]) -> str:
    """The nullable dtype of a factor or demographic column: all bool, all int, all numbers, else text."""
    present = [v for v in values if v is not None]
    if not present:
        return "string"
    if all(isinstance(v, bool) for v in present):
        return "boolean"
    if any(isinstance(v, bool) for v in present):
        return "string"
    if all(isinstance(v, int) for v in present):
        return "Int64"
    if all(isinstance(v, (int, float)) for v in present):
        return "Float64"
    return "string"


def _series(values: list[Any], dtype: str) -> pd.Series:
    if dtype == "string":
        values = [None if v is None else _text(v) for v in values]
    elif dtype == "Float64":
        values = [None if v is None or isinstance(v, bool) or not isinstance(v, (int, float)) else float(v)
                  for v in values]
    elif dtype == "Int64":
        values = [_int(v) for v in values]
    elif dtype == "boolean":
        values = [v if isinstance(v, bool) else None for v in values]
    return pd.Series(values, dtype=dtype)


def _text(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)
