"""``create_app(settings)``: the study server assembled from its parts; nothing built at import."""

from __future__ import annotations

import asyncio
import gc
import logging
import sys
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager, suppress
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy import text
from starlette.concurrency import run_in_threadpool

from app.admin import routes as admin_routes
from app.config import REPO_ROOT, Settings
from app.db.engine import READ_ONLY, make_engine, make_sessionmaker
from app.lab import bridge, console
from app.render.board import LoadBoard
from app.render.cache import RenderCache
from app.render.probe import is_gpu, render_status
from app.render.store import MediaStore
from app.study import progress, runtime
from app.study.beliefs import OptionsCache
from app.study.config import load_study_file
from app.study.errors import FlowError
from app.study.file_errors import StudyFileError
from app.study.loading import load_studies
from app.study.runtime import FlowRuntime, FlowSettings
from app.study.updates import UpdateWorker
from app.web import api, images, pages
from app.web.access_log import AccessPrivacy
from app.web.middleware import (
    BodyLimitMiddleware,
    SecurityHeadersMiddleware,
    ServerTimingMiddleware,
    TokenRedactor,
)

log = logging.getLogger(__name__)


def create_app(settings: Settings | None = None) -> FastAPI:
    """A FastAPI app on `settings` (default: the environment); DB must be migrated to head.

    As a server's factory (no `settings`: uvicorn --factory, gunicorn), a study file with a
    mistake ends the start with its one-line message (exit 4, gunicorn's "app failed to load")
    instead of a traceback per worker.
    """
    if settings is None:
        settings = Settings()
        _exit_on_bad_study_files(settings.studies)
    engine = make_engine(settings.database_url, pool_size=settings.db_pool_size)
    factory = make_sessionmaker(engine)
    runtime.attach(engine, FlowRuntime(FlowSettings.of(settings), OptionsCache(),
                                       threading.Condition()))

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        TokenRedactor.install()
        AccessPrivacy.install(settings.access_log_client_addresses,
                              settings.access_log_query_strings)
        with factory() as db:
            app.state.studies = load_studies(db, settings.studies)
            progress.warm(db, app.state.studies)  # round lengths simulated: no page waits
        _warm_imports()
        app.state.render_pool = _start_render_pool(settings, _used_domains(app.state.studies),
                                                   app.state.media_cache)
        worker = UpdateWorker(factory, settings.update_workers,
                              processes=settings.update_processes)
        worker.start()
        app.state.update_worker = worker
        app.state.load_board = LoadBoard(Path(settings.var_dir) / "render-load")
        publisher = asyncio.create_task(images.publish_render_load(app))
        _freeze_startup_objects()
        try:
            yield
        finally:
            publisher.cancel()
            with suppress(asyncio.CancelledError):
                await publisher  # its entry withdrawn
            worker.stop()
            gc.unfreeze()  # (a test process starts many apps: nothing stays frozen after one)
            if app.state.render_pool is not None:
                app.state.render_pool.close()
            engine.dispose()

    app = FastAPI(title="implied-study", version="0.1.0", lifespan=lifespan,
                  docs_url=None, redoc_url=None)  # Swagger UI would load third-party assets
    app.state.settings = settings
    app.state.secret_key = settings.resolved_secret_key()  # an unwritable var dir fails here
    app.state.engine = engine
    app.state.sessionmaker = factory
    app.state.studies = {}
    app.state.render_pool = None
    app.state.media_cache = _media_cache(settings)
    app.add_middleware(SecurityHeadersMiddleware)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(ServerTimingMiddleware)
    _add_error_handlers(app)
    app.include_router(api.router)
    app.include_router(images.router)
    app.add_api_route("/healthz", _healthz, methods=["GET"], tags=["ops"])
    _include_pages(app)
    return app


async def _healthz(request: Request) -> JSONResponse:
    """``{"status", "db", "render", "gl"}``: 200 when db and render are ok, 503 otherwise;
    ``gl`` names the GL backend and GL_RENDERER the render workers use (a GPU or llvmpipe)."""
    def db_status() -> str:
        try:
            with request.app.state.engine.connect() as conn:  # a reader: never the write lock
                conn.execution_options(**{READ_ONLY: True}).execute(text("SELECT 1"))
            return "ok"
        except Exception as exc:  # the probe reports, never raises
            return f"error: {type(exc).__name__}"

    body = {"db": await run_in_threadpool(db_status), "render": _render_status()}
    body = {"status": "ok" if all(v == "ok" for v in body.values()) else "error", **body,
            "gl": _gl_info(request.app)}
    return JSONResponse(body, status_code=200 if body["status"] == "ok" else 503)


def _exit_on_bad_study_files(paths) -> None:  # noqa: ANN001
    """Stop the server's start with one line when a study file cannot be read or validated."""
    for path in paths:
        try:
            load_study_file(path)
        except (StudyFileError, OSError) as error:
            print(f"implied: study file refused: {error}", file=sys.stderr, flush=True)
            raise SystemExit(4) from None


def _gl_info(app: FastAPI) -> dict[str, object]:
    """GL backend / renderer / version of the pool's workers, else of this process once it has
    rendered ({} before: /healthz never makes a GL context); ``gpu`` unless Mesa's software
    rasterisers (llvmpipe, softpipe, swrast) render."""
    pool = getattr(app.state, "render_pool", None)
    info: dict[str, object] = dict(getattr(pool, "info", None) or {})
    if not info and "app.render.renderer" in sys.modules:
        info = dict(sys.modules["app.render.renderer"].gl_info())
    if info.get("renderer"):
        info["gpu"] = is_gpu(str(info["renderer"]))
    return info


def _render_status() -> str:
    return render_status()


def _add_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(FlowError)
    async def flow_error(_request: Request, exc: FlowError) -> JSONResponse:
        return api.flow_error_response(exc)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(_request: Request, exc: RequestValidationError) -> JSONResponse:
        problems = [_describe(e) for e in exc.errors()]
        body: dict = {"detail": "; ".join(problems), "errors": problems}
        unknown = sorted(str(e["loc"][-1]) for e in exc.errors()
                         if e.get("type") == "extra_forbidden" and e.get("loc"))
        if unknown:
            body["unknown"] = unknown  # the same key the flow's own 422s use
        return JSONResponse(body, status_code=422)


def _describe(error: dict) -> str:
    """``body.position: Input should be a valid integer (got 'x')``."""
    where = ".".join(str(p) for p in error.get("loc", ()))
    got = error.get("input")
    shown = repr(got)[:60] if not isinstance(got, dict) else "an object"
    return f"{where}: {error.get('msg', 'invalid')} (got {shown})"


def _include_pages(app: FastAPI) -> None:
    """The participant pages, the admin area and /static."""
    app.include_router(pages.router)
    app.include_router(admin_routes.router)
    app.include_router(bridge.router)  # lab mode: the robot executor's WebSocket
    app.include_router(console.router)  # lab mode: the operator console
    static = REPO_ROOT / "static"
    if static.is_dir():
        app.mount("/static", StaticFiles(directory=Path(static)), name="static")


def _warm_imports() -> None:
    """Import the learner before the first participant needs it (first-request latency)."""
    # warm-up: importing is the point
    import app.learning.evidence  # noqa: F401
    import app.learning.implication  # noqa: F401
    import app.learning.learner  # noqa: F401
    import app.learning.policy  # noqa: F401


def _freeze_startup_objects() -> None:
    """Keep what startup built (modules, configs, ~150k objects) out of every later collection.

    A launch's burst of requests allocates enough to trigger the collector's full passes, and
    each walked the whole startup heap on the event loop while the burst waited (40 % of a
    burst's samples, py-spy). `gc.freeze` is the standard library's remedy (docs: "gc.freeze");
    no `gc.collect()` first: startup leaves little garbage, and a test process starts hundreds
    of apps."""
    gc.freeze()


def _used_domains(studies: dict) -> tuple[str, ...]:
    """The domains the loaded studies' tasks and practices use: the render workers warm these."""
    used = {t.domain for c in studies.values() for t in c.tasks}
    used |= {c.practice.domain for c in studies.values() if c.practice is not None}
    return tuple(sorted(used))


def _media_cache(settings: Settings):
    """The app's cache of rendered stills and clips: memory in front of the var dir's shared
    store (every process on that var dir serves what any of them rendered)."""
    if settings.media_cache_bytes <= 0:
        return RenderCache()
    return RenderCache(store=MediaStore(Path(settings.var_dir) / "media",
                                        settings.media_cache_bytes))


def _start_render_pool(settings: Settings, warm: tuple[str, ...] = (), cache=None):  # noqa: ANN001
    """A started render pool of the configured size, or None (images render in this process's
    render thread, through `app.web.images.media_pool`)."""
    if settings.render_pool_size <= 0:
        return None
    # deferred: loads PIL
    from app.render.pool import RenderPool

    pool = RenderPool(settings.render_pool_size, nice=settings.render_nice,
                      clip_parts=settings.render_clip_parts, warm=warm, cache=cache,
                      claim_wait=settings.clip_wait_seconds)  # another process drawing it
    pool.start()
    return pool




