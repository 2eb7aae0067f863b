"""Accounts, admin sessions, login attempts, the append-only audit log and session exclusions.

Same `Base` as the study models; migrations ``0002_admin`` and ``0005_accounts_prolific``
(per-study rights). No IP address is stored: a login
attempt keeps only an HMAC of (username, client) so rate limiting works across workers.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Boolean, ForeignKey, Integer, String, Text, UniqueConstraint, event
from sqlalchemy.orm import Mapped, Session, mapped_column

from app.db.base import Base, utcnow

ROLES = ("admin", "experimenter")
EXCLUSION_REASONS = ("test", "bot", "inattentive", "other")


class AdminUser(Base):
    """An admin or experimenter account; the password is stored as an argon2id hash only."""

    __tablename__ = "admin_users"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True, comment="login name")
    password_hash: Mapped[str] = mapped_column(String(255), comment="argon2id PHC string")
    role: Mapped[str] = mapped_column(String(16), comment="admin | experimenter")
    active: Mapped[bool] = mapped_column(Boolean, default=True, comment="false = cannot log in")
    created_at: Mapped[datetime] = mapped_column(default=utcnow, comment="UTC")
    last_login_at: Mapped[datetime | None] = mapped_column(comment="UTC")


class AdminSession(Base):
    """A login: the cookie carries its signed random id, so logout revokes it server-side."""

    __tablename__ = "admin_sessions"
    id: Mapped[str] = mapped_column(String(64), primary_key=True, comment="random session id")
    user_id: Mapped[int] = mapped_column(ForeignKey("admin_users.id"), index=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow, comment="UTC")
    expires_at: Mapped[datetime] = mapped_column(comment="UTC")
    revoked_at: Mapped[datetime | None] = mapped_column(comment="UTC; set at logout")


class LoginAttempt(Base):
    """One login attempt, keyed by an HMAC of (username, client); used for rate limiting."""

    __tablename__ = "admin_login_attempts"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    key: Mapped[str] = mapped_column(String(64), index=True, comment="HMAC-SHA256 hex")
    success: Mapped[bool] = mapped_column(Boolean)
    at: Mapped[datetime] = mapped_column(default=utcnow, index=True, comment="UTC")


class AuditEntry(Base):
    """One admin action (login, export, exclusion, withdrawal, config upload): never changed."""

    __tablename__ = "audit_log"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    at: Mapped[datetime] = mapped_column(default=utcnow, index=True, comment="UTC")
    actor: Mapped[str] = mapped_column(String(64), comment="username (kept if account goes)")
    role: Mapped[str] = mapped_column(String(16), comment="actor's role at the time")
    action: Mapped[str] = mapped_column(String(32), index=True, comment="e.g. login, export")
    target: Mapped[str | None] = mapped_column(String(200), comment="study/session it concerns")
    detail: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict, comment="JSON detail")


class SessionExclusion(Base):
    """A session marked excluded from analysis (test/bot/inattentive/other) with a reason."""

    __tablename__ = "session_exclusions"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), unique=True)
    reason: Mapped[str] = mapped_column(String(16), comment="test | bot | inattentive | other")
    note: Mapped[str] = mapped_column(Text, default="", comment="free text")
    excluded_by: Mapped[str] = mapped_column(String(64), comment="username")
    at: Mapped[datetime] = mapped_column(default=utcnow, comment="UTC")


class StudyExperimenter(Base):
    """An experimenter named on a study: a study with any such row is open to those named only."""

    __tablename__ = "study_experimenters"
    __table_args__ = (UniqueConstraint("study_id", "user_id"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id"), index=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("admin_users.id"), index=True)
    granted_by: Mapped[str] = mapped_column(String(64), comment="username or cli")
    at: Mapped[datetime] = mapped_column(default=utcnow, comment="UTC")


class AuditLogIsAppendOnly(Exception):
    """Raised when code tries to change or delete an audit entry."""


@event.listens_for(Session, "before_flush")
def _forbid_audit_changes(session: Session, _context: Any, _instances: Any) -> None:
    """The audit log is append-only at the ORM level (the migration adds DB triggers too)."""
    for obj in list(session.dirty) + list(session.deleted):
        if isinstance(obj, AuditEntry):
            raise AuditLogIsAppendOnly("the audit log is append-only")
