"""The admin area, mounted at /admin: login, dashboard, sessions, exclusion, withdrawal, export.

Every route needs an admin/experimenter login (participants' tokens never count); every POST
needs the CSRF token. Pages are server-rendered; the sessions table refreshes through htmx.
"""

from __future__ import annotations

import json
import tempfile
from datetime import timedelta
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from sqlalchemy import select

from app.admin import audit, auth, charts, csrf, monitor, ratelimit
from app.admin.deps import (
    DB,
    AdminDep,
    PostAdminDep,
    admin_settings,
    require_admin_role,
    secret,
)
from app.admin.withdraw import withdraw_session
from app.db import models as m
from app.db.admin_models import EXCLUSION_REASONS, SessionExclusion
from app.web.templating import templates

router = APIRouter(prefix="/admin", tags=["admin"], include_in_schema=False)
NO_STORE = {"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"}


def _page(request: Request, name: str, status: int = 200, **context: Any) -> HTMLResponse:
    """Render an admin template with the account and its CSRF token."""
    context.setdefault("admin", getattr(request.state, "admin", None))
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
                        secure=admin_settings(request).cookie_secure, path="/admin")


@router.post("/login")
def login(
    request: Request, db: DB,
    username: Annotated[str, Form(max_length=64)],
    password: Annotated[str, Form(max_length=512)],
    csrf_token: Annotated[str, Form(max_length=200)] = "",
    next: Annotated[str, Form(max_length=500)] = "/admin/",  # noqa: A002
) -> Response:
    """Check CSRF, rate limit, then the password; on success set the signed session cookie."""
    if not csrf.matches(request.cookies.get(csrf.LOGIN_COOKIE), csrf_token):
        raise HTTPException(403, "CSRF token missing or invalid; reload the login page")
    settings, key = admin_settings(request), secret(request)
    client = request.client.host if request.client else None
    keys = [ratelimit.attempt_key(key, username, client), ratelimit.attempt_key(key, username)]
    window = settings.login_window_seconds
    if (ratelimit.is_locked(db, keys[0], settings.login_max_failures, window)
            or ratelimit.is_locked(db, keys[1], settings.login_max_failures_user, window)):
        db.rollback()
        return _login_error(request, "Too many failed attempts; try again later.", 429)
    user = auth.authenticate(db, username, password)
    ratelimit.record(db, keys, user is not None, window)
    if user is None:
        audit.record(db, username[:64], "-", "login_failed")
        db.commit()
        return _login_error(request, "Unknown username or wrong password.", 401)
    sid = auth.start_session(db, user, settings)
    audit.record(db, user.username, user.role, "login")
    db.commit()
    response = _see_other(_safe_next(next))
    response.set_cookie(
        auth.COOKIE, auth.cookie_value(key, sid), httponly=True, samesite="lax",
        secure=settings.cookie_secure, path="/admin",
        max_age=int(timedelta(hours=settings.session_hours).total_seconds()),
    )
    response.delete_cookie(csrf.LOGIN_COOKIE, path="/admin")
    return response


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
def dashboard(request: Request, db: DB, admin: AdminDep) -> HTMLResponse:
    """Studies, their configs and status."""
    return _page(request, "index.html", studies=monitor.studies(db))


@router.post("/studies/upload")
def upload_config(
    request: Request, db: DB, admin: PostAdminDep,
    source: Annotated[str, Form(max_length=60_000)],
) -> Response:
    """Store a new config version (TOML); new sessions use it, running ones keep theirs."""
    import hashlib

    from pydantic import ValidationError

    from app.study.config import check_study, parse_study
    from app.study.loading import store_version

    require_admin_role(admin)
    try:
        config = parse_study(source)
        check_study(config)
    except (ValidationError, ValueError, ImportError) as exc:  # tomllib errors are ValueErrors
        db.rollback()
        message = f"config rejected: {str(exc).splitlines()[0][:300]}"
        return _page(request, "index.html", status=422, studies=monitor.studies(db),
                     error=message, source=source)
    digest = hashlib.sha256(source.encode()).hexdigest()
    version = store_version(db, config, source, digest)
    audit.record(db, admin.username, admin.role, "config_upload", f"study:{config.id}",
                 content_hash=digest, version_id=version.id)
    db.commit()
    request.app.state.studies[config.id] = config  # the landing page's list (this worker)
    return _see_other(f"/admin/studies/{config.id}")


def _study(db: DB, study_id: str) -> m.Study:
    study = db.get(m.Study, study_id)
    if study is None:
        raise HTTPException(404, f"unknown study {study_id!r}")
    return study


@router.get("/studies/{study_id}", response_class=HTMLResponse)
def study_page(request: Request, db: DB, admin: AdminDep, study_id: str) -> HTMLResponse:
    """One study: config, cell balance, the live sessions table."""
    study = _study(db, study_id)
    rows = monitor.session_rows(db, study_id)
    return _page(request, "study.html", study=study, version=monitor.latest_version(db, study_id),
                 rows=rows, cells=monitor.cell_counts(rows), formats=("csv", "parquet", "jsonl"))


@router.get("/studies/{study_id}/sessions", response_class=HTMLResponse)
def sessions_partial(request: Request, db: DB, admin: AdminDep, study_id: str) -> HTMLResponse:
    """The sessions table and cell counts alone (htmx refresh every few seconds)."""
    _study(db, study_id)
    rows = monitor.session_rows(db, study_id)
    return _page(request, "_sessions.html", study_id=study_id, rows=rows,
                 cells=monitor.cell_counts(rows))


def _session(db: DB, session_id: int) -> m.StudySession:
    sess = db.get(m.StudySession, session_id)
    if sess is None:
        raise HTTPException(404, f"unknown session {session_id}")
    return sess


@router.get("/sessions/{session_id}", response_class=HTMLResponse)
def session_page(request: Request, db: DB, admin: AdminDep, session_id: int) -> HTMLResponse:
    """One session: current render, step history, curves, event log, exclusion, withdrawal."""
    sess = _session(db, session_id)
    history = monitor.step_history(db, session_id)
    version = db.get(m.StudyVersion, sess.study_version_id)
    exclusion = db.scalar(select(SessionExclusion)
                          .where(SessionExclusion.session_id == session_id))
    blocks = sorted(monitor.belief_series(db, session_id))
    return _page(
        request, "session.html", sess=sess, study_id=version.study_id, history=history,
        last=history[-1] if history else None, exclusion=exclusion, blocks=blocks,
        events=monitor.events(db, session_id), reasons=EXCLUSION_REASONS,
        assignment=db.scalar(select(m.Assignment).where(m.Assignment.session_id == session_id)),
    )


def _svg(body: bytes) -> Response:
    return Response(body, media_type="image/svg+xml", headers={"Cache-Control": "no-store"})


@router.get("/sessions/{session_id}/blocks/{block}/{chart}.svg")
def session_chart(db: DB, admin: AdminDep, session_id: int, block: int, chart: str) -> Response:
    """belief / l2 / f1 chart of one block of a session."""
    _session(db, session_id)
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


def _learner_config(db: DB, session_id: int, block: int):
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
    _session(db, session_id)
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
    require_admin_role(admin)
    if confirm != "WITHDRAW":
        raise HTTPException(422, "type WITHDRAW to confirm the deletion")
    sess = _session(db, session_id)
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
    db: DB, admin: PostAdminDep, study_id: str,
    format: Annotated[str, Form(max_length=16)] = "csv",  # noqa: A002
    exclude_excluded: Annotated[bool, Form()] = False,
) -> Response:
    """The study's tables, data dictionary and manifest as a zip download."""
    from app.export import tables, writers

    _study(db, study_id)
    if format not in writers.FORMATS:
        raise HTTPException(422, f"unknown format {format!r}; valid: {', '.join(writers.FORMATS)}")
    data = tables.build(db, study_id, exclude_excluded)
    with tempfile.TemporaryDirectory() as tmp:
        writers.write_export(data, Path(tmp), format, study_id, exclude_excluded)
        body = writers.zip_directory(Path(tmp))
    audit.record(db, admin.username, admin.role, "export", f"study:{study_id}", format=format,
                 exclude_excluded=exclude_excluded, rows={k: len(v) for k, v in data.items()})
    db.commit()
    name = f"{study_id}-export-{format}.zip"
    return Response(body, media_type="application/zip", headers={
        **NO_STORE, "Content-Disposition": f'attachment; filename="{name}"'})


@router.get("/audit", response_class=HTMLResponse)
def audit_page(request: Request, db: DB, admin: AdminDep) -> HTMLResponse:
    """The audit log, newest first."""
    return _page(request, "audit.html", entries=audit.entries(db, limit=1000))


@router.post("/audit/export")
def audit_export(
    db: DB, admin: PostAdminDep, format: Annotated[str, Form(max_length=8)] = "csv",  # noqa: A002
) -> Response:
    """The whole audit log as CSV or JSON Lines (the export itself is audited)."""
    if format not in ("csv", "jsonl"):
        raise HTTPException(422, "format must be csv or jsonl")
    audit.record(db, admin.username, admin.role, "audit_export", format=format)
    db.commit()
    rows = audit.as_rows(list(reversed(audit.entries(db))))
    if format == "jsonl":
        body = "".join(json.dumps(r) + "\n" for r in rows)
        media = "application/x-ndjson"
    else:
        import csv
        import io

        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]) if rows else ["id"])
        writer.writeheader()
        for r in rows:
            writer.writerow({**r, "detail": json.dumps(r["detail"])})
        body, media = buffer.getvalue(), "text/csv"
    return Response(body, media_type=media, headers={
        **NO_STORE, "Content-Disposition": f'attachment; filename="audit-log.{format}"'})
