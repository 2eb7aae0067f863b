"""The admin area, mounted at /admin: login, dashboard, sessions, exclusion, withdrawal, export.

Every route needs an admin/experimenter login (participants' tokens never count); every POST
needs the CSRF token. Pages are server-rendered; the sessions table refreshes through htmx.
"""

from __future__ import annotations

import json
from datetime import timedelta
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.admin import accounts, audit, auth, charts, csrf, monitor, visibility
from app.admin.deps import (
    DB,
    AdminDep,
    PostAdminDep,
    ReadDB,
    admin_settings,
    require_admin_role,
    secret,
)
from app.admin.paging import page_of
from app.admin.session_length import session_length
from app.admin.withdraw import withdraw_session
from app.db import models as m
from app.db.admin_models import EXCLUSION_REASONS, SessionExclusion
from app.export import data_view
from app.export.answers import session_answers
from app.web.templating import templates

router = APIRouter(prefix="/admin", tags=["admin"], include_in_schema=False)
NO_STORE = {"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"}


def _page(request: Request, name: str, status: int = 200, **context: Any) -> HTMLResponse:
    """Render an admin template with the account and its CSRF token."""
    context.setdefault("admin", getattr(request.state, "admin", None))
    admin = context["admin"]
    context.setdefault("sees_identified", admin is not None and visibility.sees_identified(admin))
    context.setdefault("csrf_token", getattr(request.state, "csrf_token", ""))
    return templates.TemplateResponse(request, f"admin/{name}", context, status_code=status,
                                      headers=NO_STORE)


def _see_other(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=303, headers=NO_STORE)


def _safe_next(target: str | None) -> str:
    """Only local admin paths are followed after login."""
    return target if target and target.startswith("/admin") and "//" not in target else "/admin/"


# --- login / logout ---------------------------------------------------------------------------

@router.get("/login", response_class=HTMLResponse)
def login_form(request: Request, next: str | None = None) -> HTMLResponse:  # noqa: A002
    """The login form, with a fresh double-submit CSRF cookie."""
    token = csrf.new_login_token()
    response = _page(request, "login.html", login_csrf=token, next=_safe_next(next))
    _set_login_cookie(request, response, token)
    return response


def _set_login_cookie(request: Request, response: Response, token: str) -> None:
    response.set_cookie(csrf.LOGIN_COOKIE, token, httponly=True, samesite="lax",
                        secure=_secure(request), path="/admin")


@router.post("/login")
async def login(
    request: Request,
    username: Annotated[str, Form(max_length=64)],
    password: Annotated[str, Form(max_length=512)],
    csrf_token: Annotated[str, Form(max_length=200)] = "",
    next: Annotated[str, Form(max_length=500)] = "/admin/",  # noqa: A002
) -> Response:
    """Check CSRF, then app.admin.login (throttle, bounded argon2, short write); set the cookie."""
    from app.admin.login import attempt

    if not csrf.matches(request.cookies.get(csrf.LOGIN_COOKIE), csrf_token):
        raise HTTPException(403, "CSRF token missing or invalid; reload the login page")
    result = await attempt(request, username, password)
    if result.status == 429:
        response = _login_error(request, "Too many login attempts; try again in "
                                f"{result.retry_after} s.", 429)
        response.headers["Retry-After"] = str(result.retry_after)
        return response
    if result.session_id is None:
        return _login_error(request, "Unknown username or wrong password.", 401)
    settings = admin_settings(request)
    response = _see_other(_safe_next(next))
    response.set_cookie(
        auth.COOKIE, auth.cookie_value(secret(request), result.session_id), httponly=True,
        samesite="lax", secure=_secure(request), path="/admin",
        max_age=int(timedelta(hours=settings.session_hours).total_seconds()),
    )
    response.delete_cookie(csrf.LOGIN_COOKIE, path="/admin")
    return response


def _secure(request: Request) -> bool:
    """Cookies are Secure when configured so or when the browser talks HTTPS (issue 20)."""
    from app.web.client import is_https

    return admin_settings(request).cookie_secure or is_https(request)


def _login_error(request: Request, message: str, status: int) -> HTMLResponse:
    token = csrf.new_login_token()
    response = _page(request, "login.html", status=status, error=message, login_csrf=token,
                     next="/admin/")
    _set_login_cookie(request, response, token)
    return response


@router.post("/logout")
def logout(request: Request, db: DB, admin: PostAdminDep) -> Response:
    """Revoke the login server-side and drop the cookie."""
    auth.end_session(db, admin.session_id)
    audit.record(db, admin.username, admin.role, "logout")
    db.commit()
    response = _see_other("/admin/login")
    response.delete_cookie(auth.COOKIE, path="/admin")
    return response


# --- dashboard --------------------------------------------------------------------------------

@router.get("/", response_class=HTMLResponse)
def dashboard(request: Request, db: ReadDB, admin: AdminDep) -> HTMLResponse:
    """Studies, their configs and status."""
    return _page(request, "index.html", studies=_visible(db, admin))


def _visible(db: DB, admin: auth.Admin) -> list[dict[str, Any]]:
    """The studies of the index the account may see."""
    hidden = accounts.hidden_studies(db, admin)
    return [s for s in monitor.studies(db) if s["study"].id not in hidden]


@router.post("/studies/upload")
def upload_config(
    request: Request, db: DB, admin: PostAdminDep,
    source: Annotated[str, Form(max_length=60_000)],
) -> Response:
    """Store a new config version (TOML); new sessions use it, running ones keep theirs."""
    import hashlib

    from pydantic import ValidationError

    from app.study import limits
    from app.study.config import check_study, parse_study
    from app.study.loading import store_version

    require_admin_role(admin)
    try:
        limits.parse_toml(source)  # bounded in size and nesting (issue 20)
        config = parse_study(source)
        check_study(config)
    except (ValidationError, ValueError, ImportError) as exc:  # tomllib errors are ValueErrors
        db.rollback()
        message = f"config rejected: {str(exc).splitlines()[0][:300]}"
        return _page(request, "index.html", status=422, studies=_visible(db, admin),
                     error=message, source=source)
    digest = hashlib.sha256(source.encode()).hexdigest()
    version = store_version(db, config, source, digest)
    audit.record(db, admin.username, admin.role, "config_upload", f"study:{config.id}",
                 content_hash=digest, version_id=version.id)
    db.commit()
    request.app.state.studies[config.id] = config  # the landing page's list (this worker)
    return _see_other(f"/admin/studies/{config.id}")


def _study(db: Session, study_id: str, admin: auth.Admin) -> m.Study:
    study = db.get(m.Study, study_id)
    if study is None:
        raise HTTPException(404, f"unknown study {study_id!r}")
    _check_rights(db, admin, study_id)
    return study


def _audit_now(db: Session, admin: auth.Admin, action: str, target: str, **detail: Any) -> None:
    """Audit from a read-only request: in a short write transaction of its own."""
    with Session(db.get_bind(), expire_on_commit=False) as writer:
        audit.record(writer, admin.username, admin.role, action, target, **detail)
        writer.commit()


def _check_rights(db: Session, admin: auth.Admin, study_id: str, **detail: Any) -> None:
    """403 (audited) for an experimenter not named on a study that names its experimenters."""
    if not accounts.may_see(db, admin, study_id):
        db.rollback()  # a POST's write transaction must not hold the lock the audit needs
        _audit_now(db, admin, "access_denied", f"study:{study_id}", **detail)
        raise HTTPException(403, f"you are not named on study {study_id!r}; an admin can add "
                                 f"you with `implied users grant {admin.username} --study "
                                 f"{study_id}`")


@router.get("/studies/{study_id}", response_class=HTMLResponse)
def study_page(request: Request, db: ReadDB, admin: AdminDep, study_id: str,
               q: Annotated[str, Query(max_length=200)] = "",
               offset: Annotated[int, Query(ge=0, le=10**9)] = 0) -> HTMLResponse:
    """One study: config, cell balance, the live sessions table (searchable)."""
    study = _study(db, study_id, admin)
    rows = visibility.session_rows(admin, monitor.session_rows(db, study_id))
    jobs = visibility.visible_jobs(admin, db.scalars(
        select(m.ExportJob).where(m.ExportJob.study_id == study_id)
        .order_by(m.ExportJob.id.desc()).limit(5)))
    version = monitor.latest_version(db, study_id)
    return _page(request, "study.html", study=study, version=version,
                 paged=page_of([r for r in rows if r.matches(q)], offset), q=q,
                 cells=monitor.cell_counts(rows),
                 formats=("csv", "parquet", "jsonl"), named=accounts.named(db, study_id),
                 jobs=jobs, length=session_length(db, version))


DATA_PAGE_ROWS = 200  # rows per page of a long table on the Data page (max 1000)


@router.get("/studies/{study_id}/data", response_class=HTMLResponse)
def data_page(request: Request, db: ReadDB, admin: AdminDep, study_id: str) -> HTMLResponse:
    """oTree-style Data page: one row per participant (the export's participants_wide)."""
    study = _study(db, study_id, admin)
    cols, rows = data_view.wide_table(db, study_id)
    return _page(request, "data.html", study=study, columns=cols, rows=rows,
                 tables=data_view.long_tables(), cell=data_view.cell)


@router.get("/studies/{study_id}/data.csv")
def data_csv(db: ReadDB, admin: AdminDep, study_id: str) -> Response:
    """The Data page's table as CSV, written as the export writes participants_wide (audited)."""
    import tempfile

    from app.export.dictionary import is_json
    from app.export.writers import write_csv

    _study(db, study_id, admin)
    cols, rows = data_view.wide_table(db, study_id)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{data_view.WIDE}.csv"
        write_csv(path, [c.name for c in cols], rows, [c.name for c in cols if is_json(c)])
        text = path.read_text()
    _audit_now(db, admin, "data_csv", f"study:{study_id}", rows=len(rows))
    return Response(text, media_type="text/csv", headers={
        **NO_STORE,
        "Content-Disposition": f'attachment; filename="{study_id}-{data_view.WIDE}.csv"'})


@router.get("/studies/{study_id}/data/{table}", response_class=HTMLResponse)
def data_table_page(
    request: Request, db: ReadDB, admin: AdminDep, study_id: str, table: str,
    offset: Annotated[int, Query(ge=0)] = 0,
    limit: Annotated[int, Query(ge=1, le=1000)] = DATA_PAGE_ROWS,
) -> HTMLResponse:
    """One long export table of the study, a page of rows at a time."""
    study = _study(db, study_id, admin)
    if table not in data_view.long_tables():
        valid = ", ".join(data_view.long_tables())
        raise HTTPException(404, f"unknown table {table!r}; valid: {valid}")
    cols, rows, more = data_view.page(db, study_id, table, offset, limit)
    return _page(request, "data_table.html", study=study, table=table, columns=cols, rows=rows,
                 offset=offset, limit=limit, more=more, tables=data_view.long_tables(),
                 cell=data_view.cell)


@router.get("/studies/{study_id}/sessions", response_class=HTMLResponse)
def sessions_partial(request: Request, db: ReadDB, admin: AdminDep, study_id: str,
                     q: Annotated[str, Query(max_length=200)] = "",
                     offset: Annotated[int, Query(ge=0, le=10**9)] = 0) -> HTMLResponse:
    """The sessions table and cell counts alone (htmx refresh every few seconds)."""
    _study(db, study_id, admin)
    rows = visibility.session_rows(admin, monitor.session_rows(db, study_id))
    return _page(request, "_sessions.html", study_id=study_id, q=q,
                 paged=page_of([r for r in rows if r.matches(q)], offset),
                 cells=monitor.cell_counts(rows))


def _session(db: Session, session_id: int, admin: auth.Admin) -> m.StudySession:
    sess = db.get(m.StudySession, session_id)
    if sess is None:
        raise HTTPException(404, f"unknown session {session_id}")
    study_id = db.scalar(select(m.StudyVersion.study_id)
                         .where(m.StudyVersion.id == sess.study_version_id))
    _check_rights(db, admin, study_id, session=session_id)
    return sess


@router.get("/sessions/{session_id}", response_class=HTMLResponse)
def session_page(request: Request, db: ReadDB, admin: AdminDep, session_id: int) -> HTMLResponse:
    """One session: live render, step history, curves, event log, exclusion, withdrawal."""
    sess = _session(db, session_id, admin)
    version = db.get(m.StudyVersion, sess.study_version_id)
    exclusion = db.scalar(select(SessionExclusion)
                          .where(SessionExclusion.session_id == session_id))
    _audit_now(db, admin, "view_session", f"session:{session_id}", study=version.study_id)
    return _page(
        request, "session.html", sess=sess, study_id=version.study_id, exclusion=exclusion,
        answers=session_answers(db, session_id, version.config),
        events=monitor.events(db, session_id), reasons=EXCLUSION_REASONS,
        assignment=db.scalar(select(m.Assignment).where(m.Assignment.session_id == session_id)),
        **_live_context(db, sess),
    )


@router.get("/sessions/{session_id}/replay", response_class=HTMLResponse)
def session_replay(request: Request, db: ReadDB, admin: AdminDep, session_id: int) -> HTMLResponse:
    """Every recorded step of a session as its clip, in order (regenerated from stored states)."""
    sess = _session(db, session_id, admin)
    return _page(request, "replay.html", sess=sess,
                 history=monitor.step_history(db, session_id))


@router.get("/sessions/{session_id}/live", response_class=HTMLResponse)
def session_live(request: Request, db: ReadDB, admin: AdminDep, session_id: int,
                 since: str = "") -> Response:
    """The live part of the session page (htmx polls it); 204 while nothing changed."""
    sess = _session(db, session_id, admin)
    context = _live_context(db, sess)
    if since and since == context["stamp"]:
        return Response(status_code=204, headers=NO_STORE)
    return _page(request, "_live.html", sess=sess, **context)


def _live_context(db: Session, sess: m.StudySession) -> dict[str, Any]:
    history = monitor.step_history(db, sess.id)
    return {"history": history, "last": history[-1] if history else None,
            "pending": monitor.pending_step(db, sess),
            "current_ref": monitor.current_render(db, sess),
            "blocks": sorted(monitor.belief_series(db, sess.id)),
            "stamp": monitor.live_stamp(db, sess)}


@router.get("/sessions/{session_id}/img/{ref}.jpg")
async def session_image(request: Request, db: ReadDB, admin: AdminDep, session_id: int,
                        ref: Annotated[str, PathParam(max_length=40)]) -> Response:
    """A rendered state of a session, authorised by the admin login (no participant token);
    each image served is audited."""
    from starlette.concurrency import run_in_threadpool

    from app.study.images import session_image_state
    from app.web.images import jpeg_response

    def lookup() -> tuple:
        _session(db, session_id, admin)
        db.commit()  # image_state reads in its own (read-only) transaction
        found = session_image_state(db, session_id, ref)
        _audit_now(db, admin, "view_image", f"session:{session_id}", ref=ref)
        return found

    domain, state, highlight = await run_in_threadpool(lookup)
    return await jpeg_response(request, domain, state, highlight)



@router.get("/sessions/{session_id}/clip/{ref}.{fmt}")
async def session_clip(request: Request, db: ReadDB, admin: AdminDep, session_id: int,
                       ref: Annotated[str, PathParam(max_length=40)],
                       fmt: Annotated[str, PathParam(pattern="^(mp4|webp)$")]) -> Response:
    """A step's motion clip, authorised by the admin login (no participant token); audited.

    The same bytes as the participant's clip of that step (same cache key); 404 for a ref that
    names no recorded step, 503 when it cannot be rendered (the page keeps the still poster).
    """
    from starlette.concurrency import run_in_threadpool

    from app.study.images import clip_ref, stored_clip_step
    from app.web.images import clip_bytes, clip_response

    def lookup() -> tuple:
        _session(db, session_id, admin)
        parsed = clip_ref(ref)
        found = stored_clip_step(db, session_id, *parsed) if parsed else None
        db.commit()
        if found is None:
            raise HTTPException(404, f"session {session_id} has no recorded step {ref!r}")
        _audit_now(db, admin, "view_clip", f"session:{session_id}", ref=ref)
        return found

    domain, step, before, after = await run_in_threadpool(lookup)
    try:
        body = await clip_bytes(request.app, domain, step, (before, after), fmt)
    except Exception as exc:  # the poster (the After still) stays; the log says why
        raise HTTPException(503, "this clip cannot be rendered now") from exc
    return clip_response(body, fmt)

def _svg(body: bytes) -> Response:
    return Response(body, media_type="image/svg+xml", headers={"Cache-Control": "no-store"})


@router.get("/sessions/{session_id}/blocks/{block}/{chart}.svg")
def session_chart(db: ReadDB, admin: AdminDep, session_id: int, block: int, chart: str) -> Response:
    """belief / l2 / f1 chart of one block of a session."""
    _session(db, session_id, admin)
    series = monitor.belief_series(db, session_id).get(block)
    if series is None or chart not in ("belief", "l2", "f1"):
        raise HTTPException(404, "unknown chart")
    title = f"{series['domain']} · {series['condition']}"
    if chart == "belief":
        from app.domains import get_domain

        names = tuple(get_domain(series["domain"]).feature_names) if series["domain"] else ()
        return _svg(charts.belief_chart(series["n"], series["estimates"], names,
                                        series["w_true"], f"belief ŵ · {title}"))
    if chart == "l2":
        l2 = monitor.l2_series(series)
        return _svg(charts.line_chart({"L2": (series["n"], l2)} if l2 else {},
                                      f"L2 error to the chosen preference · {title}", "L2"))
    f1 = monitor.f1_series(db, session_id, block, _learner_config(db, session_id, block))
    return _svg(charts.line_chart(
        {k: (list(range(len(v))), v) for k, v in f1.items()},
        f"F1 vs participant labels · {title}", "F1", (0.0, 1.05)))


def _learner_config(db: Session, session_id: int, block: int):
    from app.learning.learner import LearnerConfig

    row = db.scalars(select(m.LearnerUpdate.config).where(
        m.LearnerUpdate.session_id == session_id, m.LearnerUpdate.block_index == block)
        .order_by(m.LearnerUpdate.id.desc()).limit(1)).first()
    return LearnerConfig.from_dict(row) if row else LearnerConfig()


# --- exclusion and withdrawal -----------------------------------------------------------------

@router.post("/sessions/{session_id}/exclude")
def exclude(
    db: DB, admin: PostAdminDep, session_id: int,
    reason: Annotated[str, Form(max_length=16)],
    note: Annotated[str, Form(max_length=2000)] = "",
) -> Response:
    """Mark a session excluded (test / bot / inattentive / other) with a reason."""
    _session(db, session_id, admin)
    if reason not in EXCLUSION_REASONS:
        valid = ", ".join(EXCLUSION_REASONS)
        raise HTTPException(422, f"unknown reason {reason!r}; valid: {valid}")
    row = db.scalar(select(SessionExclusion).where(SessionExclusion.session_id == session_id))
    if row is None:
        row = SessionExclusion(session_id=session_id, reason=reason, note=note,
                               excluded_by=admin.username)
        db.add(row)
    row.reason, row.note, row.excluded_by = reason, note, admin.username
    audit.record(db, admin.username, admin.role, "exclude", f"session:{session_id}",
                 reason=reason, note=note)
    db.commit()
    return _see_other(f"/admin/sessions/{session_id}")


@router.post("/sessions/{session_id}/include")
def include(db: DB, admin: PostAdminDep, session_id: int) -> Response:
    """Undo an exclusion."""
    _session(db, session_id, admin)
    row = db.scalar(select(SessionExclusion).where(SessionExclusion.session_id == session_id))
    if row is not None:
        db.delete(row)
        audit.record(db, admin.username, admin.role, "include", f"session:{session_id}")
        db.commit()
    return _see_other(f"/admin/sessions/{session_id}")


@router.post("/sessions/{session_id}/withdraw")
def withdraw(
    db: DB, admin: PostAdminDep, session_id: int,
    confirm: Annotated[str, Form(max_length=32)] = "",
) -> Response:
    """Delete every row of the session (admin role; type WITHDRAW to confirm); audit kept."""
    sess = _session(db, session_id, admin)
    require_admin_role(admin)
    if confirm != "WITHDRAW":
        raise HTTPException(422, "type WITHDRAW to confirm the deletion")
    study_id = db.get(m.StudyVersion, sess.study_version_id).study_id
    participant = sess.participant_id
    counts = withdraw_session(db, session_id)
    audit.record(db, admin.username, admin.role, "withdraw", f"session:{session_id}",
                 participant=participant, study=study_id, deleted=counts)
    db.commit()
    return _see_other(f"/admin/studies/{study_id}")


# --- export and audit -------------------------------------------------------------------------

@router.post("/studies/{study_id}/export")
def export(
    request: Request, db: DB, admin: PostAdminDep, study_id: str,
    format: Annotated[str, Form(max_length=16)] = "csv",  # noqa: A002
    exclude_excluded: Annotated[bool, Form()] = False,
    derived: Annotated[str, Form(max_length=8)] = "final",
    identified: Annotated[bool, Form()] = False,
) -> Response:
    """Start the study's export as a background job (one at a time); see its status page.
    De-identified unless an admin asks for the identified one (recruitment ids, payments)."""
    from app.export import jobs, writers
    from app.export.tables import DERIVED_MODES

    _study(db, study_id, admin)
    if identified:
        visibility.require_identified(admin, "the identified export")
    if format not in writers.FORMATS:
        raise HTTPException(422, f"unknown format {format!r}; valid: {', '.join(writers.FORMATS)}")
    if derived not in DERIVED_MODES:
        raise HTTPException(422, f"unknown derived {derived!r}; valid: {', '.join(DERIVED_MODES)}")
    db.commit()
    options = {"exclude_excluded": exclude_excluded, "derived": derived,
               "identified": identified}
    job, created = jobs.request_job(db, study_id, format, options, admin.username)
    if not created:
        return _page(request, "export.html", status=409, job=job,
                     error=f"Export #{job.id} is still {job.status}; start another when it ends.")
    audit.record(db, admin.username, admin.role, "export", f"study:{study_id}", format=format,
                 exclude_excluded=exclude_excluded, derived=derived, identified=identified,
                 job=job.id)
    db.commit()
    settings = request.app.state.settings
    try:
        process = jobs.launch(job.id, settings.database_url, settings.var_dir)
    except OSError as exc:
        job.status, job.slot, job.error = "failed", None, f"could not start: {exc}"
        db.commit()
    else:
        _processes(request)[job.id] = process
    return _see_other(f"/admin/exports/{job.id}")


def _processes(request: Request) -> dict:
    """The export processes this server started (polled so they are reaped)."""
    state = request.app.state
    if getattr(state, "export_processes", None) is None:
        state.export_processes = {}
    return state.export_processes


def _job(request: Request, db: Session, job_id: int) -> m.ExportJob:
    """The job; one whose process (started here) died without a word is marked failed."""
    job = db.get(m.ExportJob, job_id)
    if job is None:
        raise HTTPException(404, f"unknown export {job_id}")
    process = _processes(request).get(job_id)
    if process is not None and process.poll() is not None:
        _processes(request).pop(job_id)
        with request.app.state.sessionmaker() as writer:
            row = writer.get(m.ExportJob, job_id)
            if row.status in ("queued", "running"):
                row.status, row.slot = "failed", None
                row.error = f"export process exited with code {process.returncode}"
            writer.commit()
        return row  # detached, loaded: what the job ended as (the read snapshot is older)
    return job


@router.get("/exports/{job_id}", response_class=HTMLResponse)
def export_status(request: Request, db: ReadDB, admin: AdminDep, job_id: int,
                  partial: bool = False) -> HTMLResponse:
    """Status, progress and (when done) the download link of one export job."""
    job = _job(request, db, job_id)
    _check_rights(db, admin, job.study_id, export=job_id)
    visibility.check_job(admin, job)
    return _page(request, "_export_job.html" if partial else "export.html", job=job)


@router.get("/exports/{job_id}/download")
def export_download(request: Request, db: ReadDB, admin: AdminDep, job_id: int) -> Response:
    """The finished export's zip, streamed from var/ (never built in the request)."""
    from fastapi.responses import FileResponse

    job = _job(request, db, job_id)
    _check_rights(db, admin, job.study_id, export=job_id)
    visibility.check_job(admin, job)
    path = Path(request.app.state.settings.var_dir) / (job.path or "")
    if job.status != "done" or not job.path or not path.is_file():
        raise HTTPException(404, f"export {job_id} has no file (status {job.status})")
    return FileResponse(path, media_type="application/zip", filename=path.name,
                        headers=NO_STORE)


@router.post("/studies/{study_id}/payments")
def payments(db: DB, admin: PostAdminDep, study_id: str) -> Response:
    """The Payments CSV (PROLIFIC_PID, status, code, minutes, bonus): admins only, audited."""
    import io

    from app.export import csvsafe, identified, tables

    _study(db, study_id, admin)
    visibility.require_identified(admin, "the payments CSV")
    rows = list(identified.payments_rows(db, tables.session_ids(db, study_id)))
    audit.record(db, admin.username, admin.role, "payments", f"study:{study_id}", rows=len(rows))
    db.commit()
    buffer = io.StringIO()
    writer = csvsafe.dict_writer(buffer, [c.name for c in identified.PAYMENTS])
    writer.writeheader()
    writer.writerows(rows)
    return Response(buffer.getvalue(), media_type="text/csv", headers={
        **NO_STORE, "Content-Disposition": f'attachment; filename="{study_id}-payments.csv"'})


@router.get("/audit", response_class=HTMLResponse)
def audit_page(request: Request, db: ReadDB, admin: AdminDep) -> HTMLResponse:
    """The audit log, newest first."""
    return _page(request, "audit.html", entries=visibility.audit_entries(db, admin, limit=1000))


@router.post("/audit/export")
def audit_export(
    db: DB, admin: PostAdminDep, format: Annotated[str, Form(max_length=8)] = "csv",  # noqa: A002
) -> Response:
    """The whole audit log as CSV or JSON Lines (the export itself is audited)."""
    if format not in ("csv", "jsonl"):
        raise HTTPException(422, "format must be csv or jsonl")
    audit.record(db, admin.username, admin.role, "audit_export", format=format)
    db.commit()
    rows = audit.as_rows(list(reversed(visibility.audit_entries(db, admin))))
    if format == "jsonl":
        body = "".join(json.dumps(r) + "\n" for r in rows)
        media = "application/x-ndjson"
    else:
        import io

        from app.export import csvsafe

        buffer = io.StringIO()
        writer = csvsafe.dict_writer(buffer, list(rows[0]) if rows else ["id"])
        writer.writeheader()
        for r in rows:
            writer.writerow({**r, "detail": json.dumps(r["detail"])})
        body, media = buffer.getvalue(), "text/csv"
    return Response(body, media_type=media, headers={
        **NO_STORE, "Content-Disposition": f'attachment; filename="audit-log.{format}"'})
