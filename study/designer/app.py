"""The standalone designer app that ``facsim design`` serves (``/`` is the page, ``/healthz`` answers ok)."""

from __future__ import annotations

import contextlib

from starlette.applications import Starlette
from starlette.responses import Response
from starlette.routing import Route

from stimuli.rig import FaceRig

from ..security import SecurityMiddleware
from .routes import DesignerRoutes

__all__ = ["create_design_app"]

MAX_BODY = 16 * 1024  # the designer takes no request bodies; its state is in the query string


def create_design_app(rig=None):
    """The designer for ``rig`` (default: the packaged head), with the study server's security headers."""
    designer = DesignerRoutes(rig or FaceRig.default())

    async def health(request) -> Response:
        return Response('{"ok":true}', media_type="application/json")

    @contextlib.asynccontextmanager
    async def lifespan(app):
        yield
        designer.close()

    app = Starlette(routes=[Route("/healthz", health), *designer.routes("")], lifespan=lifespan)
    app.state.designer = designer
    return SecurityMiddleware(app, max_body=MAX_BODY)
