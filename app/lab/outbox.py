"""The durable robot command outbox: one row per step attempt, delivered until answered.

A command is derived from the session's pending step (`sessions.pending`, written with the
robot's choice), so `ensure` can (re)create it after any crash between the two commits; its uid
is deterministic, so creating it twice is a no-op. An answer is stored only by a conditional
update from a non-final status: a ``done`` that arrives twice (re-sent after an outage) is
stored once and acknowledged both times.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db.base import utcnow
from app.db.lab_models import FINAL, LabCommand
from app.db.models import Episode, StudySession
from app.lab import targets
from app.lab.protocol import VERSION
from app.study.pending import PendingStep, pending_of

OPEN = ("pending", "accepted")


def uid_of(session_id: int, episode_id: int, t: int, attempt: int) -> str:
    """The command id: names its session, step and attempt (the executor's at-most-once key)."""
    return f"s{session_id}e{episode_id}t{t}a{attempt}"


def latest(db: Session, session_id: int, episode_id: int, t: int) -> LabCommand | None:
    """The newest attempt of a step's command."""
    return db.scalar(select(LabCommand).where(
        LabCommand.session_id == session_id, LabCommand.episode_id == episode_id,
        LabCommand.t == t).order_by(LabCommand.attempt.desc()).limit(1))


def ensure(db: Session, sess: StudySession, study_id: str, attempt: int = 1) -> LabCommand:
    """The command of the session's pending step (created if missing; the caller commits)."""
    p = pending_of(sess)
    if p is None:
        raise ValueError(f"session {sess.id} has no pending step")
    found = db.scalar(select(LabCommand).where(
        LabCommand.uid == uid_of(sess.id, p.episode_id, p.t, attempt)))
    if found is not None:
        return found
    command = LabCommand(
        uid=uid_of(sess.id, p.episode_id, p.t, attempt), study_id=study_id,
        session_id=sess.id, episode_id=p.episode_id, t=p.t, attempt=attempt,
        action=p.robot_action, payload=payload_of(sess, db.get(Episode, p.episode_id), p,
                                                  attempt), status="pending",
        deliveries=0)
    try:
        with db.begin_nested():
            db.add(command)
    except IntegrityError:  # another writer created it first
        return db.scalar(select(LabCommand).where(LabCommand.uid == command.uid))
    return command


def payload_of(sess: StudySession, episode: Any, p: PendingStep,
               attempt: int) -> dict[str, Any]:
    """The ``command`` message of a pending step (app.lab.protocol); the states let an
    executor plan (or, like robot-sim, time) the motion."""
    domain = episode.domain
    return {
        "type": "command", "protocol": VERSION,
        "id": uid_of(sess.id, p.episode_id, p.t, attempt), "session": sess.id,
        "step": {"episode": p.episode_id, "t": p.t, "attempt": attempt},
        "action": p.robot_action, "blocked": p.robot_blocked,
        "action_text": targets.action_text(domain, p.robot_action, p.robot_blocked),
        "domain": domain, "targets": targets.of_step(domain, p, episode.current_state),
        "human_action": p.human_action, "state_before": episode.current_state,
        "state_after": p.state_after,
    }


def undelivered(db: Session, study_id: str, skip: set[str], held: set[int]) -> list[LabCommand]:
    """Open commands of a study not yet sent on this connection (`skip`), paused sessions'
    (`held`) left out, oldest first."""
    rows = db.scalars(select(LabCommand).where(
        LabCommand.study_id == study_id, LabCommand.status.in_(OPEN))
        .order_by(LabCommand.id)).all()
    return [c for c in rows if c.uid not in skip and c.session_id not in held]


def mark_sent(db: Session, uid: str) -> None:
    """Count one delivery (the first sets sent_at; the caller commits)."""
    now = utcnow()
    db.execute(update(LabCommand).where(LabCommand.uid == uid).values(
        deliveries=LabCommand.deliveries + 1))
    db.execute(update(LabCommand).where(LabCommand.uid == uid, LabCommand.sent_at.is_(None))
               .values(sent_at=now))


class Refused(Exception):
    """An executor answer that is not used (wrong study, other session, old step)."""


def record_answer(db: Session, study_id: str, device_id: int, kind: str, uid: str,
                  session_id: int, episode_id: int, t: int, reason: str | None) -> str:
    """Store one answer; returns the command's status after it (Refused when not used).

    Refused: an unknown id, a command of another study, a session or step that differs from
    the command's, an answer for an attempt that is no longer the step's newest, or a final
    status that contradicts the one stored. A repeated answer equal to the stored one is fine.
    """
    command = db.scalar(select(LabCommand).where(LabCommand.uid == uid))
    if command is None or command.study_id != study_id:
        raise Refused(f"unknown command id {uid!r} for this device's study")
    if (command.session_id, command.episode_id, command.t) != (session_id, episode_id, t):
        raise Refused(f"command {uid} is session {command.session_id} step "
                      f"{command.episode_id}/{command.t}, not {session_id} {episode_id}/{t}")
    newest = latest(db, command.session_id, command.episode_id, command.t)
    if newest is not None and newest.attempt != command.attempt and command.status not in FINAL:
        raise Refused(f"command {uid} is an old attempt; the step's command is {newest.uid}")
    if command.status in FINAL:
        if kind == "accepted" or kind == command.status:
            return command.status  # a re-sent answer: already stored once
        raise Refused(f"command {uid} is already {command.status}; {kind!r} not used")
    if kind == "accepted":
        if command.status == "pending":
            db.execute(update(LabCommand).where(LabCommand.id == command.id,
                                                LabCommand.status == "pending")
                       .values(status="accepted", accepted_at=utcnow(), device_id=device_id))
        return "accepted"
    stored = db.execute(update(LabCommand).where(
        LabCommand.id == command.id, LabCommand.status.in_(OPEN))
        .values(status=kind, reason=reason, finished_at=utcnow(), device_id=device_id)).rowcount
    if stored != 1:  # a concurrent answer won; report what it stored
        db.refresh(command)
    return kind if stored == 1 else command.status
