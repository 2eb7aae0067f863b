"""The lab step loop on top of the study flow (docs/lab.md has the sequence diagram).

One step: the operator enters the participant's action (or perception publishes it) → the flow's
action submission chooses the robot's action from the current belief (after the previous step's
learner update) → the command goes into the outbox → the executor reports ``done`` (or
``failed``: the operator retries or records what really happened) → the step stays open while
the participant may press buttons → the next entry (or "close the round") closes it: the flow's
feedback submission stores the step, its explicit feedback and the learner update, exactly as a
browser session's.

Button rule: a press attaches to the session's robot command most recently finished (done or
failed) when it arrives. If that step is still open, the press is ``open`` and the last open press
of the step becomes its explicit feedback (accept or reject) when it closes; a press after the
step closed is ``closed`` (stored and exported, not given to the learner: that step's update is
already fixed); a press before any robot action finished is ``none``. No press is merged,
debounced or dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.lab_models import BUTTONS, LabCommand, LabPress
from app.db.models import Episode, Event, StudySession, StudyVersion
from app.domains import get_domain
from app.lab import outbox
from app.study import flow
from app.study.config import StudyConfig
from app.study.flow import FlowError
from app.study.pages.step import ACTION, FEEDBACK
from app.study.pending import pending_of
from app.study.sessions import session_config

CORRECTIONS = ("as_intended", "no_effect")  # what really happened after a failed robot action
MAX_NOTE = 2000


@dataclass(frozen=True)
class LabSession:
    """A lab-mode session as the console and the bridge see it."""

    id: int
    token: str
    study_id: str
    config: StudyConfig


def lab_session(db: Session, session_id: int) -> LabSession:
    """The session if its study is in lab mode (FlowError 404 / 409 otherwise)."""
    sess = db.get(StudySession, session_id)
    if sess is None:
        raise FlowError(404, f"unknown session {session_id}")
    cfg = session_config(db, sess)
    if cfg.lab is None:
        raise FlowError(409, f"session {session_id}'s study {cfg.id!r} is not in lab mode; "
                             "add a [lab] section to its study file")
    study_id = db.scalar(select(StudyVersion.study_id)
                         .where(StudyVersion.id == sess.study_version_id))
    return LabSession(sess.id, sess.token, study_id, cfg)


def _lock(db: Session, session_id: int) -> StudySession:
    """The session row, locked for this transaction (SQLite: BEGIN IMMEDIATE)."""
    return db.scalars(select(StudySession).where(StudySession.id == session_id)
                      .with_for_update().execution_options(populate_existing=True)).one()


def _event(db: Session, sess: StudySession, kind: str, **data: Any) -> None:
    db.add(Event(session_id=sess.id, kind=f"lab:{kind}", position=sess.position, data=data))


def _step_of(sess: StudySession) -> tuple[int, int] | None:
    p = pending_of(sess)
    return None if p is None else p.step


def paused(db: Session, session_id: int) -> bool:
    """Whether the operator paused (or stopped) the session and has not resumed it."""
    last = db.scalar(select(Event.kind).where(
        Event.session_id == session_id, Event.kind.in_(("lab:pause", "lab:resume")))
        .order_by(Event.id.desc()).limit(1))
    return last == "lab:pause"


def _transaction(db: Session, work):
    try:
        result = work()
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return result


# --- the step ---------------------------------------------------------------------------------


def enter_action(db: Session, session_id: int, key: str, operator: str,
                 client_time: str | None = None) -> LabCommand:
    """The participant's action for the current state: closes the open step first (its robot
    action must be finished), then the flow chooses the robot's action; returns its command."""
    lab = lab_session(db, session_id)
    db.commit()
    if db.get(StudySession, session_id).page_kind == FEEDBACK.name:
        close_step(db, session_id, operator)
    sess = db.get(StudySession, session_id)
    db.refresh(sess)
    db.commit()
    if sess.page_kind != ACTION.name:
        raise FlowError(409, f"the session is on its {sess.page_kind!r} page, not at a step")
    if paused(db, session_id):
        db.rollback()
        raise FlowError(409, "the session is paused; resume it on the console first")
    payload: dict[str, Any] = {"action": key}
    if client_time is not None:
        payload["client_time"] = client_time
    try:
        flow.apply(db, lab.token, sess.position, ACTION.name, payload, lab=True)
    except flow.StaleSubmission as exc:
        raise FlowError(409, f"the step moved on meanwhile ({exc}); reload the console") from None
    return _transaction(db, lambda: outbox.ensure(db, _lock(db, session_id), lab.study_id))


def close_step(db: Session, session_id: int, operator: str) -> None:
    """Store the open step (flow feedback submission) with the explicit feedback the presses
    decided; refused while its robot action is unfinished or failed without a resolution."""
    lab = lab_session(db, session_id)
    db.commit()

    def work() -> None:
        sess = _lock(db, session_id)
        if sess.page_kind != FEEDBACK.name or pending_of(sess) is None:
            raise FlowError(409, "no open step to close")
        episode_id, t = _step_of(sess)
        command = outbox.latest(db, session_id, episode_id, t)
        _check_finished(sess, command)
        feedback = decided_feedback(db, session_id, episode_id, t)
        flow.apply(db, lab.token, sess.position, FEEDBACK.name, {"feedback": feedback},
                   lab=True)

    try:
        _transaction(db, work)
    except flow.StaleSubmission as exc:
        raise FlowError(409, f"the step moved on meanwhile ({exc}); reload the console") from None


def _check_finished(sess: StudySession, command: LabCommand | None) -> None:
    if command is None or command.status in outbox.OPEN:
        what = "has not been sent" if command is None else f"is {command.status}"
        raise FlowError(409, f"the robot's action of this step {what}; wait for the robot's "
                             "done (or stop the robot)")
    p = pending_of(sess)
    resolved = p is not None and (p.lab_correction or {}).get("command") == command.uid
    if command.status != "done" and not resolved:
        raise FlowError(409, f"the robot's action {command.status} ({command.reason}); retry it "
                             f"or record what really happened: one of {list(CORRECTIONS)}")


def decided_feedback(db: Session, session_id: int, episode_id: int, t: int) -> str | None:
    """The step's explicit feedback: the button of its last open press (None: no press)."""
    return db.scalar(select(LabPress.button).where(
        LabPress.session_id == session_id, LabPress.episode_id == episode_id, LabPress.t == t,
        LabPress.attached == "open").order_by(LabPress.id.desc()).limit(1))


def replace_action(db: Session, session_id: int, key: str, operator: str) -> None:
    """Undo within the step: the participant really did `key` (the robot's action stays)."""
    lab_session(db, session_id)
    db.commit()

    def work() -> None:
        sess = _lock(db, session_id)
        p = pending_of(sess)
        if sess.page_kind != FEEDBACK.name or p is None:
            raise FlowError(409, "no open step: undo works within the step only")
        if key not in p.human_feasible:
            raise FlowError(422, f"illegal action {key!r}; legal: {p.human_feasible}",
                            {"unknown": [str(key)], "allowed": p.human_feasible})
        episode = db.get(Episode, p.episode_id)
        dom = get_domain(episode.domain)
        state = dom.state_from_dict(episode.current_state)
        after, blocked = dom.step_outcome(state, p.robot_action, key)
        _event(db, sess, "undo", episode=p.episode_id, t=p.t, before=p.human_action,
               after=key, by=operator)
        sess.pending = p.changed(human_action=key, state_after=dom.state_to_dict(after),
                                 robot_blocked=bool(blocked)).to_json()

    _transaction(db, work)


def correct(db: Session, session_id: int, what: str, operator: str) -> None:
    """After a failed robot action: record what really happened (stored with the intended
    action); ``no_effect`` makes the robot's action a no-op of the step, like a blocked one."""
    if what not in CORRECTIONS:
        raise FlowError(422, f"unknown correction {what!r}; allowed: {list(CORRECTIONS)}",
                        {"invalid": ["what"], "allowed": list(CORRECTIONS)})
    lab_session(db, session_id)
    db.commit()

    def work() -> None:
        sess = _lock(db, session_id)
        p = pending_of(sess)
        command = None if p is None else outbox.latest(db, session_id, *p.step)
        if command is None or command.status != "failed":
            raise FlowError(409, "a correction follows a failed robot action; none is failed")
        episode = db.get(Episode, p.episode_id)
        dom = get_domain(episode.domain)
        state = dom.state_from_dict(episode.current_state)
        if what == "no_effect":
            after, _ = dom.step_outcome(state, "WAIT", p.human_action)
            actual, blocked = dom.state_to_dict(after), True
        else:
            actual, blocked = p.state_after, p.robot_blocked
        record = {"command": command.uid, "what": what, "reason": command.reason,
                  "intended_robot_action": p.robot_action,
                  "intended_state_after": p.state_after, "actual_state_after": actual,
                  "by": operator}
        _event(db, sess, "correction", episode=p.episode_id, t=p.t, **record)
        sess.pending = p.changed(state_after=actual, robot_blocked=blocked,
                                 lab_correction=record).to_json()

    _transaction(db, work)


def retry(db: Session, session_id: int, operator: str) -> LabCommand:
    """Send a failed (or stopped) step's robot action again, as the step's next attempt."""
    lab = lab_session(db, session_id)
    db.commit()

    def work() -> LabCommand:
        sess = _lock(db, session_id)
        p = pending_of(sess)
        command = None if p is None else outbox.latest(db, session_id, *p.step)
        if command is None or command.status not in ("failed", "cancelled"):
            raise FlowError(409, "only a failed robot action can be retried")
        _event(db, sess, "retry", episode=p.episode_id, t=p.t, after=command.uid,
               by=operator)
        return outbox.ensure(db, sess, lab.study_id, attempt=command.attempt + 1)

    return _transaction(db, work)


# --- buttons, notes, pause --------------------------------------------------------------------


def press(db: Session, session_id: int, button: str, source: str, key: str | None = None,
          client_time: str | None = None) -> LabPress:
    """Store one button press as it arrived, attached by the module's rule."""
    if button not in BUTTONS:
        raise FlowError(422, f"unknown button {button!r}; allowed: {list(BUTTONS)}",
                        {"invalid": ["button"], "allowed": list(BUTTONS)})
    if client_time is not None:
        try:
            datetime.fromisoformat(str(client_time).replace("Z", "+00:00"))
        except ValueError:
            raise FlowError(422, "client_time must be an ISO 8601 time") from None
    lab_session(db, session_id)
    db.commit()

    def work() -> LabPress:
        sess = _lock(db, session_id)
        judged = db.scalar(select(LabCommand).where(
            LabCommand.session_id == session_id, LabCommand.status.in_(("done", "failed")))
            .order_by(LabCommand.finished_at.desc(), LabCommand.id.desc()).limit(1))
        step = None if judged is None else (judged.episode_id, judged.t)
        attached = "none" if step is None else (
            "open" if sess.page_kind == FEEDBACK.name and _step_of(sess) == step else "closed")
        row = LabPress(session_id=session_id, button=button,
                       key=None if key is None else str(key)[:32], source=source,
                       client_time=None if client_time is None else str(client_time)[:64],
                       episode_id=None if step is None else step[0],
                       t=None if step is None else step[1], attached=attached)
        db.add(row)
        db.flush()
        return row

    return _transaction(db, work)


def note(db: Session, session_id: int, text: str, operator: str) -> None:
    """A free-text note on the current step (or the session between steps)."""
    if not isinstance(text, str) or not 0 < len(text.strip()) <= MAX_NOTE:
        raise FlowError(422, f"a note is a text of 1-{MAX_NOTE} characters")
    lab_session(db, session_id)
    db.commit()

    def work() -> None:
        sess = _lock(db, session_id)
        step = _step_of(sess)
        _event(db, sess, "note", episode=None if step is None else step[0],
               t=None if step is None else step[1], page=sess.page_kind, text=text, by=operator)

    _transaction(db, work)


def set_paused(db: Session, session_id: int, pause: bool, operator: str,
               reason: str = "") -> None:
    """Pause (``stop`` also tells the executor to stop) or resume the session's robot steps."""
    lab_session(db, session_id)
    db.commit()

    def work() -> None:
        sess = _lock(db, session_id)
        if paused(db, session_id) == pause:
            return
        _event(db, sess, "pause" if pause else "resume", reason=reason[:200], by=operator)

    _transaction(db, work)


def presses(db: Session, session_id: int, limit: int = 50) -> list[LabPress]:
    """The session's newest presses first."""
    return list(db.scalars(select(LabPress).where(LabPress.session_id == session_id)
                           .order_by(LabPress.id.desc()).limit(limit)))
