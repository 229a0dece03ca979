"""The experimenter's pages, behind the token: the dashboard (participants started, completed, declined and
abandoned per condition; live record counts; the flagged sessions with their reasons; export links) and the
exports themselves.

The token is given as ``Authorization: Bearer TOKEN`` (scripts) or typed once into the login form, which sets
an HttpOnly, SameSite=Strict cookie scoped to ``/experimenter``. Without it every page here answers 401. A
token is compared in constant time (as SHA-256 digests); an address that sends wrong tokens again and again
waits between tries (429 with ``Retry-After``; :mod:`study.server.logins`).
"""

from __future__ import annotations

import asyncio
import html
import json
import time
from urllib.parse import parse_qs

from starlette.requests import Request
from starlette.responses import HTMLResponse, RedirectResponse, Response, StreamingResponse

from ..clock import SYSTEM, Clock
from ..security import token_matches
from .logins import LoginLimiter

__all__ = ["ExperimenterPages", "COOKIE"]

COOKIE = "facsim_token"
_STYLE = ("body{font:15px/1.45 system-ui,sans-serif;margin:2rem auto;max-width:60rem;color:#222;background:#f4f4f4}"
          "table{border-collapse:collapse;background:#fff}td,th{border:1px solid #ccc;padding:.35rem .7rem;"
          "text-align:right}th{background:#e8e8e8}td:first-child,th:first-child{text-align:left}"
          "a{color:#0b5cad}.muted{color:#666}input{font:inherit;padding:.3rem}button{font:inherit;padding:.3rem .8rem}"
          ".facsim-inline{display:inline;margin:0}")


def _page(title: str, body: str, status: int = 200, refresh: int | None = None) -> HTMLResponse:
    meta = f'<meta http-equiv="refresh" content="{refresh}">' if refresh else ""
    return HTMLResponse(f'<!doctype html><html lang="en"><head><meta charset="utf-8">{meta}<title>'
                        f'{html.escape(title)}</title><link rel="icon" href="data:,">'
                        '<link rel="stylesheet" href="/experimenter/style.css">'
                        f'</head><body>{body}</body></html>', status_code=status,
                        headers={"cache-control": "no-store"})


class ExperimenterPages:
    """The experimenter's pages over one study (``state``: :class:`study.server.app.StudyState`); ``clock``
    times the waits of :class:`~study.server.logins.LoginLimiter`."""

    def __init__(self, state, clock: Clock = SYSTEM):
        self.state = state
        self.limiter = LoginLimiter(clock)
        #: more of the dashboard: async ``section(request) -> html`` each (the controls of
        #: :mod:`study.server.controls`), drawn after the summary
        self.sections: list = []

    def _check(self, request: Request, token: str | None) -> Response | None:
        """``None`` when ``token`` is the experimenter token, else the answer: 429 while the address waits
        (the token is then not even compared), 401 otherwise. A wrong token counts against the address."""
        if not token:
            return self._denied(request)
        address = request.client.host if request.client else "unknown"
        if self.limiter.wait(address) > 0:
            return self._held(request, address)
        if token_matches(token, self.state.token_hash):
            self.limiter.succeeded(address)
            return None
        self.limiter.failed(address)
        return self._denied(request)

    def refusal(self, request: Request) -> Response | None:
        """``None`` for a request that carries the token, else the 401 (the login form for a browser) or 429."""
        auth = request.headers.get("authorization", "")
        token = auth[7:] if auth.lower().startswith("bearer ") else request.cookies.get(COOKIE)
        return self._check(request, token)

    def _denied(self, request: Request) -> Response:
        if "text/html" in request.headers.get("accept", ""):
            return _page("facsim: experimenter login", _login_form(request.url.path), status=401)
        return Response('{"error":"the experimenter token is required"}', status_code=401,
                        media_type="application/json", headers={"www-authenticate": "Bearer"})

    def _held(self, request: Request, address: str, form: bool = False) -> Response:
        wait = self.limiter.retry_after(address)
        message = f"too many wrong tokens from this address: try again in {wait} s"
        if form or "text/html" in request.headers.get("accept", ""):
            response = _page("facsim: experimenter login", f"<p>{html.escape(message.capitalize())}.</p>"
                             + _login_form(request.url.path), status=429)
        else:
            response = Response(json.dumps({"error": message}), status_code=429, media_type="application/json",
                                headers={"cache-control": "no-store"})
        response.headers["retry-after"] = str(wait)
        return response

    async def css(self, request: Request) -> Response:
        return Response(_STYLE, media_type="text/css")

    async def login(self, request: Request) -> Response:
        # a urlencoded one-field form: parsed here rather than through python-multipart
        if request.headers.get("content-type", "").split(";")[0].strip() != "application/x-www-form-urlencoded":
            return _page("facsim: experimenter login", _login_form(), status=415)
        fields = parse_qs((await request.body()).decode("utf-8", "replace"), max_num_fields=5)
        token = (fields.get("token") or [""])[0]
        back = _return_path((fields.get("next") or [""])[0])
        refused = self._check(request, token)
        if refused is not None and refused.status_code == 429:
            return self._held(request, request.client.host if request.client else "unknown", form=True)
        if refused is not None:
            return _page("facsim: experimenter login", "<p>Wrong token.</p>" + _login_form(back), status=401)
        response = RedirectResponse(back, status_code=303)
        response.set_cookie(COOKIE, token, httponly=True, samesite="strict", path="/experimenter",
                            secure=request.url.scheme == "https")
        return response

    async def summary(self, request: Request) -> Response:
        refused = self.refusal(request)
        if refused is not None:
            return refused
        rows = await asyncio.to_thread(self.state.store.summary, self.state.protocol.name)
        return Response(json.dumps({"study": self.state.protocol.name, "protocol_hash": self.state.protocol.hash,
                                    "conditions": rows, "time": time.time()}),
                        media_type="application/json", headers={"cache-control": "no-store"})

    async def dashboard(self, request: Request) -> Response:
        refused = self.refusal(request)
        if refused is not None:
            return refused
        st = self.state
        rows = await asyncio.to_thread(st.store.summary, st.protocol.name)
        mine = [r for r in rows if r.get("protocol_hash") == st.protocol.hash]
        others = [r for r in rows if r.get("protocol_hash") != st.protocol.hash]
        cols = ("started", "active", "completed", "declined", "withdrawn", "deleted", "abandoned", "records")
        head = "".join(f"<th>{c}</th>" for c in ("condition",) + cols)
        known = {r["condition"] for r in mine}
        body_rows = [r for r in mine] + [dict(condition=c, **{k: 0 for k in cols}) for c in st.conditions
                                         if c not in known]
        trs = "".join("<tr>" + f"<td>{html.escape(str(r['condition']))}</td>" +
                      "".join(f"<td>{int(r.get(c, 0))}</td>" for c in cols) + "</tr>" for r in body_rows)
        total = {c: sum(int(r.get(c, 0)) for r in body_rows) for c in cols}
        trs += "<tr><th>all</th>" + "".join(f"<th>{total[c]}</th>" for c in cols) + "</tr>"
        target = st.protocol.model.recruitment.target
        other = (f'<p class="muted">The database also holds {sum(int(r["started"]) for r in others)} sessions of '
                 f'other protocol versions; the export includes them.</p>' if others else "")
        flagged = await asyncio.to_thread(st.store.flagged_sessions, st.protocol.name)
        body = (f"<h1>{html.escape(st.title)}</h1>"
                f'<p class="muted">study <b>{html.escape(st.protocol.name)}</b> &middot; protocol '
                f"{st.protocol.hash[:12]} &middot; platform {html.escape(st.protocol.model.recruitment.platform)}"
                f" &middot; {f'target {target} per condition' if target else 'no target'} &middot; updated "
                f"{time.strftime('%H:%M:%S')} (live: updated every 5 s)</p>"
                f'<table id="facsim-summary"><tr>{head}</tr>{trs}</table>{other}'
                f"{_flagged_html(flagged, st.protocol.model.study.code_when_flagged)}"
                + "".join([await section(request) for section in self.sections]) +
                "<h2>Export</h2><ul>"
                '<li><a href="/experimenter/export/trials.csv">trials.csv</a>: the tidy table, one row per face shown</li>'
                '<li><a href="/experimenter/export/records.jsonl">records.jsonl</a>: every raw record</li>'
                '<li><a href="/experimenter/export/sessions.jsonl">sessions.jsonl</a>: every session with its plan</li>'
                "</ul><p class=\"muted\">A Psych-DS folder with a data dictionary: <code>facsim export --db URL -o DIR"
                "</code>.</p>"
                f"<p class=\"muted\">Study link: <code>{html.escape(st.study_link(request))}</code></p>"
                '<h2>Design</h2><p><a href="/experimenter/design/">The expression designer</a>: the domain control '
                "map and AU sliders, rendered live; its faces can be pasted into a protocol.</p>")
        return _page(f"facsim: {st.protocol.name}", body)

    async def export(self, request: Request) -> Response:
        refused = self.refusal(request)
        if refused is not None:
            return refused
        from study import export  # pandas: loaded when a table is exported, not at start-up

        name = request.path_params["name"]
        store = self.state.store
        if name == "trials.csv":
            from study.export.spreadsheet import spreadsheet_csv

            text = await asyncio.to_thread(lambda: spreadsheet_csv(export.tidy_table(store)))
            return Response(text, media_type="text/csv; charset=utf-8", headers=_download(name))
        if name in ("records.jsonl", "sessions.jsonl"):
            lines = await asyncio.to_thread(
                lambda: [json.dumps(r, sort_keys=True) + "\n" for r in
                         (export.raw_records(store) if name == "records.jsonl" else export.raw_sessions(store))])
            return StreamingResponse(iter(lines), media_type="application/x-ndjson", headers=_download(name))
        return Response('{"error":"not found"}', status_code=404, media_type="application/json")


_FLAGGED_SHOWN = 200  # flagged sessions listed on the dashboard; the export has every one


def _flagged_html(flagged: list[dict], code_when_flagged: bool) -> str:
    """The dashboard's section of flagged sessions (:mod:`study.server.plausibility`), newest first."""
    what = ("a flagged session still gets its completion code" if code_when_flagged else
            "a flagged session gets no code: it is told that it is under review")
    if not flagged:
        return "<h2>Flagged sessions</h2><p class=\"muted\">None so far.</p>"
    # the flags first: the page's first column is the left-aligned one
    rows = "".join(
        "<tr><td>" + "<br>".join(f"<b>{html.escape(name)}</b>: {html.escape(reason)}"
                                 for name, reason in f["flags"].items())
        + f"</td><td><code>{html.escape(f['session'])}</code></td><td>{html.escape(f['participant'])}</td>"
        f"<td>{html.escape(f['status'])}</td></tr>" for f in flagged[:_FLAGGED_SHOWN])
    more = (f'<p class="muted">and {len(flagged) - _FLAGGED_SHOWN} more (see the export\'s flag_ columns).</p>'
            if len(flagged) > _FLAGGED_SHOWN else "")
    return (f"<h2>Flagged sessions ({len(flagged)})</h2><p class=\"muted\">Sessions whose timing or browser is "
            f"implausible for a person (the README's plausibility flags); {what}. The export's flag_ columns "
            "hold them, and [analysis.exclusions] can leave them out.</p>"
            "<table><tr><th>flags</th><th>session</th><th>participant</th><th>status</th></tr>"
            f"{rows}</table>{more}")


def _download(name: str) -> dict:
    return {"content-disposition": f'attachment; filename="{name}"', "cache-control": "no-store"}


_LOGIN_FORM = ('<h1>Experimenter login</h1><form method="post" action="/experimenter/login">'
               '<label>Token <input type="password" name="token" autocomplete="current-password" size="48">'
               '</label>{next} <button type="submit">Log in</button></form>'
               '<p class="muted">The token is printed when <code>facsim serve</code> first runs, or set in '
               '<code>FACSIM_TOKEN</code>.</p>')


def _return_path(path: str) -> str:
    """Where a login goes back to: an experimenter page's path, nothing else (no other site, no query)."""
    ok = (path.startswith("/experimenter") and all(c.isalnum() or c in "/-_." for c in path) and "//" not in path
          and ".." not in path)
    return path if ok and not path.startswith("/experimenter/login") else "/experimenter"


def _login_form(back: str = "/experimenter") -> str:
    back = _return_path(back)
    hidden = f'<input type="hidden" name="next" value="{html.escape(back)}">' if back != "/experimenter" else ""
    return _LOGIN_FORM.format(next=hidden)
