"""The audit log: its page and its export (the export itself is audited)."""

from __future__ import annotations

import io
import json
from typing import Annotated

from fastapi import Form, HTTPException, Request
from fastapi.responses import HTMLResponse, Response

from app.admin import audit, visibility
from app.admin.deps import (
    DB,
    AdminDep,
    PostAdminDep,
    ReadDB,
)
from app.admin.rendering import NO_STORE, page
from app.admin.routers import admin_router
from app.export import csvsafe

router = admin_router()


@router.get("/audit", response_class=HTMLResponse)
def audit_page(request: Request, db: ReadDB, admin: AdminDep) -> HTMLResponse:
    """The audit log, newest first."""
    return page(request, "audit.html", entries=visibility.audit_entries(db, admin, limit=1000))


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
        buffer = io.StringIO()
        writer = csvsafe.dict_writer(buffer, list(rows[0]) if rows else ["id"])
        writer.writeheader()
        for r in rows:
            writer.writerow({**r, "detail": json.dumps(r["detail"])})
        body, media = buffer.getvalue(), "text/csv"
    return Response(body, media_type=media, headers={
        **NO_STORE, "Content-Disposition": f'attachment; filename="audit-log.{format}"'})
