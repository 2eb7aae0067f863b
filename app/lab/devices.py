"""Per-study device tokens: what a robot controller presents in its ``hello`` (never an admin
login, never a participant's token). Only the SHA-256 of a token is stored."""

from __future__ import annotations

import hashlib
import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.base import utcnow
from app.db.lab_models import LabDevice
from app.db.models import Study


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def issue(db: Session, study_id: str, created_by: str, label: str = "") -> str:
    """A new token for `study_id` (shown once; the caller commits)."""
    if db.get(Study, study_id) is None:
        raise ValueError(f"unknown study {study_id!r}; load it first (implied serve --study)")
    token = "dev_" + secrets.token_urlsafe(32)
    db.add(LabDevice(study_id=study_id, token_hash=_digest(token), label=label[:200],
                     created_by=created_by))
    return token


def device_for(db: Session, token: object) -> LabDevice | None:
    """The unrevoked device of `token`, or None."""
    if not isinstance(token, str) or not 8 <= len(token) <= 200:
        return None
    device = db.scalar(select(LabDevice).where(LabDevice.token_hash == _digest(token)))
    return device if device is not None and device.revoked_at is None else None


def revoke(db: Session, device_id: int) -> None:
    """Refuse this device from now on (the caller commits)."""
    device = db.get(LabDevice, device_id)
    if device is not None and device.revoked_at is None:
        device.revoked_at = utcnow()
