"""JSON API (``/api/v1``): the participant flow for bots, load tests and a robot bridge.

A session is authorised by its opaque token, in the path or as ``Authorization: Bearer <token>``.
Stale submissions answer 409 with the current page; refused ones 4xx with what was wrong.
"""

from __future__ import annotations

import logging
from typing import Annotated, Any

from anyio import from_thread
from fastapi import APIRouter, Header, HTTPException, Path, Request
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field

from app.study import flow, limits, starts
from app.study.known import unknown_message
from app.study.starts import StartRequest
from app.web.client import client_address
from app.web.deps import SessionDep
from app.web.images import prefetch_clip
from app.web.start_limits import start_limits
from app.web.start_queue import start_queue

router = APIRouter(prefix="/api/v1", tags=["participant"])
log = logging.getLogger(__name__)

TokenPath = Annotated[str, Path(min_length=20, max_length=64, pattern=r"^[A-Za-z0-9_\-]+$")]


class PageOut(BaseModel):
    """A page of the flow: its kind, the position the next POST must carry, its context."""

    kind: str
    position: int
    context: dict[str, Any]


RecruitmentText = Annotated[str, Field(min_length=1, max_length=200)]


class RecruitmentIn(BaseModel):
    """The recruiter's ids; the schema lists exactly the ones the flow accepts."""

    model_config = ConfigDict(extra="forbid")
    PROLIFIC_PID: RecruitmentText | None = None
    STUDY_ID: RecruitmentText | None = None
    SESSION_ID: RecruitmentText | None = None


class StartIn(BaseModel):
    """Recruitment ids (PROLIFIC_PID, STUDY_ID, SESSION_ID) and/or a generic participant label."""

    model_config = ConfigDict(extra="forbid")
    recruitment: RecruitmentIn = RecruitmentIn()
    label: Annotated[str, Field(max_length=200)] | None = None


class StartOut(BaseModel):
    """The new session's token (keep it secret) and its first page."""

    token: str
    page: PageOut


class SubmitIn(BaseModel):
    """One submission: the page it answers (position and kind) and the page's payload."""

    model_config = ConfigDict(extra="forbid")
    position: int = Field(ge=0, le=1_000_000)
    kind: str = Field(max_length=32)
    payload: dict[str, Any] = {}


class ErrorOut(BaseModel):
    """A refused request: what was wrong (``detail``) and, where it applies, lists of keys."""

    detail: str
    missing: list[str] | None = None
    unknown: list[str] | None = None


class StaleOut(BaseModel):
    """A stale or replayed submission: nothing changed; this is the current page."""

    detail: str
    page: PageOut


_ERRORS = {404: {"model": ErrorOut}, 422: {"model": ErrorOut}}
_BODY_ERRORS = {400: {"model": ErrorOut, "description": "body is not valid UTF-8 / JSON"},
                413: {"model": ErrorOut, "description": "body larger than max_body_bytes"}}


def page_out(page: flow.Page) -> PageOut:
    """The API form of a flow page."""
    return PageOut(kind=page.kind, position=page.position, context=page.context)


def page_response(page: flow.Page) -> Response:
    """A page as the JSON body FastAPI would make of it (`response_model=PageOut`), encoded here:
    returning the model made FastAPI validate it again in a second worker-thread hop."""
    return Response(page_out(page).model_dump_json(by_alias=True), media_type="application/json")


def flow_error_response(exc: flow.FlowError) -> JSONResponse:
    """The JSON body of a refused submission (a `retry_after` in it is also the header)."""
    retry_after = exc.detail.get("retry_after")
    headers = {"Retry-After": str(retry_after)} if retry_after is not None else None
    return JSONResponse({"detail": exc.message, **exc.detail}, status_code=exc.status,
                        headers=headers)


def _bearer(authorization: str | None) -> str:
    if authorization and authorization.lower().startswith("bearer "):
        return authorization[7:].strip()
    raise flow.FlowError(401, "missing 'Authorization: Bearer <token>'")


@router.post("/studies/{study_id}/sessions", response_model=StartOut, status_code=201,
             responses={**_ERRORS, **_BODY_ERRORS})
async def start(study_id: Annotated[str, Path(max_length=64)], body: StartIn,
                request: Request) -> StartOut:
    """Start a session in a study (assignment, balanced over the study's cells, at consent).

    The starts that arrive together are made in one transaction (app.web.start_queue): at a
    launch hundreds arrive at once, and one transaction each queued them for the write lock."""
    wait = start_limits(request.app).check(study_id, client_address(request))
    if wait:
        raise HTTPException(429, f"too many starts from this address or for this study; "
                                 f"try again in {wait} s", headers={"Retry-After": str(wait)})
    recruitment = body.recruitment.model_dump(exclude_none=True)
    try:
        token, page = await start_queue(request.app).start(
            StartRequest(study_id, recruitment, body.label), starts.start_many)
    except flow.FlowError as exc:
        served = getattr(request.app.state, "studies", None) or {}
        if exc.status == 404 and study_id not in served:  # `implied bots --study` typo
            raise flow.FlowError(404, unknown_message(study_id, served), say=exc.say) from None
        raise
    return StartOut(token=token, page=page_out(page))


@router.get("/sessions/{token}", response_model=PageOut, responses=_ERRORS)
def get_page(token: TokenPath, db: SessionDep) -> PageOut:
    """The session's current page."""
    return page_out(flow.current_page(db, token))


@router.post("/sessions/{token}/submit", response_model=PageOut,
             responses={**_ERRORS, **_BODY_ERRORS, 409: {"model": StaleOut}})
def submit(token: TokenPath, body: SubmitIn, request: Request) -> Response:
    """Answer the current page; returns the next one (409 + current page when stale)."""
    return _submit_in_session(token, body, request)


@router.get("/session", response_model=PageOut, responses={**_ERRORS, 401: {"model": ErrorOut}})
def get_page_bearer(db: SessionDep,
                    authorization: Annotated[str | None, Header()] = None) -> PageOut:
    """The current page of the session named by the bearer token."""
    return page_out(flow.current_page(db, _bearer(authorization)))


@router.post("/session/submit", response_model=PageOut,
             responses={**_ERRORS, **_BODY_ERRORS, 401: {"model": ErrorOut},
                        409: {"model": StaleOut}})
def submit_bearer(body: SubmitIn, request: Request,
                  authorization: Annotated[str | None, Header()] = None) -> Response:
    """Answer the current page of the bearer token's session."""
    return _submit_in_session(_bearer(authorization), body, request)


def _submit_in_session(token: str, body: SubmitIn, request: Request) -> Response:
    """`_submit` in a database session of its own, opened and closed in the route's thread (as
    a dependency, FastAPI entered and left it in two more worker-thread hops a request)."""
    with request.app.state.sessionmaker() as db:
        return _submit(db, token, body, request)


def _prefetch(request: Request, clip: flow.Clip | None) -> None:
    """Schedule the clip on the event loop; a failure here never fails the submission."""
    if clip is None:
        return
    try:
        from_thread.run_sync(prefetch_clip, request.app, clip)
    except Exception as exc:  # the clip then renders when first asked for
        log.warning("clip prefetch not scheduled: %r", exc)


def _submit(db: Any, token: str, body: SubmitIn, request: Request) -> Response:
    try:
        limits.check_payload(body.payload)  # 422 naming a field no database can store
        shown, clip = flow.answer(db, token, body.position, body.kind, body.payload)
        page = page_response(shown)
        _prefetch(request, clip)  # committed: render its clip now (docs/rendering.md)
        return page
    except flow.StaleSubmission as exc:
        page = page_out(flow.current_page(db, token))
        return JSONResponse({"detail": f"stale submission: {exc}", "page": page.model_dump()},
                            status_code=409)
