"""Compare what simulated participants submitted with what the database holds, row by row."""

from __future__ import annotations

import time
from collections import Counter
from typing import Any

from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from app.db.models import (
    BeliefSnapshot,
    Consent,
    Demographic,
    Episode,
    Event,
    ExplicitFeedback,
    LearnerUpdate,
    Step,
    StudySession,
    SurveyAnswer,
    UnchosenLabel,
)
from tests.system.driver import Ledger, Sent

OPEN = ("pending", "running")


def engine_for(db_url: str):
    """A plain engine for reading the test database from the test process."""
    return create_engine(db_url)


def wait_for_updates(db_url: str, timeout: float = 120.0) -> dict[str, int]:
    """Wait until no learner update is pending or running; the final status counts."""
    engine = engine_for(db_url)
    deadline = time.monotonic() + timeout
    try:
        while True:
            with Session(engine) as db:
                counts = dict(db.execute(select(LearnerUpdate.status, func.count())
                                         .group_by(LearnerUpdate.status)).all())
            if not any(counts.get(s) for s in OPEN) or time.monotonic() > deadline:
                return counts
            time.sleep(0.2)
    finally:
        engine.dispose()


def _answer_text(value: Any) -> str | None:
    """How the flow stores a survey answer (numbers as %g, empty answers not at all)."""
    if value in (None, ""):
        return None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{float(value):g}"
    return str(value)


def _expected_answers(sent: list[Sent], kind: str) -> dict[str, str]:
    out = {}
    for s in sent:
        if s.kind == kind:
            out.update({k: t for k, v in s.payload.items() if (t := _answer_text(v)) is not None})
    return out


def _steps_expected(sent: list[Sent]) -> list[tuple[str, bool | None, dict]]:
    """(human action, accepted, {(agent, key): label}) per feedback, in submission order."""
    actions = [s.payload["action"] for s in sent if s.kind == "action"]
    feedbacks = [s.payload for s in sent if s.kind == "feedback"]
    assert len(actions) == len(feedbacks), "every action needs its feedback in a finished session"
    out = []
    for action, fb in zip(actions, feedbacks, strict=True):
        labels = {("robot", k): v for k, v in fb["robot_labels"].items()}
        labels.update({("human", k): v for k, v in fb["human_labels"].items()})
        accepted = None if fb["feedback"] is None else fb["feedback"] == "accept"
        out.append((action, accepted, labels))
    return out


def check_session(db: Session, ledger: Ledger) -> tuple[list[str], Counter]:
    """Problems (empty when the DB holds exactly the ledger) and counts of expected rows."""
    problems: list[str] = []
    expected: Counter = Counter()
    tag = ledger.token[:6]
    sess = db.scalars(select(StudySession).where(StudySession.token == ledger.token)).one()
    positions = [s.position for s in ledger.sent]
    if positions != list(range(len(positions))):
        problems.append(f"{tag}: submitted positions not 0..n-1: {positions}")
    if (sess.page_kind, sess.position) != ("complete", len(positions)):
        problems.append(f"{tag}: session at {sess.page_kind}@{sess.position}, "
                        f"expected complete@{len(positions)}")
    events = db.execute(select(Event.kind, Event.position).where(
        Event.session_id == sess.id, Event.kind.like("submit:%"))
        .order_by(Event.position, Event.id)).all()
    want_events = [(f"submit:{s.kind}", s.position) for s in ledger.sent]
    if [tuple(e) for e in events] != want_events:
        problems.append(f"{tag}: submit events {events} != submissions {want_events}")
    expected["submissions"] += len(want_events)

    consents = db.scalar(select(func.count()).select_from(Consent)
                         .where(Consent.session_id == sess.id))
    if consents != 1:
        problems.append(f"{tag}: {consents} consent rows")
    expected["consents"] += 1

    demo = dict(db.execute(select(Demographic.field, Demographic.value)
                           .where(Demographic.session_id == sess.id)).all())
    want_demo = _expected_answers(ledger.sent, "demographics")
    if demo != want_demo:
        problems.append(f"{tag}: demographics {demo} != {want_demo}")
    expected["demographics"] += len(want_demo)

    survey = dict(db.execute(select(SurveyAnswer.question, SurveyAnswer.value)
                             .where(SurveyAnswer.session_id == sess.id)).all())
    want_survey = _expected_answers(ledger.sent, "post_study")
    want_survey.update(_expected_answers(ledger.sent, "comparison"))
    if survey != want_survey:
        problems.append(f"{tag}: survey answers {survey} != {want_survey}")
    expected["survey_answers"] += len(want_survey)

    steps = db.scalars(select(Step).join(Episode, Episode.id == Step.episode_id)
                       .where(Step.session_id == sess.id)
                       .order_by(Episode.block_index, Episode.episode_index, Step.t)).all()
    want_steps = _steps_expected(ledger.sent)
    if len(steps) != len(want_steps):
        problems.append(f"{tag}: {len(steps)} steps stored, {len(want_steps)} submitted")
    for step, (action, accepted, labels) in zip(steps, want_steps, strict=False):
        fb = db.scalars(select(ExplicitFeedback.accepted)
                        .where(ExplicitFeedback.step_id == step.id)).all()
        got_labels = {(a, k): v for a, k, v in db.execute(
            select(UnchosenLabel.agent, UnchosenLabel.action_key, UnchosenLabel.accepted)
            .where(UnchosenLabel.step_id == step.id)).all()}
        if step.human_action != action:
            problems.append(f"{tag}: step {step.id} action {step.human_action} != {action}")
        if fb != ([] if accepted is None else [accepted]):
            problems.append(f"{tag}: step {step.id} feedback {fb} != {accepted}")
        if got_labels != labels:
            problems.append(f"{tag}: step {step.id} labels {got_labels} != {labels}")
        expected["feedback"] += accepted is not None
        expected["labels"] += len(labels)
    expected["steps"] += len(want_steps)

    upd = Counter(db.scalars(select(LearnerUpdate.status)
                             .where(LearnerUpdate.session_id == sess.id)).all())
    if upd != Counter({"done": len(want_steps)}):
        problems.append(f"{tag}: learner updates {dict(upd)}, expected {len(want_steps)} done")
    snaps = Counter(db.scalars(select(BeliefSnapshot.phase)
                               .where(BeliefSnapshot.session_id == sess.id)).all())
    blocks = db.scalar(select(func.count(func.distinct(Episode.block_index)))
                       .where(Episode.session_id == sess.id))
    want_snaps = Counter({"initial": blocks, "before": len(want_steps),
                          "after": len(want_steps)})
    if snaps != want_snaps:
        problems.append(f"{tag}: snapshots {dict(snaps)} != {dict(want_snaps)}")
    expected["snapshots"] += sum(want_snaps.values())
    return problems, expected


def stored_counts(db: Session, session_ids: list[int]) -> Counter:
    """Rows actually stored for the given sessions, by the same names as `check_session`."""
    def count(model, where=None) -> int:
        cond = where if where is not None else model.session_id.in_(session_ids)
        return db.scalar(select(func.count()).select_from(model).where(cond))

    step_ids = select(Step.id).where(Step.session_id.in_(session_ids))
    return Counter({
        "submissions": db.scalar(select(func.count()).select_from(Event).where(
            Event.session_id.in_(session_ids), Event.kind.like("submit:%"))),
        "consents": count(Consent), "demographics": count(Demographic),
        "survey_answers": count(SurveyAnswer), "steps": count(Step),
        "feedback": count(ExplicitFeedback, ExplicitFeedback.step_id.in_(step_ids)),
        "labels": count(UnchosenLabel, UnchosenLabel.step_id.in_(step_ids)),
        "snapshots": count(BeliefSnapshot),
    })


def check_all(db_url: str, ledgers: list[Ledger]) -> tuple[list[str], Counter, Counter]:
    """(problems, expected row counts, stored row counts) over all ledgers."""
    engine = engine_for(db_url)
    problems: list[str] = []
    expected: Counter = Counter()
    try:
        with Session(engine) as db:
            for ledger in ledgers:
                found, counts = check_session(db, ledger)
                problems += found
                expected.update(counts)
            ids = list(db.scalars(select(StudySession.id).where(
                StudySession.token.in_([lg.token for lg in ledgers]))).all())
            stored = stored_counts(db, ids)
    finally:
        engine.dispose()
    return problems, expected, stored
