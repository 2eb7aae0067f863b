"""Participant HTML pages: landing, start, and one URL per session that shows the current page.

Routes parse, call `app.study.flow`, render. The server owns the position (oTree style): every POST
carries the page's `position` and `kind`; a stale one changes nothing and redirects to the current
page (Post/Redirect/Get, 303). Every participant response carries `Cache-Control: no-store` and
`Referrer-Policy: no-referrer`, because the session token is in the URL.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping
from typing import Any
from urllib.parse import urlencode

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.formparsers import MultiPartException

from app.study import flow, limits
from app.study.registry import PAGE_KINDS
from app.study.starts import StartRequest
from app.study.validation import RECRUITMENT_KEYS
from app.web import forms
from app.web.client import client_address, is_https
from app.web.deps import SessionDep
from app.web.images import prefetch_clip
from app.web.start_limits import start_limits
from app.web.start_queue import start_queue
from app.web.templating import templates

logger = logging.getLogger(__name__)
router = APIRouter(include_in_schema=False, default_response_class=HTMLResponse)

PRIVATE_HEADERS = {"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"}
MAX_LABEL = 64
DEFAULT_BODY_LIMIT = 64 * 1024
_TOKEN = re.compile(r"[A-Za-z0-9_\-]{16,128}")
_RECRUITMENT_VALUE = re.compile(r"[A-Za-z0-9_\-.]{1,64}")
_FORM_TYPES = ("application/x-www-form-urlencoded", "multipart/form-data")
RESUME_COOKIE = "implied_session_"  # + study id: this browser's session of that study
RESUME_SECONDS = 7 * 24 * 3600
NOTICE_COOKIE = "implied_notice"  # a one-shot message for the next view of /s/<token>
STALE_NOTICE = (
    "This page had already been answered (in another tab or window, or before you went back), "
    "so the answer you just sent was not stored; below is the page you are on now, with what "
    "was stored first."
)

class FormProblem(Exception):
    """A request body the page cannot read (too big, wrong type, malformed): `status` says which."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


async def read_fields(request: Request) -> dict[str, str]:
    """The posted form as one string per name, within the size and field limits."""
    settings = getattr(request.app.state, "settings", None)
    limit = getattr(settings, "max_body_bytes", None) or DEFAULT_BODY_LIMIT
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > limit:
        raise FormProblem(413, "The form is too large.")
    if not request.headers.get("content-type", "").lower().startswith(_FORM_TYPES):
        raise FormProblem(415, "Please submit the page's form.")
    body = await request.body()
    if len(body) > limit:
        raise FormProblem(413, "The form is too large.")
    try:
        form = await request.form(max_files=0, max_fields=forms.MAX_FIELDS + 1)
        return forms.fields_of(form.multi_items())
    except ValueError as exc:
        raise FormProblem(422, str(exc)) from None
    except (HTTPException, MultiPartException) as exc:  # starlette's multipart parser errors
        raise FormProblem(400, "The form could not be read.") from exc


# --- landing and start ---------------------------------------------------------------------------


@router.get("/", name="landing")
def landing(request: Request, db: SessionDep) -> Response:
    """The default (or only) study's start page, else the list of studies open now."""
    studies = open_studies(request)
    default = getattr(request.app.state.settings, "default_study", None)
    if default not in studies and len(studies) == 1:
        default = next(iter(studies))
    query = urlencode(recruitment_query(request))
    suffix = f"?{query}" if query else ""
    if default not in studies:  # a list of studies: carry on with this browser's open session
        for study_id in sorted(studies):
            token = _resumable(request, db, study_id, recruitment_query(request))
            if token is not None:
                return _redirect_to_session(request, token)
    if default in studies:
        return _private(RedirectResponse(_url(request, f"/start/{default}{suffix}"), 303))
    listed = [{"title": studies[k].title, "url": _url(request, f"/start/{k}{suffix}")}
              for k in sorted(studies)]
    return _private(templates.TemplateResponse(request, "landing.html", {"studies": listed}))


@router.get("/start/{study_id}", name="start")
async def start_form(request: Request, study_id: str) -> Response:
    """A one-button page that starts a session (a GET never creates one: link previews prefetch).

    On the event loop, without a database session: at a launch hundreds open it at once, and
    each waited twice for a worker thread (the session, then the page) behind the others."""
    study = open_studies(request).get(study_id)
    if study is None:
        return _error(request, 404, "Study not found", "There is no open study at this address.")
    token = await _resumable_token(request, study_id, recruitment_query(request))
    if token is not None:  # Back to the welcome page, or the link opened again: carry on
        return _redirect_to_session(request, token)
    malformed = limits.recruitment_problem(study, recruitment_query(request))
    if not malformed and getattr(study, "require_recruitment", False) and \
            "PROLIFIC_PID" not in recruitment_query(request):
        malformed = ("PROLIFIC_PID", "it has no PROLIFIC_PID")
    if malformed:  # refused here, not after "Begin" (issue 20)
        return _error(request, 422, "This study link is not complete",
                      f"The link that brought you here is damaged ({malformed[1]}). Please open "
                      "the study again from the page where you found it (for Prolific: your "
                      "Prolific study page), or write to the researchers if it keeps happening.")
    context = {"study": study, "recruitment": recruitment_query(request),
               "post_url": _url(request, f"/start/{study_id}")}
    return _private(templates.TemplateResponse(request, "start.html", context))


def recruitment_query(request: Request) -> dict[str, str]:
    """The recruitment ids (Prolific's) of the query string; anything else is dropped."""
    return {k: v for k, v in request.query_params.items() if k in RECRUITMENT_KEYS and v}


def open_studies(request: Request) -> Mapping[str, Any]:
    """{study id: config} of the studies this server loaded at start (configs have `.title`)."""
    return getattr(request.app.state, "studies", None) or {}


@router.post("/start/{study_id}")
async def start(request: Request, study_id: str) -> Response:
    """Create the session from the start form and send the participant to its first page."""
    if study_id not in open_studies(request):
        return _error(request, 404, "Study not found", "There is no open study at this address.")
    try:
        fields = await read_fields(request)
        recruitment, label = parse_start(fields)
        if not getattr(open_studies(request)[study_id], "participant_number", False):
            label = None  # no box on the page: nothing typed may reach the export (issue 23)
    except FormProblem as exc:
        return _error(request, exc.status, "This form could not be used", exc.message)
    except ValueError as exc:
        return _error(request, 422, "This form could not be used", str(exc))
    token = await _resumable_token(request, study_id, recruitment)
    if token is not None:  # a second "Begin" from this browser: never a second session
        return _redirect_to_session(request, token)
    wait = start_limits(request.app).check(study_id, client_address(request))
    if wait:
        response = _error(request, 429, "Too many people are starting right now",
                          f"Please wait {wait} seconds and press Begin again.")
        response.headers["Retry-After"] = str(wait)
        return response
    try:
        token, _ = await start_queue(request.app).start(
            StartRequest(study_id, recruitment, label, _cookie_token(request, study_id)),
            flow.start_many)
    except flow.FlowError as exc:
        return _error(request, exc.status, "The study could not start", exc.message)
    response = _redirect_to_session(request, token)
    response.set_cookie(_resume_cookie(study_id), token, max_age=RESUME_SECONDS,
                        path=_url(request, "/"), httponly=True, samesite="lax",
                        secure=is_https(request))  # directly or via the trusted proxy
    return response


def _resume_cookie(study_id: str) -> str:
    """The resume cookie's name for `study_id` (cookie names allow letters, digits, - and _)."""
    return RESUME_COOKIE + re.sub(r"[^A-Za-z0-9_\-]", "-", study_id)


def _resumable(request: Request, db: Any, study_id: str,
               recruitment: Mapping[str, str]) -> str | None:
    """The token of this browser's unfinished session of the study (its cookie), else None."""
    token = _cookie_token(request, study_id)
    if token is None:
        return None
    return token if flow.unfinished(db, study_id, token, dict(recruitment)) else None


async def _resumable_token(request: Request, study_id: str,
                           recruitment: Mapping[str, str]) -> str | None:
    """`_resumable`, reading the database (in a worker thread, a session of its own) only when
    this browser has a resume cookie: a launch's first visits have none."""
    if _cookie_token(request, study_id) is None:
        return None
    return await _in_thread(_resumable_in_session, request, study_id, recruitment)


def _resumable_in_session(request: Request, study_id: str,
                          recruitment: Mapping[str, str]) -> str | None:
    with request.app.state.sessionmaker() as db:
        return _resumable(request, db, study_id, recruitment)


def _cookie_token(request: Request, study_id: str) -> str | None:
    """This browser's resume cookie of the study, when it has a token's shape."""
    token = request.cookies.get(_resume_cookie(study_id))
    return token if token and _TOKEN.fullmatch(token) else None


def parse_start(fields: Mapping[str, str]) -> tuple[dict[str, str], str | None]:
    """Recruitment ids (Prolific's, checked for shape) and the optional participant label."""
    recruitment = {}
    for key in RECRUITMENT_KEYS:
        value = fields.get(key, "").strip()
        if value:
            if not _RECRUITMENT_VALUE.fullmatch(value):
                raise ValueError(f"{key} has an unexpected form.")
            recruitment[key] = value
    label = fields.get("label", "").strip() or None
    if label is not None and len(label) > MAX_LABEL:
        raise ValueError(f"The participant label may have at most {MAX_LABEL} characters.")
    return recruitment, label


# --- the session page ----------------------------------------------------------------------------


@router.get("/s/{token}", name="session_page")
def show(request: Request, token: str, db: SessionDep) -> Response:
    """Whatever page the server says the participant is on (refresh and back land here)."""
    if not _TOKEN.fullmatch(token):
        return _unknown_session(request)
    try:
        page = flow.current_page(db, token)
    except flow.FlowError as exc:
        return _flow_error_page(request, exc)
    stale = request.cookies.get(NOTICE_COOKIE) == "stale"
    response = render_page(request, token, page, notice=STALE_NOTICE if stale else None)
    if stale:
        response.delete_cookie(NOTICE_COOKIE, path=_url(request, f"/s/{token}"))
    return response


@router.post("/s/{token}")
async def answer(request: Request, token: str, db: SessionDep) -> Response:
    """Submit the current page's form; stale or replayed posts go back to the current page.

    The envelope (position, kind) is checked against the session row before the page is built,
    and the page is built once: to read the form, and to show it again with what was wrong."""
    if not _TOKEN.fullmatch(token):
        return _unknown_session(request)
    try:
        fields = await read_fields(request)
        position, kind = forms.parse_envelope(fields)
    except (FormProblem, ValueError) as exc:
        return await _form_problem(request, token, db, exc)
    try:
        page = await _in_thread(flow.page_at, db, token, position, kind)
    except flow.StaleSubmission:
        return _stale(request, token)  # another tab, Back, a replay: nothing is stored
    except flow.FlowError as exc:
        return _flow_error_page(request, exc)
    try:
        payload = forms.parse_payload(kind, fields, page.context)
    except ValueError as exc:
        detail = {"missing": getattr(exc, "missing", [])}
        return render_page(
            request, token, page, error=str(exc), detail=detail, submitted=fields, status=422
        )
    try:
        limits.check_payload(payload)  # 422 naming a field no database can store
        clip = await _in_thread(flow.apply, db, token, position, kind, payload)  # then redirect
    except flow.StaleSubmission:
        return _stale(request, token)
    except flow.FlowError as exc:
        logger.info("refused %s at %s: %s", kind, position, exc.message)  # the technical detail
        return render_page(
            request, token, page, error=_participant_text(exc), detail=exc.detail,
            submitted=fields, status=exc.status,
        )  # fmt: skip
    prefetch_clip(request.app, clip)  # both actions are known: the step's clip renders while
    return _redirect_to_session(request, token)  # the browser follows the redirect


async def _form_problem(request: Request, token: str, db: Any, exc: Exception) -> Response:
    """The current page again, saying why its form could not be read (nothing is stored)."""
    try:
        page = await _in_thread(flow.current_page, db, token)
    except flow.FlowError as error:
        return _flow_error_page(request, error)
    status = exc.status if isinstance(exc, FormProblem) else 422
    message = exc.message if isinstance(exc, FormProblem) else str(exc)
    return render_page(request, token, page, error=message, status=status)


def render_page(
    request: Request,
    token: str,
    page: Any,
    *,
    error: str | None = None,
    notice: str | None = None,
    detail: Mapping[str, Any] | None = None,
    submitted: Mapping[str, str] | None = None,
    status: int = 200,
) -> Response:
    """The template of `page.kind` with its context, an optional error and the answers to keep."""
    kind = PAGE_KINDS.get(page.kind)
    if kind is None:
        return _error(request, 500, "Something went wrong", "This page cannot be shown.")
    missing = missing_names(detail or {})
    context = {
        "page": page,
        "kind": kind,
        "c": page.context,
        "post_url": _url(request, f"/s/{token}"),
        "error": error,
        "notice": notice,
        "missing": missing_texts(page.context, missing),
        "missing_names": set(missing),
        "submitted": dict(submitted or {}),
    }
    template = kind.template
    if page.context.get("lab") and kind.in_lab_by_operator:
        template = "lab_step.html"  # lab mode: the operator console records the step
    response = templates.TemplateResponse(request, template, context, status_code=status)
    return _private(response)


def missing_names(detail: Mapping[str, Any]) -> list[str]:
    """Form names of what a refusal lists as missing (the flow names labels by key + agent)."""
    missing = [str(m) for m in detail.get("missing", []) or []]
    agent = detail.get("agent")
    if agent in ("robot", "human"):
        return [f"{agent}_label:{m}" for m in missing]
    return missing


def missing_texts(context: Mapping[str, Any], missing: list[str]) -> list[str]:
    """What the participant still has to answer, in the page's words rather than form names."""
    words = {f["name"]: f["label"] for f in context.get("fields", [])}
    for prefix, key in (("robot_label", "robot_unchosen"), ("human_label", "human_unchosen")):
        who = "Robot" if prefix == "robot_label" else "You"
        for act in context.get(key, []):
            words[f"{prefix}:{act['key']}"] = f"{who}: {act['text']}"
    return [words.get(m, m) for m in missing]


# --- helpers -------------------------------------------------------------------------------------


def _participant_text(exc: Exception) -> str:
    """The plain sentence a refusal shows on the page (keys and field names stay in the log)."""
    return getattr(exc, "participant_text", None) or getattr(exc, "message", str(exc))


async def _in_thread(func: Any, *args: Any) -> Any:
    """Run a synchronous flow call off the event loop."""
    return await run_in_threadpool(func, *args)


def _url(request: Request, path: str) -> str:
    """`path` under the app's root path."""
    return request.scope.get("root_path", "").rstrip("/") + path


def _private(response: Response) -> Response:
    """No caching and no referrer: the URL holds the session token."""
    response.headers.update(PRIVATE_HEADERS)
    return response


def _redirect_to_session(request: Request, token: str) -> Response:
    """Post/Redirect/Get to the session's one URL."""
    return _private(RedirectResponse(_url(request, f"/s/{token}"), status_code=303))


def _stale(request: Request, token: str) -> Response:
    """Redirect to the current page, which then says once that this answer was not stored."""
    response = _redirect_to_session(request, token)
    response.set_cookie(NOTICE_COOKIE, "stale", max_age=120, path=_url(request, f"/s/{token}"),
                        httponly=True, samesite="lax", secure=request.url.scheme == "https")
    return response


def _error(request: Request, status: int, title: str, message: str) -> Response:
    """The error page with `status`."""
    context = {"title": title, "message": message}
    return _private(templates.TemplateResponse(request, "error.html", context, status_code=status))


def _unknown_session(request: Request) -> Response:
    """404 for a token that is malformed or unknown; says nothing about which."""
    return _error(
        request, 404, "Link not valid",
        "This study link is not valid. Please use the link you were given, or contact the "
        "researchers.",
    )  # fmt: skip


def _flow_error_page(request: Request, exc: Exception) -> Response:
    """A flow error raised before any page is known (e.g. an unknown session token)."""
    if getattr(exc, "status", 400) == 404:
        return _unknown_session(request)
    message = getattr(exc, "message", None) or str(exc)
    return _error(request, getattr(exc, "status", 400), "Something went wrong", message)
