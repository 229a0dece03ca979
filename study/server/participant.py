"""The participant API: where a browser gets its plan and where a click becomes a stored row.

``GET  /api/study``                       what the client needs before a session (title, platform, parameters)
``POST /api/sessions``                    open or resume the session of a study link's participant
``POST /api/sessions/{id}/records``       store records (``X-Write-Key``); answered once they are durable
``POST /api/sessions/{id}/complete``      the completion code / redirect, once every expected record is stored
``POST /api/sessions/{id}/withdraw``      the participant withdraws: records erased (:mod:`study.server.withdraw`)

A withdrawn or deleted session (a tombstone, :mod:`study.store.control`) answers every later request with 410
(``{"error": "withdrawn"}``); a new participant arriving while recruitment is paused or closed gets 503
(``{"error": "paused"}`` or ``"closed"``), while a started session goes on to its end.

A process caches each session it serves (the plan, decoded once; the key hash and status, trusted for
``CACHE_S``). While the app runs, :meth:`ParticipantAPI.keep_fresh` re-reads the key hash and status of every
session in use in one query every ``CACHE_S / 2``, so a request never waits for that read; a session the
refresher has not reached in time is read by the request itself. Those intervals are measured on the API's
``clock`` (:mod:`study.clock`).

Several processes may serve one database (``facsim serve --workers N``, or several hosts): each caches only what
never changes (the plan, how a stored gate was answered) or re-reads it (a key rotated through another process
stops working here within ``CACHE_S``); the completion reads the status and the stored records from the
database. The ``remaining`` of a records reply counts the records this process saw since it opened the session
(another process's are not in it): a hint, never what decides the completion.

Every body is validated whole before anything is stored (:mod:`study.server.bodies`); a record is accepted
only for a node of the session's plan that records, with data of that node's kind that fits the node. Writes
are idempotent on (session, node index): a resent record is acknowledged and not stored twice, and a resent
record whose data differs from the stored one is refused (409 naming the node), so a duplicate never changes
what is stored nor the session's status.

Records follow the plan's gates (:mod:`study.plan.nodes`: the consent, the browser check): a record of a node is
accepted only when every gate before it is stored, or comes earlier in the same request, with a value that
lets the participant through; otherwise the request is refused (409 naming the node) and nothing of it is
stored. How a gate was answered never changes once stored, so each process caches it. The session's status
follows what is stored: a declining consent is stored and sets ``declined`` in one transaction.

A session's timing is checked when it completes (:mod:`study.server.plausibility`), and its browser's
fingerprint when it opens and again when it completes (:meth:`study.store.flags.FlagStore.note_fingerprint`;
not on platform ``lab``, whose participants share the lab's computers). What they find is stored as the
session's flags; with the protocol's ``[study] code_when_flagged = false`` a flagged session gets no code:
its answer says ``review``, everything it sent is kept, and the experimenter decides.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import logging
import re
import secrets
from typing import Any
from urllib.parse import quote

from pydantic import ValidationError
from starlette.requests import Request
from starlette.responses import Response

from stimuli.protocol.presentation import PLATFORM_PARAMETERS

from ..clock import SYSTEM, Clock
from ..store import ERASED, RecordConflict, StoreError
from ..store.control import recruitment
from .bodies import RECORD_MODELS, NodeSpec, RecordsBody, SessionBody, check_against_node
from .plausibility import CHECKED, check_session

__all__ = ["ParticipantAPI", "PROLIFIC_REDIRECT", "REVIEW_MESSAGE", "gone"]

PROLIFIC_REDIRECT = "https://app.prolific.com/submissions/complete?cc={code}"
_PARTICIPANT = re.compile(r"^[A-Za-z0-9_.:@-]{1,64}$")
_SESSION = re.compile(r"^[A-Za-z0-9_-]{10,64}$")
#: How long a process trusts its cached key hash and status of a session before reading them again (the plan
#: is read once: it never changes).
CACHE_S = 2.0
#: Sessions used within this many seconds are kept fresh by :meth:`ParticipantAPI.keep_fresh`; others are read
#: again by their next request.
ACTIVE_S = 60.0
log = logging.getLogger("facsim.study")
#: What a flagged session is told instead of its code when the protocol withholds it (``code_when_flagged``).
REVIEW_MESSAGE = ("Your answers are saved. The researcher reviews your session before confirming it; you may "
                  "close this page.")
#: The platforms whose participants share computers: their browsers' fingerprints say nothing.
_SHARED_COMPUTERS = ("lab",)


def _json(data: Any, status: int = 200) -> Response:
    return Response(json.dumps(data, separators=(",", ":")), status_code=status, media_type="application/json",
                    headers={"cache-control": "no-store"})


def _error(status: int, message: str, **extra) -> Response:
    return _json({"error": message, **extra}, status)


def gone(status: str = "withdrawn") -> Response:
    """The 410 of every request of a tombstone (a withdrawn or deleted session)."""
    what = "you withdrew from this study" if status == "withdrawn" else "the researcher deleted this session"
    return _json({"error": "withdrawn", "status": status,
                  "message": f"This session has ended: {what}, and its answers were deleted."}, 410)


_CLOSED = {"paused": "This study is not taking new participants at the moment. Please try again later.",
           "closed": "This study is closed: it takes no new participants. Thank you for your interest."}


def _validation_message(exc: ValidationError, prefix: str = "") -> str:
    parts = []
    for err in exc.errors()[:5]:
        where = ".".join(str(p) for p in err["loc"])
        parts.append(f"{prefix}{where}: {err['msg']}" if where else f"{prefix}{err['msg']}")
    more = len(exc.errors()) - 5
    return "; ".join(parts) + (f" (and {more} more)" if more > 0 else "")


class _Cached:
    """A session as one server process keeps it: the row without its plan, the plan as :class:`NodeSpec`
    tuples (what checking a record needs), when to re-read the key and status, the nodes known stored, when it
    was last used. Every change of ``row`` assigns a new row (rows are frozen), which is how a refresh knows that
    a request changed the session while it was reading."""

    __slots__ = ("row", "specs", "until", "recorded", "used", "gates", "gate_specs")

    def __init__(self, row, recorded: set[int] | None, now: float):
        self.specs = tuple(NodeSpec.of(node) for node in row.plan)
        self.gate_specs = tuple(spec for spec in self.specs if spec.gate is not None)
        self.gates: dict[int, bool] = {}  # gate node -> whether its stored record lets the participant through
        self.row = dataclasses.replace(row, plan=[])
        self.used, self.until = now, now + CACHE_S
        self.recorded = recorded

    def take(self, state, read_at: float) -> None:
        """The key hash and status read (a :class:`~study.store.SessionState`) at ``read_at``, trusted for
        ``CACHE_S`` from then."""
        self.row = dataclasses.replace(self.row, key_hash=state.key_hash, status=state.status)
        self.until = read_at + CACHE_S


class ParticipantAPI:
    """The participant endpoints over one study (``state``: :class:`study.server.app.StudyState`); ``clock``
    times the session cache (:data:`study.clock.SYSTEM`)."""

    def __init__(self, state, clock: Clock = SYSTEM):
        self.state = state
        self.clock = clock
        self._cache: dict[str, _Cached] = {}
        self._refresh_failed_at = None

    # -- the cache's refresher ------------------------------------------------------------------------------------

    async def keep_fresh(self) -> None:
        """Run for the app's lifetime (its lifespan starts it): every ``CACHE_S / 2`` seconds, :meth:`refresh`.
        Without it every session's next request after ``CACHE_S`` re-reads its key and status itself; with
        hundreds of participants those reads come in bursts that delay every request (``bench/README.md``
        has the figures)."""
        while True:
            await self.clock.sleep(CACHE_S / 2)
            try:
                await self.refresh()
            except Exception as exc:  # noqa: BLE001 - the store is down: requests read (and report) themselves
                now = self.clock.monotonic()
                if self._refresh_failed_at is None or now - self._refresh_failed_at > 60:
                    log.warning("could not refresh the cached sessions (%s); requests read them themselves", exc)
                self._refresh_failed_at = now
            else:
                self._refresh_failed_at = None

    async def refresh(self) -> int:
        """Re-read, in one query, the key hash and status of every cached session used in the last ``ACTIVE_S``
        seconds, and trust them for ``CACHE_S`` from the moment the read began. A session that a request changed
        meanwhile keeps the request's row; a session gone from the store (or now of another protocol) leaves the
        cache. Returns the number of sessions refreshed."""
        began = self.clock.monotonic()
        seen = {sid: (entry, entry.row) for sid, entry in self._cache.items() if began - entry.used < ACTIVE_S}
        if not seen:
            return 0
        states = await self.state.store.session_states(list(seen))
        fresh = 0
        for sid, (entry, row) in seen.items():
            if self._cache.get(sid) is not entry or entry.row is not row:
                continue  # replaced or changed by a request while the read ran: that is newer
            state = states.get(sid)
            if state is None or state.protocol_hash != self.state.protocol.hash:
                del self._cache[sid]
                continue
            entry.take(state, began)
            fresh += 1
        return fresh

    # -- sessions -------------------------------------------------------------------------------------------------

    async def study(self, request: Request) -> Response:
        st = self.state
        platform = st.protocol.model.recruitment.platform
        params = PLATFORM_PARAMETERS[platform]
        return _json({"study": st.protocol.name, "title": st.protocol.model.study.title or st.protocol.name,
                      "platform": platform, "participant_param": params[0], "params": list(params)})

    async def open_session(self, request: Request) -> Response:
        st = self.state
        body = await self._body(request, SessionBody)
        if isinstance(body, Response):
            return body
        platform = st.protocol.model.recruitment.platform
        names = PLATFORM_PARAMETERS[platform]
        participant = body.params.get(names[0], "").strip()
        if not participant:
            return _error(400, f"the study link lacks the participant parameter {names[0]!r} (platform {platform})")
        if not _PARTICIPANT.match(participant):
            return _error(400, f"parameter {names[0]!r} must be 1-64 letters, digits or . _ - : @")
        params = {k: v for k, v in body.params.items() if k in names}
        key = None
        row = None
        if body.resume is not None:
            row = await st.store.get_session(body.resume.session) if _SESSION.match(body.resume.session) else None
            if row is not None and row.status in ERASED and row.key_ok(body.resume.key):
                return gone(row.status)  # the browser that withdrew: it does not start again
            if row is not None and row.key_ok(body.resume.key) and row.participant == participant \
                    and row.protocol_hash == st.protocol.hash:
                key = body.resume.key
            else:
                row = None
        if row is None:
            state = await asyncio.to_thread(recruitment, st.store, st.protocol.name)

            def choose(counts):  # only a new participant is chosen for: a started session goes on when paused
                return st.choose(counts) if state == "open" else None

            row, key, created = await st.store.open_session(
                study=st.protocol.name, protocol_hash=st.protocol.hash, participant=participant, platform=platform,
                params=params, client=body.client.model_dump(), choose=choose)
            if row is None and state != "open":
                return _json({"error": state, "message": _CLOSED[state]}, 503)
            if row is None:
                return _json({"error": "full", "message": "This study has all the participants it needs. Thank "
                                                          "you for your interest."}, 503)
            if not created:  # the same participant from another browser or device: a new key, the old one stops
                key = await st.store.rotate_key(row.id)
                row = await st.store.get_session(row.id)
            else:
                await self._note_fingerprint(row)
        recorded = await st.store.recorded_nodes(row.id)
        self._cache[row.id] = _Cached(row, set(recorded), self.clock.monotonic())
        return _json({"session": row.id, "key": key, "status": row.status, "title": st.title,
                      "nodes": st.public_nodes(row), "recorded": recorded})

    # -- records --------------------------------------------------------------------------------------------------

    async def records(self, request: Request) -> Response:
        st = self.state
        got = await self._session(request)
        if isinstance(got, Response):
            return got
        entry = got
        row = entry.row
        body = await self._body(request, RecordsBody)
        if isinstance(body, Response):
            return body
        specs = entry.specs
        ins = []
        for i, rec in enumerate(body.records):
            if rec.node >= len(specs):
                return _error(422, f"records[{i}].node: the plan has no node {rec.node} (it has {len(specs)})")
            node = specs[rec.node]
            if not node.record:
                return _error(422, f"records[{i}].node: node {rec.node} ({node.kind}) takes no record")
            model = RECORD_MODELS[node.kind]
            try:
                data = model.model_validate(rec.data)
            except ValidationError as exc:
                return _error(422, _validation_message(exc, f"records[{i}].data."))
            why = check_against_node(data, node)
            if why is not None:
                return _error(422, f"records[{i}].data: {why}")
            ins.append(st.record_in(node, data.model_dump(), rec.client_time))
        refusal = await self._gate_refusal(entry, ins)
        if refusal is not None:
            return refusal
        declines = any(specs[r.node_index].kind == "consent" and r.payload.get("consent") is not True for r in ins)
        status = "declined" if declines and row.status == "active" else None
        try:
            stored = await st.store.submit(row.id, ins, protocol_hash=row.protocol_hash, strict=True, status=status)
        except RecordConflict as exc:
            return _error(409, f"node {exc.node} {exc.why}: a node is answered once", node=exc.node)
        except StoreError:  # a tombstone is not written to: erased since this process last read its status
            state = await st.store.session_state(row.id)
            if state is None or state.status not in ERASED:
                raise
            entry.take(state, self.clock.monotonic())
            return gone(state.status)
        for r in ins:  # stored now, and for good
            gate = specs[r.node_index].gate
            if gate is not None:
                entry.gates.setdefault(r.node_index, r.payload.get(gate) is True)
        if status is not None:
            entry.row = row = dataclasses.replace(row, status=status)
        if entry.recorded is not None:
            entry.recorded.update(stored)
            remaining = row.n_expected - len(entry.recorded)
        else:
            remaining = None
        return _json({"stored": stored, "remaining": remaining})

    async def _gate_refusal(self, entry: _Cached, ins: list) -> Response | None:
        """The 409 for the first record that comes after a gate not passed (not stored and not earlier in this
        request, or answered with its field not true), or ``None``. Gates this process has not seen stored
        are read from the store, once: a stored record never changes."""
        specs = entry.specs
        last = max(r.node_index for r in ins)
        gates = [g for g in entry.gate_specs if g.index < last]
        if not gates:
            return None
        sent: dict[int, dict] = {}
        for r in ins:
            sent.setdefault(r.node_index, r.payload)
        unread = [g.index for g in gates if g.index not in entry.gates and g.index not in sent]
        if unread:
            for index, payload in (await self.state.store.payloads(entry.row.id, unread)).items():
                entry.gates[index] = payload.get(specs[index].gate) is True
        for r in sorted(ins, key=lambda r: r.node_index):
            for g in gates:
                if g.index >= r.node_index:
                    break
                if g.index in entry.gates:
                    passed = entry.gates[g.index]
                elif g.index in sent:
                    passed = sent[g.index].get(g.gate) is True
                else:
                    return _error(409, f"node {r.node_index} comes after node {g.index} ({g.kind}), which is not "
                                       "stored yet: send it first", node=r.node_index)
                if not passed:
                    why = ("this participant declined consent" if g.kind == "consent" else
                           f"node {g.index} ({g.kind}) was answered with {g.gate} false")
                    return _error(409, f"{why}: nothing after node {g.index} is stored (node {r.node_index} was "
                                       "sent)", node=r.node_index)
        return None

    async def complete(self, request: Request) -> Response:
        st = self.state
        got = await self._session(request, fresh=True)
        if isinstance(got, Response):
            return got
        row = got.row
        if row.status == "declined":
            return _error(409, "declined", missing=[])
        recorded = set(await st.store.recorded_nodes(row.id))
        missing = [n.index for n in got.specs if n.record and n.index not in recorded]
        if missing:
            return _json({"error": "records missing", "missing": missing}, 409)
        if row.status != "complete":
            row = await self._check_and_complete(row.id)
            if row is None:
                return _error(404, "no such session")
            got.row = row
        if not st.protocol.model.study.code_when_flagged and await st.store.session_flags(row.id):
            return _json({"complete": True, "review": True, "code": "", "redirect": "", "message": REVIEW_MESSAGE})
        return _json({"complete": True, "code": st.completion_code, "redirect": st.redirect_for(row)})

    async def _check_and_complete(self, session_id: str):
        """Check the session's timing and fingerprint (module docstring), then set it ``complete`` with what the
        checks found, in one transaction; returns the completed row (None for a session no longer stored)."""
        store = self.state.store
        session = await store.get_session(session_id)
        if session is None:  # gone since the request began
            return None
        recs = await asyncio.to_thread(lambda: list(store.iter_records(session_id)))
        found = check_session(session.plan, recs, created_at=session.created_at, completed_at=store.clock.time())
        await self._note_fingerprint(session)
        if found:
            log.info("session %s is flagged: %s", session_id, ", ".join(found))
        return await store.complete_checked(session_id, found, CHECKED)

    async def _note_fingerprint(self, row) -> None:
        if self.state.protocol.model.recruitment.platform in _SHARED_COMPUTERS:
            return
        try:
            await self.state.store.note_fingerprint(row)
        except Exception as exc:  # noqa: BLE001 - the session goes on; its completion notes it again
            log.warning("could not note the browser fingerprint of session %s (%s)", row.id, exc)

    # -- helpers --------------------------------------------------------------------------------------------------

    async def _body(self, request: Request, model):
        if request.headers.get("content-type", "").split(";")[0].strip() != "application/json":
            return _error(415, "send the body as application/json")
        raw = await request.body()
        try:
            data = json.loads(raw)
        except (ValueError, UnicodeDecodeError):
            return _error(400, "the body is not valid JSON")
        try:
            return model.model_validate(data)
        except ValidationError as exc:
            return _error(422, _validation_message(exc))

    async def _session(self, request: Request, fresh: bool = False, erased_ok: bool = False):
        sid = request.path_params["session"]
        key = request.headers.get("x-write-key", "")
        if not _SESSION.match(sid):
            return _error(404, "no such session")
        entry = self._cache.get(sid)
        now = self.clock.monotonic()
        if entry is None:  # the plan never changes: read (and decode) it once per process
            row = await self.state.store.get_session(sid)
            if row is None or row.protocol_hash != self.state.protocol.hash:
                return _error(404, "no such session")
            entry = _Cached(row, None, now)
            if len(self._cache) > 100_000:
                self._cache.clear()
            self._cache[sid] = entry
        elif fresh or entry.until < now:  # the key (rotated on another device) and the status may
            state = await self.state.store.session_state(sid)
            if state is None:
                self._cache.pop(sid, None)
                return _error(404, "no such session")
            entry.take(state, now)
        entry.used = now
        if not key or not entry.row.key_ok(key):
            return _error(403, "wrong write key for this session")
        if entry.row.status in ERASED and not erased_ok:
            return gone(entry.row.status)
        return entry


def fill_redirect(template: str, code: str, participant: str, params: dict) -> str:
    """``template`` with ``{code}``, ``{participant}`` and the platform parameters filled in (URL-quoted)."""
    values = {"code": code, "participant": participant, **params}

    def sub(match: re.Match) -> str:
        return quote(str(values.get(match.group(1), "")), safe="")

    return re.sub(r"\{([A-Za-z_]+)\}", sub, template)


def new_session_seed() -> int:
    """A fresh randomisation seed for a participant's plan (63 bits; logged with the session)."""
    return secrets.randbits(63)
