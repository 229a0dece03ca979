"""The experimenter's controls of a running study, behind the token: each participant's progress (live), their
raw records, deleting one participant's data, and pausing, resuming or closing recruitment.

``GET  /experimenter/api/participants``                JSON: recruitment state, each session's progress, the audit log
``GET  /experimenter/participants/{id}/records.jsonl`` one session's raw records, one JSON object a line
``POST /experimenter/participants/{id}/delete``        delete one session's data (a confirmation page first)
``POST /experimenter/recruitment``                     ``action``: ``pause``, ``resume``, ``close`` (confirmed)

The dashboard (:mod:`study.server.experimenter`) shows :meth:`ExperimenterControls.section`, which
``/static/facsim/dashboard.js`` refreshes every few seconds from the JSON route. The forms are CSRF-safe: the
token's cookie is ``SameSite=Strict`` (a form posted from another site carries none), a cross-site
``Origin`` is refused, and a form posted with the cookie must carry the dashboard's form token (an HMAC of the
experimenter token's hash, which a page of another site cannot read); a script sending ``Authorization:
Bearer`` needs no form token, a browser never adds that header by itself. What a deletion does, and what the
audit log keeps, is :mod:`study.store.control`'s.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import html
import json
import re
import time
from urllib.parse import parse_qs, urlsplit

from starlette.requests import Request
from starlette.responses import RedirectResponse, Response, StreamingResponse

from ..store import StoreError
from ..store.control import (audit_log, erase_session, find_sessions, progress, recruitment, set_recruitment)
from .experimenter import _page

__all__ = ["ExperimenterControls"]

_SESSION = re.compile(r"^[A-Za-z0-9_-]{10,64}$")
#: An active session with no write for this long is shown as abandoned (as in the dashboard's summary).
ABANDONED_S = 3600
_ACTIONS = {"pause": "paused", "resume": "open", "close": "closed"}


def _json(data, status: int = 200) -> Response:
    return Response(json.dumps(data, separators=(",", ":")), status_code=status, media_type="application/json",
                    headers={"cache-control": "no-store"})


class ExperimenterControls:
    """The controls over one study (``state``: :class:`study.server.app.StudyState`), behind the token checks of
    ``pages`` (:class:`~study.server.experimenter.ExperimenterPages`)."""

    def __init__(self, state, pages):
        self.state = state
        self.pages = pages

    def routes(self) -> list:
        """The Starlette routes of the controls."""
        from starlette.routing import Route

        return [Route("/experimenter/api/participants", self.participants),
                Route("/experimenter/participants/{session}/records.jsonl", self.raw_records),
                Route("/experimenter/participants/{session}/delete", self.delete, methods=["POST"]),
                Route("/experimenter/recruitment", self.recruitment, methods=["POST"])]

    # -- the form token -------------------------------------------------------------------------------------------

    def form_token(self) -> str:
        """The dashboard forms' CSRF token: an HMAC of the experimenter token's hash."""
        return hmac.new(self.state.token_hash.encode(), b"facsim-dashboard-form", hashlib.sha256).hexdigest()[:32]

    def _hidden(self) -> str:
        return f'<input type="hidden" name="csrf" value="{self.form_token()}">'

    async def _form(self, request: Request) -> dict | Response:
        """The posted form's fields (first values), or the refusal: no token (401/429), a cross-site origin or a
        missing form token (403), not a urlencoded form (415)."""
        refused = self.pages.refusal(request)
        if refused is not None:
            return refused
        origin = request.headers.get("origin")
        hosts = {request.url.netloc, request.headers.get("x-forwarded-host", "")}  # behind a proxy: its host
        if request.headers.get("sec-fetch-site") == "cross-site" or (
                origin and origin != "null" and urlsplit(origin).netloc not in hosts):
            return _page("facsim: refused", "<p>Refused: this form was posted from another site.</p>", status=403)
        if request.headers.get("content-type", "").split(";")[0].strip() != "application/x-www-form-urlencoded":
            return _page("facsim: refused", "<p>Send the form as application/x-www-form-urlencoded.</p>", status=415)
        fields = {k: v[0] for k, v in parse_qs((await request.body()).decode("utf-8", "replace"),
                                                max_num_fields=10).items()}
        bearer = request.headers.get("authorization", "").lower().startswith("bearer ")
        if not bearer and not hmac.compare_digest(fields.get("csrf", ""), self.form_token()):
            return _page("facsim: refused", "<p>Refused: the form lacks the dashboard's form token. Reload the "
                         '<a href="/experimenter">dashboard</a> and try again.</p>', status=403)
        return fields

    @staticmethod
    def _origin(request: Request) -> str:
        return request.client.host if request.client else "unknown"

    # -- reading ---------------------------------------------------------------------------------------------------

    def _participants(self) -> dict:
        st = self.state
        rows = progress(st.store, st.protocol.name, st.protocol.hash)
        flags = {sid: sorted(found) for sid, found in st.store.flags_by_session(st.protocol.name).items()}
        now = time.time()
        out = []
        for r in rows:
            status = r["status"]
            if status == "active" and now - r["updated_at"] > ABANDONED_S:
                status = "abandoned"
            out.append({"id": r["id"], "participant": r["participant"], "condition": r["condition"],
                        "status": status, "records": int(r["records"]), "expected": int(r["n_expected"]),
                        "last_node": r["last_node"], "last_kind": r["last_kind"],
                        "since_last_s": round(now - r["updated_at"], 1),
                        "flags": flags.get(r["id"], [])})
        return {"study": st.protocol.name, "recruitment": recruitment(st.store, st.protocol.name),
                "participants": out,
                "audit": audit_log(st.store, st.protocol.name, limit=50), "time": now}

    async def participants(self, request: Request) -> Response:
        refused = self.pages.refusal(request)
        if refused is not None:
            return refused
        return _json(await asyncio.to_thread(self._participants))

    async def raw_records(self, request: Request) -> Response:
        refused = self.pages.refusal(request)
        if refused is not None:
            return refused
        sid = request.path_params["session"]
        store = self.state.store
        row = await store.get_session(sid) if _SESSION.match(sid) else None
        if row is None or row.study != self.state.protocol.name:
            return _json({"error": f"no session {sid!r} in study {self.state.protocol.name!r}"}, 404)
        lines = await asyncio.to_thread(lambda: [json.dumps(r, sort_keys=True) + "\n"
                                                 for r in store.iter_records(sid)])
        return StreamingResponse(iter(lines), media_type="application/x-ndjson",
                                 headers={"cache-control": "no-store",
                                          "content-disposition": f'inline; filename="{sid}.jsonl"'})

    # -- changing ----------------------------------------------------------------------------------------------------

    async def delete(self, request: Request) -> Response:
        fields = await self._form(request)
        if isinstance(fields, Response):
            return fields
        st = self.state
        sid = request.path_params["session"]
        try:
            found = [s for s in await asyncio.to_thread(find_sessions, st.store, sid, st.protocol.name)
                     if s["id"] == sid] if _SESSION.match(sid) else []
        except StoreError:
            found = []
        if not found:
            return _page("facsim: no such participant", f"<p>No session {html.escape(sid)} in study "
                         f"{html.escape(st.protocol.name)}; nothing was changed.</p>"
                         '<p><a href="/experimenter">Back to the dashboard</a></p>', status=404)
        s = found[0]
        if fields.get("confirm") != "yes":
            body = (f"<h1>Delete this participant's data?</h1><p>Session <code>{html.escape(sid)}</code>, "
                    f"participant <code>{html.escape(s['participant'])}</code>, status {html.escape(s['status'])}, "
                    f"{int(s['records'])} records.</p><p>Their records, plan and platform id are deleted for good "
                    "(also from every later export); a tombstone (the session id, when, \"deleted\") and an audit "
                    f"entry stay.</p><form method=\"post\" action=\"/experimenter/participants/{html.escape(sid)}/"
                    f"delete\">{self._hidden()}<input type=\"hidden\" name=\"confirm\" value=\"yes\">"
                    '<button type="submit" id="facsim-confirm-delete">Delete for good</button> '
                    '<a href="/experimenter">Cancel</a></form>')
            return _page("facsim: delete a participant's data", body)
        erased = await erase_session(st.store, sid, status="deleted", actor="dashboard", origin=self._origin(request))
        what = ("was erased already (a tombstone); nothing was changed" if erased.already else
                f"is deleted: {erased.records} records erased; the audit log has the entry")
        return _page("facsim: deleted", f"<p>Session <code>{html.escape(sid)}</code> {what}.</p>"
                     '<p><a href="/experimenter">Back to the dashboard</a></p>')

    async def recruitment(self, request: Request) -> Response:
        fields = await self._form(request)
        if isinstance(fields, Response):
            return fields
        st = self.state
        action = fields.get("action", "")
        if action not in _ACTIONS:
            return _page("facsim: refused", f"<p>Unknown action {html.escape(action)!r}; valid: pause, resume, "
                         "close.</p>", status=400)
        if action == "close" and fields.get("confirm") != "yes":
            body = ("<h1>Close the study?</h1><p>No new participant can ever start it again (a closed study "
                    "stays closed, even after a restart). Participants who have started can finish.</p>"
                    f'<form method="post" action="/experimenter/recruitment">{self._hidden()}'
                    '<input type="hidden" name="action" value="close"><input type="hidden" name="confirm" '
                    'value="yes"><button type="submit" id="facsim-confirm-close">Close for good</button> '
                    '<a href="/experimenter">Cancel</a></form>')
            return _page("facsim: close the study", body)
        try:
            await asyncio.to_thread(set_recruitment, st.store, st.protocol.name, _ACTIONS[action],
                                    actor="dashboard", origin=self._origin(request))
        except StoreError as exc:
            return _page("facsim: refused", f"<p>{html.escape(str(exc))}.</p>"
                         '<p><a href="/experimenter">Back to the dashboard</a></p>', status=409)
        return RedirectResponse("/experimenter", status_code=303)

    # -- the dashboard's section -----------------------------------------------------------------------------------

    async def section(self, request: Request) -> str:
        """The dashboard's recruitment controls, participants table and audit log (HTML), first drawn here and
        then kept fresh by ``dashboard.js``."""
        data = await asyncio.to_thread(self._participants)
        state = data["recruitment"]
        words = {"open": "open: new participants can start",
                 "paused": "paused: new participants see a \"paused\" page; started ones can finish",
                 "closed": "closed: no new participant can ever start; started ones can finish"}
        buttons = ""
        if state != "closed":
            other = "resume" if state == "paused" else "pause"
            buttons = "".join(
                f'<form method="post" action="/experimenter/recruitment" class="facsim-inline">{self._hidden()}'
                f'<input type="hidden" name="action" value="{a}"><button type="submit" id="facsim-{a}">'
                f"{a.capitalize()} recruitment</button></form> " for a in (other, "close"))
        rows = "".join(_participant_row(p, self._hidden()) for p in data["participants"])
        audit = "".join(_audit_row(a) for a in data["audit"]) or '<tr><td colspan="6">none yet</td></tr>'
        return (f'<h2>Recruitment</h2><p>Recruitment is <b id="facsim-recruitment">{html.escape(words[state])}</b>'
                f"</p><p>{buttons}</p>"
                f'<h2>Participants</h2><p class="muted">Live: updated every 5 s. Raw records: a session\'s '
                "records.jsonl.</p>"
                f'<table id="facsim-participants" data-csrf="{self.form_token()}"><thead><tr><th>session</th>'
                "<th>participant</th><th>condition</th><th>status</th><th>records</th><th>last node</th>"
                f"<th>since last record</th><th>flags</th><th></th></tr></thead><tbody>{rows}</tbody>"
                "</table><h2>Audit log</h2><p class=\"muted\">Withdrawals, deletions and recruitment changes (it "
                "never holds the data erased).</p><table id=\"facsim-audit\"><thead><tr><th>when (UTC)</th>"
                "<th>action</th><th>by</th><th>from</th><th>session</th><th>records</th></tr></thead>"
                f"<tbody>{audit}</tbody></table>"
                '<script type="module" src="/static/facsim/dashboard.js"></script>')


def _ago(seconds: float) -> str:
    s = int(seconds)
    return f"{s} s" if s < 120 else f"{s // 60} min" if s < 7200 else f"{s // 3600} h"


def _participant_row(p: dict, hidden: str) -> str:
    sid = html.escape(p["id"])
    last = "" if p["last_node"] is None else f"{int(p['last_node'])} ({html.escape(str(p['last_kind']))})"
    flags = html.escape(", ".join(p["flags"])) or "none"
    erased = p["status"] in ("withdrawn", "deleted")
    delete = ("" if erased else
              f'<form method="post" action="/experimenter/participants/{sid}/delete" class="facsim-inline">'
              f'{hidden}<button type="submit">Delete&hellip;</button></form>')
    raw = "" if erased else f' <a href="/experimenter/participants/{sid}/records.jsonl">records</a>'
    return (f'<tr data-session="{sid}"><td><code>{sid[:10]}</code>{raw}</td><td>{html.escape(p["participant"])}'
            f"</td><td>{html.escape(p['condition'])}</td><td>{html.escape(p['status'])}</td>"
            f"<td>{p['records']} / {p['expected']}</td><td>{last}</td><td>{_ago(p['since_last_s'])}</td>"
            f"<td>{flags}</td><td>{delete}</td></tr>")


def _audit_row(a: dict) -> str:
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(a["at"]))
    return (f"<tr><td>{when}</td><td>{html.escape(a['action'])}</td><td>{html.escape(a['actor'])}</td>"
            f"<td>{html.escape(a['origin'])}</td><td><code>{html.escape(a['session_id'] or '')}</code></td>"
            f"<td>{int(a['records'])}</td></tr>")
