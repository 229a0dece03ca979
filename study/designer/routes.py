"""The designer's web routes: the page, its controls' choices, state checks, frames and "Save this face".

==========================  ==========================================================================================
route (under the prefix)    answer
==========================  ==========================================================================================
``/``                       the page (``web/designer.html``)
``/static/{name}``          the page's own modules (``boot.js``, ``designer.js``) and style
``/api/options``            JSON: recipe sets and expressions, action units the rig can show (FACS names, sides,
                            intensity letters), views, lights, skin presets, named tints, default poles, the
                            timeline's easings and frame rates
``/api/state?QUERY``        JSON: the state's canonical fields and query, the ``facsim render`` command and the
                            protocol item; for a dynamic state also the ``facsim animate`` command
                            (``animate_command``) and the frame grid (``timeline``: ``frames``, ``end_ms``,
                            ``last_ms``, ``apex_onset_ms``, ``apex_end_ms``); 400 ``{"error", "key"}`` for a bad value
``/api/frame?QUERY``        the frame (``x-facsim-size`` wide and high) as the raw RGBA bytes of the rectangle
                            ``x-facsim-rect: x,y,w,h`` that holds the face; every other pixel is the background,
                            ``x-facsim-fill: r,g,b,a``; headers ``x-facsim-page``
                            and ``x-facsim-seq`` (a page id and a rising counter) let a newer request from the same
                            page make an older, not yet started one answer 204 (dropped); ``x-facsim-quality:
                            preview`` asks for the frame without multisampling (default ``exact``); a dynamic
                            state's ``frame=K`` is the timeline's face at ``1000 K / fps`` ms
                            (:meth:`Timeline.face_at <stimuli.motion.Timeline.face_at>`), answered with
                            ``x-facsim-frame: K`` and ``x-facsim-time-ms``; 400 as above
``/api/image.png?QUERY``    the picture as ``facsim render`` writes it, metadata embedded, as a download
==========================  ==========================================================================================

The standalone ``facsim design`` serves these at ``/``; ``facsim serve`` mounts them at ``/experimenter/design``
behind the experimenter token (``guard``).
"""

from __future__ import annotations

import asyncio
import json
import threading
from pathlib import Path
from typing import Awaitable, Callable, Optional
from urllib.parse import parse_qs

from starlette.requests import Request
from starlette.responses import FileResponse, RedirectResponse, Response
from starlette.routing import Route

from stimuli.blend.domain_map import DEFAULT_POLES
from stimuli.colour.skin_presets import SKIN_PRESETS
from stimuli.colour.tints import tint_names
from stimuli.errors import FacsimError
from stimuli.facs.au_table import au_info
from stimuli.facs.mapping import AUMapping
from stimuli.facs.notation import DEFAULT_SCALE
from stimuli.facs.recipes import expression_names, recipe_set_names
from stimuli.identity import identities
from stimuli.motion import EASINGS, FPS_RANGE
from stimuli.render.camera import VIEWS
from stimuli.render.lights import LIGHTS

from .frames import FrameMaker
from .state import KEYS, SIZE_RANGE, DesignState, StateError

__all__ = ["DesignerRoutes", "WEB_DIR"]

WEB_DIR = Path(__file__).resolve().parent / "web"
_FILES = {"boot.js": "text/javascript; charset=utf-8", "designer.js": "text/javascript; charset=utf-8",
          "designer.css": "text/css; charset=utf-8"}
_NO_STORE = {"cache-control": "no-store"}
Guard = Callable[[Request], Optional[Response]]


def _json(data, status: int = 200) -> Response:
    return Response(json.dumps(data), status_code=status, media_type="application/json", headers=_NO_STORE)


def _bad_state(exc: StateError) -> Response:
    return _json({"error": str(exc), "key": exc.key}, 400)


class DesignerRoutes:
    """The designer for one rig; ``guard(request)`` returns a response to refuse a request (or ``None``)."""

    def __init__(self, rig, guard: Guard | None = None):
        # ``rig`` may be a function that returns it: then the rig is loaded, and its render process started,
        # by the first request (a study server that may never show the designer starts without them)
        self._rig = rig
        self.guard = guard
        self._frames: FrameMaker | None = None
        self._lock = threading.Lock()

    @property
    def rig(self):
        """The rig (loaded by the first call when a function was given)."""
        if callable(self._rig):
            with self._lock:
                if callable(self._rig):
                    self._rig = self._rig()
        return self._rig

    @property
    def frames(self) -> FrameMaker:
        """The frame maker (and its render process), made by the first call."""
        if self._frames is None:
            rig = self.rig
            with self._lock:
                if self._frames is None:
                    self._frames = FrameMaker(rig)
        return self._frames

    def routes(self, prefix: str = "") -> list[Route]:
        p = prefix.rstrip("/")
        # the page's links are relative: the prefix without its slash redirects to the page
        top = [Route(p, self._guarded(self.to_page))] if p else []
        return top + [Route(p + "/", self._guarded(self.page)), Route(p + "/static/{name}", self._guarded(self.static)),
                Route(p + "/api/options", self._guarded(self.options)),
                Route(p + "/api/state", self._guarded(self.state)),
                Route(p + "/api/frame", self._guarded(self.frame)),
                Route(p + "/api/image.png", self._guarded(self.image))]

    def _guarded(self, handler: Callable[[Request], Awaitable[Response]]):
        async def endpoint(request: Request) -> Response:
            if self.guard is not None:
                refused = self.guard(request)
                if refused is not None:
                    return refused
            return await handler(request)

        return endpoint

    def close(self) -> None:
        if self._frames is not None:
            self._frames.close()

    # ------------------------------------------------------------------ handlers
    async def to_page(self, request: Request) -> Response:
        return RedirectResponse(request.url.path + "/" + (f"?{request.url.query}" if request.url.query else ""), 307)

    async def page(self, request: Request) -> Response:
        return FileResponse(WEB_DIR / "designer.html", media_type="text/html; charset=utf-8", headers=_NO_STORE)

    async def static(self, request: Request) -> Response:
        name = request.path_params["name"]
        if name not in _FILES:
            return _json({"error": "not found"}, 404)
        return FileResponse(WEB_DIR / name, media_type=_FILES[name], headers=_NO_STORE)

    def _state(self, request: Request) -> DesignState:
        params = parse_qs(request.url.query, keep_blank_values=True, max_num_fields=200)
        return DesignState.from_query(params, self.rig)

    async def options(self, request: Request) -> Response:
        return _json(await asyncio.to_thread(design_options, self.rig))

    async def state(self, request: Request) -> Response:
        try:
            s = await asyncio.to_thread(self._state, request)
        except StateError as exc:
            return _bad_state(exc)
        out = {"fields": s.fields(), "query": s.query(), "command": s.render_command(),
               "protocol_item": s.protocol_item()}
        if s.motion is not None:
            out |= {"animate_command": s.animate_command(), "timeline": s.timeline_fields()}
        return _json(out)

    async def frame(self, request: Request) -> Response:
        try:
            s = self._state(request)
            seq = int(request.headers.get("x-facsim-seq", "0"))
        except StateError as exc:
            return _bad_state(exc)
        except ValueError:
            return _json({"error": "x-facsim-seq must be a whole number", "key": "x-facsim-seq"}, 400)
        page = request.headers.get("x-facsim-page", "")[:64]
        quality = request.headers.get("x-facsim-quality", "exact")
        if quality not in ("exact", "preview"):
            return _json({"error": "x-facsim-quality must be exact or preview", "key": "x-facsim-quality"}, 400)
        try:
            frame = await self.frames.frame(s, page, seq, preview=quality == "preview")
        except FacsimError as exc:  # e.g. a skin whose calibration fails
            return _json({"error": str(exc), "key": "skin"}, 400)
        if frame is None:
            return Response(status_code=204, headers={**_NO_STORE, "x-facsim-seq": str(seq)})
        timing = {} if s.frame is None else {"x-facsim-frame": str(s.frame),
                                             "x-facsim-time-ms": repr(float(s.time_ms()))}
        return Response(frame.rgba, media_type="application/octet-stream",
                        headers={**_NO_STORE, **timing, "x-facsim-size": str(frame.size), "x-facsim-seq": str(seq),
                                 "x-facsim-rect": ",".join(map(str, frame.rect)),
                                 "x-facsim-fill": ",".join(map(str, frame.fill)),
                                 "x-facsim-quality": "exact" if frame.exact else "preview",
                                 "x-facsim-render-ms": f"{frame.render_ms:.1f}",
                                 "x-facsim-wait-ms": f"{frame.wait_ms:.1f}", "x-facsim-total-ms": f"{frame.total_ms:.1f}"})

    async def image(self, request: Request) -> Response:
        try:
            s = self._state(request)
        except StateError as exc:
            return _bad_state(exc)
        data, name = await self.frames.png(s)
        return Response(data, media_type="image/png",
                        headers={**_NO_STORE, "content-disposition": f'attachment; filename="{name}"'})


def design_options(rig) -> dict:
    """What the page's controls offer for ``rig``."""
    mapping = AUMapping.for_rig(rig)
    aus = []
    for code in mapping.supported_codes():
        info = au_info(code)
        aus.append({"code": code, "name": info.name, "kind": info.kind, "laterality": info.laterality})
    return {
        "keys": list(KEYS),
        "recipes": {name: list(expression_names(name)) for name in recipe_set_names()},
        "poles": list(DEFAULT_POLES),
        "aus": aus,
        "letters": {"names": list(DEFAULT_SCALE.letters), "upper": list(DEFAULT_SCALE.upper_bounds),
                    "weights": list(DEFAULT_SCALE.weights)},
        "views": [v for v in VIEWS if v != "profile"],
        "lights": {name: light.description for name, light in LIGHTS.items()},
        "skins": {name: {"ita": round(float(p.ita), 1)} for name, p in SKIN_PRESETS.items()},
        "tints": list(tint_names()),
        "identities": {name: i.description for name, i in identities().items()},
        "easings": {name: text for name, text in EASINGS.items()},
        "fps": list(FPS_RANGE),
        "sizes": [s for s in (128, 256, 384, 512, 768, 1024) if SIZE_RANGE[0] <= s <= SIZE_RANGE[1]],
    }
