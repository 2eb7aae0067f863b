"""ASGI middleware: request body limit (413), security headers, token redaction in access logs,
Server-Timing."""

from __future__ import annotations

import json
import logging
import re
import time
from contextvars import ContextVar
from typing import Any

Scope = dict[str, Any]

CSP = ("default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; "
       "frame-ancestors 'none'; base-uri 'none'; form-action 'self'")
_SECURITY = [
    (b"referrer-policy", b"no-referrer"),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"content-security-policy", CSP.encode()),
]
_SECURITY_NAMES = frozenset(name for name, _ in _SECURITY)


class BodyLimitMiddleware:
    """Refuse bodies over `max_bytes` with 413 before any handler sees them."""

    def __init__(self, app: Any, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.max_bytes):
            await self._refuse(send)
            return
        messages, size = [], 0
        while True:
            message = await receive()
            messages.append(message)
            size += len(message.get("body", b""))
            if size > self.max_bytes:
                await self._refuse(send)
                return
            if message["type"] != "http.request" or not message.get("more_body"):
                break

        async def replay() -> dict:
            return messages.pop(0) if messages else await receive()

        await self.app(scope, replay, send)

    async def _refuse(self, send: Any) -> None:
        body = json.dumps({"detail": f"request body too large: at most {self.max_bytes} bytes"})
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode()), *_SECURITY]})
        await send({"type": "http.response.body", "body": body.encode()})


class SecurityHeadersMiddleware:
    """No referrer (tokens travel in URLs), no framing, no sniffing, same-origin assets only;
    API and participant responses are never cached (images excepted)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = scope.get("path", "")
        no_store = path.startswith(("/api/", "/s/", "/start/")) and "/img/" not in path

        async def send_with_headers(message: dict) -> None:
            if message["type"] == "http.response.start":
                headers = [h for h in message.get("headers", [])
                           if h[0].lower() not in _SECURITY_NAMES]
                headers.extend(_SECURITY)
                names = {h[0].lower() for h in headers}
                if no_store and b"cache-control" not in names:
                    headers.append((b"cache-control", b"no-store"))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


class TokenRedactor(logging.Filter):
    """Replace session tokens in log lines (access logs print paths) with ``<token>``."""

    PATTERN = re.compile(r"(/(?:s|sessions)/)[A-Za-z0-9_\-]{20,64}")

    def filter(self, record: logging.LogRecord) -> bool:
        if record.args:
            record.args = tuple(self.PATTERN.sub(r"\1<token>", a) if isinstance(a, str) else a
                                for a in record.args)
        if isinstance(record.msg, str):
            record.msg = self.PATTERN.sub(r"\1<token>", record.msg)
        return True

    @classmethod
    def install(cls) -> None:
        """Attach once to uvicorn's access logger."""
        logger = logging.getLogger("uvicorn.access")
        if not any(isinstance(f, cls) for f in logger.filters):
            logger.addFilter(cls())


# The database time of the request being served: [seconds, queries], set by
# ServerTimingMiddleware; sync handlers run in a thread with a copy of the context, which holds
# the same list.
_DB_TIME: ContextVar[list | None] = ContextVar("implied_db_time", default=None)
_DB_HOOKED = False


def _query_started(conn: Any, *_: Any) -> None:
    conn.info.setdefault("implied_query_started", []).append(time.perf_counter())


def _query_done(conn: Any, *_: Any) -> None:
    started = conn.info.get("implied_query_started")
    spent = _DB_TIME.get()
    if started:
        began = started.pop()
        if spent is not None:
            spent[0] += time.perf_counter() - began
            spent[1] += 1


def _hook_database() -> None:
    """Time every SQL statement of every engine (two clock reads a statement)."""
    global _DB_HOOKED
    if _DB_HOOKED:
        return
    from sqlalchemy import event
    from sqlalchemy.engine import Engine

    event.listen(Engine, "before_cursor_execute", _query_started)
    event.listen(Engine, "after_cursor_execute", _query_done)
    _DB_HOOKED = True


def server_timing(app_ms: float, db_seconds: float, queries: int) -> str:
    """The header's value: the app's turnaround and, within it, the database's."""
    return (f'app;dur={app_ms:.1f}, db;dur={db_seconds * 1000:.1f};desc="{queries} '
            f'quer{"y" if queries == 1 else "ies"}"')


class ServerTimingMiddleware:
    """``Server-Timing: app;dur=<ms>, db;dur=<ms>;desc="<n> queries"`` on every response: the
    server's own turnaround, and the time its SQL statements took."""

    def __init__(self, app: Any) -> None:
        self.app = app
        _hook_database()

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = time.perf_counter()
        spent = [0.0, 0]
        reset = _DB_TIME.set(spent)

        async def send_timed(message: dict) -> None:
            if message["type"] == "http.response.start":
                ms = (time.perf_counter() - started) * 1000
                value = server_timing(ms, spent[0], spent[1]).encode()
                message = {**message, "headers": [*message.get("headers", []),
                                                  (b"server-timing", value)]}
            await send(message)

        try:
            await self.app(scope, receive, send_timed)
        finally:
            _DB_TIME.reset(reset)
