"""Lab mode's stored data (issue 24): robot device tokens, the command outbox, button presses.

Same `Base` as the study models; migration ``0024_lab_bridge``. The outbox row is written in
the transaction that chose the robot's action and is delivered until the executor's final answer
is stored, so a command is never lost; its `uid` names (session, episode, step, attempt), so a
conforming executor that remembers the uids it ran executes a re-delivery at most once.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Boolean, ForeignKey, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from app.db.base import Base, utcnow

FINAL = ("done", "failed", "cancelled")
BUTTONS = ("accept", "reject")


class LabDevice(Base):
    """A robot executor's per-study token (only its SHA-256 is stored; not an admin login)."""

    __tablename__ = "lab_devices"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True, comment="sha256 hex")
    label: Mapped[str] = mapped_column(String(200), default="", comment="e.g. panda-1")
    created_by: Mapped[str] = mapped_column(String(64), comment="username or cli")
    created_at: Mapped[datetime] = mapped_column(default=utcnow, comment="UTC")
    revoked_at: Mapped[datetime | None] = mapped_column(comment="UTC; revoked tokens refused")


class LabCommand(Base):
    """One robot command of one step (a retry after a failure is the next attempt)."""

    __tablename__ = "lab_commands"
    __table_args__ = (UniqueConstraint("session_id", "episode_id", "t", "attempt"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    uid: Mapped[str] = mapped_column(String(64), unique=True, comment="s<sess>e<ep>t<t>a<n>")
    study_id: Mapped[str] = mapped_column(String(64), index=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), index=True)
    episode_id: Mapped[int] = mapped_column(ForeignKey("episodes.id"))
    t: Mapped[int] = mapped_column(Integer, comment="step index within the episode")
    attempt: Mapped[int] = mapped_column(Integer, default=1)
    action: Mapped[str] = mapped_column(String(120), comment="the robot's action key")
    payload: Mapped[dict[str, Any]] = mapped_column(JSON, comment="the command as sent")
    status: Mapped[str] = mapped_column(String(16), default="pending", index=True,
                                        comment="pending | accepted | done | failed | cancelled")
    reason: Mapped[str | None] = mapped_column(Text, comment="failed: the executor's reason")
    deliveries: Mapped[int] = mapped_column(Integer, default=0, comment="times sent")
    created_at: Mapped[datetime] = mapped_column(default=utcnow, comment="UTC")
    sent_at: Mapped[datetime | None] = mapped_column(comment="UTC, first delivery")
    accepted_at: Mapped[datetime | None] = mapped_column(comment="UTC")
    finished_at: Mapped[datetime | None] = mapped_column(comment="UTC, done/failed stored")
    device_id: Mapped[int | None] = mapped_column(ForeignKey("lab_devices.id"))


class LabPress(Base):
    """One button press exactly as it arrived, and the step it was attached to (docs/lab.md)."""

    __tablename__ = "lab_presses"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), index=True)
    button: Mapped[str] = mapped_column(String(8), comment="accept (green) | reject (red)")
    key: Mapped[str | None] = mapped_column(String(32), comment="the key the button box typed")
    source: Mapped[str] = mapped_column(String(16), comment="console | bridge")
    client_time: Mapped[str | None] = mapped_column(String(64), comment="ISO time of the sender")
    server_time: Mapped[datetime] = mapped_column(default=utcnow, comment="UTC, at arrival")
    episode_id: Mapped[int | None] = mapped_column(ForeignKey("episodes.id"),
                                                   comment="the judged step's episode")
    t: Mapped[int | None] = mapped_column(Integer, comment="the judged step's index")
    attached: Mapped[str] = mapped_column(String(16),
                                          comment="open | closed | none (docs/lab.md)")
    used: Mapped[bool] = mapped_column(Boolean, default=False,
                                       comment="true: became the step's explicit feedback")
