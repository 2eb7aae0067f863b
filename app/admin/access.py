"""Who may see what in the admin area: a study or session looked up with the account's rights,
and the audit entry a read-only request writes (an access denied, a session viewed)."""

from __future__ import annotations

from typing import Any

from fastapi import HTTPException
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.admin import accounts, audit, auth
from app.db import models as m


def study_of(db: Session, study_id: str, admin: auth.Admin) -> m.Study:
    """The study, once the account may see it (404 unknown, 403 not named on it)."""
    study = db.get(m.Study, study_id)
    if study is None:
        raise HTTPException(404, f"unknown study {study_id!r}")
    check_rights(db, admin, study_id)
    return study


def audit_now(db: Session, admin: auth.Admin, action: str, target: str, **detail: Any) -> None:
    """Audit from a read-only request: in a short write transaction of its own."""
    with Session(db.get_bind(), expire_on_commit=False) as writer:
        audit.record(writer, admin.username, admin.role, action, target, **detail)
        writer.commit()


def check_rights(db: Session, admin: auth.Admin, study_id: str, **detail: Any) -> None:
    """403 (audited) for an experimenter not named on a closed study (`accounts.Rights`)."""
    if not accounts.may_see(db, admin, study_id):
        db.rollback()  # a POST's write transaction must not hold the lock the audit needs
        audit_now(db, admin, "access_denied", f"study:{study_id}", **detail)
        raise HTTPException(403, f"you are not named on study {study_id!r}; an admin can add "
                                 f"you with `implied users grant {admin.username} --study "
                                 f"{study_id}` or in the study file's experimenters list")


def session_of(db: Session, session_id: int, admin: auth.Admin) -> m.StudySession:
    """The session, once the account may see its study (404 unknown, 403 not named on it)."""
    sess = db.get(m.StudySession, session_id)
    if sess is None:
        raise HTTPException(404, f"unknown session {session_id}")
    study_id = db.scalar(select(m.StudyVersion.study_id)
                         .where(m.StudyVersion.id == sess.study_version_id))
    check_rights(db, admin, study_id, session=session_id)
    return sess
