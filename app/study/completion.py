"""Completion code and redirect: part of the final submission's transaction, shown only after it."""

from __future__ import annotations

import secrets
import string
from typing import Any

from app.db.base import utcnow
from app.db.models import Event
from app.study.config import StudyConfig

_ALPHABET = string.ascii_uppercase + string.digits


def new_code() -> str:
    """A per-session completion code (10 characters, ~51 bits)."""
    return "".join(secrets.choice(_ALPHABET) for _ in range(10))


def complete(db: Any, sess: Any, cfg: StudyConfig) -> None:
    """Mark the session completed with its code; the page shows it only once this commits."""
    sess.status = "completed"
    sess.completed_at = utcnow()
    sess.completion_code = cfg.completion_code or new_code()
    sess.page_kind = "complete"
    db.add(Event(session_id=sess.id, kind="complete", position=sess.position, data={}))


def redirect_url(cfg: StudyConfig, code: str | None) -> str | None:
    """The configured redirect (``{code}`` filled in), or None."""
    if not cfg.completion_redirect or code is None:
        return None
    return cfg.completion_redirect.replace("{code}", code)
