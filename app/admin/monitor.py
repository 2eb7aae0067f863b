"""What the dashboard shows: studies, the sessions table, cell balance, one session's record."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from datetime import datetime
from types import SimpleNamespace
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Bundle, Session

from app.db import models as m
from app.db.admin_models import SessionExclusion
from app.db.base import as_utc, utcnow
from app.study.pending import pending_of
from app.study.refs import render_ref
from app.study.status import (  # noqa: F401 - ABANDONED_AFTER: the dashboard's name for it
    ABANDONED_AFTER,
    reservation_seconds,
    session_status,
    stalled,
)


@dataclass(frozen=True)
class SessionRow:
    """One line of the sessions table."""

    id: int
    participant: str
    label: str | None
    cell: str
    conditions: str
    task_order: str
    page_kind: str
    block: int
    episode: int
    step: int
    seconds_idle: float
    last_activity: datetime | None
    stalled: bool
    status: str  # active | completed | abandoned | screened_out
    excluded: str | None
    pid: str | None = None  # PROLIFIC_PID
    completion_code: str | None = None

    @property
    def seconds_on_step(self) -> float | None:
        """Time on the current page: None once the session ended (completed, screened out), as
        the clock stops at the end; an abandoned session's keeps counting (it may come back)."""
        return self.seconds_idle if self.status in ("active", "abandoned") else None

    def matches(self, query: str) -> bool:
        """Whether a search (PROLIFIC_PID, completion code, participant, label, session id) hits."""
        q = query.strip().lower()
        return not q or any(q in str(v).lower() for v in (
            self.pid, self.completion_code, self.participant, self.label, self.id) if v)


def latest_version(db: Session, study_id: str) -> m.StudyVersion | None:
    """The config version new sessions of the study start with."""
    return db.scalars(select(m.StudyVersion).where(m.StudyVersion.study_id == study_id)
                      .order_by(m.StudyVersion.id.desc()).limit(1)).first()


def studies(db: Session) -> list[dict[str, Any]]:
    """Every study with its latest config and session counts by status."""
    now = utcnow()
    reservations = reservation_seconds(db)
    counts: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for study_id, version, stored, last in db.execute(  # one pass over every study's sessions
            select(m.StudyVersion.study_id, m.StudySession.study_version_id,
                   m.StudySession.status, m.StudySession.last_activity)
            .join(m.StudyVersion, m.StudyVersion.id == m.StudySession.study_version_id)):
        counts[study_id][session_status(stored, (now - as_utc(last)).total_seconds(),
                                        reservations.get(version))] += 1
    versions = dict(db.execute(select(m.StudyVersion.study_id, func.count())
                               .group_by(m.StudyVersion.study_id)).all())
    return [{"study": study, "version": latest_version(db, study.id),
             "counts": dict(counts[study.id]), "versions": versions.get(study.id, 0)}
            for study in db.scalars(select(m.Study).order_by(m.Study.id))]


def session_rows(db: Session, study_id: str, now: datetime | None = None) -> list[SessionRow]:
    """The sessions table of one study, newest first."""
    now = now or utcnow()
    query = (
        select(m.StudySession, m.Participant, m.Assignment, SessionExclusion)
        .join(m.StudyVersion, m.StudyVersion.id == m.StudySession.study_version_id)
        .join(m.Participant, m.Participant.id == m.StudySession.participant_id)
        .outerjoin(m.Assignment, m.Assignment.session_id == m.StudySession.id)
        .outerjoin(SessionExclusion, SessionExclusion.session_id == m.StudySession.id)
        .where(m.StudyVersion.study_id == study_id).order_by(m.StudySession.id.desc())
    )
    steps = dict(db.execute(  # only this study's sessions (the table refreshes every 5 s)
        select(m.Episode.session_id, func.max(m.Episode.steps_done))
        .join(m.StudySession, m.StudySession.id == m.Episode.session_id)
        .join(m.StudyVersion, m.StudyVersion.id == m.StudySession.study_version_id)
        .where(m.Episode.status == "active", m.StudyVersion.study_id == study_id)
        .group_by(m.Episode.session_id)).all())
    pids = dict(db.execute(  # PROLIFIC_PID per participant of this study
        select(m.RecruitmentId.participant_id, m.RecruitmentId.value)
        .join(m.StudySession, m.StudySession.participant_id == m.RecruitmentId.participant_id)
        .join(m.StudyVersion, m.StudyVersion.id == m.StudySession.study_version_id)
        .where(m.RecruitmentId.name == "PROLIFIC_PID", m.StudyVersion.study_id == study_id)
    ).all())
    reservations = reservation_seconds(db, study_id)
    rows = []
    for s, p, a, x in db.execute(query):
        idle = (now - as_utc(s.last_activity)).total_seconds()
        status = session_status(s.status, idle, reservations.get(s.study_version_id))
        rows.append(SessionRow(
            id=s.id, participant=p.id, label=p.label, cell=a.cell if a else "–",
            conditions=", ".join(a.conditions) if a else "–",
            task_order=", ".join(a.task_order) if a else "–", page_kind=s.page_kind,
            block=s.block_index, episode=s.episode_index, step=int(steps.get(s.id, 0) or 0),
            seconds_idle=idle, last_activity=as_utc(s.last_activity),
            stalled=stalled(status, idle),
            status=status, excluded=x.reason if x else None, pid=pids.get(p.id),
            completion_code=s.completion_code,
        ))
    return rows


def cell_counts(rows: list[SessionRow]) -> dict[str, dict[str, int]]:
    """Per assignment cell, sessions as analysed (completed, not excluded), excluded (bots too),
    or by their status otherwise (active, abandoned, screened_out)."""
    out: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for r in rows:
        key = "excluded" if r.excluded else "analysed" if r.status == "completed" else r.status
        out[r.cell][key] += 1
    return {cell: dict(v) for cell, v in sorted(out.items())}


# The step and episode columns the session page shows (the states, feasible sets and samples
# are not loaded: the live page reads the history on every change).
class _Record(Bundle):
    """Columns read as one plain object (attribute access; a Row's own names such as `t` are
    reserved)."""

    def create_row_processor(self, query, procs, labels):
        def make(row):
            return SimpleNamespace(**dict(zip(labels, (p(row) for p in procs), strict=True)))
        return make


_STEP = _Record("step", m.Step.id, m.Step.t, m.Step.human_action, m.Step.robot_action,
               m.Step.robot_blocked, m.Step.render_ref, m.Step.server_time_feedback)
_EPISODE = _Record("episode", m.Episode.block_index, m.Episode.episode_index, m.Episode.domain)


def step_count(db: Session, session_id: int) -> int:
    """How many steps the session has stored."""
    return db.scalar(select(func.count()).select_from(m.Step)
                     .where(m.Step.session_id == session_id)) or 0


def step_history(db: Session, session_id: int, last: int | None = None) -> list[dict[str, Any]]:
    """Every step (or the `last` ones) with both actions, the feedback and the participant's
    labels, oldest first."""
    query = (select(_STEP, _EPISODE).join(m.Episode, m.Episode.id == m.Step.episode_id)
             .where(m.Step.session_id == session_id))
    if last is None:
        steps = list(db.execute(query.order_by(m.Step.id)))
    else:
        steps = list(db.execute(query.order_by(m.Step.id.desc()).limit(last)))[::-1]
    ids = [s.id for s, _ in steps]
    feedback = dict(db.execute(select(m.ExplicitFeedback.step_id, m.ExplicitFeedback.accepted)
                               .where(m.ExplicitFeedback.step_id.in_(ids))).all())
    labels: dict[tuple[int, str], list[tuple[str, bool]]] = defaultdict(list)
    for step_id, agent, key, accepted in db.execute(
            select(m.UnchosenLabel.step_id, m.UnchosenLabel.agent, m.UnchosenLabel.action_key,
                   m.UnchosenLabel.accepted).where(m.UnchosenLabel.step_id.in_(ids))
            .order_by(m.UnchosenLabel.id)):
        labels[(step_id, agent)].append((key, accepted))
    return [
        {"step": s, "episode": e, "feedback": feedback.get(s.id),
         "robot_labels": labels.get((s.id, "robot"), []),
         "human_labels": labels.get((s.id, "human"), [])}
        for s, e in steps
    ]


def belief_series(db: Session, session_id: int) -> dict[int, dict[str, Any]]:
    """Per block: block steps n, estimates after each update, and the true weights."""
    out: dict[int, dict[str, Any]] = {}
    for block, domain, w_true, condition in db.execute(
            select(m.Episode.block_index, m.Episode.domain, m.Episode.true_weights,
                   m.Episode.condition).where(m.Episode.session_id == session_id)
            .order_by(m.Episode.id)):
        out.setdefault(block, {"domain": domain, "w_true": w_true,
                               "n": [], "estimates": [], "condition": condition})
    query = (  # the estimate alone: a snapshot's samples are large
        select(m.BeliefSnapshot.block_index, m.BeliefSnapshot.estimate, m.Step.n)
        .join(m.LearnerUpdate, m.LearnerUpdate.id == m.BeliefSnapshot.update_id)
        .join(m.Step, m.Step.id == m.LearnerUpdate.step_id)
        .where(m.BeliefSnapshot.session_id == session_id, m.BeliefSnapshot.phase == "after")
        .order_by(m.BeliefSnapshot.block_index, m.Step.n)
    )
    for block_index, estimate, n in db.execute(query):
        block = out.setdefault(block_index, {"domain": "", "w_true": None, "n": [],
                                             "estimates": [], "condition": ""})
        block["n"].append(int(n))
        block["estimates"].append(estimate)
    return out


def l2_series(block: dict[str, Any]) -> list[float]:
    """‖ŵ_n − w_true‖ after each update of a block (the participant's chosen option)."""
    from app.learning.metrics import l2_error

    if not block.get("w_true"):
        return []
    w = np.asarray(block["w_true"], float)
    return [l2_error(np.asarray(e, float), w) for e in block["estimates"]]


F1_MODELS = ("fixed", "implied", "no_prior", "implied_knn")


def f1_series(db: Session, session_id: int, block: int, config: Any,
              upto_n: int | None = None) -> dict[str, list[float]]:
    """Per implication model, F1 against the participant's labels after each block step (up to
    block step `upto_n`); empty when there are no labels (Study B)."""
    from app.study.beliefs import history

    return f1_points(history(db, session_id, block, upto_n)[0], config, session_id)


def f1_points(options: list, config: Any, session_id: int,
              known: dict[str, list[float]] | None = None) -> dict[str, list[float]]:
    """`f1_series` of a block's feedback history: each model relabels the history up to step n
    (labels of past steps are revised, as live), and F1 counts every unchosen-action label up
    to n. The points in `known` (a prefix computed before: a point never changes, it has its
    own seed) are kept and only the later ones computed."""
    from dataclasses import replace

    from app.learning import metrics
    from app.learning.implications import get_implication

    if not any(o.human_labels for o in options):
        return {}
    steps = metrics.step_index(options)
    last = max(steps, default=-1)
    out: dict[str, list[float]] = {}
    for model in F1_MODELS:
        fn, cfg = get_implication(model), replace(config, implication=model)
        curve = list((known or {}).get(model, []))[:last + 1]
        for n in range(len(curve), last + 1):
            sub = [o for o, s in zip(options, steps, strict=True) if s <= n]
            labels, _ = fn(sub, cfg, np.random.default_rng([session_id, n]))
            curve.append(metrics.f1_score(labels, metrics.human_labels(sub)))
        out[model] = curve
    return out


def events(db: Session, session_id: int, limit: int = 500) -> list[m.Event]:
    """The session's event log, oldest first (capped)."""
    return list(db.scalars(select(m.Event).where(m.Event.session_id == session_id)
                           .order_by(m.Event.id).limit(limit)))


def live_stamp(db: Session, sess: m.StudySession) -> str:
    """Changes whenever the live session page would show something new (a submission or a
    finished learner update): the page's poll gets 204 while it stays the same."""
    done = db.scalar(select(func.count()).select_from(m.LearnerUpdate).where(
        m.LearnerUpdate.session_id == sess.id, m.LearnerUpdate.status == "done"))
    return f"{sess.position}.{done or 0}"


def pending_step(db: Session, sess: m.StudySession) -> dict[str, Any] | None:
    """The step awaiting feedback: its episode, the render after it and both chosen actions."""
    p = pending_of(sess)
    if p is None:
        return None
    ep = db.get(m.Episode, p.episode_id)
    return {"episode": ep, "t": p.t, "human_action": p.human_action,
            "robot_action": p.robot_action, "robot_blocked": p.robot_blocked,
            "before_ref": render_ref(p.episode_id, p.t),
            "after_ref": render_ref(p.episode_id, p.t + 1)}


def current_render(db: Session, sess: m.StudySession) -> str | None:
    """The reference of the state the participant sees now (the active episode's state)."""
    ep = db.scalars(select(m.Episode).where(
        m.Episode.session_id == sess.id, m.Episode.block_index == sess.block_index,
        m.Episode.episode_index == sess.episode_index)).first()
    return render_ref(ep.id, ep.steps_done) if ep is not None else None
