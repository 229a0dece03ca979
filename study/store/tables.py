"""The tables of the study store: SQLAlchemy Core, portable between SQLite and PostgreSQL.

This module is the one place that names the store's tables and columns. Types are the portable ones (Text,
Integer, BigInteger, Float), so the same code runs on both back ends; JSON is stored as compact UTF-8 text
(``json.dumps`` with ``allow_nan=False``), times as float epoch seconds (``client_time``: the client's epoch
milliseconds, as the browser gives them).

``sessions``, one row per participant of a protocol:

==================  ==========  ================================================================================
column              type        meaning
==================  ==========  ================================================================================
``id``              text, PK    opaque session id (``secrets.token_urlsafe(16)``)
``key_hash``        text        SHA-256 (hex) of the session's write key; the key itself is never stored
``study``           text        study name
``protocol_hash``   text        SHA-256 of the canonical protocol the session's plan was made from
``participant``     text        the recruitment platform's participant id
``platform``        text        the recruitment platform (``prolific``, ``link``...)
``params``          text        JSON object: the platform's URL parameters
``condition``       text        the between-participants condition assigned
``seed``            bigint      the plan's randomisation seed (signed 64-bit), logged so the plan can be rebuilt
``plan``            text        JSON list: the full server-side plan, one dict per node
``n_expected``      integer     number of plan nodes whose ``record`` is true (records needed to complete)
``status``          text        ``active``, ``complete``, ``declined``, or a tombstone's ``withdrawn`` / ``deleted``
                                (:data:`STATUSES`; :mod:`study.store.control`)
``client``          text        JSON object: what the browser said about itself
``created_at``      float       epoch seconds
``updated_at``      float       epoch seconds of the last write to the session or its records
``completed_at``    float null  epoch seconds the session was set ``complete``
==================  ==========  ================================================================================

UNIQUE (``study``, ``protocol_hash``, ``participant``): a participant of a protocol has one session.

``records``, one row per recorded plan node, PRIMARY KEY (``session_id``, ``node_index``): a node is stored
once, and a resubmission changes nothing (the first write wins):

==================  ==========  ================================================================================
``session_id``      text, FK    ``sessions.id``
``node_index``      integer     index of the node in the session's plan
``kind``            text        the node's kind (``trial``, ``survey``...)
``phase``           text null   the node's phase (``practice``, ``main``...)
``payload``         text        JSON object: the client's data for the node
``client_time``     float null  the client's clock when it made the record, epoch milliseconds
``server_time``     float       epoch seconds when the server stored it
``protocol_hash``   text        the protocol the record was made under
==================  ==========  ================================================================================

``flags``, one row per plausibility flag a session has (:mod:`study.store.flags`), PRIMARY KEY
(``session_id``, ``flag``):

==================  ==========  ================================================================================
``session_id``      text, FK    ``sessions.id``
``flag``            text        the flag's name (:data:`stimuli.protocol.analysis.SESSION_FLAGS`)
``reason``          text        why, in words (the numbers and nodes that failed, the other session)
``created_at``      float       epoch seconds the flag was set (or its reason last changed)
==================  ==========  ================================================================================

``fingerprints``, one row per session whose browser said what it is, PRIMARY KEY ``session_id``, indexed on
(``study``, ``fingerprint``): ``fingerprint`` is the SHA-256 (hex) of the browser's user agent, screen size,
pixel ratio, time zone and language, as the session stored them in ``client``.

``meta``: ``key``/``value`` text; ``store_version`` is :data:`STORE_VERSION`; ``recruitment:<study>`` is the
study's recruitment state (``open``, ``paused``, ``closed``; :mod:`study.store.control`).

``audit``, one row per act of an experimenter or participant on the data (a withdrawal, a deletion, recruitment
paused, resumed or closed); it never holds the data erased (:mod:`study.store.control`):

==================  ==========  ================================================================================
``id``              integer PK  in the order written
``at``              float       epoch seconds
``action``          text        ``withdraw``, ``delete``, ``pause``, ``resume`` or ``close``
``actor``           text        ``participant``, ``dashboard`` or ``cli``
``origin``          text        the dashboard's client address or the CLI's user@host; empty for a participant
``study``           text        the study name
``session_id``      text null   the session erased (its tombstone keeps the id)
``records``         integer     the records erased (0 for recruitment changes)
==================  ==========  ================================================================================

The ``flags``, ``fingerprints`` and ``audit`` tables came after version 1's first layout; opening a store made before
them creates them (tables are created when missing), so the layout version stays 1.
"""

from __future__ import annotations

from sqlalchemy import (BigInteger, Column, Float, ForeignKey, Index, Integer, MetaData, PrimaryKeyConstraint,
                        Table, Text, UniqueConstraint)

__all__ = ["metadata", "sessions", "records", "flags", "fingerprints", "meta", "audit", "STATUSES", "ERASED",
           "STORE_VERSION"]

STORE_VERSION = 1
"""The layout version written to ``meta.store_version``; a store of another version is refused."""

STATUSES = ("active", "complete", "declined", "withdrawn", "deleted")
"""The values of ``sessions.status``."""

ERASED = ("withdrawn", "deleted")
"""The statuses of a tombstone: a session whose records, plan and platform id were erased
(:mod:`study.store.control`)."""

metadata = MetaData()

sessions = Table(
    "sessions", metadata,
    Column("id", Text, primary_key=True),
    Column("key_hash", Text, nullable=False),
    Column("study", Text, nullable=False),
    Column("protocol_hash", Text, nullable=False),
    Column("participant", Text, nullable=False),
    Column("platform", Text, nullable=False),
    Column("params", Text, nullable=False),
    Column("condition", Text, nullable=False),
    Column("seed", BigInteger, nullable=False),
    Column("n_expected", Integer, nullable=False),
    Column("status", Text, nullable=False),
    Column("client", Text, nullable=False),
    Column("created_at", Float, nullable=False),
    Column("updated_at", Float, nullable=False),
    Column("completed_at", Float, nullable=True),
    UniqueConstraint("study", "protocol_hash", "participant", name="sessions_participant_key"),
)

# The plan is written once and read once per server process and session; kept out of ``sessions`` so that the
# row every record submission touches (``updated_at``) stays a few hundred bytes, not the plan's size.
plans = Table(
    "plans", metadata,
    Column("session_id", Text, ForeignKey("sessions.id", name="plans_session_fkey"), primary_key=True),
    Column("plan", Text, nullable=False),
)

records = Table(
    "records", metadata,
    Column("session_id", Text, ForeignKey("sessions.id", name="records_session_fkey"), nullable=False),
    Column("node_index", Integer, nullable=False),
    Column("kind", Text, nullable=False),
    Column("phase", Text, nullable=True),
    Column("payload", Text, nullable=False),
    Column("client_time", Float, nullable=True),
    Column("server_time", Float, nullable=False),
    Column("protocol_hash", Text, nullable=False),
    PrimaryKeyConstraint("session_id", "node_index", name="records_pkey"),
)

flags = Table(
    "flags", metadata,
    Column("session_id", Text, ForeignKey("sessions.id", name="flags_session_fkey"), nullable=False),
    Column("flag", Text, nullable=False),
    Column("reason", Text, nullable=False),
    Column("created_at", Float, nullable=False),
    PrimaryKeyConstraint("session_id", "flag", name="flags_pkey"),
)

fingerprints = Table(
    "fingerprints", metadata,
    Column("session_id", Text, ForeignKey("sessions.id", name="fingerprints_session_fkey"), primary_key=True),
    Column("study", Text, nullable=False),
    Column("fingerprint", Text, nullable=False),
    Index("fingerprints_study_idx", "study", "fingerprint"),
)

meta = Table(
    "meta", metadata,
    Column("key", Text, primary_key=True),
    Column("value", Text, nullable=False),
)

audit = Table(
    "audit", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("at", Float, nullable=False),
    Column("action", Text, nullable=False),
    Column("actor", Text, nullable=False),
    Column("origin", Text, nullable=False),
    Column("study", Text, nullable=False),
    Column("session_id", Text, nullable=True),
    Column("records", Integer, nullable=False),
)
