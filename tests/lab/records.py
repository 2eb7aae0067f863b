"""What a session stored, in a form two sessions can be compared by (no ids, no times)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.db.models import BeliefSnapshot, ExplicitFeedback, LearnerUpdate, Step, StudySession

STEP_FIELDS = ("t", "n", "state_before", "robot_feasible", "human_feasible", "robot_action",
               "human_action", "robot_probs", "robot_blocked", "state_after", "belief_estimate")


def stored(db_url: str, session_id: int) -> dict[str, Any]:
    """Steps, explicit feedback, learner updates and belief snapshots of one session."""
    engine = create_engine(db_url)
    try:
        with Session(engine) as db:
            steps = db.scalars(select(Step).where(Step.session_id == session_id)
                               .order_by(Step.id)).all()
            ids = [s.id for s in steps]
            feedback = {f.step_id: f.accepted for f in db.scalars(
                select(ExplicitFeedback).where(ExplicitFeedback.step_id.in_(ids)))}
            updates = db.scalars(select(LearnerUpdate).where(
                LearnerUpdate.session_id == session_id).order_by(LearnerUpdate.id)).all()
            order = {s.id: i for i, s in enumerate(steps)}
            snaps = db.scalars(select(BeliefSnapshot).where(
                BeliefSnapshot.session_id == session_id).order_by(BeliefSnapshot.id)).all()
            by_update = {u.id: order[u.step_id] for u in updates}
            sess = db.get(StudySession, session_id)
            return {
                "steps": [{f: getattr(s, f) for f in STEP_FIELDS} for s in steps],
                "feedback": [feedback.get(s.id) for s in steps],
                "updates": [(order[u.step_id], u.block_index, u.implication, u.status, u.config)
                            for u in updates],
                "snapshots": sorted((s.block_index, by_update.get(s.update_id, -1), s.phase,
                                     s.samples, s.estimate) for s in snaps),
                "fitted_beta": sess.fitted_beta, "page": sess.page_kind,
            }
    finally:
        engine.dispose()
