"""Login rate limit stored in the database, so it holds across workers and restarts.

Attempts are keyed by an HMAC of (username, client address), of the username alone and of the
client address alone: neither the address nor a failed username's text is stored in the keys.
A success clears nothing (failures simply age out), so a guessed password cannot reset a counter.
The policy (which key locks, which only slows down) is `app.admin.login`'s.
"""

from __future__ import annotations

import hashlib
import hmac
from datetime import timedelta
from typing import Any

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from app.db.admin_models import LoginAttempt
from app.db.base import utcnow


def attempt_key(secret: str, username: str, client: str | None = None) -> str:
    """Opaque key of a username (optionally + client); only this HMAC is stored."""
    raw = f"{username.strip().lower()}|{client or '*'}"
    return hmac.new(secret.encode(), raw.encode(), hashlib.sha256).hexdigest()


def client_key(secret: str, client: str | None) -> str:
    """Opaque key of a client address over every username it tries."""
    raw = f"\0client|{client or '*'}"  # \0: no username can spell it
    return hmac.new(secret.encode(), raw.encode(), hashlib.sha256).hexdigest()


def failures(db: Session, keys: list[str], window_seconds: int) -> dict[str, tuple[int, Any]]:
    """{key: (failures within the window, time of the latest one)} in one read."""
    since = utcnow() - timedelta(seconds=window_seconds)
    rows = db.execute(
        select(LoginAttempt.key, func.count(), func.max(LoginAttempt.at))
        .where(LoginAttempt.key.in_(keys), LoginAttempt.success.is_(False),
               LoginAttempt.at >= since)
        .group_by(LoginAttempt.key))
    found = {key: (int(count), last) for key, count, last in rows}
    return {key: found.get(key, (0, None)) for key in keys}


def recent_failures(db: Session, key: str, window_seconds: int) -> int:
    """Failed attempts of `key` within the window."""
    since = utcnow() - timedelta(seconds=window_seconds)
    return db.scalar(
        select(func.count()).select_from(LoginAttempt).where(
            LoginAttempt.key == key, LoginAttempt.success.is_(False), LoginAttempt.at >= since
        )
    ) or 0


def record(db: Session, keys: list[str], success: bool, window_seconds: int) -> None:
    """Store one attempt under each key and drop attempts older than the window."""
    now = utcnow()
    cutoff = now - timedelta(seconds=window_seconds)
    db.execute(delete(LoginAttempt).where(LoginAttempt.at < cutoff))
    db.add_all(LoginAttempt(key=k, success=success, at=now) for k in keys)
