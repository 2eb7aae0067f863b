"""A lean load client: simulated participants over raw HTTP/1.1 keep-alive connections (asyncio
streams, no HTTP library), run in a process of its own (`client_main`), so that the load
generator costs a small fraction of what the server spends on the same requests.

Each participant walks the study through the JSON API with a random bot (`app.bots.Bot`), fetches
every picture its pages show once (a browser caches them: the URLs are immutable), and thinks
between pages. A clip is asked on a second connection while the participant reads the page, as
the browser does, and a 503 that says `retry` is asked again after 2.5 s and 5 s
(static/clip.js) until the page is left: "GET clip" is the first ask, "GET clip again" a retry,
"clip shown" whether the page got to play it (200) or not (503) and when. Records go to the
parent through a multiprocessing queue:
``(name, started_unix_s, client_ms, status, server_ms or -1)``; ``("lag", …)`` rows are the
event loop's lateness (a loop running late inflates every timing it takes).
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

STEP_PAGES = ("action", "feedback")  # the pages that think --think; the rest --intro-think
CLIP_RETRIES, CLIP_RETRY_S = 2, 2.5  # static/clip.js: RETRIES, RETRY_MS


class Connection:
    """One HTTP/1.1 keep-alive connection (reopened when the server closes it)."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    async def request(self, method: str, path: str, body: bytes = b""
                      ) -> tuple[int, dict[str, str], bytes]:
        """(status, lower-case headers, body); one retry on a connection the server closed."""
        for attempt in (1, 2):
            if self._writer is None:
                self._reader, self._writer = await asyncio.open_connection(self.host, self.port)
            try:
                return await self._exchange(method, path, body)
            except (ConnectionError, asyncio.IncompleteReadError):
                self.close()
                if attempt == 2:
                    raise
        raise AssertionError("unreachable")

    async def _exchange(self, method: str, path: str, body: bytes
                        ) -> tuple[int, dict[str, str], bytes]:
        head = (f"{method} {path} HTTP/1.1\r\nHost: {self.host}\r\n"
                f"Content-Length: {len(body)}\r\n")
        if body:
            head += "Content-Type: application/json\r\n"
        self._writer.write(head.encode() + b"\r\n" + body)  # one write: headers and body
        await self._writer.drain()
        status_line = await self._reader.readline()
        if not status_line:
            raise ConnectionResetError("closed by the server")
        status = int(status_line.split()[1])
        headers: dict[str, str] = {}
        while (line := await self._reader.readline()) not in (b"\r\n", b"\n", b""):
            name, _, value = line.decode("latin-1").partition(":")
            headers[name.strip().lower()] = value.strip()
        if "content-length" in headers:
            data = await self._reader.readexactly(int(headers["content-length"]))
        elif headers.get("transfer-encoding") == "chunked":
            data = await self._chunked()
        else:
            data = await self._reader.read()
        if headers.get("connection") == "close":
            self.close()
        return status, headers, data

    async def _chunked(self) -> bytes:
        parts = []
        while size := int((await self._reader.readline()).split(b";")[0], 16):
            parts.append(await self._reader.readexactly(size))
            await self._reader.readline()
        await self._reader.readline()
        return b"".join(parts)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
        self._reader = self._writer = None


@dataclass
class Plan:
    """What one client process runs: its participants, when each starts, when all stop."""

    host: str
    port: int
    study: str
    think: float
    intro_think: float
    participants: list[tuple[int, float]]  # (index, unix start time)
    end: float  # unix time
    seed: int = 1


async def participant(plan: Plan, index: int, start: float, out: list) -> None:
    """One participant from `start` on: sessions one after another until the plan ends."""
    import numpy as np

    from app.bots import Bot

    await asyncio.sleep(max(0.0, start - time.time()))
    rng = np.random.default_rng((plan.seed, index))
    conn = Connection(plan.host, plan.port)
    clip_conn = Connection(plan.host, plan.port)  # the browser's second connection
    seen: set[str] = set()

    async def timed(name: str, method: str, path: str, body: bytes = b"",
                    via: Connection | None = None) -> tuple[int, bytes]:
        t0, c0 = time.time(), time.perf_counter()
        try:
            status, headers, data = await (via or conn).request(method, path, body)
        except (OSError, asyncio.IncompleteReadError, ValueError, IndexError):
            out.append((name, t0, (time.perf_counter() - c0) * 1000, 599, -1.0))
            raise
        server = headers.get("server-timing", "")
        server_ms = float(server[8:].split(",")[0]) if server.startswith("app;dur=") else -1.0
        out.append((name, t0, (time.perf_counter() - c0) * 1000, status, server_ms))
        return status, data

    async def media(page: dict) -> None:
        ctx = page.get("context", {})
        for key in ("image_url", "before_image_url", "after_image_url"):
            url = ctx.get(key)
            if url and url not in seen:
                seen.add(url)
                await timed("GET image", "GET", url)

    async def clip(url: str) -> None:
        """The feedback page's clip, asked again as static/clip.js does until the page is left."""
        t0, c0, status = time.time(), time.perf_counter(), 503
        try:
            for tries in range(CLIP_RETRIES + 1):
                if tries:
                    await asyncio.sleep(CLIP_RETRY_S * tries)
                status, data = await timed("GET clip again" if tries else "GET clip", "GET",
                                           f"{url}.mp4?try={tries}", via=clip_conn)
                if status != 503 or not json.loads(data or b"{}").get("retry"):
                    break
        except (OSError, asyncio.IncompleteReadError, ValueError, IndexError):
            clip_conn.close()
            status = 599
        except asyncio.CancelledError:  # left mid-request: the connection's state is unknown
            clip_conn.close()
            raise
        finally:  # also when the participant leaves the page first (the task is cancelled)
            out.append(("clip shown", t0, (time.perf_counter() - c0) * 1000,
                        200 if status == 200 else 503, -1.0))

    async def session() -> None:
        bot = Bot(rng)
        body = json.dumps({"recruitment": {}, "label": f"bench-{index}"}).encode()
        status, data = await timed("POST sessions", "POST",
                                   f"/api/v1/studies/{plan.study}/sessions", body)
        if status != 201:
            await asyncio.sleep(plan.think)
            return
        started = json.loads(data)
        token, page = started["token"], started["page"]
        while page["kind"] != "complete" and time.time() < plan.end:
            await media(page)
            clip_url = page.get("context", {}).get("clip_url")
            playing = asyncio.ensure_future(clip(clip_url)) if clip_url else None
            think = plan.think if page["kind"] in STEP_PAGES else plan.intro_think
            await asyncio.sleep(think * (0.5 + rng.random()))
            if playing is not None:  # the page is left: a clip still asked for is not shown
                playing.cancel()
                await asyncio.gather(playing, return_exceptions=True)
            body = json.dumps({"position": page["position"], "kind": page["kind"],
                               "payload": bot.answer(page)}).encode()
            status, data = await timed(f"submit {page['kind']}", "POST",
                                       f"/api/v1/sessions/{token}/submit", body)
            if status == 200:
                page = json.loads(data)
            elif status == 409:  # stale: the body carries the current page
                page = json.loads(data).get("page", page)
            else:
                await asyncio.sleep(plan.think)

    try:
        while time.time() < plan.end:
            try:
                await session()
            except (OSError, asyncio.IncompleteReadError, ValueError, IndexError):
                conn.close()  # recorded as a 599; a new session after a pause
                await asyncio.sleep(plan.think)
    finally:
        conn.close()
        clip_conn.close()


async def lag_monitor(plan: Plan, out: list, every: float = 0.1) -> None:
    """How late this process's event loop wakes up (ms): its own saturation, measured."""
    while time.time() < plan.end:
        t0 = time.perf_counter()
        await asyncio.sleep(every)
        out.append(("lag", time.time(), (time.perf_counter() - t0 - every) * 1000, 0, -1.0))


async def run_plan(plan: Plan, queue, stop) -> None:  # noqa: ANN001 (multiprocessing objects)
    out: list = []
    tasks = [asyncio.ensure_future(participant(plan, i, s, out)) for i, s in plan.participants]
    tasks.append(asyncio.ensure_future(lag_monitor(plan, out)))
    try:
        while time.time() < plan.end and not stop.is_set():
            await asyncio.sleep(0.5)
            if out:
                batch, out[:] = list(out), []
                queue.put(batch)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        if out:
            queue.put(list(out))
        queue.put(None)  # this process is done


def client_main(plan: Plan, queue, stop) -> None:  # noqa: ANN001
    """Entry point of a spawned client process."""
    asyncio.run(run_plan(plan, queue, stop))
