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
#: no framing. ``style-src 'unsafe-inline'`` is needed because jsPsych's plugins set ``style=`` attributes, and
#: ``font-src data:`` because jspsych.css embeds its fonts.
CSP = ("default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; script-src 'self'; "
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
    with 413 (by ``Content-Length``, and while streaming for chunked bodies), and turns any unhandled error
    into a bare 500 (the traceback goes to the server log only)."""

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

        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    length = int(value)
                except ValueError:
                    return await _respond(send_with_headers, *json_error(400, "bad Content-Length"))
                if length > self.max_body:
                    return await _respond(send_with_headers, *json_error(
                        413, f"request body of {length} bytes exceeds the limit of {self.max_body}"))

        received = 0

        async def limited_receive():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_body:
                    raise _TooLarge()
            return message

        try:
            await self.app(scope, limited_receive, send_with_headers)
        except _TooLarge:
            if not started:
                await _respond(send_with_headers, *json_error(413, f"request body exceeds {self.max_body} bytes"))
        except Exception:  # noqa: BLE001 - the one place that turns any failure into a bare 500
            log.exception("unhandled error on %s %s", scope.get("method"), scope.get("path"))
            if not started:
                await _respond(send_with_headers, *json_error(500, "internal server error"))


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
