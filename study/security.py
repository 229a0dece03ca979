"""What guards the study server: security headers on every response, request-size limits, the experimenter
token, and errors that tell a client what was wrong without a stack trace.

The middlewares are plain ASGI (no per-request task switching, unlike Starlette's ``BaseHTTPMiddleware``), so
they cost little on the hot path of trial submissions.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import secrets
from typing import Awaitable, Callable

__all__ = [
    "CSP",
    "SECURITY_HEADERS",
    "SecurityMiddleware",
    "new_token",
    "token_hash",
    "token_matches",
    "json_error",
]

log = logging.getLogger("facsim.study")

#: The page may load scripts, styles, images and data from its own origin only; no inline scripts, no eval,
#: no framing. ``style-src 'unsafe-inline'`` is needed because jsPsych's plugins set ``style=`` attributes,
#: ``font-src data:`` because jspsych.css embeds its fonts, and ``media-src blob:`` because jsPsych preloads a
#: clip into a blob URL of the page's own, which the video plugin plays.
CSP = ("default-src 'self'; img-src 'self' data:; media-src 'self' blob:; style-src 'self' 'unsafe-inline'; script-src 'self'; "
       "connect-src 'self'; font-src 'self' data:; object-src 'none'; base-uri 'none'; form-action 'self'; "
       "frame-ancestors 'none'")

SECURITY_HEADERS = [
    (b"content-security-policy", CSP.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"cross-origin-resource-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=(), fullscreen=(self)"),
]

Send = Callable[[dict], Awaitable[None]]


def json_error(status: int, message: str, **extra) -> tuple[int, bytes]:
    return status, json.dumps({"error": message, **extra}).encode()


class SecurityMiddleware:
    """Adds :data:`SECURITY_HEADERS` to every HTTP response, refuses request bodies over ``max_body`` bytes
    with 413, and turns any unhandled error into a bare 500 (the traceback goes to the server log only).

    A body is measured before the app sees it: by ``Content-Length`` when the request has one (and, while it
    streams, that the body keeps to it), else (``Transfer-Encoding: chunked``) by reading it here, up to the
    limit, before the app is called. An error raised from inside the app's reading would be answered by the
    framework's own error handler first (a plain 500), so the limit is never enforced from inside the app."""

    def __init__(self, app, *, max_body: int):
        self.app = app
        self.max_body = max_body

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        started = False

        async def send_with_headers(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
                message = dict(message)
                message["headers"] = list(message.get("headers", [])) + SECURITY_HEADERS
            await send(message)

        length = None
        chunked = False
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    length = int(value)
                except ValueError:
                    return await _respond(send_with_headers, *json_error(400, "bad Content-Length"))
                if length > self.max_body:
                    return await _respond(send_with_headers, *json_error(
                        413, f"request body of {length} bytes exceeds the limit of {self.max_body}"))
            elif name == b"transfer-encoding":
                chunked = True

        if length is None and chunked:
            body = await _read_body(receive, self.max_body)
            if body is None:
                return await _respond(send_with_headers, *json_error(
                    413, f"request body exceeds the limit of {self.max_body} bytes"))
            receive = _replay(body, receive)

        received = 0

        async def limited_receive():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_body:  # more than its Content-Length said: the server stops it first
                    raise _TooLarge()
            return message

        try:
            await self.app(scope, limited_receive, send_with_headers)
        except _TooLarge:
            if not started:
                await _respond(send_with_headers, *json_error(
                    413, f"request body exceeds the limit of {self.max_body} bytes"))
        except Exception:  # noqa: BLE001 - the one place that turns any failure into a bare 500
            log.exception("unhandled error on %s %s", scope.get("method"), scope.get("path"))
            if not started:
                await _respond(send_with_headers, *json_error(500, "internal server error"))


async def _read_body(receive, limit: int) -> bytes | None:
    """The whole request body, or ``None`` as soon as it exceeds ``limit`` bytes (or the client left)."""
    chunks, size = [], 0
    while True:
        message = await receive()
        if message["type"] != "http.request":
            return None
        chunk = message.get("body", b"")
        size += len(chunk)
        if size > limit:
            return None
        chunks.append(chunk)
        if not message.get("more_body", False):
            return b"".join(chunks)


def _replay(body: bytes, receive):
    """A ``receive`` that gives ``body`` as one message, then whatever ``receive`` gives (a disconnect)."""
    pending = [{"type": "http.request", "body": body, "more_body": False}]

    async def replayed():
        return pending.pop() if pending else await receive()

    return replayed


class _TooLarge(Exception):
    pass


async def _respond(send: Send, status: int, body: bytes) -> None:
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"cache-control", b"no-store"),
                            (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


def new_token() -> str:
    """A fresh experimenter token (32 random bytes, URL-safe)."""
    return secrets.token_urlsafe(32)


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def token_matches(given: str | None, expected_hash: str) -> bool:
    """Whether ``given`` is the token whose sha256 is ``expected_hash`` (constant-time compare)."""
    if not given:
        return False
    return hmac.compare_digest(token_hash(given), expected_hash)
