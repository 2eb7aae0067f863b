"""The append-only audit log of admin actions: record one, list them, export them."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.admin_models import AuditEntry

ACTIONS = (
    "login", "login_failed", "logout", "export", "export_failed", "exclude", "include", "withdraw",
    "config_upload", "audit_export", "create_admin", "user_disable", "user_enable",
    "user_delete", "password_reset", "study_grant", "study_revoke", "access_denied",
    "view_session", "view_image", "evaluate", "payments",
)


def record(
    db: Session, actor: str, role: str, action: str, target: str | None = None, **detail: Any
) -> AuditEntry:
    """Append one entry (the caller commits, in the same transaction as the action)."""
    entry = AuditEntry(actor=actor, role=role, action=action, target=target, detail=detail)
    db.add(entry)
    return entry


def entries(db: Session, limit: int | None = None) -> list[AuditEntry]:
    """Newest first."""
    query = select(AuditEntry).order_by(AuditEntry.id.desc())
    if limit:
        query = query.limit(limit)
    return list(db.scalars(query))


def as_rows(items: list[AuditEntry]) -> list[dict[str, Any]]:
    """Flat dicts for CSV/JSON export."""
    return [
        {
            "id": e.id, "at": e.at.isoformat(), "actor": e.actor, "role": e.role,
            "action": e.action, "target": e.target, "detail": e.detail,
        }
        for e in items
    ]
