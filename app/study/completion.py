"""Completion and screen-out codes and redirects: part of the final submission's transaction,
shown only after it.

The study file's ``[prolific]`` section, when present, names the completion code (or a redirect)
and the screen-out code given to those who do not consent; without it a fixed top-level
``completion_code`` or one random code per session is used.
"""

from __future__ import annotations

import secrets
import string
from typing import Any

from app.db.base import utcnow
from app.db.models import Event
from app.study.config import PROLIFIC_COMPLETE_URL, StudyConfig

_ALPHABET = string.ascii_uppercase + string.digits


def new_code() -> str:
    """A per-session completion code (10 characters, ~51 bits)."""
    return "".join(secrets.choice(_ALPHABET) for _ in range(10))


def completion_code(cfg: StudyConfig) -> str | None:
    """The study's fixed completion code, if it has one."""
    return (cfg.prolific and cfg.prolific.completion_code) or cfg.completion_code


def complete(db: Any, sess: Any, cfg: StudyConfig) -> None:
    """Mark the session completed with its code; the page shows it only once this commits."""
    sess.status = "completed"
    sess.completed_at = utcnow()
    sess.completion_code = completion_code(cfg) or new_code()
    sess.page_kind = "complete"
    db.add(Event(session_id=sess.id, kind="complete", position=sess.position, data={}))


def can_screen_out(cfg: StudyConfig) -> bool:
    """Whether a refused consent ends the session with a screen-out code."""
    return bool(cfg.prolific and cfg.prolific.screen_out_code)


def screen_out(db: Any, sess: Any, cfg: StudyConfig) -> None:
    """End the session of someone who did not consent: screen-out code, nothing else stored."""
    sess.status = "screened_out"
    sess.completed_at = utcnow()
    sess.completion_code = cfg.prolific.screen_out_code
    sess.page_kind = "screened_out"
    db.add(Event(session_id=sess.id, kind="screen_out", position=sess.position, data={}))


def redirect_url(cfg: StudyConfig, code: str | None) -> str | None:
    """Where the participant goes with `code` (``{code}`` filled in), or None."""
    if code is None:
        return None
    template = cfg.completion_redirect
    if cfg.prolific is not None:
        template = cfg.prolific.completion_redirect or PROLIFIC_COMPLETE_URL
    return template.replace("{code}", code) if template else None


def check_study_id(cfg: StudyConfig, recruitment: dict[str, str]) -> str | None:
    """Why the recruitment ids do not fit the expected Prolific STUDY_ID (None: they fit).

    A link with a PROLIFIC_PID must carry the expected STUDY_ID; a link with neither (a pilot
    run from the lab) is let through."""
    expected = cfg.prolific.study_id if cfg.prolific else None
    if not expected:
        return None
    given = recruitment.get("STUDY_ID")
    if given is None and "PROLIFIC_PID" not in recruitment:
        return None
    if given != expected:
        return ("this link belongs to another Prolific study (STUDY_ID "
                f"{given or 'missing'}); please open the study from its own Prolific page")
    return None
