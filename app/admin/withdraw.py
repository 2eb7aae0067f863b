"""Withdrawal: delete every row of a participant's session (the audit entry stays)."""

from __future__ import annotations

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from app.db import models as m
from app.db.admin_models import SessionExclusion


def withdraw_session(db: Session, session_id: int) -> dict[str, int]:
    """Delete the session and everything it stored, children first; the caller commits.

    The participant and their recruitment ids go too when no other session refers to them.
    Returns the number of rows deleted per table.
    """
    sess = db.get(m.StudySession, session_id)
    if sess is None:
        raise KeyError(session_id)
    steps = select(m.Step.id).where(m.Step.session_id == session_id)
    updates = select(m.LearnerUpdate.id).where(m.LearnerUpdate.session_id == session_id)
    by_session = [
        m.BeliefSnapshot, m.LearnerUpdate, m.Step, m.Episode, m.SurveyAnswer, m.Demographic,
        m.Consent, m.Assignment, m.Event, SessionExclusion,
    ]
    counts = {
        "derived_labels": _delete(db, delete(m.DerivedLabel).where(
            m.DerivedLabel.update_id.in_(updates) | m.DerivedLabel.step_id.in_(steps))),
        "unchosen_labels": _delete(db, delete(m.UnchosenLabel).where(
            m.UnchosenLabel.step_id.in_(steps))),
        "explicit_feedback": _delete(db, delete(m.ExplicitFeedback).where(
            m.ExplicitFeedback.step_id.in_(steps))),
    }
    for model in by_session:
        counts[model.__tablename__] = _delete(
            db, delete(model).where(model.session_id == session_id))
    participant = sess.participant_id
    counts["sessions"] = _delete(db, delete(m.StudySession).where(m.StudySession.id == session_id))
    others = db.scalar(select(func.count()).select_from(m.StudySession)
                       .where(m.StudySession.participant_id == participant))
    if not others:
        counts["recruitment_ids"] = _delete(db, delete(m.RecruitmentId).where(
            m.RecruitmentId.participant_id == participant))
        counts["participants"] = _delete(db, delete(m.Participant).where(
            m.Participant.id == participant))
    return counts


def _delete(db: Session, statement) -> int:  # noqa: ANN001
    return int(db.execute(statement.execution_options(synchronize_session=False)).rowcount or 0)
