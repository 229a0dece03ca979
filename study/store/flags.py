"""The plausibility flags of sessions and the browser fingerprints behind one of them, in the store.

:class:`FlagStore` is the part of :class:`study.store.Store` that reads and writes the ``flags`` and
``fingerprints`` tables (:mod:`study.store.tables`); the checks that decide a flag are the server's
(:mod:`study.server.plausibility`). A flag is a name of :data:`stimuli.protocol.analysis.SESSION_FLAGS` with a
reason in words; a session has each flag once, and a check run again replaces what it found before.

* :meth:`FlagStore.complete_checked` stores what the completion's checks found and sets the session
  ``complete`` in one transaction, so a completed session's flags are never missing.
* :meth:`FlagStore.note_fingerprint` keeps the fingerprint of a session's browser and flags
  ``duplicate_fingerprint`` on it and on every other session of the study with the same fingerprint and another
  participant id, each naming the others. It is idempotent (the server calls it when a session opens and again
  when it completes); on PostgreSQL a transaction-scoped advisory lock on (study, fingerprint) makes two
  processes that open such sessions at once see each other.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
from typing import Callable, Iterable, Mapping

from sqlalchemy import delete, func, select
from sqlalchemy.dialects import postgresql as pg_dialect
from sqlalchemy.dialects import sqlite as sqlite_dialect
from sqlalchemy.engine import Connection

from .tables import fingerprints, flags, sessions

__all__ = ["FlagStore", "fingerprint_of", "FINGERPRINT_FIELDS", "DUPLICATE_FLAG"]

#: The fields of a session's ``client`` (what the browser said about itself) that make its fingerprint.
FINGERPRINT_FIELDS = ("user_agent", "screen_width", "screen_height", "device_pixel_ratio", "timezone", "language")
#: The flag :meth:`FlagStore.note_fingerprint` sets.
DUPLICATE_FLAG = "duplicate_fingerprint"
_NAMED = 5  # other sessions named in a duplicate's reason; more are counted


def fingerprint_of(client: Mapping) -> str | None:
    """SHA-256 (hex) of the :data:`FINGERPRINT_FIELDS` of a session's ``client`` dict, or ``None`` when the
    browser sent no user agent (nothing to recognise it by)."""
    if not isinstance(client, Mapping) or not str(client.get("user_agent") or "").strip():
        return None
    parts = {name: client.get(name) for name in FINGERPRINT_FIELDS}
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _lock_key(study: str, fingerprint: str) -> int:
    digest = hashlib.sha256(f"facsim-fingerprint\0{study}\0{fingerprint}".encode()).digest()
    return int.from_bytes(digest[:8], "big", signed=True)


class FlagStore:
    """The flag methods of :class:`study.store.Store` (a mixin: it uses the store's writer, reads and clock)."""

    backend: str
    clock: object
    _write: Callable
    _write_sync: Callable
    _read: Callable

    def _upsert_flags(self, conn: Connection, session_id: str, found: Mapping[str, str], now: float) -> None:
        if not found:
            return
        dialect = sqlite_dialect if self.backend == "sqlite" else pg_dialect
        insert = dialect.insert(flags)
        upsert = insert.on_conflict_do_update(index_elements=["session_id", "flag"],
                                              set_={"reason": insert.excluded.reason,
                                                    "created_at": insert.excluded.created_at})
        conn.execute(upsert, [{"session_id": session_id, "flag": name, "reason": str(reason), "created_at": now}
                              for name, reason in found.items()])

    # -- the completion's checks --------------------------------------------------------------------------------
    def _complete_checked_op(self, session_id: str, found: Mapping[str, str], checked: Iterable[str]):
        found, checked = dict(found), sorted(set(checked) | set(found))
        status_op = self._set_status_op(session_id, "complete")

        def op(conn: Connection):
            row = status_op(conn)  # raises for an unknown session before any flag is written
            if checked:
                conn.execute(delete(flags).where(flags.c.session_id == session_id, flags.c.flag.in_(checked)))
            self._upsert_flags(conn, session_id, found, self.clock.time())
            return row

        return op

    def _flag_duplicates(self, conn: Connection, group, now: float) -> None:
        """Flag ``duplicate_fingerprint`` on each session of ``group`` (``(id, participant)`` pairs sharing one
        fingerprint), naming the sessions of the other participants."""
        for sid, participant in group:
            others = [(o, p) for o, p in group if p != participant]
            named = ", ".join(f"{o} (participant {p})" for o, p in others[:_NAMED])
            more = f" and {len(others) - _NAMED} more" if len(others) > _NAMED else ""
            plural = "s" if len(others) > 1 else ""
            reason = f"the same browser fingerprint as session{plural} {named}{more}"
            self._upsert_flags(conn, sid, {DUPLICATE_FLAG: reason}, now)

    def _forget_flags(self, conn: Connection, session_id: str, now: float) -> None:
        """Inside an erasing transaction (:mod:`study.store.control`): drop the session's flags and fingerprint,
        and rewrite the ``duplicate_fingerprint`` flags of the sessions that shared its fingerprint, whose
        reasons named it and its participant id, so that nothing of the erased participant stays behind."""
        fingerprint = conn.execute(select(fingerprints.c.fingerprint).where(
            fingerprints.c.session_id == session_id)).scalar()
        conn.execute(delete(flags).where(flags.c.session_id == session_id))
        conn.execute(delete(fingerprints).where(fingerprints.c.session_id == session_id))
        if fingerprint is None:
            return
        group = conn.execute(
            select(sessions.c.id, sessions.c.participant)
            .select_from(fingerprints.join(sessions, sessions.c.id == fingerprints.c.session_id))
            .where(fingerprints.c.fingerprint == fingerprint)
            .order_by(sessions.c.created_at, sessions.c.id)).all()
        conn.execute(delete(flags).where(flags.c.session_id.in_([sid for sid, _ in group]),
                                         flags.c.flag == DUPLICATE_FLAG))
        if len({participant for _, participant in group}) >= 2:
            self._flag_duplicates(conn, group, now)

    async def complete_checked(self, session_id: str, found: Mapping[str, str], checked: Iterable[str]):
        """Set the session ``complete`` (as :meth:`set_status`) and, in the same transaction, replace its flags
        named in ``checked`` by ``found`` (flag name -> reason). Returns the updated session row."""
        return await self._write(self._complete_checked_op(session_id, found, checked))

    def complete_checked_sync(self, session_id: str, found: Mapping[str, str], checked: Iterable[str]):
        """:meth:`complete_checked`, blocking."""
        return self._write_sync(self._complete_checked_op(session_id, found, checked))

    # -- fingerprints -------------------------------------------------------------------------------------------
    def _note_fingerprint_op(self, row):
        fingerprint = fingerprint_of(row.client)

        def op(conn: Connection) -> list[str]:
            if self.backend == "postgresql":
                conn.execute(select(func.pg_advisory_xact_lock(_lock_key(row.study, fingerprint))))
            dialect = sqlite_dialect if self.backend == "sqlite" else pg_dialect
            conn.execute(dialect.insert(fingerprints).on_conflict_do_nothing(index_elements=["session_id"]).values(
                session_id=row.id, study=row.study, fingerprint=fingerprint))
            group = conn.execute(
                select(sessions.c.id, sessions.c.participant)
                .select_from(fingerprints.join(sessions, sessions.c.id == fingerprints.c.session_id))
                .where(fingerprints.c.study == row.study, fingerprints.c.fingerprint == fingerprint)
                .order_by(sessions.c.created_at, sessions.c.id)).all()
            if len({participant for _, participant in group}) < 2:
                return []
            self._flag_duplicates(conn, group, self.clock.time())
            return [sid for sid, participant in group if participant != row.participant]

        return op

    async def note_fingerprint(self, row) -> list[str]:
        """Keep the browser fingerprint of the session ``row`` (a :class:`~study.store.SessionRow`) and flag
        ``duplicate_fingerprint`` on every session of its study with that fingerprint when they have more than
        one participant id among them. Returns the ids of the sessions of other participants it matches; a
        session whose browser sent no user agent has no fingerprint (nothing is written)."""
        if fingerprint_of(row.client) is None:
            return []
        return await self._write(self._note_fingerprint_op(row))

    def note_fingerprint_sync(self, row) -> list[str]:
        """:meth:`note_fingerprint`, blocking."""
        if fingerprint_of(row.client) is None:
            return []
        return self._write_sync(self._note_fingerprint_op(row))

    # -- reading ------------------------------------------------------------------------------------------------
    def session_flags_sync(self, session_id: str) -> dict[str, str]:
        """The flags of one session: name -> reason (empty when it has none)."""
        return dict(self._read(lambda c: c.execute(select(flags.c.flag, flags.c.reason).where(
            flags.c.session_id == session_id).order_by(flags.c.flag)).all()))

    async def session_flags(self, session_id: str) -> dict[str, str]:
        """:meth:`session_flags_sync` in a worker thread."""
        return await asyncio.to_thread(self.session_flags_sync, session_id)

    def flags_by_session(self, study: str | None = None) -> dict[str, dict[str, str]]:
        """Every flagged session (of ``study``, if given): session id -> {flag name: reason}; for the export and
        the dashboard."""
        query = select(flags.c.session_id, flags.c.flag, flags.c.reason).order_by(flags.c.session_id, flags.c.flag)
        if study is not None:
            query = query.select_from(flags.join(sessions, sessions.c.id == flags.c.session_id)).where(
                sessions.c.study == study)
        out: dict[str, dict[str, str]] = {}
        for sid, name, reason in self._read(lambda c: c.execute(query).all()):
            out.setdefault(sid, {})[name] = reason
        return out

    def flagged_sessions(self, study: str | None = None) -> list[dict]:
        """Every flagged session (of ``study``, if given), newest first, for the dashboard: dicts with ``session``,
        ``participant``, ``status``, ``protocol_hash``, ``created_at`` and ``flags`` (name -> reason)."""
        query = (select(sessions.c.id, sessions.c.participant, sessions.c.status, sessions.c.protocol_hash,
                        sessions.c.created_at, flags.c.flag, flags.c.reason)
                 .select_from(flags.join(sessions, sessions.c.id == flags.c.session_id))
                 .order_by(sessions.c.created_at.desc(), sessions.c.id, flags.c.flag))
        if study is not None:
            query = query.where(sessions.c.study == study)
        out: dict[str, dict] = {}
        for r in self._read(lambda c: c.execute(query).all()):
            entry = out.setdefault(r.id, {"session": r.id, "participant": r.participant, "status": r.status,
                                          "protocol_hash": r.protocol_hash, "created_at": r.created_at,
                                          "flags": {}})
            entry["flags"][r.flag] = r.reason
        return list(out.values())
