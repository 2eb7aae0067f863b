"""A session's status as the experimenter sees it: active, stalled, abandoned, completed.

An active session idle longer than its study's reservation window (`reservation_minutes`, whose
default is the study file's) is abandoned: it then holds no counterbalancing cell
(app.study.assignment), so the dashboard, the exports and the payments all call it so.
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import timedelta
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.models import StudyVersion
from app.study.config import StudyConfig

STALLED_AFTER = timedelta(minutes=5)  # active, nothing submitted for this long
RESERVATION_MINUTES: float = StudyConfig.model_fields["reservation_minutes"].default
ABANDONED_AFTER = timedelta(minutes=RESERVATION_MINUTES)  # a study sets its own


def session_status(stored: str, idle_seconds: float, reservation: float | None = None) -> str:
    """active | completed | abandoned: an active session idle past the reservation (seconds; its
    study's reservation_minutes) is abandoned, as it then holds no cell."""
    limit = ABANDONED_AFTER.total_seconds() if reservation is None else reservation
    if stored == "active" and idle_seconds > limit:
        return "abandoned"
    return stored


def stalled(status: str, idle_seconds: float) -> bool:
    """An active session with nothing submitted for `STALLED_AFTER`."""
    return status == "active" and idle_seconds > STALLED_AFTER.total_seconds()


def reservation_of(config: Mapping[str, Any]) -> float:
    """A study version's reservation window in seconds, from its stored config JSON."""
    return 60.0 * float(config.get("reservation_minutes", RESERVATION_MINUTES))


def reservation_seconds(db: Session, study_id: str | None = None) -> dict[int, float]:
    """{version id: its config's reservation_minutes in seconds} (of one study, or all)."""
    query = select(StudyVersion.id, StudyVersion.config)
    if study_id is not None:
        query = query.where(StudyVersion.study_id == study_id)
    return {vid: reservation_of(cfg) for vid, cfg in db.execute(query)}
