"""What the experimenter and the participant control in the store: erasing a session, the audit log, the study's
recruitment state, and each session's progress for the dashboard.

**Erasure.** :func:`erase_session` deletes a session's records and plan in one transaction and leaves a
*tombstone* in its place: the session row keeps its id, study, protocol hash, condition, when it started
(``created_at``), when it was erased (``updated_at``), its key hash and the status ``withdrawn`` (the
participant withdrew) or ``deleted`` (the experimenter deleted it). Everything the participant gave or the
browser said is blanked: the platform id (``participant`` becomes ``<status>/<session id>``, which no real
platform id can be, so the tombstone never matches an arriving participant), the URL parameters, the browser's
description, the plan and its seed. So the counts stay honest (a withdrawn participant was recruited: the
dashboard and ``sessions.jsonl`` show the tombstone) and nothing that could identify the participant is
kept. The key hash stays so that the browser that withdrew is told "withdrawn" again (withdrawal is
idempotent), while any other write to a tombstone is refused by the store (:meth:`Store.submit` does not
touch a tombstone). A tombstone does not count toward a condition's target, so the condition is filled again.
A participant who opens the study link again from another browser is, for facsim, a new participant: nothing
is kept that could recognise them (the platform's own record of the submission is what stops a second try).

**Audit log.** Every erasure and every recruitment change writes a row of the ``audit`` table
(:mod:`study.store.tables`) in the same transaction: when, what, who (``participant``, ``dashboard``, ``cli``)
and from where (the dashboard's client address, the CLI's ``user@host``; nothing for a participant), which
session and how many records were erased. It never holds the data erased. :func:`audit_log` reads it.

**Recruitment.** :func:`recruitment` and :func:`set_recruitment`: ``open`` (the default), ``paused`` (new
participants see a "paused" page; sessions already started go on to their end), ``closed`` (the same, for
good: a closed study never opens again). Kept in ``meta`` under ``recruitment:<study>``, so it survives a
restart and holds for every server process on the database. A server reads it when a participant it has no
session for arrives (one read per new session), so one arriving in the very instant of a change may still be
let in; every later one is not.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import and_, delete, func, or_, select, update
from sqlalchemy.engine import Connection

from .store import Store, StoreError
from .tables import ERASED, audit, meta, plans, records, sessions

__all__ = ["Erased", "erase_session", "erase_session_sync", "find_sessions", "audit_log", "recruitment",
           "set_recruitment", "progress", "RECRUITMENT", "ACTORS", "UnknownParticipant"]

RECRUITMENT = ("open", "paused", "closed")
"""The recruitment states of a study; ``closed`` is final."""

ACTORS = ("participant", "dashboard", "cli")
"""Who erased a session or changed recruitment, as the audit log names them."""

_ACTIONS = {"withdrawn": "withdraw", "deleted": "delete"}


class UnknownParticipant(StoreError):
    """No session has this id or platform id (nothing was changed)."""


@dataclass(frozen=True)
class Erased:
    """What :func:`erase_session` did: the session, its study, the tombstone's status, the records erased and
    whether the session was a tombstone already (then nothing was changed and no audit entry written)."""

    session_id: str
    study: str
    status: str
    records: int
    already: bool
    at: float


def _meta_key(study: str) -> str:
    return f"recruitment:{study}"


def _audit_row(conn: Connection, *, at: float, action: str, actor: str, origin: str, study: str,
               session_id: str | None, n: int) -> None:
    if actor not in ACTORS:
        raise StoreError(f"unknown actor {actor!r}; valid values: {', '.join(ACTORS)}")
    conn.execute(audit.insert().values(at=at, action=action, actor=actor, origin=origin, study=study,
                                       session_id=session_id, records=n))


def _erase_op(store: Store, session_id: str, status: str, actor: str, origin: str):
    if status not in ERASED:
        raise StoreError(f"erase: the status must be one of {', '.join(ERASED)}, got {status!r}")

    def op(conn: Connection) -> Erased:
        now = store.clock.time()
        row = conn.execute(select(sessions.c.study, sessions.c.status).where(sessions.c.id == session_id)).first()
        if row is None:
            raise UnknownParticipant(f"no session {session_id!r} in the study store {store.url}")
        if row.status in ERASED:
            return Erased(session_id, row.study, row.status, 0, True, now)
        n = conn.execute(delete(records).where(records.c.session_id == session_id)).rowcount
        conn.execute(update(plans).where(plans.c.session_id == session_id).values(plan="[]"))
        store._forget_flags(conn, session_id, now)
        conn.execute(update(sessions).where(sessions.c.id == session_id).values(
            participant=f"{status}/{session_id}", params="{}", client="{}", seed=0, n_expected=0, status=status,
            updated_at=now, completed_at=None))
        _audit_row(conn, at=now, action=_ACTIONS[status], actor=actor, origin=origin, study=row.study,
                   session_id=session_id, n=n)
        return Erased(session_id, row.study, status, int(n), False, now)

    return op


def erase_session_sync(store: Store, session_id: str, *, status: str, actor: str, origin: str = "") -> Erased:
    """Erase a session's records, plan and platform id, leaving its tombstone, and write the audit entry, in one
    transaction (durable on return; see the module docstring).

    Parameters
    ----------
    store : Store
        The study store.
    session_id : str
        The session's id.
    status : str
        ``withdrawn`` (the participant withdrew) or ``deleted`` (the experimenter deleted it).
    actor : str
        ``participant``, ``dashboard`` or ``cli`` (:data:`ACTORS`).
    origin : str
        Where the request came from (the dashboard's client address, the CLI's user@host); empty for a
        participant, whose address is not kept.

    Returns
    -------
    Erased
        ``already`` is true when the session was a tombstone already: nothing changed, no audit entry.

    Raises
    ------
    UnknownParticipant
        No session has this id; nothing was changed.
    """
    return store._write_sync(_erase_op(store, session_id, status, actor, origin))


async def erase_session(store: Store, session_id: str, *, status: str, actor: str, origin: str = "") -> Erased:
    """:func:`erase_session_sync`, awaiting the store's writer without blocking the event loop."""
    return await store._write(_erase_op(store, session_id, status, actor, origin))


def find_sessions(store: Store, participant: str, study: str | None = None) -> list[dict]:
    """The sessions whose id or platform id is ``participant``, oldest first. A platform id may have one
    session per protocol version, so several can match; a tombstone is found by its id only.

    Parameters
    ----------
    store : Store
        The study store.
    participant : str
        A session id or a platform participant id.
    study : str, optional
        Only sessions of this study.

    Returns
    -------
    list of dict
        ``id``, ``study``, ``participant``, ``status``, ``records`` (stored).

    Raises
    ------
    UnknownParticipant
        None matches.
    """
    n = select(func.count()).where(records.c.session_id == sessions.c.id).scalar_subquery()
    query = (select(sessions.c.id, sessions.c.study, sessions.c.participant, sessions.c.status, n.label("records"))
             .where(or_(sessions.c.id == participant, sessions.c.participant == participant))
             .order_by(sessions.c.created_at, sessions.c.id))
    if study is not None:
        query = query.where(sessions.c.study == study)
    found = [dict(r._mapping) for r in store._read(lambda c: c.execute(query).all())]
    if not found:
        where = f" of study {study!r}" if study is not None else ""
        raise UnknownParticipant(f"no session{where} has the id or platform id {participant!r} in the study store "
                                 f"{store.url}; nothing was changed")
    return found


def audit_log(store: Store, study: str | None = None, limit: int | None = None) -> list[dict]:
    """The audit log (of ``study``, if given), newest first.

    Parameters
    ----------
    store : Store
        The study store.
    study : str, optional
        Only this study's entries.
    limit : int, optional
        At most this many entries.

    Returns
    -------
    list of dict
        The ``audit`` table's columns (:mod:`study.store.tables`): ``id``, ``at`` (epoch s), ``action``,
        ``actor``, ``origin``, ``study``, ``session_id``, ``records``.
    """
    query = select(audit).order_by(audit.c.id.desc())
    if study is not None:
        query = query.where(audit.c.study == study)
    if limit is not None:
        query = query.limit(limit)
    return [dict(r._mapping) for r in store._read(lambda c: c.execute(query).all())]


def recruitment(store: Store, study: str) -> str:
    """The study's recruitment state.

    Parameters
    ----------
    store : Store
        The study store.
    study : str
        The study's name.

    Returns
    -------
    str
        ``open`` (also when never set), ``paused`` or ``closed`` (:data:`RECRUITMENT`).
    """
    value = store._read(lambda c: c.execute(select(meta.c.value).where(meta.c.key == _meta_key(study)))
                        .scalar_one_or_none())
    return value if value in RECRUITMENT else "open"


def set_recruitment(store: Store, study: str, state: str, *, actor: str, origin: str = "") -> str:
    """Set the study's recruitment state with its audit entry, in one transaction. Setting the state it has
    changes nothing and writes no entry.

    Parameters
    ----------
    store : Store
        The study store.
    study : str
        The study's name.
    state : str
        ``open``, ``paused`` or ``closed`` (:data:`RECRUITMENT`).
    actor : str
        ``participant``, ``dashboard`` or ``cli`` (:data:`ACTORS`).
    origin : str
        Where the change came from (the dashboard's client address, the CLI's user@host).

    Returns
    -------
    str
        The state now.

    Raises
    ------
    StoreError
        An unknown state, or a change of a closed study (closed is final).
    """
    if state not in RECRUITMENT:
        raise StoreError(f"unknown recruitment state {state!r}; valid values: {', '.join(RECRUITMENT)}")
    action = {"open": "resume", "paused": "pause", "closed": "close"}[state]

    def op(conn: Connection) -> str:
        key = _meta_key(study)
        now_state = conn.execute(select(meta.c.value).where(meta.c.key == key)).scalar_one_or_none() or "open"
        if now_state == state:
            return state
        if now_state == "closed":
            raise StoreError(f"the study {study!r} is closed: recruitment cannot be {action}d again")
        conn.execute(store._upsert_meta, {"key": key, "value": state})
        _audit_row(conn, at=store.clock.time(), action=action, actor=actor, origin=origin, study=study,
                   session_id=None, n=0)
        return state

    return store._write_sync(op)


def progress(store: Store, study: str, protocol_hash: str, *, limit: int = 500) -> list[dict]:
    """Each session of a protocol as the dashboard shows it, most recently written first.

    Parameters
    ----------
    store : Store
        The study store.
    study, protocol_hash : str
        The protocol's study name and hash.
    limit : int
        At most this many sessions (default 500).

    Returns
    -------
    list of dict
        ``id``, ``participant``, ``condition``, ``status``, ``records`` (stored), ``n_expected``, ``last_node``
        (the highest node index stored, or None), ``last_kind`` (its kind), ``created_at``, ``updated_at``
        (epoch s).
    """
    per = (select(records.c.session_id, func.count().label("n"), func.max(records.c.node_index).label("last"))
           .group_by(records.c.session_id).subquery())
    last = records.alias("last_record")
    query = (select(sessions.c.id, sessions.c.participant, sessions.c.condition, sessions.c.status,
                    sessions.c.n_expected, sessions.c.created_at, sessions.c.updated_at,
                    func.coalesce(per.c.n, 0).label("records"), per.c.last.label("last_node"),
                    last.c.kind.label("last_kind"))
             .select_from(sessions.outerjoin(per, per.c.session_id == sessions.c.id)
                          .outerjoin(last, and_(last.c.session_id == sessions.c.id, last.c.node_index == per.c.last)))
             .where(sessions.c.study == study, sessions.c.protocol_hash == protocol_hash)
             .order_by(sessions.c.updated_at.desc(), sessions.c.id).limit(limit))
    return [dict(r._mapping) for r in store._read(lambda c: c.execute(query).all())]

