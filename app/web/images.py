"""``/s/{token}/img/{ref}.jpg``: the rendered state a page shows, via the render pool."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from app.study.images import image_state

router = APIRouter(include_in_schema=False)


async def render(request: Request, domain: str, state: dict, highlight: tuple) -> bytes:
    """JPEG bytes from the app's render pool, or in a worker thread when there is none."""
    settings = request.app.state.settings
    size = (settings.render_width, settings.render_height)
    pool = getattr(request.app.state, "render_pool", None)
    if pool is not None:
        return await pool.render(domain, state, size[0], size[1], highlight, "jpeg")
    from app.render import render_jpeg

    return await run_in_threadpool(render_jpeg, domain, state, size[0], size[1], highlight)


@router.get("/s/{token}/img/{ref}.jpg")
async def state_image(request: Request, token: Annotated[str, Path(max_length=64)],
                      ref: Annotated[str, Path(max_length=40)]) -> Response:
    """The picture of one stored state of the token's session (immutable, so cacheable)."""

    def lookup():
        with request.app.state.sessionmaker() as db:
            return image_state(db, token, ref)

    domain, state, highlight = await run_in_threadpool(lookup)
    body = await render(request, domain, state, highlight)
    return Response(body, media_type="image/jpeg",
                    headers={"Cache-Control": "private, max-age=86400, immutable"})
