"""ASGI middleware of the service: a 500 that never leaks or floods, and body size limits.

- :class:`ErrorGuard` (outermost of the app's own middleware): an exception that no handler
  took becomes ``500 {"detail": ...}`` with ``Connection: close``, logged once with its
  traceback and a message cut to :data:`MAX_LOGGED_CHARS` (a bad input is never logged in
  full). Every other 5xx response also gets ``Connection: close``, so a client never sees its
  keep-alive connection dropped without notice.
- :class:`BodyLimit`: a request to a limited route (``POST /campaigns``: ``max_spec_bytes``;
  ``POST /cases``: ``max_upload_bytes`` plus the form's overhead) is refused with ``413`` on its
  ``Content-Length`` before any byte is read; a chunked body is counted while it is read and
  refused as soon as it passes the limit (the rest is not read; the connection is closed).
- :class:`RedactKeysInAccessLog`: query parameters that may hold a key are redacted in
  uvicorn's access log.
"""

from __future__ import annotations

import json
import logging
import traceback
from collections.abc import Callable
from urllib.parse import unquote_plus

logger = logging.getLogger("gsc.service")
MAX_LOGGED_CHARS = 300  # of an exception's message in the log
CLOSE = (b"connection", b"close")


def short(text: str, limit: int = MAX_LOGGED_CHARS) -> str:
    """``text`` cut to ``limit`` characters, saying how much was left out."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text) - limit} more)"


def _log_exception(scope: dict, exc: BaseException) -> None:
    frames = "".join(traceback.format_tb(exc.__traceback__))
    logger.error("internal error on %s %s: %s: %s\n%s", scope.get("method"),
                 short(scope.get("path", ""), 200), type(exc).__name__, short(str(exc)),
                 frames.rstrip())


async def _send_json(send: Callable, status: int, detail, close: bool = True,
                     headers: list | None = None) -> None:
    body = json.dumps({"detail": detail}).encode()
    head = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
            *(headers or [])]
    if close:
        head.append(CLOSE)
    await send({"type": "http.response.start", "status": status, "headers": head})
    await send({"type": "http.response.body", "body": body})


class ErrorGuard:
    """500 with ``Connection: close`` for an unhandled exception; ``Connection: close`` on
    every 5xx."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def guarded_send(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
                if message["status"] >= 500:
                    headers = [h for h in message.get("headers", [])
                               if h[0].lower() != b"connection"]
                    message = {**message, "headers": [*headers, CLOSE]}
            await send(message)

        try:
            await self.app(scope, receive, guarded_send)
        except BodyTooLarge as exc:
            if not started:
                await _send_json(send, 413, str(exc))
        except Exception as exc:
            _log_exception(scope, exc)
            if not started:
                await _send_json(send, 500,
                                 "internal server error (the service log has the details)")


class BodyTooLarge(Exception):  # noqa: N818
    """A request body over its route's limit; the message says which limit."""


class BodyLimit:
    """``413`` for a body over the limit of its route (see the module's docstring).

    ``limits(method, path)`` gives ``(bytes, setting name)`` for a limited route, else
    ``None``."""

    def __init__(self, app, limits: Callable[[str, str], tuple[int, str] | None]):
        self.app = app
        self.limits = limits

    async def __call__(self, scope, receive, send):
        limit = self.limits(scope.get("method", ""), scope.get("path", "")) \
            if scope["type"] == "http" else None
        if limit is None:
            await self.app(scope, receive, send)
            return
        size, name = limit
        declared = dict(scope.get("headers", [])).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > size:
            await _send_json(send, 413, f"the body is {int(declared)} bytes; this server's "
                                        f"limit is {size} ({name})")
            return
        seen = 0

        async def counted_receive():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > size:
                    raise BodyTooLarge(f"the body is more than {size} bytes; this server's "
                                       f"limit is {size} ({name})")
            return message

        await self.app(scope, counted_receive, send)


SECRET_PARAMS = frozenset({"api_key", "apikey", "api-key", "key", "token", "access_token",
                           "x-api-key", "authorization", "bearer"})


def redact_query(target: str) -> str:
    """``target`` (a path with its query) with the value of every query parameter that may
    hold a key (:data:`SECRET_PARAMS`, any case) replaced by ``REDACTED``."""
    path, sep, query = target.partition("?")
    if not sep:
        return target
    parts = []
    for item in query.split("&"):
        name, eq, _ = item.partition("=")
        if eq and unquote_plus(name).strip().lower() in SECRET_PARAMS:
            item = f"{name}=REDACTED"
        parts.append(item)
    return f"{path}?{'&'.join(parts)}"


class RedactKeysInAccessLog(logging.Filter):
    """uvicorn's access log line (``client - "METHOD target HTTP/x" status``) with the query
    parameters that may hold a key redacted: a key sent as ``?api_key=...`` (which the service
    never accepts) is not written to the log."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and len(args) >= 3 and isinstance(args[2], str):
            record.args = (*args[:2], redact_query(args[2]), *args[3:])
        return True


def install_access_log_redaction() -> None:
    """Add :class:`RedactKeysInAccessLog` to ``uvicorn.access`` (once)."""
    log = logging.getLogger("uvicorn.access")
    if not any(isinstance(f, RedactKeysInAccessLog) for f in log.filters):
        log.addFilter(RedactKeysInAccessLog())
