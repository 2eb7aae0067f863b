"""Who may see what in the admin area: the one place routes and pages ask (issue 20).

- Studies: an admin sees every study; an experimenter the open ones and the ones that name them,
  in the study file's `experimenters` list or by a grant (`app.admin.accounts.may_see`, checked
  by `app.admin.access.study_of` / `session_of`); a study file with the list is closed.
- Identified data (recruitment ids such as PROLIFIC_PID, payments, identified export jobs and
  their zips): admins only, in every route, page, link and search. Experimenters see a
  participant by the opaque participant id.
- The audit log: an entry about a study or one of its sessions is shown to whoever may see that
  study; every other entry (logins, failed logins, accounts, audit exports) is global and shown
  to admins only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

from fastapi import HTTPException
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.admin.accounts import hidden_studies
from app.admin.auth import Admin
from app.db import models as m
from app.db.admin_models import AuditEntry


def sees_identified(admin: Admin) -> bool:
    """Whether the account may see recruitment ids, payments and identified exports."""
    return admin.role == "admin"


def require_identified(admin: Admin, what: str = "identified data") -> None:
    """403 unless the account may see identified data."""
    if not sees_identified(admin):
        raise HTTPException(403, f"{what} is for admins only (it names participants); "
                                 "the de-identified export has everything else")


def is_identified_job(job: m.ExportJob) -> bool:
    """Whether an export job's zip holds recruitment ids and payments."""
    return bool((job.options or {}).get("identified"))


def check_job(admin: Admin, job: m.ExportJob) -> None:
    """403 for an identified export job (status, link, download) seen by a non-admin."""
    if is_identified_job(job):
        require_identified(admin, f"export {job.id} (identified)")


def visible_jobs(admin: Admin, jobs: Iterable[m.ExportJob]) -> list[m.ExportJob]:
    """The export jobs a study page may list to this account."""
    return [j for j in jobs if sees_identified(admin) or not is_identified_job(j)]


def session_rows(admin: Admin, rows: Iterable[Any]) -> list[Any]:
    """Sessions-table rows as this account may see them (no PROLIFIC_PID for experimenters:
    a search then cannot find a session by it either)."""
    if sees_identified(admin):
        return list(rows)
    return [dataclasses.replace(r, pid=None) for r in rows]


def audit_entries(db: Session, admin: Admin, limit: int | None = None) -> list[AuditEntry]:
    """The audit log, newest first, filtered by the account's study rights."""
    query = select(AuditEntry).order_by(AuditEntry.id.desc())
    if sees_identified(admin):
        return list(db.scalars(query.limit(limit) if limit else query))
    hidden = hidden_studies(db, admin)
    shown: list[AuditEntry] = []
    for batch in _batches(db, query):
        studies = _entry_studies(db, batch)
        shown += [e for e in batch if studies.get(e.id) not in (None, *hidden)]
        if limit and len(shown) >= limit:
            return shown[:limit]
    return shown


def _batches(db: Session, query: Any, size: int = 1000) -> Iterable[list[AuditEntry]]:
    offset = 0
    while batch := list(db.scalars(query.offset(offset).limit(size))):
        yield batch
        offset += size


def _entry_studies(db: Session, entries: list[AuditEntry]) -> dict[int, str]:
    """{entry id: study id} of the entries about a study or a session (others are global)."""
    found: dict[int, str] = {}
    sessions: dict[int, list[int]] = {}
    for e in entries:
        kind, _, ident = (e.target or "").partition(":")
        detail = e.detail or {}
        if kind == "study":
            found[e.id] = ident
        elif kind == "session" and ident.isdigit():
            if isinstance(detail.get("study"), str):
                found[e.id] = detail["study"]
            else:
                sessions.setdefault(int(ident), []).append(e.id)
    if sessions:
        version = m.StudyVersion.id == m.StudySession.study_version_id
        rows = db.execute(select(m.StudySession.id, m.StudyVersion.study_id)
                          .join(m.StudyVersion, version).where(m.StudySession.id.in_(sessions)))
        for session_id, study_id in rows:
            for entry_id in sessions[session_id]:
                found[entry_id] = study_id
    return found  # a withdrawn session's entries without a study in them: global (admins)
