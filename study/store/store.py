"""The durable store of the study app: sessions and their records in SQLite (WAL) or PostgreSQL.

:class:`Store` is the only code that writes the tables of :mod:`study.store.tables`. Its contract:

* **A write is durable when it returns.** Every write (a session opened, records submitted, a key rotated, a
  status set) runs in the store's writer thread (:mod:`study.store.writer`), which commits the writes queued
  together in one transaction (*group commit*, ``commit="group"``, the default) or each in its own
  (``commit="each"``, the one-fsync-per-request baseline), and answers a caller only after the commit has
  returned. SQLite runs with ``journal_mode=WAL`` and ``synchronous=FULL`` (a commit is on disk),
  ``busy_timeout=10000`` and ``foreign_keys=ON`` on every connection; PostgreSQL with the server's
  ``synchronous_commit`` (``on`` unless an administrator changed it).
* **Records are idempotent.** A record is keyed by (session, node index) and stored once: submitting it again,
  with any payload, changes nothing and reports it as stored (the first write wins). With ``strict=True`` (what
  the server uses) a resubmission whose payload differs from the stored one, or from another record of the
  same node in the same call, raises :class:`RecordConflict` instead, and nothing of that call is stored: a
  duplicate can never be mistaken for an answer. A record for a session that does not exist is refused
  (:class:`StoreError`), never stored as an orphan.
* **One session per participant and protocol.** :meth:`Store.open_session` finds the session of (study,
  protocol hash, participant) or makes it; the condition of a new session is chosen by the caller's
  ``choose(counts)`` from the numbers of sessions per condition, inside the writer's transaction, so
  concurrent arrivals see each other: on SQLite the writer's ``BEGIN IMMEDIATE`` serialises writers across
  processes, on PostgreSQL a transaction-scoped advisory lock on (study, protocol hash) does, so several
  server processes on one database still fill conditions evenly.
* **Keys are never stored.** A session's write key is returned once, when it is made (or rotated); the store
  keeps its SHA-256 and :meth:`SessionRow.key_ok` compares in constant time.
* **Reads never wait for the writer.** They use other pooled connections (WAL lets SQLite readers run beside
  the writer); every read has an ``async`` form that runs in a worker thread, and every write an ``async``
  form that awaits the writer without blocking the event loop, for the Starlette server. The ``_sync`` forms
  block, for tests, the command line and the export.

URLs: ``sqlite:///relative/path.db``, ``sqlite:////absolute/path.db`` (or a bare file path), and
``postgresql://user:password@host:port/database`` (the psycopg 3 driver is used; ``postgres://`` and
``postgresql+psycopg://`` are accepted too). A URL is shown with its password masked, in :attr:`Store.url`,
in ``repr`` and in every error message.

Example::

    with Store("sqlite:///study-data/pilot.db") as store:
        row, key, created = store.open_session_sync(study="pilot", protocol_hash=h, participant="p1",
                                                    platform="link", params={}, client={}, choose=choose)
        store.submit_sync(row.id, [RecordIn(0, "trial", "main", {"rt": 512}, None)], protocol_hash=h)
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import json
import re
import secrets
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Literal, Sequence

from sqlalchemy import (and_, bindparam, case, create_engine, event, func, inspect, literal_column, select,
                        update)
from sqlalchemy.dialects import postgresql as pg_dialect
from sqlalchemy.dialects import sqlite as sqlite_dialect
from sqlalchemy.engine import URL, Connection, Engine, make_url
from sqlalchemy.exc import DBAPIError, SQLAlchemyError

from stimuli.errors import FacsimError

from ..clock import SYSTEM, Clock
from .flags import FlagStore
from .tables import ERASED, STATUSES, STORE_VERSION, meta, metadata, plans, records, sessions
from .writer import Writer, WriterClosed

__all__ = ["Store", "SessionRow", "RecordIn", "StoreError", "RecordConflict", "Chooser", "BACKENDS",
           "COMMIT_MODES"]

BACKENDS = ("sqlite", "postgresql")
"""The databases the store runs on."""

COMMIT_MODES = ("group", "each")
"""``group``: the writes queued together share one commit; ``each``: one commit per write (the baseline)."""

Chooser = Callable[[dict[str, int]], "tuple[str, int, list[dict]] | None"]
"""``choose(counts) -> (condition, seed, plan) | None``: the new participant's condition from the numbers of
(not declined) sessions per condition, or ``None`` when the study is full. It runs in the writer thread inside
the transaction that inserts the session, so it must be quick and free of side effects (it may run twice)."""

_SEED_RANGE = (-(2**63), 2**63)
_SQLITE_PRAGMAS = ("PRAGMA busy_timeout=10000", "PRAGMA journal_mode=WAL", "PRAGMA synchronous=FULL",
                   "PRAGMA foreign_keys=ON")
_WRITER_OPTION = "facsim_store_writer"
_SETUP_LOCK = 0x66616373696D  # "facsim": the advisory lock held while PostgreSQL tables are created


class StoreError(FacsimError):
    """The store cannot be opened, or a write was refused or failed; the message names the (masked) URL."""


class RecordConflict(StoreError):
    """A strict submission (``submit(..., strict=True)``) carried a record of node ``node`` that differs from
    the one stored, or from another of the same node in the same call; nothing of that submission was stored."""

    def __init__(self, session_id: str, node: int, why: str):
        super().__init__(f"node {node} of session {session_id!r} {why}")
        self.session_id, self.node, self.why = session_id, node, why


@dataclass(frozen=True)
class SessionRow:
    """One participant's session as stored (``params``, ``plan`` and ``client`` decoded from JSON).

    ``seed`` is the plan's randomisation seed; ``n_expected`` the number of plan nodes with ``record`` true;
    ``status`` one of ``active``, ``complete``, ``declined``; times are float epoch seconds.
    """

    id: str
    study: str
    protocol_hash: str
    participant: str
    platform: str
    params: dict
    condition: str
    seed: int
    plan: list[dict]
    n_expected: int
    status: str
    client: dict
    created_at: float
    updated_at: float
    completed_at: float | None
    key_hash: str = field(default="", repr=False)

    def key_ok(self, key: str) -> bool:
        """True when ``key`` is this session's write key (constant-time comparison of SHA-256 digests)."""
        if not self.key_hash or not isinstance(key, str):
            return False
        return hmac.compare_digest(_hash_key(key), self.key_hash)


@dataclass(frozen=True)
class SessionState:
    """What may change in a session after it opened: its write key (rotated for a returning participant on a
    new device) and its status; read on its own, without the plan, so a server can check a key cheaply."""

    id: str
    status: str
    protocol_hash: str
    n_expected: int
    key_hash: str = field(repr=False)

    def key_ok(self, key: str) -> bool:
        """Whether ``key`` is this session's current write key (constant-time compare of its sha256)."""
        if not self.key_hash or not isinstance(key, str):
            return False
        return hmac.compare_digest(_hash_key(key), self.key_hash)


@dataclass(frozen=True)
class RecordIn:
    """One record a client submits: the plan node it answers, and the client's data for it.

    ``node_index``: index of the node in the session's plan (int >= 0); ``kind``/``phase``: the node's;
    ``payload``: a JSON-able dict; ``client_time``: the client's clock, epoch milliseconds, or None.
    """

    node_index: int
    kind: str
    phase: str | None
    payload: dict
    client_time: float | None = None


def _hash_key(key: str) -> str:
    return hashlib.sha256(key.encode("utf-8")).hexdigest()


def _dumps(value: Any) -> str:
    return json.dumps(value, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def _mask(url: str) -> str:
    """``url`` with its password replaced by ``***`` (also when it does not parse)."""
    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return re.sub(r"(://[^:/@]*:)[^@]*@", r"\1***@", url)


class Store(FlagStore):
    """The sessions and records of every study, in one SQLite file or PostgreSQL database (their plausibility
    flags: :class:`study.store.flags.FlagStore`).

    ``url``: the database (see the module docstring), default ``sqlite:///facsim-study.db``; a SQLite file's
    folder is made if missing. ``commit``: ``group`` (default) or ``each`` (:data:`COMMIT_MODES`).
    ``max_batch``: most writes in one group commit (default 1024). ``clock``: where the times it writes come
    from (:data:`study.clock.SYSTEM`; :mod:`study.clock`). Tables are created on open; a store
    written by another layout version is refused. ``create=False`` opens only a store that exists (for
    readers such as ``facsim export``): a missing SQLite file or a database without facsim's tables is a
    :class:`StoreError` naming it, and nothing is created. Close it (or use it as a context manager) to stop the
    writer after it has run every write already queued.
    """

    def __init__(self, url: str = "sqlite:///facsim-study.db", *, commit: Literal["group", "each"] = "group",
                 max_batch: int = 1024, clock: Clock = SYSTEM, create: bool = True) -> None:
        self._raw_url = str(url) if "://" in str(url) else "sqlite:///" + str(url)  # a bare path: a SQLite file
        self._url = _mask(self._raw_url)
        self._writer: Writer | None = None  # set once the store is open (close() is safe before that)
        if commit not in COMMIT_MODES:
            raise StoreError(f"unknown commit mode {commit!r}; valid values: {', '.join(COMMIT_MODES)}")
        if isinstance(max_batch, bool) or not isinstance(max_batch, int) or max_batch < 1:
            raise StoreError(f"max_batch must be an int >= 1, got {max_batch!r}")
        self.commit, self.max_batch = commit, max_batch
        self.clock = clock
        self._create = create
        sa_url = self._parse(self._raw_url)
        self.backend = sa_url.get_backend_name()
        self._password = sa_url.password
        try:
            self.engine = self._make_engine(sa_url)
        except Exception as exc:  # a driver that is not installed, a bad option
            raise self._error("cannot open the study store", exc) from exc
        dialect = sqlite_dialect if self.backend == "sqlite" else pg_dialect
        # RETURNING names the rows inserted: a strict submission compares the others with what is stored
        self._insert_records = dialect.insert(records).on_conflict_do_nothing(
            index_elements=["session_id", "node_index"]).returning(records.c.session_id, records.c.node_index)
        # built once: submit is the hot path. A tombstone (a withdrawn or deleted session) is not touched, so a
        # record sent to it after its erasure (another process's cache not yet fresh) is refused, never stored
        # (the statuses inlined as constants: an IN list is an "expanding" parameter, which executemany refuses)
        live = [sessions.c.status != literal_column(f"'{status}'") for status in ERASED]
        self._touch = (update(sessions).where(sessions.c.id == bindparam("sid"), *live)
                       .values(updated_at=bindparam("now")))
        self._insert_meta = dialect.insert(meta).on_conflict_do_nothing(index_elements=["key"])
        upsert = dialect.insert(meta)
        self._upsert_meta = upsert.on_conflict_do_update(index_elements=["key"], set_={"value": upsert.excluded.value})
        try:
            self._setup()
            self._writer = Writer(self._write_connection, max_batch=1 if commit == "each" else max_batch,
                                  wrap=self._wrap_write_error)
        except Exception as exc:
            self.engine.dispose()
            if isinstance(exc, StoreError):
                raise
            raise self._error("cannot open the study store", exc) from exc

    # ------------------------------------------------------------------------------------------- opening
    @property
    def url(self) -> str:
        """The database URL, password masked."""
        return self._url

    def __repr__(self) -> str:
        return f"Store({self._url!r}, commit={self.commit!r})"

    def _parse(self, raw: str) -> URL:
        try:
            url = make_url(raw)
        except Exception as exc:
            raise StoreError(f"cannot open the study store {self._url}: not a database URL ({exc})") from exc
        backend = url.get_backend_name()
        if backend == "postgres":
            backend = "postgresql"
        if backend not in BACKENDS:
            raise StoreError(f"cannot open the study store {self._url}: unsupported database {backend!r}; "
                             f"valid values: {', '.join(BACKENDS)}")
        if backend == "postgresql":
            if url.drivername in ("postgresql", "postgres"):
                url = url.set(drivername="postgresql+psycopg")
            return url
        if url.database in (None, "", ":memory:") or url.query.get("mode") == "memory":
            raise StoreError(f"cannot open the study store {self._url}: an in-memory SQLite database is not "
                             "shared between the writer and the readers; give a file, e.g. sqlite:///study.db")
        if not self._create:
            self._check_sqlite_store(Path(url.database))
            return url
        try:
            Path(url.database).parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(f"cannot open the study store {self._url}: {exc}") from exc
        return url

    def _check_sqlite_store(self, path: Path) -> None:
        """Refuse a SQLite file that is missing or holds no facsim tables, read-only: the engine's pragmas
        (WAL) would change even a file that is then refused."""
        if not path.is_file():
            raise StoreError(f"no study store at {self._url}: the file {str(path)!r} does not exist")
        try:
            conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
            try:
                found = conn.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?",
                                     (meta.name,)).fetchone()
            finally:
                conn.close()
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open the study store {self._url}: {exc}") from exc
        if found is None:
            raise StoreError(f"no study store at {self._url}: the database holds no facsim tables")

    def _make_engine(self, url: URL) -> Engine:
        if self.backend == "sqlite":
            engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 10.0})

            @event.listens_for(engine, "connect")
            def _sqlite_connect(dbapi_conn, _record):
                dbapi_conn.isolation_level = None  # the "begin" hook below emits BEGIN itself
                cursor = dbapi_conn.cursor()
                try:
                    for pragma in _SQLITE_PRAGMAS:
                        cursor.execute(pragma)
                finally:
                    cursor.close()

            @event.listens_for(engine, "begin")
            def _sqlite_begin(conn):
                # The writer takes the write lock when its transaction starts, so reading the condition counts
                # and inserting a session are one step even with several processes on the file.
                immediate = conn.get_execution_options().get(_WRITER_OPTION)
                conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")

            return engine
        connect_args: dict[str, Any] = {"application_name": "facsim-study"}
        if "connect_timeout" not in url.query:
            connect_args["connect_timeout"] = 10
        return create_engine(url, connect_args=connect_args, pool_pre_ping=True, pool_size=8, max_overflow=16)

    def _write_connection(self) -> Connection:
        conn = self.engine.connect()
        conn.execution_options(**{_WRITER_OPTION: True})
        return conn

    def _setup(self) -> None:
        with self._write_connection() as conn, conn.begin():
            if self.backend == "postgresql":  # two processes opening a new database at once
                conn.execute(select(func.pg_advisory_xact_lock(_SETUP_LOCK)))
            if not self._create and not inspect(conn).has_table(meta.name):
                raise StoreError(f"no study store at {self._url}: the database holds no facsim tables")
            metadata.create_all(conn)
            conn.execute(self._insert_meta.values(key="store_version", value=str(STORE_VERSION)))
            found = conn.execute(select(meta.c.value).where(meta.c.key == "store_version")).scalar_one()
        if found != str(STORE_VERSION):
            raise StoreError(f"the study store {self._url} has layout version {found}; this facsim reads "
                             f"version {STORE_VERSION}")

    def close(self) -> None:
        """Run every write already queued, stop the writer and close the connections. Idempotent."""
        writer = self._writer
        if writer is not None and not writer.closed:
            writer.close()
            self.engine.dispose()

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def stats(self) -> dict[str, int]:
        """Writer counters: ``ops``, ``batches``, ``commits``, ``retried_batches``, ``failed_ops``,
        ``max_batch`` (largest batch run), ``connections`` (write connections made)."""
        return dict(self._writer.stats)

    # ------------------------------------------------------------------------------------------- errors
    def _error(self, what: str, exc: BaseException) -> StoreError:
        cause = exc.orig if isinstance(exc, DBAPIError) and exc.orig is not None else exc
        text = " ".join(str(cause).split()) or type(cause).__name__
        if self._password:
            text = text.replace(self._password, "***")
        return StoreError(f"{what} {self._url}: {text}")

    def _wrap_write_error(self, exc: BaseException) -> BaseException:
        """The error a writer's caller gets: the store's own and the chooser's as they are, database ones
        as :class:`StoreError`."""
        if isinstance(exc, SQLAlchemyError):
            err = self._error("write failed in the study store", exc)
            err.__cause__ = exc
            return err
        return exc

    # ------------------------------------------------------------------------------------------- writing
    def _check_open(self) -> None:
        if self._writer.closed:
            raise StoreError(f"the study store {self._url} is closed")
        if self._writer.in_writer():
            raise StoreError("a store write was called from inside a write (the chooser?): it would wait for ever")

    def _write_sync(self, fn: Callable[[Connection], Any]) -> Any:
        """Run ``fn(conn)`` in the writer; returns once its transaction has committed."""
        self._check_open()
        try:
            return self._writer.call(fn)
        except WriterClosed:  # closed since the check
            raise StoreError(f"the study store {self._url} is closed") from None

    async def _write(self, fn: Callable[[Connection], Any]) -> Any:
        self._check_open()
        try:
            return await self._writer.acall(fn)
        except WriterClosed:
            raise StoreError(f"the study store {self._url} is closed") from None

    # sessions ----------------------------------------------------------------------------------------------
    def _open_session_op(self, study: str, protocol_hash: str, participant: str, platform: str, params: dict,
                         client: dict, choose: Chooser) -> Callable[[Connection], tuple]:
        for name, value in (("study", study), ("protocol_hash", protocol_hash), ("participant", participant),
                            ("platform", platform)):
            if not isinstance(value, str) or not value:
                raise StoreError(f"open_session: {name} must be a non-empty str, got {value!r}")
        for name, value in (("params", params), ("client", client)):
            if not isinstance(value, dict):
                raise StoreError(f"open_session: {name} must be a dict, got {type(value).__name__}")
        params_json, client_json = self._json("params", params), self._json("client", client)

        def op(conn: Connection) -> tuple[SessionRow | None, str | None, bool]:
            if self.backend == "postgresql":
                conn.execute(select(func.pg_advisory_xact_lock(_lock_key(study, protocol_hash))))
            found = conn.execute(_WITH_PLAN.where(
                sessions.c.study == study, sessions.c.protocol_hash == protocol_hash,
                sessions.c.participant == participant)).first()
            if found is not None:
                return _session_row(found), None, False
            chosen = choose(_condition_counts(conn, study, protocol_hash))
            if chosen is None:
                return None, None, False
            condition, seed, plan = self._check_choice(chosen)
            key, now = secrets.token_urlsafe(24), self.clock.time()
            row = dict(id=secrets.token_urlsafe(16), key_hash=_hash_key(key), study=study,
                       protocol_hash=protocol_hash, participant=participant, platform=platform, params=params_json,
                       condition=condition, seed=seed,
                       n_expected=sum(1 for node in plan if node.get("record") is True), status="active",
                       client=client_json, created_at=now, updated_at=now, completed_at=None)
            conn.execute(sessions.insert().values(**row))
            conn.execute(plans.insert().values(session_id=row["id"], plan=_dumps(plan)))
            return _session_row(dict(row, plan=_dumps(plan))), key, True

        return op

    def _check_choice(self, chosen) -> tuple[str, int, list[dict]]:
        try:
            condition, seed, plan = chosen
        except (TypeError, ValueError):
            raise StoreError(f"choose() must return (condition, seed, plan) or None, got {chosen!r}") from None
        if not isinstance(condition, str):
            raise StoreError(f"choose(): the condition must be a str, got {condition!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or not _SEED_RANGE[0] <= seed < _SEED_RANGE[1]:
            raise StoreError(f"choose(): the seed must be an int in the signed 64-bit range, got {seed!r}")
        if not isinstance(plan, list) or not all(isinstance(node, dict) for node in plan):
            raise StoreError("choose(): the plan must be a list of dicts")
        self._json("plan", plan)
        return condition, seed, plan

    def _json(self, what: str, value: Any) -> str:
        try:
            return _dumps(value)
        except (TypeError, ValueError) as exc:
            raise StoreError(f"{what} is not JSON-serialisable: {exc}") from exc

    async def open_session(self, *, study: str, protocol_hash: str, participant: str, platform: str,
                           params: dict, client: dict, choose: Chooser) -> tuple[SessionRow | None, str | None, bool]:
        """Find or make the session of (study, protocol hash, participant).

        Returns ``(row, None, False)`` when it exists (no new key: see :meth:`rotate_key`), ``(row, key, True)``
        when it was made (``key`` is its write key, returned this once), or ``(None, None, False)`` when
        ``choose`` said the study is full. Serialised with every other write, across processes too.
        """
        return await self._write(self._open_session_op(study, protocol_hash, participant, platform, params,
                                                       client, choose))

    def open_session_sync(self, *, study: str, protocol_hash: str, participant: str, platform: str, params: dict,
                          client: dict, choose: Chooser) -> tuple[SessionRow | None, str | None, bool]:
        """:meth:`open_session`, blocking."""
        return self._write_sync(self._open_session_op(study, protocol_hash, participant, platform, params,
                                                      client, choose))

    def _rotate_key_op(self, session_id: str) -> Callable[[Connection], str]:
        def op(conn: Connection) -> str:
            key = secrets.token_urlsafe(24)
            done = conn.execute(update(sessions).where(sessions.c.id == session_id).values(
                key_hash=_hash_key(key), updated_at=self.clock.time()))
            if done.rowcount == 0:
                raise self._unknown(session_id)
            return key

        return op

    async def rotate_key(self, session_id: str) -> str:
        """A new write key for the session (a returning participant on a new device); the old one stops working."""
        return await self._write(self._rotate_key_op(session_id))

    def rotate_key_sync(self, session_id: str) -> str:
        """:meth:`rotate_key`, blocking."""
        return self._write_sync(self._rotate_key_op(session_id))

    def _set_status_op(self, session_id: str, status: str) -> Callable[[Connection], SessionRow]:
        if status not in STATUSES:
            raise StoreError(f"unknown session status {status!r}; valid values: {', '.join(STATUSES)}")

        def op(conn: Connection) -> SessionRow:
            now = self.clock.time()
            values: dict[str, Any] = {"status": status, "updated_at": now}
            if status == "complete":
                values["completed_at"] = func.coalesce(sessions.c.completed_at, now)
            done = conn.execute(update(sessions).where(sessions.c.id == session_id).values(**values))
            if done.rowcount == 0:
                raise self._unknown(session_id)
            return _session_row(conn.execute(_WITH_PLAN.where(sessions.c.id == session_id)).one())

        return op

    async def set_status(self, session_id: str, status: str) -> SessionRow:
        """Set the session's status (:data:`~study.store.tables.STATUSES`); ``complete`` also sets
        ``completed_at`` (kept from the first time). Returns the updated row."""
        return await self._write(self._set_status_op(session_id, status))

    def set_status_sync(self, session_id: str, status: str) -> SessionRow:
        """:meth:`set_status`, blocking."""
        return self._write_sync(self._set_status_op(session_id, status))

    def _unknown(self, session_id: str) -> StoreError:
        return StoreError(f"no session {session_id!r} in the study store {self._url}")

    # meta --------------------------------------------------------------------------------------------------
    def get_meta(self, key: str) -> str | None:
        """The value kept under ``key`` in the ``meta`` table, or None (e.g. the experimenter token's hash)."""
        return self._read(lambda c: c.execute(select(meta.c.value).where(meta.c.key == key)).scalar_one_or_none())

    def set_meta(self, key: str, value: str) -> None:
        """Keep ``value`` under ``key`` in the ``meta`` table (durable on return); ``store_version`` is the
        store's own and cannot be set."""
        if not isinstance(key, str) or not key or not isinstance(value, str):
            raise StoreError(f"set_meta needs a non-empty str key and a str value, got {key!r}: {value!r}")
        if key == "store_version":
            raise StoreError("the meta key 'store_version' belongs to the store and cannot be set")
        self._write_sync(lambda conn: conn.execute(self._upsert_meta, {"key": key, "value": value}) and None)

    # records -----------------------------------------------------------------------------------------------
    def _submit_op(self, session_id: str, items: Sequence[RecordIn], protocol_hash: str, strict: bool = False,
                   status: str | None = None):
        if not isinstance(protocol_hash, str) or not protocol_hash:
            raise StoreError(f"submit: protocol_hash must be a non-empty str, got {protocol_hash!r}")
        if status is not None and status not in STATUSES:
            raise StoreError(f"submit: unknown session status {status!r}; valid values: {', '.join(STATUSES)}")
        rows: dict[int, dict] = {}
        for i, rec in enumerate(items):
            if not isinstance(rec, RecordIn):
                raise StoreError(f"submit: record {i} is a {type(rec).__name__}, not a RecordIn")
            index = rec.node_index
            if isinstance(index, bool) or not isinstance(index, int) or index < 0:
                raise StoreError(f"submit: record {i} has node_index {index!r}; it must be an int >= 0")
            if not isinstance(rec.kind, str) or not (rec.phase is None or isinstance(rec.phase, str)):
                raise StoreError(f"submit: node {index} needs a str kind and a str or None phase")
            if not isinstance(rec.payload, dict):
                raise StoreError(f"submit: the payload of node {index} must be a dict, "
                                 f"got {type(rec.payload).__name__}")
            ctime = rec.client_time
            if ctime is not None and (isinstance(ctime, bool) or not isinstance(ctime, (int, float))
                                      or ctime != ctime or ctime in (float("inf"), float("-inf"))):
                raise StoreError(f"submit: node {index} has client_time {ctime!r}; it must be a finite number or None")
            payload = self._json(f"the payload of node {index}", rec.payload)
            if index in rows:  # the first of a node in one call wins too
                if strict and json.loads(rows[index]["payload"]) != rec.payload:
                    raise RecordConflict(session_id, index, "comes twice in one submission with different data")
                continue
            rows[index] = dict(session_id=session_id, node_index=index, kind=rec.kind, phase=rec.phase,
                               payload=payload, client_time=None if ctime is None else float(ctime),
                               protocol_hash=protocol_hash)
        indices = sorted(rows)

        def op(conn: Connection) -> list[int]:
            now = self.clock.time()
            if conn.execute(self._touch, {"sid": session_id, "now": now}).rowcount == 0:
                raise self._unknown(session_id)
            if rows:
                inserted = conn.execute(self._insert_records, [dict(row, server_time=now) for row in rows.values()])
                if strict:
                    self._refuse_conflicts(conn, [op], {tuple(key) for key in inserted})
            if status is not None:
                conn.execute(update(sessions).where(sessions.c.id == session_id).values(status=status))
            return indices

        if status is None:  # a status change is rare (a declined consent): it runs on its own
            op.merge = self._submit_many  # the writer runs the submits of one batch together (two statements)
        op.session_id, op.rows, op.indices, op.strict = session_id, rows, indices, strict
        return op

    def _submit_many(self, conn: Connection, ops: Sequence) -> list[list[int]]:
        """Every submit of one batch as two statements: one ``updated_at`` update per session, one insert of
        every record. An unknown session among them, or a strict one with a conflicting record, raises, and the
        writer runs the batch op by op, so it fails alone (with its own message)."""
        now = self.clock.time()
        sids = list(dict.fromkeys(op.session_id for op in ops))
        touched = conn.execute(self._touch, [{"sid": sid, "now": now} for sid in sids]).rowcount
        if touched != len(sids):
            raise StoreError(f"{len(sids) - touched} unknown session(s) in a batch of submissions")
        rows = [dict(row, server_time=now) for op in ops for row in op.rows.values()]
        if rows:
            inserted = {tuple(key) for key in conn.execute(self._insert_records, rows)}
            self._refuse_conflicts(conn, [op for op in ops if op.strict], inserted)
        return [op.indices for op in ops]

    def _refuse_conflicts(self, conn: Connection, ops: Sequence, inserted: set) -> None:
        """Raise :class:`RecordConflict` for the first record of the strict ``ops`` that was not ``inserted``
        (its node was stored already, or by another op of the batch) and whose stored payload differs."""
        for op in ops:
            kept = [i for i in op.indices if (op.session_id, i) not in inserted]
            if not kept:
                continue
            stored = dict(conn.execute(select(records.c.node_index, records.c.payload).where(
                records.c.session_id == op.session_id, records.c.node_index.in_(kept))).all())
            for i in kept:
                if json.loads(stored[i]) != json.loads(op.rows[i]["payload"]):
                    raise RecordConflict(op.session_id, i, "is stored already with different data")

    async def submit(self, session_id: str, records: Sequence[RecordIn], *, protocol_hash: str,
                     strict: bool = False, status: str | None = None) -> list[int]:
        """Store records of a session; returns, once they are durable, the node indices now stored (those just
        written and those that already were: a node is stored once, the first write wins). Also updates the
        session's ``updated_at``. An unknown session raises :class:`StoreError`.

        ``strict``: a record that differs from the stored one of its node (or from another of its node in
        ``records``) raises :class:`RecordConflict`, and nothing of this call is stored. ``status`` (one of
        :data:`~study.store.tables.STATUSES`): set the session's status in the same transaction, so the status
        can never disagree with the records that decided it (a declined consent)."""
        return await self._write(self._submit_op(session_id, records, protocol_hash, strict, status))

    def submit_sync(self, session_id: str, records: Sequence[RecordIn], *, protocol_hash: str,
                    strict: bool = False, status: str | None = None) -> list[int]:
        """:meth:`submit`, blocking."""
        return self._write_sync(self._submit_op(session_id, records, protocol_hash, strict, status))

    # ------------------------------------------------------------------------------------------- reading
    def _read(self, fn: Callable[[Connection], Any]) -> Any:
        try:
            with self.engine.connect() as conn:
                return fn(conn)
        except SQLAlchemyError as exc:
            raise self._error("read failed in the study store", exc) from exc

    def get_session_sync(self, session_id: str) -> SessionRow | None:
        """The session with this id, or None."""
        row = self._read(lambda c: c.execute(_WITH_PLAN.where(sessions.c.id == session_id)).first())
        return None if row is None else _session_row(row)

    async def get_session(self, session_id: str) -> SessionRow | None:
        """:meth:`get_session_sync` in a worker thread."""
        return await asyncio.to_thread(self.get_session_sync, session_id)

    def session_state_sync(self, session_id: str) -> SessionState | None:
        """The session's key hash and status (no plan, no JSON to decode), or None."""
        row = self._read(lambda c: c.execute(_STATE.where(sessions.c.id == session_id)).first())
        return None if row is None else _state_of(row)

    async def session_state(self, session_id: str) -> SessionState | None:
        """:meth:`session_state_sync` in a worker thread."""
        return await asyncio.to_thread(self.session_state_sync, session_id)

    def session_states_sync(self, session_ids: Sequence[str]) -> dict[str, SessionState]:
        """The key hash and status of many sessions at once (one query per 500 ids): id -> state, unknown ids
        absent. What a server process uses to refresh every session it serves without a read per request."""
        ids = list(dict.fromkeys(session_ids))
        chunks = [ids[i:i + 500] for i in range(0, len(ids), 500)]
        return self._read(lambda c: {row.id: _state_of(row) for chunk in chunks
                                     for row in c.execute(_STATE.where(sessions.c.id.in_(chunk)))})

    async def session_states(self, session_ids: Sequence[str]) -> dict[str, SessionState]:
        """:meth:`session_states_sync` in a worker thread."""
        return await asyncio.to_thread(self.session_states_sync, session_ids)

    def find_session_sync(self, study: str, protocol_hash: str, participant: str) -> SessionRow | None:
        """The session of (study, protocol hash, participant), or None."""
        row = self._read(lambda c: c.execute(_WITH_PLAN.where(
            sessions.c.study == study, sessions.c.protocol_hash == protocol_hash,
            sessions.c.participant == participant)).first())
        return None if row is None else _session_row(row)

    async def find_session(self, study: str, protocol_hash: str, participant: str) -> SessionRow | None:
        """:meth:`find_session_sync` in a worker thread."""
        return await asyncio.to_thread(self.find_session_sync, study, protocol_hash, participant)

    def recorded_nodes_sync(self, session_id: str) -> list[int]:
        """The node indices of the session's stored records, ascending."""
        return self._read(lambda c: list(c.execute(select(records.c.node_index).where(
            records.c.session_id == session_id).order_by(records.c.node_index)).scalars()))

    async def recorded_nodes(self, session_id: str) -> list[int]:
        """:meth:`recorded_nodes_sync` in a worker thread."""
        return await asyncio.to_thread(self.recorded_nodes_sync, session_id)

    def payloads_sync(self, session_id: str, node_indices: Sequence[int]) -> dict[int, dict]:
        """The stored payloads of some of the session's nodes: node index -> payload (decoded); nodes not stored
        are absent. What the server reads to learn how a gate (a consent) was answered."""
        wanted = sorted({int(i) for i in node_indices})
        if not wanted:
            return {}
        rows = self._read(lambda c: c.execute(select(records.c.node_index, records.c.payload).where(
            records.c.session_id == session_id, records.c.node_index.in_(wanted))).all())
        return {int(i): json.loads(payload) for i, payload in rows}

    async def payloads(self, session_id: str, node_indices: Sequence[int]) -> dict[int, dict]:
        """:meth:`payloads_sync` in a worker thread."""
        return await asyncio.to_thread(self.payloads_sync, session_id, node_indices)

    def condition_counts(self, study: str, protocol_hash: str) -> dict[str, int]:
        """Sessions per condition of a protocol, declined ones and tombstones excluded (conditions with none are
        absent)."""
        return self._read(lambda c: _condition_counts(c, study, protocol_hash))

    def summary(self, study: str | None = None, *, abandoned_after_s: float = 3600) -> list[dict]:
        """Progress per (study, protocol hash, condition), sorted by them.

        Each dict: ``study``, ``protocol_hash``, ``condition``, ``started`` (sessions), ``completed``,
        ``declined``, ``withdrawn``, ``deleted`` (tombstones: :mod:`study.store.control`), ``abandoned`` (active with
        no write for ``abandoned_after_s`` seconds), ``active`` (the other active ones; started = completed +
        declined + withdrawn + deleted + abandoned + active) and ``records`` (stored).
        """
        s = sessions
        cutoff = self.clock.time() - abandoned_after_s
        per_session = select(records.c.session_id, func.count().label("n")).group_by(records.c.session_id).subquery()
        stale = and_(s.c.status == "active", s.c.updated_at < cutoff)
        fresh = and_(s.c.status == "active", s.c.updated_at >= cutoff)

        def tally(condition):
            return func.sum(case((condition, 1), else_=0))

        query = (select(s.c.study, s.c.protocol_hash, s.c.condition, func.count().label("started"),
                        tally(s.c.status == "complete").label("completed"),
                        tally(s.c.status == "declined").label("declined"),
                        tally(s.c.status == "withdrawn").label("withdrawn"),
                        tally(s.c.status == "deleted").label("deleted"),
                        tally(stale).label("abandoned"), tally(fresh).label("active"),
                        func.coalesce(func.sum(per_session.c.n), 0).label("records"))
                 .select_from(s.outerjoin(per_session, per_session.c.session_id == s.c.id))
                 .group_by(s.c.study, s.c.protocol_hash, s.c.condition)
                 .order_by(s.c.study, s.c.protocol_hash, s.c.condition))
        if study is not None:
            query = query.where(s.c.study == study)
        counts = ("started", "completed", "declined", "withdrawn", "deleted", "abandoned", "active", "records")
        return [{"study": r.study, "protocol_hash": r.protocol_hash, "condition": r.condition,
                 **{name: int(getattr(r, name) or 0) for name in counts}}
                for r in self._read(lambda c: c.execute(query).all())]

    def iter_sessions(self, study: str | None = None) -> Iterator[SessionRow]:
        """Every session (of ``study``, if given), by creation time; streamed, for the export."""
        query = _WITH_PLAN.order_by(sessions.c.created_at, sessions.c.id)
        if study is not None:
            query = query.where(sessions.c.study == study)
        for row in self._stream(query):
            yield _session_row(row)

    def iter_records(self, session_id: str | None = None) -> Iterator[dict]:
        """Every record (of one session, if given) as a dict of the ``records`` columns, ``payload`` decoded,
        ordered by session id and node index; streamed, for the export."""
        query = select(records).order_by(records.c.session_id, records.c.node_index)
        if session_id is not None:
            query = query.where(records.c.session_id == session_id)
        for row in self._stream(query):
            out = row._asdict()
            out["payload"] = json.loads(out["payload"])
            yield out

    def _stream(self, query) -> Iterator:
        try:
            with self.engine.connect() as conn:
                yield from conn.execution_options(yield_per=1000).execute(query)
        except SQLAlchemyError as exc:
            raise self._error("read failed in the study store", exc) from exc


#: A session row with its plan (the plan lives in its own table; see :mod:`study.store.tables`).
_WITH_PLAN = select(sessions, plans.c.plan).select_from(sessions.join(plans, plans.c.session_id == sessions.c.id))
_STATE = select(sessions.c.id, sessions.c.key_hash, sessions.c.status, sessions.c.protocol_hash,
                sessions.c.n_expected)


def _state_of(row) -> SessionState:
    return SessionState(id=row.id, status=row.status, protocol_hash=row.protocol_hash, n_expected=int(row.n_expected),
                        key_hash=row.key_hash)


def _lock_key(study: str, protocol_hash: str) -> int:
    """The signed 64-bit PostgreSQL advisory-lock key of a protocol's condition assignment."""
    digest = hashlib.sha256(f"facsim-assign\0{study}\0{protocol_hash}".encode()).digest()
    return int.from_bytes(digest[:8], "big", signed=True)


def _condition_counts(conn: Connection, study: str, protocol_hash: str) -> dict[str, int]:
    rows = conn.execute(select(sessions.c.condition, func.count()).where(
        sessions.c.study == study, sessions.c.protocol_hash == protocol_hash,
        sessions.c.status.notin_(("declined", *ERASED)))
        .group_by(sessions.c.condition))
    return {condition: int(n) for condition, n in rows}


def _session_row(row) -> SessionRow:
    m = row if isinstance(row, dict) else row._mapping
    return SessionRow(id=m["id"], study=m["study"], protocol_hash=m["protocol_hash"], participant=m["participant"],
                      platform=m["platform"], params=json.loads(m["params"]), condition=m["condition"],
                      seed=int(m["seed"]), plan=json.loads(m["plan"]), n_expected=int(m["n_expected"]),
                      status=m["status"], client=json.loads(m["client"]), created_at=m["created_at"],
                      updated_at=m["updated_at"], completed_at=m["completed_at"], key_hash=m["key_hash"])
