"""``/s/{token}/img/{ref}.jpg`` and ``/s/{token}/clip/{ref}.mp4|webp``: what a page shows, via the
render pool (a clip is prefetched when the action is submitted; see docs/rendering.md)."""

from __future__ import annotations

import asyncio
import logging
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from app.render.board import PUBLISH_SECONDS
from app.study.errors import FlowError
from app.study.images import Clip, read_clip_step, read_image_state

router = APIRouter(include_in_schema=False)
log = logging.getLogger(__name__)
IMMUTABLE = {"Cache-Control": "private, max-age=86400, immutable"}
# a clip refused as busy or late renders on into the cache: static/clip.js asks again after
# 2.5 s and 5 s, and the 503 says so (body `retry`, header Retry-After)
CLIP_RETRY_AFTER = 3
VIEW = "table"  # the pages show the table, not the empty wall above and floor below it


async def render(request: Request, domain: str, state: dict, highlight: tuple) -> bytes:
    """JPEG bytes of the table view (a crop of a render_width x render_height frame), from the
    app's shared media cache or its render pool (this process's render thread when none)."""
    settings = request.app.state.settings
    size = (settings.render_width, settings.render_height)
    return await media_pool(request.app).render(domain, state, size[0], size[1], highlight,
                                                "jpeg", VIEW)


@router.get("/s/{token}/img/{ref}.jpg")
async def state_image(request: Request, token: Annotated[str, Path(max_length=64)],
                      ref: Annotated[str, Path(max_length=40)]) -> Response:
    """The picture of one stored state of the token's session (immutable, so cacheable)."""

    domain, state, highlight = await run_in_threadpool(image_state, request.app, token, ref)
    return await jpeg_response(request, domain, state, highlight)


def image_state(app: Any, token: str, ref: str) -> tuple[str, dict, tuple]:
    """(domain, state, highlight) of the picture, in a thread (a step picture: one read)."""
    return read_image_state(app.state.engine, app.state.sessionmaker, token, ref)


async def jpeg_response(request: Request, domain: str, state: dict, highlight: tuple) -> Response:
    """The rendered state as a JPEG (a stored state never changes, so it may be cached)."""
    body = await render(request, domain, state, highlight)
    return Response(body, media_type="image/jpeg", headers=IMMUTABLE)


def media_pool(app: Any):
    """The app's render pool, or an in-process one (size 0) made on first use; both on the
    app's shared media cache."""
    pool = getattr(app.state, "render_pool", None)
    if pool is None:
        pool = getattr(app.state, "media_pool", None)
        if pool is None:
            from app.render.pool import RenderPool

            pool = app.state.media_pool = RenderPool(
                size=0, cache=getattr(app.state, "media_cache", None))
    return pool


async def clip_bytes(app: Any, domain: str, step: dict, highlights: tuple[tuple, tuple],
                     fmt: str, wait: float | None = None) -> bytes:
    """The clip of `step` at `clip_size` of the server's picture size (the browser scales it to
    the picture's box), from the pool (cached, joined or new; ClipLate after `wait` s)."""
    from app.render.clip import ClipStep, clip_size

    settings = app.state.settings
    width, height = clip_size(settings.render_width, settings.render_height)
    return await media_pool(app).clip(domain, ClipStep.of(step), width, height, highlights[0],
                                      highlights[1], fmt, view=VIEW, wait=wait)


def clip_response(body: bytes, fmt: str) -> Response:
    from app.render.clip import MEDIA_TYPES

    return Response(body, media_type=MEDIA_TYPES[fmt], headers=IMMUTABLE)


@router.get("/s/{token}/clip/{ref}.{fmt}")
async def step_clip(request: Request, token: Annotated[str, Path(max_length=64)],
                    ref: Annotated[str, Path(max_length=40)],
                    fmt: Annotated[str, Path(pattern="^(mp4|webp)$")]) -> Response:
    """The motion clip of the step that led to image `ref`; 503 when it cannot be rendered (the
    page then keeps its stills, silently)."""

    from app.render.pool import ClipBusy, ClipLate

    domain, step, before, after = await run_in_threadpool(read_clip_step,
                                                          request.app.state.engine, token, ref)
    try:
        body = await clip_bytes(request.app, domain, step, (before, after), fmt,
                                wait=request.app.state.settings.clip_wait_seconds)
    except ClipBusy as exc:  # overloaded or late: the stills show the step, no page waits
        raise FlowError(503, "This clip is not ready yet; the pictures show the step."
                        if isinstance(exc, ClipLate) else
                        "Too many clips are being made; the pictures show the step.",
                        {"retry": True, "retry_after": CLIP_RETRY_AFTER}) from exc
    except Exception as exc:  # the page falls back to the stills; the log says why
        log.warning("clip %s of a session failed: %r", ref, exc)
        raise FlowError(503, "This clip cannot be shown; the pictures show the step.",
                        {"retry": False}) from exc
    return clip_response(body, fmt)


def render_load(app: Any) -> dict[str, Any]:
    """Every server process's render pools now and since they started (this one's as of now,
    the others' as published, app/render/board.py), and the share of media served without
    drawing: the dashboard's render card, where a box running hot shows."""
    own = media_pool(app).load()
    board = getattr(app.state, "load_board", None)
    load = board.total(own) if board is not None else {**own, "processes": 1}
    asked = load["stills_asked"] + load["clips_asked"]
    drawn = load["stills_rendered"] + load["clips_rendered"]
    load["reused"] = (asked - drawn) / asked if asked else None
    load["shared_store"] = getattr(getattr(app.state, "media_cache", None), "store",
                                   None) is not None
    return load


async def publish_render_load(app: Any) -> None:
    """Write this process's render load to the board every few seconds, until cancelled."""
    board = app.state.load_board
    try:
        while True:
            try:
                board.publish(media_pool(app).load())
            except OSError as exc:  # a full or read-only disk: the card shows this process only
                log.warning("render load not published: %r", exc)
            await asyncio.sleep(PUBLISH_SECONDS)
    finally:
        board.withdraw()


def prefetch_clip(app: Any, clip: Clip | None) -> None:
    """Start rendering the clip of the step just submitted (`flow.apply` returned it; only with
    a real render pool: the in-process fallback of tests and one-user dev renders a clip when
    it is first asked for)."""
    import asyncio

    pool = getattr(app.state, "render_pool", None)
    if pool is None or clip is None:
        return
    from app.render.clip import clip_format

    async def prefetch() -> None:
        domain, step, before, after = clip
        size = (app.state.settings.render_width, app.state.settings.render_height)
        # the page asks for the two stills now (the After one is the clip's poster; its
        # request joins this render): the pool renders them before the clip's parts, which
        # start as soon as a worker is free. The state after, untagged, is the next action
        # page's picture: drawn from the same GL render.
        await asyncio.gather(pool.render(domain, step["state_before"], *size, before, "jpeg",
                                         VIEW),
                             pool.render_variants(domain, step["state_after"], *size,
                                                  (after, ()), "jpeg", VIEW),
                             clip_bytes(app, domain, step, (before, after), clip_format()))

    task = asyncio.ensure_future(prefetch())
    _PREFETCHES.add(task)
    task.add_done_callback(_prefetched)


_PREFETCHES: set = set()


def _prefetched(task) -> None:
    from app.render.pool import ClipBusy

    _PREFETCHES.discard(task)
    error = None if task.cancelled() else task.exception()
    if error is not None and not isinstance(error, ClipBusy):  # busy: the stills will show
        log.warning("clip prefetch failed: %r", error)
