"""Session starts that arrive together are made together (a group commit, app.study.starts).

One batch is in flight at a time per process; the starts that arrive meanwhile wait and go as
the next batch. An idle server starts a session at once (a batch of one), a launch's burst in a
few transactions instead of hundreds queueing for the write lock one by one. A database error
fails no start that could have succeeded alone: the batch is then retried one start at a time.
How the batch size and the task that picks batches were chosen: docs/server.md, "Why the code is
shaped so".
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from app.study.starts import Outcome, StartRequest

log = logging.getLogger(__name__)

MAX_BATCH = 50  # starts per transaction (bounds the write lock's hold and a batch's latency)
BatchFn = Callable[[Any, list[StartRequest]], list[Outcome]]


class StartQueue:
    """The starts waiting for the next batch, and the task that runs the batches."""

    def __init__(self, sessionmaker: Callable[[], Any]) -> None:
        self._sessionmaker = sessionmaker
        self._waiting: list[tuple[StartRequest, BatchFn, asyncio.Future]] = []
        self._runner: asyncio.Task | None = None
        self._thread = ThreadPoolExecutor(1, thread_name_prefix="starts")  # never behind pages

    async def start(self, request: StartRequest, batch: BatchFn) -> tuple[str, Any]:
        """(token, first page) of `request`, started by `batch` (app.study.starts.start_many)
        with the others waiting now; a refusal raises its FlowError."""
        future = asyncio.get_running_loop().create_future()
        self._waiting.append((request, batch, future))
        runner = self._runner  # a runner per event loop (a test client may make a loop per call)
        if runner is None or runner.done() or runner.get_loop() is not future.get_loop():
            self._runner = asyncio.create_task(self._run())
        outcome = await asyncio.shield(future)  # a client gone still gets its session stored
        if isinstance(outcome, BaseException):
            raise outcome
        return outcome

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            mine = [w for w in self._waiting if w[2].get_loop() is loop]
            if not mine:
                return
            fn = mine[0][1]
            taken = [w for w in mine if w[1] == fn][:MAX_BATCH]
            ids = {id(w) for w in taken}
            self._waiting = [w for w in self._waiting if id(w) not in ids]
            requests = [w[0] for w in taken]
            try:
                outcomes = await loop.run_in_executor(self._thread, self._batch, fn, requests)
            except BaseException as exc:  # cancelled (shutdown): nobody waits forever
                for _, _, future in taken:
                    if not future.done():
                        future.set_exception(exc if isinstance(exc, Exception)
                                             else RuntimeError("server shutting down"))
                raise
            for (_, _, future), outcome in zip(taken, outcomes, strict=True):
                if not future.done():
                    future.set_result(outcome)

    def _batch(self, fn: BatchFn, requests: list[StartRequest]) -> list[Any]:
        """Outcomes of `requests` (a start's exception as its outcome), in a worker thread."""
        try:
            with self._sessionmaker() as db:
                return list(fn(db, requests))
        except Exception as exc:
            if len(requests) == 1:
                return [exc]
            log.warning("batch of %d starts failed (%r); starting them one by one",
                        len(requests), exc)
        outcomes: list[Any] = []
        for request in requests:
            try:
                with self._sessionmaker() as db:
                    outcomes.extend(fn(db, [request]))
            except Exception as exc:
                outcomes.append(exc)
        return outcomes


def start_queue(app: Any) -> StartQueue:
    """The app's start queue (made on first use, in the event loop)."""
    queue = getattr(app.state, "start_queue", None)
    if queue is None:
        sessionmaker = getattr(app.state, "sessionmaker", None) or contextlib.nullcontext
        queue = app.state.start_queue = StartQueue(sessionmaker)  # (no DB: a page test's app)
    return queue
