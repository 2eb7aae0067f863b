"""How long completed sessions really took, per page kind (issue 23): median and 90th percentile.

Every accepted submission is an event ``submit:<kind>`` (app.study.flow); the time on a page is
the time from the previous submission (the session's start for the first page) to this one. A
session's seconds per kind are summed, then the median and p90 are taken over the completed
sessions of the study (bots, labelled ``bot:``, left out), beside the whole session's length
(start to completion). The dashboard shows them next to the estimate (app.study.duration).
"""

from __future__ import annotations

from collections import defaultdict
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.models import Event, Participant, StudySession, StudyVersion

__all__ = ["measured", "per_kind_seconds"]


def per_kind_seconds(started: datetime, submits: list[tuple[str, datetime]]) -> dict[str, float]:
    """Seconds spent per page kind of one session, from its start and its (kind, time) submits."""
    out: dict[str, float] = defaultdict(float)
    previous = started
    for kind, at in sorted(submits, key=lambda s: s[1]):
        out[kind] += max(0.0, (at - previous).total_seconds())
        previous = at
    return dict(out)


def _quantiles(values: list[float]) -> dict[str, float]:
    """Median and 90th percentile in minutes."""
    minutes = np.asarray(values, dtype=float) / 60
    return {"median": float(np.median(minutes)), "p90": float(np.percentile(minutes, 90))}


def measured(db: Session, study_id: str) -> dict[str, Any] | None:
    """{"sessions": n, "total": {median, p90}, "kinds": {kind: {median, p90}}} in minutes over
    the study's completed non-bot sessions, or None before the first one."""
    sessions = db.execute(
        select(StudySession.id, StudySession.started_at, StudySession.completed_at)
        .join(StudyVersion, StudyVersion.id == StudySession.study_version_id)
        .join(Participant, Participant.id == StudySession.participant_id)
        .where(StudyVersion.study_id == study_id, StudySession.completed_at.is_not(None),
               (Participant.label.is_(None)) | (Participant.label.not_like("bot:%")))).all()
    if not sessions:
        return None
    submits: dict[int, list[tuple[str, datetime]]] = defaultdict(list)
    rows = db.execute(select(Event.session_id, Event.kind, Event.created_at).where(
        Event.session_id.in_([s.id for s in sessions]), Event.kind.like("submit:%")))
    for session_id, kind, at in rows:
        submits[session_id].append((kind.removeprefix("submit:"), at))
    per_session = [per_kind_seconds(s.started_at, submits[s.id]) for s in sessions]
    kinds = sorted({k for p in per_session for k in p})
    return {
        "sessions": len(sessions),
        "total": _quantiles([(s.completed_at - s.started_at).total_seconds() for s in sessions]),
        "kinds": {k: _quantiles([p.get(k, 0.0) for p in per_session]) for k in kinds},
    }
