"""The executor connections of this server process and the robot's status per study.

One executor per study at a time: a new ``hello`` replaces the old connection (closed with code
4409), so a command is never in flight on two robots. Request threads create commands and call
`wake`; each connection's sender drains its queue on the event loop. It also polls the outbox
every `POLL_SECONDS`, which covers commands created by another server process.
"""

from __future__ import annotations

import asyncio
import threading
import time
from dataclasses import dataclass, field
from typing import Any

WAKE = object()
POLL_SECONDS = 0.5


@dataclass(eq=False)
class Connection:
    """One executor's live WebSocket."""

    study_id: str
    device_id: int
    executor: str
    websocket: Any
    queue: asyncio.Queue = field(default_factory=asyncio.Queue)
    sending: asyncio.Lock = field(default_factory=asyncio.Lock)  # one frame at a time
    sent: set[str] = field(default_factory=set)  # command ids sent on this connection
    last_seen: float = field(default_factory=time.monotonic)


    async def send(self, text: str) -> None:
        """Send one frame (the sender task and the receive loop both answer)."""
        async with self.sending:
            await self.websocket.send_text(text)


class Hub:
    """Which executor serves which study, and a thread-safe way to reach it."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_study: dict[str, Connection] = {}
        self._loop: asyncio.AbstractEventLoop | None = None

    def attach(self, conn: Connection) -> Connection | None:
        """Serve `conn`'s study through it; returns the connection it replaces."""
        self._loop = asyncio.get_running_loop()
        with self._lock:
            old = self._by_study.get(conn.study_id)
            self._by_study[conn.study_id] = conn
        return old

    def detach(self, conn: Connection) -> None:
        """`conn` is gone (only if it still serves its study)."""
        with self._lock:
            if self._by_study.get(conn.study_id) is conn:
                del self._by_study[conn.study_id]

    def connection(self, study_id: str) -> Connection | None:
        """The study's live connection, if any."""
        with self._lock:
            return self._by_study.get(study_id)

    def online(self, study_id: str, offline_after: float) -> bool:
        """Connected and heard from within `offline_after` seconds."""
        conn = self.connection(study_id)
        return conn is not None and time.monotonic() - conn.last_seen <= offline_after

    def wake(self, study_id: str) -> None:
        """Deliver the study's new commands now (from any thread)."""
        self._put(study_id, WAKE)

    def send(self, study_id: str, message: dict[str, Any]) -> bool:
        """Queue a control message (``stop``) for the study's executor; False when offline."""
        return self._put(study_id, message)

    def _put(self, study_id: str, item: object) -> bool:
        conn, loop = self.connection(study_id), self._loop
        if conn is None or loop is None:
            return False
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            conn.queue.put_nowait(item)
        else:
            loop.call_soon_threadsafe(conn.queue.put_nowait, item)
        return True


def hub_of(app: Any) -> Hub:
    """The app's hub (made on first use)."""
    hub = getattr(app.state, "lab_hub", None)
    if hub is None:
        hub = app.state.lab_hub = Hub()
    return hub
