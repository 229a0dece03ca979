"""The files the study server hands out: the client's own scripts, jsPsych from ``study/web/node_modules``,
and the stimulus images under their content-hash URLs. Each route resolves names against an allow-list, never
by joining a requested path onto a folder, so no request can reach a file outside them.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from starlette.requests import Request
from starlette.responses import FileResponse, Response

from stimuli.errors import FacsimError

from ..catalogue import MEDIA_TYPES

__all__ = ["WEB_DIR", "WebFiles", "WebSetupError"]

#: The client's folder: the pages, ``lab.js``, ``client/`` (the participant client's ES modules),
#: ``package.json`` and (after ``npm ci``) ``node_modules``.
WEB_DIR = Path(__file__).resolve().parent.parent / "web"
#: The folders under ``WEB_DIR`` whose files are served too, as ``/static/facsim/FOLDER/NAME``.
_OWN_FOLDERS = ("client",)
_OWN = re.compile(r"^[a-z][a-z0-9_-]{0,40}\.(js|css|html|svg|png)$")
_HASH = re.compile(r"^[0-9a-f]{64}$")
_TYPES = {".js": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8",
          ".html": "text/html; charset=utf-8", ".svg": "image/svg+xml", ".png": "image/png",
          ".map": "application/json"}
IMMUTABLE = "public, max-age=31536000, immutable"


class WebSetupError(FacsimError):
    """The client's npm packages are not installed."""


def _not_found() -> Response:
    return Response('{"error":"not found"}', status_code=404, media_type="application/json")


class WebFiles:
    """The allow-listed web files under ``web_dir``; checks at start that every npm dependency is installed."""

    def __init__(self, web_dir: Path = WEB_DIR):
        self.web_dir = web_dir
        package = json.loads((web_dir / "package.json").read_text())
        self.packages = {}
        for name, version in package.get("dependencies", {}).items():
            folder = web_dir / "node_modules" / name
            installed = folder / "package.json"
            if not installed.is_file():
                raise WebSetupError(f"the study client's npm package {name}@{version} is not installed in "
                                    f"{web_dir / 'node_modules'}: run `npm ci --prefix {web_dir}` (the README's "
                                    f"set-up does)")
            got = json.loads(installed.read_text()).get("version")
            if got != version:
                raise WebSetupError(f"{name} {got} is installed in {folder}, but package.json pins {version}: "
                                    f"run `npm ci --prefix {web_dir}`")
            self.packages[name] = folder.resolve()
        self.own = {p.name: p for p in web_dir.iterdir() if p.is_file() and _OWN.match(p.name)}
        for folder in _OWN_FOLDERS:
            if (web_dir / folder).is_dir():
                self.own.update({f"{folder}/{p.name}": p for p in (web_dir / folder).iterdir()
                                 if p.is_file() and _OWN.match(p.name)})

    def page(self, name: str) -> Response:
        path = self.own.get(name)
        if path is None:
            return _not_found()
        return FileResponse(path, media_type=_TYPES[".html"], headers={"cache-control": "no-cache"})

    async def own_file(self, request: Request) -> Response:
        path = self.own.get(request.path_params["name"])
        if path is None:
            return _not_found()
        return FileResponse(path, media_type=_TYPES.get(path.suffix, "application/octet-stream"),
                            headers={"cache-control": "no-cache"})

    async def npm_file(self, request: Request) -> Response:
        parts = request.path_params["path"].split("/")
        n = 2 if parts and parts[0].startswith("@") else 1
        name, rest = "/".join(parts[:n]), parts[n:]
        folder = self.packages.get(name)
        if folder is None or len(rest) < 2 or rest[0] not in ("dist", "css") or any(
                not p or p.startswith(".") or "\\" in p for p in rest):
            return _not_found()
        path = folder.joinpath(*rest)
        try:
            path = path.resolve(strict=True)
        except (FileNotFoundError, RuntimeError, OSError):
            return _not_found()
        if folder not in path.parents or not path.is_file() or path.suffix not in _TYPES:
            return _not_found()
        return FileResponse(path, media_type=_TYPES[path.suffix], headers={"cache-control": "public, max-age=3600"})


async def stimulus_file(request: Request, catalogue) -> Response:
    """``GET /stimuli/{digest}.{ext}``: a metadata-free image (``png``) or clip (``webm``, ``mp4``) of the
    catalogue, cached forever by its hash. Starlette's file response answers a ``Range`` request with the part
    asked for (206), as a media element may ask for a clip it streams rather than preloads."""
    digest, ext = request.path_params["digest"], request.path_params["ext"]
    path = catalogue.path(digest, ext) if _HASH.match(digest) and ext in MEDIA_TYPES else None
    if path is None:
        return _not_found()
    return FileResponse(path, media_type=MEDIA_TYPES[ext], headers={"cache-control": IMMUTABLE})
