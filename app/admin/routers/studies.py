"""The studies: the index, a new config version, one study's page and its Data pages."""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path
from typing import Annotated, Any

from fastapi import Form, HTTPException, Query, Request
from fastapi.responses import HTMLResponse, Response
from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.admin import accounts, audit, auth, monitor, visibility
from app.admin.access import audit_now, study_of
from app.admin.deps import (
    DB,
    AdminDep,
    PostAdminDep,
    ReadDB,
    require_admin_role,
)
from app.admin.paging import page_of
from app.admin.rendering import NO_STORE, page, see_other
from app.admin.routers import admin_router
from app.admin.routers.exports import PAYMENT_DOWNLOADS
from app.admin.session_length import session_length
from app.db import models as m
from app.export import data_view
from app.export.dictionary import is_json
from app.export.writers import write_csv
from app.study import limits
from app.study.config import check_study, parse_study
from app.web.images import render_load

router = admin_router()


@router.get("/", response_class=HTMLResponse)
def dashboard(request: Request, db: ReadDB, admin: AdminDep) -> HTMLResponse:
    """Studies, their configs and status; this process's render load."""
    return page(request, "index.html", studies=_visible(db, admin),
                render_load=render_load(request.app))


def _visible(db: Session, admin: auth.Admin) -> list[dict[str, Any]]:
    """The studies of the index the account may see."""
    hidden = accounts.hidden_studies(db, admin)
    return [s for s in monitor.studies(db) if s["study"].id not in hidden]


@router.post("/studies/upload")
def upload_config(
    request: Request, db: DB, admin: PostAdminDep,
    source: Annotated[str, Form(max_length=60_000)],
) -> Response:
    """Store a new config version (TOML); new sessions use it, running ones keep theirs."""
    # looked up when called (tests replace it)
    from app.study.loading import store_version

    require_admin_role(admin)
    try:
        limits.parse_toml(source)  # bounded in size and nesting (issue 20)
        config = parse_study(source)
        check_study(config)
    except (ValidationError, ValueError, ImportError) as exc:  # tomllib errors are ValueErrors
        db.rollback()
        message = f"config rejected: {str(exc).splitlines()[0][:300]}"
        return page(request, "index.html", status=422, studies=_visible(db, admin),
                     error=message, source=source)
    digest = hashlib.sha256(source.encode()).hexdigest()
    version = store_version(db, config, source, digest)
    audit.record(db, admin.username, admin.role, "config_upload", f"study:{config.id}",
                 content_hash=digest, version_id=version.id)
    db.commit()
    request.app.state.studies[config.id] = config  # the landing page's list (this worker)
    return see_other(f"/admin/studies/{config.id}")


@router.get("/studies/{study_id}", response_class=HTMLResponse)
def study_page(request: Request, db: ReadDB, admin: AdminDep, study_id: str,
               q: Annotated[str, Query(max_length=200)] = "",
               offset: Annotated[int, Query(ge=0, le=10**9)] = 0) -> HTMLResponse:
    """One study: config, cell balance, the live sessions table (searchable)."""
    study = study_of(db, study_id, admin)
    rows = visibility.session_rows(admin, monitor.session_rows(db, study_id))
    jobs = visibility.visible_jobs(admin, db.scalars(
        select(m.ExportJob).where(m.ExportJob.study_id == study_id)
        .order_by(m.ExportJob.id.desc()).limit(5)))
    version = monitor.latest_version(db, study_id)
    return page(request, "study.html", study=study, version=version,
                 paged=page_of([r for r in rows if r.matches(q)], offset), q=q,
                 cells=monitor.cell_counts(rows),
                 formats=("csv", "parquet", "jsonl"), rights=accounts.rights(db, study_id),
                 jobs=jobs, length=session_length(db, version),
                 payment_lists=PAYMENT_DOWNLOADS if visibility.sees_identified(admin) else {})


DATA_PAGE_ROWS = 200  # rows per page of a long table on the Data page (max 1000)


@router.get("/studies/{study_id}/data", response_class=HTMLResponse)
def data_page(request: Request, db: ReadDB, admin: AdminDep, study_id: str) -> HTMLResponse:
    """oTree-style Data page: one row per participant (the export's participants_wide)."""
    study = study_of(db, study_id, admin)
    cols, rows = data_view.wide_table(db, study_id)
    return page(request, "data.html", study=study, columns=cols, rows=rows,
                 tables=data_view.long_tables(), cell=data_view.cell)


@router.get("/studies/{study_id}/data.csv")
def data_csv(db: ReadDB, admin: AdminDep, study_id: str) -> Response:
    """The Data page's table as CSV, written as the export writes participants_wide (audited)."""
    study_of(db, study_id, admin)
    cols, rows = data_view.wide_table(db, study_id)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{data_view.WIDE}.csv"
        write_csv(path, [c.name for c in cols], rows, [c.name for c in cols if is_json(c)])
        text = path.read_text()
    audit_now(db, admin, "data_csv", f"study:{study_id}", rows=len(rows))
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
    study = study_of(db, study_id, admin)
    if table not in data_view.long_tables():
        valid = ", ".join(data_view.long_tables())
        raise HTTPException(404, f"unknown table {table!r}; valid: {valid}")
    cols, rows, more = data_view.page(db, study_id, table, offset, limit)
    return page(request, "data_table.html", study=study, table=table, columns=cols, rows=rows,
                 offset=offset, limit=limit, more=more, tables=data_view.long_tables(),
                 cell=data_view.cell)
