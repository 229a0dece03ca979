"""The study server: one protocol, one stimulus set, one store, as a Starlette app.

:func:`create_app` checks everything before it serves: the protocol validates, the stimulus set was made
from this very protocol (same hash) and is complete, the npm client is installed. The app keeps no state
of its own beyond caches of what the database holds, so several processes (or hosts) can serve one study
from one PostgreSQL database.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import RedirectResponse, Response
from starlette.routing import Route

from stimuli.errors import FacsimError
from stimuli.rig import FaceRig

from ..catalogue import Catalogue
from ..checked import load_checked
from ..clock import SYSTEM, Clock
from ..designer.routes import DesignerRoutes
from ..plan import build_plan, choose_condition, conditions
from ..store import RecordIn, Store

from .controls import ExperimenterControls
from .experimenter import ExperimenterPages
from .files import WEB_DIR, WebFiles, stimulus_file
from .participant import PROLIFIC_REDIRECT, ParticipantAPI, fill_redirect, new_session_seed
from .withdraw import WithdrawRoute
from ..security import SecurityMiddleware, new_token, token_hash

__all__ = ["StudyState", "create_app", "fresh_folder", "ServerSetupError", "MAX_BODY", "TOKEN_ENV", "resolve_token"]

log = logging.getLogger("facsim.study")

#: The largest request body accepted (bytes).
MAX_BODY = 256 * 1024
#: The environment variable that sets the experimenter token.
TOKEN_ENV = "FACSIM_TOKEN"
_TOKEN_META = "experimenter_token_sha256"


class ServerSetupError(FacsimError):
    """The study cannot be served as configured (protocol, stimulus set, database or client)."""


@dataclass
class StudyState:
    """What every request handler reads: the protocol, its stimulus catalogue, the store, the token's hash."""

    protocol: object
    catalogue: object
    store: object
    token_hash: str
    conditions: list = field(default_factory=list)

    @property
    def title(self) -> str:
        return self.protocol.model.study.title or self.protocol.name

    @property
    def completion_code(self) -> str:
        return self.protocol.model.recruitment.completion_code

    def choose(self, counts):
        """The store's callback for a new participant: ``(condition, seed, plan nodes)`` or ``None`` (full)."""
        condition = choose_condition(self.protocol, counts)
        if condition is None:
            return None
        seed = new_session_seed()
        plan = build_plan(self.protocol, self.catalogue, seed=seed, condition=condition)
        return condition, seed, plan.to_json()

    def public_nodes(self, row) -> list[dict]:
        return [{k: v for k, v in node.items() if k != "private"} for node in row.plan]

    def record_in(self, node, data: dict, client_time):
        """The store's record of ``data`` answering ``node`` (a :class:`~study.server.bodies.NodeSpec`)."""
        return RecordIn(node_index=node.index, kind=node.kind, phase=node.phase, payload=data,
                        client_time=None if client_time is None else float(client_time))

    def redirect_for(self, row) -> str:
        recruitment = self.protocol.model.recruitment
        template = recruitment.redirect or (PROLIFIC_REDIRECT if recruitment.platform == "prolific" else "")
        return fill_redirect(template, self.completion_code, row.participant, row.params) if template else ""

    def study_link(self, request: Request) -> str:
        platform = self.protocol.model.recruitment.platform
        base = f"{request.url.scheme}://{request.url.netloc}/study"
        examples = {"prolific": "?PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}",
                    "sona": "?id=%SURVEY_CODE%", "mturk": "?workerId=...&assignmentId=...&hitId=..."}
        if platform == "lab":
            return f"{request.url.scheme}://{request.url.netloc}/lab"
        return base + examples.get(platform, "")


def resolve_token(store, *, env: Optional[dict] = None, new: bool = False) -> tuple[str, Optional[str]]:
    """The experimenter token's sha256, and the token itself when it was just made (to print once).

    ``FACSIM_TOKEN`` in the environment wins; else the hash kept in the store's ``meta`` table; else (first
    run, or ``new``) a fresh token whose hash is stored."""
    env = os.environ if env is None else env
    given = env.get(TOKEN_ENV, "").strip()
    if given:
        if len(given) < 16:
            raise ServerSetupError(f"{TOKEN_ENV} is too short: use at least 16 characters (32 random bytes are "
                                   f"made for you when it is unset)")
        return token_hash(given), None
    stored = store.get_meta(_TOKEN_META)
    if stored and not new:
        return stored, None
    token = new_token()
    store.set_meta(_TOKEN_META, token_hash(token))
    return token_hash(token), token


def fresh_folder(stimuli_dir: Path, protocol_hash: str) -> Path:
    """The folder ``facsim serve`` suggests rendering the protocol ``protocol_hash``'s set into when
    ``stimuli_dir`` holds another protocol's: ``DIR-<first 8 hex digits>`` beside it, named for the protocol, so
    it is new, or holds this protocol's set already (``facsim stimuli`` then completes it)."""
    return stimuli_dir.parent / f"{stimuli_dir.name}-{protocol_hash[:8]}"


def create_app(protocol_path, stimuli_dir, *, db_url: str = "sqlite:///facsim-study.db", cache_dir=None,
               store=None, token_hash_value: Optional[str] = None, web_dir: Path = WEB_DIR,
               commit: str = "group", clock: Clock = SYSTEM) -> Starlette:
    """The study app for one protocol file and the stimulus set made from it.

    ``cache_dir`` holds the metadata-free copies of the images (default ``STIMULI_DIR/.served``); ``store``
    (a :class:`study.store.Store`) is opened from ``db_url`` when not given; the experimenter token comes from
    :func:`resolve_token` unless ``token_hash_value`` is given; ``clock`` (:mod:`study.clock`) times the
    session cache and the store opened here.

    What is slow is done once, not at every start: the protocol is checked in full once per file
    (:mod:`study.checked`), the images are checked and copied once per set (the catalogue's index), the
    manifest is read once the server listens, and the designer's rig and render process start with its first
    request; ``bench/serve_start.py`` measures the start."""
    stimuli_dir = Path(stimuli_dir)
    cache = Path(cache_dir) if cache_dir else stimuli_dir / ".served"
    protocol = load_checked(protocol_path, cache)  # checked in full once per file, then parsed (study.checked)
    catalogue = Catalogue.build(stimuli_dir, cache)
    if catalogue.protocol_hash != protocol.hash:
        raise ServerSetupError(
            f"the stimulus set in {stimuli_dir} was made from protocol {catalogue.protocol_hash[:12]}, not from "
            f"{protocol_path} ({protocol.hash[:12]}): render this protocol's set into a new folder, "
            f"`facsim stimuli {protocol_path} -o {fresh_folder(stimuli_dir, protocol.hash)}`, and serve that")
    web = WebFiles(web_dir)
    own_store = store is None
    if store is None:
        store = Store(db_url, commit=commit, clock=clock)
    if token_hash_value is None:
        token_hash_value, token = resolve_token(store)
        if token:
            log.warning("experimenter token (shown once; set %s to choose your own): %s", TOKEN_ENV, token)
    state = StudyState(protocol=protocol, catalogue=catalogue, store=store, token_hash=token_hash_value,
                       conditions=conditions(protocol))
    api = ParticipantAPI(state, clock=clock)
    pages = ExperimenterPages(state, clock=clock)
    controls = ExperimenterControls(state, pages)  # progress, deletion, recruitment (study.server.controls)
    pages.sections.append(controls.section)
    withdraw = WithdrawRoute(api)
    designer = DesignerRoutes(FaceRig.default, guard=pages.refusal)  # the rig and its renderer: on first use

    async def stimulus(request: Request) -> Response:
        return await stimulus_file(request, catalogue)

    async def study_page(request: Request) -> Response:
        return web.page("study.html")

    async def lab_page(request: Request) -> Response:
        return web.page("lab.html")

    async def root(request: Request) -> Response:
        target = "/lab" if protocol.model.recruitment.platform == "lab" else "/study"
        return RedirectResponse(target + (f"?{request.url.query}" if request.url.query else ""), status_code=302)

    async def health(request: Request) -> Response:
        return Response('{"ok":true}', media_type="application/json")

    routes = [
        Route("/", root),
        Route("/study", study_page),
        Route("/lab", lab_page),
        Route("/healthz", health),
        Route("/api/study", api.study),
        Route("/api/sessions", api.open_session, methods=["POST"]),
        Route("/api/sessions/{session}/records", api.records, methods=["POST"]),
        Route("/api/sessions/{session}/complete", api.complete, methods=["POST"]),
        Route("/api/sessions/{session}/withdraw", withdraw.withdraw, methods=["POST"]),
        Route("/stimuli/{digest}.{ext}", stimulus),
        Route("/static/facsim/{name:path}", web.own_file),
        Route("/static/npm/{path:path}", web.npm_file),
        Route("/experimenter", pages.dashboard),
        Route("/experimenter/style.css", pages.css),
        Route("/experimenter/login", pages.login, methods=["POST"]),
        Route("/experimenter/api/summary", pages.summary),
        Route("/experimenter/export/{name}", pages.export),
        *controls.routes(),
        *designer.routes("/experimenter/design"),
    ]

    @contextlib.asynccontextmanager
    async def lifespan(app):
        refresher = asyncio.create_task(api.keep_fresh(), name="facsim-session-refresher")
        # the manifest (and pandas) for the first new participant's plan: read once the server is up
        warm = asyncio.create_task(asyncio.to_thread(lambda: catalogue.manifest), name="facsim-manifest")
        yield
        warm.cancel()
        refresher.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await refresher
        designer.close()
        if own_store:
            store.close()

    app = Starlette(routes=routes, lifespan=lifespan, exception_handlers={404: _not_found, 405: _not_allowed})
    app.state.study = state
    return SecurityMiddleware(app, max_body=MAX_BODY)


async def _not_found(request: Request, exc) -> Response:
    return Response('{"error":"not found"}', status_code=404, media_type="application/json")


async def _not_allowed(request: Request, exc) -> Response:
    return Response('{"error":"method not allowed"}', status_code=405, media_type="application/json")
