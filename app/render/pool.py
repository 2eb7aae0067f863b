"""Rendering off the web server's event loop, in spawned worker processes with one GL context each.

Mesa serialises GL contexts inside one process, so threads do not add throughput; processes do
(1.9-2.1x with two). Workers are *spawned*, never forked: a forked child would inherit the
parent's GL and thread state. Encoded frames are cached in the parent, so a hit never crosses a
process boundary. ``size=0`` renders in this process's one render thread (tests, one-user dev).

Jobs wait in the parent, not in the executor's FIFO queue: each worker is handed one job at a
time, stills before clip parts (`STILL`, `CLIP`), so a still waits at most for one running job,
never behind a queue of clips.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import logging
import multiprocessing
import os
import threading
import time
from collections import Counter
from collections.abc import Awaitable, Callable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from functools import partial
from typing import Any, TypeVar
from weakref import WeakKeyDictionary

from app.render import (
    CACHE,
    as_highlight,
    as_state,
    encode_frame,
    encode_frames,
    frame_cache_key,
)
from app.render.cache import RenderCache
from app.render.clip import ClipStep, clip_cache_key
from app.render.store import MediaStore

log = logging.getLogger(__name__)
T = TypeVar("T")
STILL, CLIP = 0, 1  # job priorities: lower first
CLAIM_POLL = 0.02  # s between looks at the store while another process draws a key


def _init_worker(domains: Sequence[str], gl_threads: int, nice: int = 0) -> None:
    """Pin llvmpipe's thread count, lower the worker's CPU priority by `nice` (the web
    process's requests come first), compile every scene so the first request is not slow."""
    if nice:
        os.nice(nice)
    if gl_threads:
        os.environ["LP_NUM_THREADS"] = str(gl_threads)  # read when Mesa makes the context
    from app.render.renderer import scene_renderer

    for domain in domains:
        try:
            scene_renderer(domain)
        except Exception:  # that domain's pictures fail on their own; the others keep serving
            log.exception("render worker: the scene of domain %r does not compile", domain)


def _render_job(domain: str, state: Mapping[str, Any], width: int, height: int,
                highlight: tuple[str, ...], fmt: str, view: str = "full") -> bytes:
    """One frame, in a worker: the state crosses the process boundary as its dict form."""
    return encode_frame(domain, as_state(domain, state), width, height, highlight, fmt, view)


def _variants_job(domain: str, state: Mapping[str, Any], width: int, height: int,
                  highlights: tuple[tuple[str, ...], ...], fmt: str, view: str = "full"
                  ) -> list[bytes]:
    """One GL render of `state`, encoded once per highlight (a state's tagged and untagged
    pictures differ only in the overlay)."""
    return encode_frames(domain, as_state(domain, state), width, height, highlights, fmt, view)


def _clip_job(domain: str, step: Mapping[str, Any], width: int, height: int, fps: int,
              highlight_before: tuple[str, ...], highlight_after: tuple[str, ...],
              fmt: str, view: str = "full", part: tuple[int, int] = (0, 1)) -> bytes:
    """One motion clip (or one part of it), in a worker: rendered and encoded there."""
    from app.render.clip import ClipStep, encode_clip

    return encode_clip(domain, ClipStep.of(step), width, height, fps, highlight_before,
                       highlight_after, fmt, part, view)


def _worker_info(hold: float = 0.0) -> dict[str, str]:
    """The worker's pid and GL backend / renderer (after `hold` s, so jobs spread over workers)."""
    from app.render.renderer import gl_context, gl_info

    gl_context()
    time.sleep(hold)
    return {"pid": str(os.getpid()), **gl_info()}


async def _in_process(job: Callable[[], T]) -> T:
    """`job` in this process's render thread, awaited without blocking the event loop."""
    from app.render.renderer import submit_to_render_thread

    return await asyncio.wrap_future(submit_to_render_thread(job))


class _Dispatcher:
    """Hands queued jobs to the executor one per worker, lowest priority value first (FIFO
    within one priority). Thread-safe: the executor's callbacks run in its manager thread."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.busy = 0
        self._lock = threading.Lock()
        self._queue: list[tuple[int, int, Future, Callable[[], Future]]] = []
        self._order = itertools.count()

    def submit(self, priority: int, start: Callable[[], Future]) -> Future:
        """A future of the job `start` submits to the executor once a worker is free for it."""
        outer: Future = Future()
        with self._lock:
            heapq.heappush(self._queue, (priority, next(self._order), outer, start))
        self._dispatch()
        return outer

    @property
    def waiting(self) -> int:
        """Jobs not yet handed to a worker."""
        return len(self._queue)

    def fail_waiting(self, error: BaseException) -> None:
        """Fail every job not yet handed to a worker (the pool is closing)."""
        with self._lock:
            queued, self._queue = self._queue, []
        for _, _, outer, _ in queued:
            if outer.set_running_or_notify_cancel():
                outer.set_exception(error)

    def _dispatch(self) -> None:
        while True:
            with self._lock:
                if self.busy >= self.workers or not self._queue:
                    return
                _, _, outer, start = heapq.heappop(self._queue)
                if not outer.set_running_or_notify_cancel():  # timed out while waiting
                    continue
                self.busy += 1
            try:
                inner = start()
            except BaseException as exc:  # a broken or closed executor
                self._done(outer, None, exc)
                continue
            inner.add_done_callback(lambda f, outer=outer: self._done(outer, f))

    def _done(self, outer: Future, inner: Future | None,
              error: BaseException | None = None) -> None:
        with self._lock:
            self.busy -= 1
        if inner is not None:
            error = inner.exception() if not inner.cancelled() else RuntimeError("cancelled")
        if error is not None:
            outer.set_exception(error)
        else:
            outer.set_result(inner.result())
        self._dispatch()


_RUNNING: set[asyncio.Task] = set()  # still renders in flight (the loop keeps weak references)


class ClipBusy(RuntimeError):
    """More clips wait than the pool can render soon: the page shows its stills instead."""


class ClipLate(ClipBusy):
    """The clip was not ready within the request's wait bound (it renders on, for the cache)."""


class RenderPool:
    """`size` spawned render processes behind an async API; started and stopped explicitly."""

    def __init__(self, size: int = 2, cache: RenderCache | None = None,
                 timeout: float = 30.0, warm: Sequence[str] = (),
                 gl_threads: int = 1, clip_parts: int | None = None,
                 clip_backlog: int | None = None, nice: int = 0,
                 claim_wait: float = 3.0) -> None:
        if size < 0:
            raise ValueError(f"pool size {size}: expected 0 (in-process) or more workers")
        self.size = size
        self.cache = CACHE if cache is None else cache
        self.timeout = timeout
        self.warm = tuple(warm)
        self.gl_threads = gl_threads  # llvmpipe threads per worker; 0 keeps Mesa's default
        self.nice = nice  # added to the workers' nice value: the request path preempts renders
        # an MP4 clip is rendered in this many parts on the workers at once (remuxed into one
        # file), so one participant's clip is ready sooner; two parts per worker: a still waits
        # for at most a quarter clip, and the worker that drew the poster still takes a share
        # (4 parts cost ~10 % more CPU than 1); clips take turns for the workers
        self.clip_parts = 2 * max(size, 1) if clip_parts is None else max(1, clip_parts)
        # clips waiting or rendering beyond this are refused (ClipBusy) rather than queued for
        # ever: under overload participants get the stills and the request path stays fast
        self.clip_backlog = 2 * max(1, size) if clip_backlog is None else clip_backlog
        # a key another process of the shared store is drawing is awaited this long, then
        # drawn here too (the default clip wait bound: no page waits longer for a still)
        self.claim_wait = claim_wait
        self.clips_refused = 0  # refused at once: the backlog was full
        self.clips_late = 0  # not ready within a request's wait bound
        self.asked: Counter[str] = Counter()  # stills / clips requested (hits, joins, renders)
        self.rendered: Counter[str] = Counter()  # stills / clips this pool actually drew
        self._clip_gates: WeakKeyDictionary[asyncio.AbstractEventLoop, asyncio.Semaphore] = (
            WeakKeyDictionary())
        self._clips: dict[tuple[Any, ...], asyncio.Future[bytes]] = {}
        self._stills: dict[tuple[Any, ...], asyncio.Future[bytes]] = {}
        self.info: dict[str, str] = {}
        self._executor: ProcessPoolExecutor | None = None
        self._dispatcher = _Dispatcher(max(1, size))

    @property
    def started(self) -> bool:
        """True between `start` and `close` (always usable when size is 0)."""
        return self.size == 0 or self._executor is not None

    def start(self) -> None:
        """Spawn the workers and wait until one answers; logs its GL renderer."""
        if self.size == 0 or self._executor is not None:
            return
        self._executor = self._spawn()
        deadline = time.monotonic() + max(self.timeout, 60.0)
        ready: dict[str, dict[str, str]] = {}
        while len(ready) < self.size and time.monotonic() < deadline:  # every worker warmed up
            jobs = [self._executor.submit(_worker_info, 0.05) for _ in range(self.size)]
            ready.update((i["pid"], i) for i in (job.result(timeout=max(self.timeout, 60.0))
                                                  for job in jobs))
        info = next(iter(ready.values()))
        self.info = {k: v for k, v in info.items() if k != "pid"}
        from app.render.probe import is_gpu

        log.info("render pool: %d spawned workers, MUJOCO_GL=%s GL_RENDERER=%s (%s)", len(ready),
                 info.get("backend"), info.get("renderer"),
                 "GPU" if is_gpu(info.get("renderer", "")) else "software rendering, no GPU")

    def _spawn(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.size,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_worker,
                                   initargs=(self.warm, self.gl_threads, self.nice))

    def close(self) -> None:
        """Stop the workers (pending frames are cancelled)."""
        executor, self._executor = self._executor, None
        self._dispatcher.fail_waiting(RuntimeError("the render pool was closed"))
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)

    async def render(self, domain: str, state: Mapping[str, Any], width: int = 640,
                     height: int = 480, highlight: Sequence[str] = (), fmt: str = "jpeg",
                     view: str = "full") -> bytes:
        """The encoded frame of `state` (a ``state_to_dict`` dict), rendered off the loop; a
        request arriving while the same frame renders joins that render."""
        return (await self.render_variants(domain, state, width, height, (highlight,), fmt,
                                           view))[0]

    async def render_variants(self, domain: str, state: Mapping[str, Any], width: int,
                              height: int, highlights: Sequence[Sequence[str]],
                              fmt: str = "jpeg", view: str = "full") -> list[bytes]:
        """The encoded frames of `state` with each of `highlights`: cached, joined while they
        render, or drawn now from one GL render."""
        wanted = [as_highlight(h) for h in highlights]
        parsed = as_state(domain, state)
        keys = [frame_cache_key(domain, parsed, width, height, h, fmt, view) for h in wanted]
        self.asked["still"] += len(keys)
        loop = asyncio.get_running_loop()
        found: dict[tuple[Any, ...], bytes | asyncio.Future[bytes]] = {}
        missing = []
        for key, highlight in zip(keys, wanted, strict=True):
            cached = self.cache.get(key)
            running = self._stills.get(key)
            if cached is not None:
                found[key] = cached
            elif running is not None and running.get_loop() is loop:
                found[key] = running
            elif key not in found:
                found[key] = self._stills[key] = loop.create_future()
                missing.append((key, highlight, found[key]))
        if missing:  # a task: the render goes on for the joiners if this request goes away
            task = asyncio.ensure_future(self._render_missing(domain, state, width, height, fmt,
                                                              view, missing))
            _RUNNING.add(task)
            task.add_done_callback(_RUNNING.discard)
        return [v if isinstance(v, bytes) else await asyncio.shield(v)
                for v in (found[k] for k in keys)]

    async def _render_missing(self, domain: str, state: Mapping[str, Any], width: int,
                              height: int, fmt: str, view: str,
                              missing: list[tuple[tuple[Any, ...], tuple[str, ...],
                                                  asyncio.Future[bytes]]]) -> None:
        """Render the `missing` frames in one job; settle (and forget) their futures (an error
        goes to whoever awaits them). A frame another process is drawing (its claim in the
        shared store) is awaited instead, and drawn here only if that process gives up."""
        for key, _, future in missing:
            future.add_done_callback(partial(self._forget_still, key))
        args = (domain, dict(state), width, height, fmt, view)
        try:
            mine, theirs = [], []
            for item in missing:
                found = self._claim(item[0])
                if isinstance(found, bytes):  # stored meanwhile by another process
                    item[2].set_result(found)
                else:
                    (mine if found else theirs).append(item)
            try:
                frames = await self._draw_stills(args, [h for _, h, _ in mine]) if mine else []
                for (key, _, future), frame in zip(mine, frames, strict=True):
                    self.cache.put(key, frame)
                    future.set_result(frame)
            finally:
                self._release([key for key, _, _ in mine])
            for key, highlight, future in theirs:
                future.set_result(await self._drawn_once(
                    key, partial(self._draw_one_still, args, highlight)))
        except BaseException as exc:  # cancelled too: nobody may wait for ever
            error = exc if isinstance(exc, Exception) else RuntimeError("render cancelled")
            for _, _, future in missing:
                if not future.done():
                    future.set_exception(error)
                    future.exception()  # marked retrieved: those awaiting it re-raise it
            if not isinstance(exc, Exception):
                raise

    async def _draw_stills(self, args: tuple[Any, ...], highlights: list[tuple[str, ...]]
                           ) -> list[bytes]:
        """The frames of one state with each of `highlights`, from one GL render."""
        domain, state, width, height, fmt, view = args
        if self.size == 0:
            frames = await _in_process(partial(_variants_job, domain, state, width, height,
                                               tuple(highlights), fmt, view))
        elif len(highlights) == 1:  # the plain job: what most requests need
            frames = [await self._submit((domain, state, width, height, highlights[0], fmt,
                                          view))]
        else:
            frames = await self._submit((domain, state, width, height, tuple(highlights), fmt,
                                         view), _variants_job)
        self.rendered["still"] += len(highlights)
        return frames

    async def _draw_one_still(self, args: tuple[Any, ...], highlight: tuple[str, ...]) -> bytes:
        return (await self._draw_stills(args, [highlight]))[0]

    def _store(self) -> MediaStore | None:
        return getattr(self.cache, "store", None)

    def _claim(self, key: tuple[Any, ...]) -> bool | bytes:
        """True when this process draws `key` (it holds the store's claim, or there is no
        store), False while another process does; the bytes when that one has stored them."""
        store = self._store()
        if store is None:
            return True
        if not store.claim(key):  # stored already, the claim not yet (or never) released?
            return (store.path(key).exists() and self.cache.get(key)) or False
        found = self.cache.get(key)  # stored between our miss and our claim
        if found is not None:
            store.release(key)
            return found
        return True

    def _release(self, keys: Sequence[tuple[Any, ...]]) -> None:
        store = self._store()
        for key in keys if store is not None else ():
            store.release(key)

    async def _drawn_once(self, key: tuple[Any, ...],
                          draw: Callable[[], Awaitable[bytes]]) -> bytes:
        """`key`'s bytes drawn by one process of all that share the store: by another one that
        claimed it first (awaited, polling the store, at most `claim_wait` s), or by `draw` here
        (after that one gave up, or past the bound)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.claim_wait
        while (found := self._claim(key)) is False and loop.time() < deadline:
            await asyncio.sleep(CLAIM_POLL)
        if isinstance(found, bytes):
            return found
        try:  # past the wait bound, drawn here too (the other claim stays that process's)
            data = await draw()
            self.cache.put(key, data)
        finally:
            if found:
                self._release([key])
        return data

    def _forget_still(self, key: tuple[Any, ...], done: asyncio.Future[bytes]) -> None:
        if self._stills.get(key) is done:
            del self._stills[key]

    async def clip(self, domain: str, step: ClipStep, width: int = 640, height: int = 480,
                   highlight_before: Sequence[str] = (), highlight_after: Sequence[str] = (),
                   fmt: str = "mp4", fps: int | None = None, view: str = "full",
                   wait: float | None = None) -> bytes:
        """The encoded motion clip of `step`: cached, or joined while another request renders it,
        or rendered now: an MP4 in `clip_parts` workers at once, its parts remuxed.

        ClipBusy when the backlog is full; ClipLate when `wait` seconds pass first (the render
        goes on and fills the cache: a replay finds it)."""
        from app.render.motion import FPS

        fps = fps or FPS
        highlight_before, highlight_after = as_highlight(highlight_before), as_highlight(
            highlight_after)
        key = clip_cache_key(domain, step, width, height, fps, highlight_before,
                             highlight_after, fmt, view)
        self.asked["clip"] += 1
        cached = self.cache.get(key)
        if cached is not None:
            return cached
        loop = asyncio.get_running_loop()
        running = self._clips.get(key)
        if running is None or running.get_loop() is not loop:
            if len(self._clips) >= self.clip_backlog:
                self.clips_refused += 1
                raise ClipBusy(f"{len(self._clips)} clips are already waiting or rendering")
            args = (domain, step.as_dict(), width, height, fps, highlight_before,
                    highlight_after, fmt, view)
            running = asyncio.ensure_future(self._render_clip(key, args))
            self._clips[key] = running
            running.add_done_callback(lambda done: self._forget(key, done))
        if wait is None:
            return await asyncio.shield(running)
        try:
            return await asyncio.wait_for(asyncio.shield(running), max(wait, 0.0))
        except TimeoutError as exc:
            self.clips_late += 1
            raise ClipLate(f"the clip was not ready within {wait:g} s") from exc

    def _forget(self, key: tuple[Any, ...], done: asyncio.Future[bytes]) -> None:
        if self._clips.get(key) is done:
            del self._clips[key]

    async def _render_clip(self, key: tuple[Any, ...], args: tuple[Any, ...]) -> bytes:
        loop = asyncio.get_running_loop()
        gate = self._clip_gates.get(loop)
        if gate is None:  # a semaphore belongs to one event loop (tests run several)
            gate = self._clip_gates[loop] = asyncio.Semaphore(max(1, self.size
                                                                  // self.clip_parts))
        return await self._drawn_once(key, partial(self._draw_clip, gate, key, args))

    async def _draw_clip(self, gate: asyncio.Semaphore, key: tuple[Any, ...],
                         args: tuple[Any, ...]) -> bytes:
        """The clip drawn here, in its turn (unless stored while it waited for it): in-process,
        in one worker, or in `clip_parts` parts remuxed. Waiting for another process's draw
        takes no turn."""
        async with gate:
            return self.cache.get(key) or await self._draw_clip_now(args)

    async def _draw_clip_now(self, args: tuple[Any, ...]) -> bytes:
        if self.size == 0:
            clip = await _in_process(partial(_clip_job, *args))
        elif self.clip_parts == 1 or args[7] != "mp4":
            clip = await self._submit(args, _clip_job)
        else:
            from app.render.clip import join_mp4

            n = self.clip_parts
            parts = await asyncio.gather(*(self._submit((*args, (k, n)), _clip_job)
                                           for k in range(n)))
            clip = await asyncio.to_thread(join_mp4, parts)
        self.rendered["clip"] += 1
        return clip

    async def _submit(self, args: tuple[Any, ...], job: Callable[..., bytes] = _render_job
                      ) -> bytes:
        """Run one job in a worker (clip parts after every waiting still); a crashed pool is
        respawned once and the job retried."""
        if self._executor is None:
            raise RuntimeError("RenderPool.render before start() (or after close())")
        priority = CLIP if job is _clip_job else STILL
        for attempt in (1, 2):
            executor = self._executor
            try:
                future = self._dispatcher.submit(priority, partial(executor.submit, job, *args))
                return await asyncio.wait_for(asyncio.wrap_future(future), self.timeout)
            except BrokenProcessPool:
                if attempt == 2:
                    raise
                if self._executor is executor:  # not yet respawned by a concurrent call
                    log.warning("render pool: a worker died; respawning %d workers", self.size)
                    executor.shutdown(wait=False, cancel_futures=True)
                    self._executor = self._spawn()
        raise AssertionError("unreachable")

    def load(self) -> dict[str, int]:
        """What the pool holds now and has done since it started (the dashboard's render card)."""
        return {"workers": self.size, "busy": self._dispatcher.busy,
                "jobs_waiting": self._dispatcher.waiting, "clips_open": len(self._clips),
                "clip_backlog": self.clip_backlog, "clips_refused": self.clips_refused,
                "clips_late": self.clips_late,
                "stills_asked": self.asked["still"], "stills_rendered": self.rendered["still"],
                "clips_asked": self.asked["clip"], "clips_rendered": self.rendered["clip"]}

    async def worker_info(self) -> dict[str, str]:
        """pid and GL details of one worker (of this process when size is 0)."""
        if self.size == 0:
            return await _in_process(_worker_info)
        if self._executor is None:
            raise RuntimeError("RenderPool.worker_info before start()")
        return await asyncio.wrap_future(self._executor.submit(_worker_info))
