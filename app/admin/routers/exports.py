"""Exports and payments: an export as a background job, its status and download, the
Payments CSV."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Annotated

from fastapi import Form, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, Response
from sqlalchemy.orm import Session

from app.admin import audit, visibility
from app.admin.access import check_rights, study_of
from app.admin.deps import (
    DB,
    AdminDep,
    PostAdminDep,
    ReadDB,
)
from app.admin.rendering import NO_STORE, page, see_other
from app.admin.routers import admin_router
from app.db import models as m
from app.export import csvsafe, identified, jobs, tables, writers

router = admin_router()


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
    # deferred: loads scipy
    from app.export.tables import DERIVED_MODES

    study_of(db, study_id, admin)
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
        return page(request, "export.html", status=409, job=job,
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
    return see_other(f"/admin/exports/{job.id}")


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
    check_rights(db, admin, job.study_id, export=job_id)
    visibility.check_job(admin, job)
    return page(request, "_export_job.html" if partial else "export.html", job=job)


@router.get("/exports/{job_id}/download")
def export_download(request: Request, db: ReadDB, admin: AdminDep, job_id: int) -> Response:
    """The finished export's zip, streamed from var/ (never built in the request)."""
    job = _job(request, db, job_id)
    check_rights(db, admin, job.study_id, export=job_id)
    visibility.check_job(admin, job)
    path = Path(request.app.state.settings.var_dir) / (job.path or "")
    if job.status != "done" or not job.path or not path.is_file():
        raise HTTPException(404, f"export {job_id} has no file (status {job.status})")
    return FileResponse(path, media_type="application/zip", filename=path.name,
                        headers=NO_STORE)


# What the study page's Payments button offers: the full table, or one of the lists Prolific's
# bulk tools take (app.export.identified.LISTS), as {form value: (file name, description)}.
PAYMENT_DOWNLOADS = {
    "csv": ("payments.csv", "Payments CSV (every column)"),
    "approve": ("prolific-approve.txt", "Prolific approve list (PIDs)"),
    "review": ("prolific-review.txt", "Prolific review list (excluded PIDs)"),
    "bonus": ("prolific-bonus.csv", "Prolific bonus list (PID,amount)"),
}


@router.post("/studies/{study_id}/payments")
def payments(db: DB, admin: PostAdminDep, study_id: str,
             list_: Annotated[str, Form(alias="list", max_length=8)] = "csv") -> Response:
    """The Payments CSV (PROLIFIC_PID, status, code, exclusion, decision, minutes, bonus) or one
    of the Prolific approve / review / bonus lists: admins only, audited."""
    study_of(db, study_id, admin)
    visibility.require_identified(admin, "the payments CSV and the Prolific lists")
    if list_ not in PAYMENT_DOWNLOADS:
        raise HTTPException(422, f"unknown payments list {list_!r}; "
                                 f"valid: {', '.join(PAYMENT_DOWNLOADS)}")
    rows = list(identified.payments_rows(db, tables.session_ids(db, study_id)))
    audit.record(db, admin.username, admin.role, "payments", f"study:{study_id}", rows=len(rows),
                 list=list_)
    db.commit()
    name = PAYMENT_DOWNLOADS[list_][0]
    if list_ == "csv":
        buffer = io.StringIO()
        writer = csvsafe.dict_writer(buffer, [c.name for c in identified.PAYMENTS])
        writer.writeheader()
        writer.writerows(rows)
        body, media = buffer.getvalue(), "text/csv"
    else:
        body = identified.prolific_lists(rows)[name]
        media = "text/csv" if name.endswith(".csv") else "text/plain"
    return Response(body, media_type=media, headers={
        **NO_STORE, "Content-Disposition": f'attachment; filename="{study_id}-{name}"'})
