"""Long-format export tables joined by stable ids (session_id, episode_id, step_id, update_id).

Each table is a list of `Col` specs (name, source column, unit, meaning) plus a query that yields
its rows; the data dictionary is generated from the same specs and the models' column types.
Recruitment ids and completion codes are not exported (they identify or pay people).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import models as m
from app.db.admin_models import SessionExclusion


@dataclass(frozen=True)
class Col:
    """One exported column: where it comes from (``table.column`` for its SQL type), its unit."""

    name: str
    meaning: str
    source: str | None = None
    unit: str = ""
    kind: str | None = None  # type when not taken from `source` (int, float, bool, str, json)


def _plain(value: Any) -> Any:
    """A column value as exported: datetimes as ISO 8601, everything else as stored."""
    return value.isoformat() if isinstance(value, datetime) else value


def _session_ids(db: Session, study_id: str, exclude_excluded: bool) -> list[int]:
    query = (
        select(m.StudySession.id)
        .join(m.StudyVersion, m.StudyVersion.id == m.StudySession.study_version_id)
        .where(m.StudyVersion.study_id == study_id)
    )
    if exclude_excluded:
        excluded = select(SessionExclusion.session_id)
        query = query.where(m.StudySession.id.not_in(excluded))
    return list(db.scalars(query.order_by(m.StudySession.id)))


def _steps(db: Session, ids: list[int]) -> list[m.Step]:
    return list(db.scalars(select(m.Step).where(m.Step.session_id.in_(ids)).order_by(m.Step.id)))


SESSIONS = [
    Col("session_id", "stable id of the session", "sessions.id"),
    Col("participant_id", "opaque participant id", "sessions.participant_id"),
    Col("study_id", "study id", "study_versions.study_id"),
    Col("study_version_id", "config version the session ran", "sessions.study_version_id"),
    Col("config_hash", "content hash of that config", "study_versions.content_hash"),
    Col("seed", "session seed; block b uses seed + b", "sessions.seed"),
    Col("status", "active | completed", "sessions.status"),
    Col("page_kind", "page the participant is on (or last was on)", "sessions.page_kind"),
    Col("position", "server-owned page counter", "sessions.position"),
    Col("cell", "balanced assignment cell", "assignments.cell"),
    Col("conditions", "condition per block, in order", "assignments.conditions"),
    Col("task_order", "task (domain) order", "assignments.task_order"),
    Col("consent_version", "consent text version agreed to", "consents.version"),
    Col("consented_at", "when consent was given", "consents.consented_at", "ISO 8601 UTC"),
    Col("started_at", "session start", "sessions.started_at", "ISO 8601 UTC"),
    Col("last_activity", "last request of the participant", "sessions.last_activity",
        "ISO 8601 UTC"),
    Col("completed_at", "completion time", "sessions.completed_at", "ISO 8601 UTC"),
    Col("excluded", "marked excluded by an experimenter", kind="bool"),
    Col("exclusion_reason", "test | bot | inattentive | other", "session_exclusions.reason"),
    Col("exclusion_note", "free-text reason", "session_exclusions.note"),
]


def sessions_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One row per session with its assignment, consent and exclusion."""
    query = (
        select(m.StudySession, m.StudyVersion, m.Assignment, m.Consent, SessionExclusion)
        .join(m.StudyVersion, m.StudyVersion.id == m.StudySession.study_version_id)
        .outerjoin(m.Assignment, m.Assignment.session_id == m.StudySession.id)
        .outerjoin(m.Consent, m.Consent.session_id == m.StudySession.id)
        .outerjoin(SessionExclusion, SessionExclusion.session_id == m.StudySession.id)
        .where(m.StudySession.id.in_(ids)).order_by(m.StudySession.id)
    )
    for s, v, a, c, x in db.execute(query):
        yield {
            "session_id": s.id, "participant_id": s.participant_id, "study_id": v.study_id,
            "study_version_id": v.id, "config_hash": v.content_hash, "seed": s.seed,
            "status": s.status, "page_kind": s.page_kind, "position": s.position,
            "cell": a.cell if a else None, "conditions": a.conditions if a else None,
            "task_order": a.task_order if a else None,
            "consent_version": c.version if c else None,
            "consented_at": _plain(c.consented_at) if c else None,
            "started_at": _plain(s.started_at), "last_activity": _plain(s.last_activity),
            "completed_at": _plain(s.completed_at), "excluded": x is not None,
            "exclusion_reason": x.reason if x else None, "exclusion_note": x.note if x else None,
        }


EPISODES = [
    Col("episode_id", "stable id of the episode", "episodes.id"),
    Col("session_id", "session it belongs to", "episodes.session_id"),
    Col("block_index", "block (belief scope: one task under one condition)",
        "episodes.block_index"),
    Col("episode_index", "episode within the block", "episodes.episode_index"),
    Col("condition", "condition name of the block", "episodes.condition"),
    Col("implication", "implication model the robot learned with", "episodes.implication"),
    Col("practice", "practice episode (Study B)", "episodes.practice"),
    Col("domain", "task domain", "episodes.domain"),
    Col("domain_version", "domain VERSION", "episodes.domain_version"),
    Col("initial_state_id", "initial state id", "episodes.initial_state_id"),
    Col("initial_state", "initial state (domain state_to_dict)", "episodes.initial_state"),
    Col("true_option", "preference option A-F the participant chose", "episodes.true_option"),
    Col("true_weights", "unit weight vector of that option", "episodes.true_weights",
        "feature weights"),
    Col("seed", "block seed of seed_rng", "episodes.seed"),
    Col("status", "active | complete | cutoff", "episodes.status"),
    Col("steps_done", "steps taken", "episodes.steps_done", "steps"),
    Col("started_at", "episode start", "episodes.started_at", "ISO 8601 UTC"),
    Col("completed_at", "episode end", "episodes.completed_at", "ISO 8601 UTC"),
]


STEPS = [
    Col("step_id", "stable id of the step", "steps.id"),
    Col("episode_id", "episode it belongs to", "steps.episode_id"),
    Col("session_id", "session it belongs to", "steps.session_id"),
    Col("t", "step index within the episode (0-based)", "steps.t", "steps"),
    Col("n", "step index within the block (0-based; seeds and belief scope)", "steps.n", "steps"),
    Col("state_before", "state before the joint step (state_to_dict)", "steps.state_before"),
    Col("state_after", "state after the joint step", "steps.state_after"),
    Col("robot_action", "robot's chosen action key", "steps.robot_action"),
    Col("human_action", "participant's chosen action key", "steps.human_action"),
    Col("robot_blocked", "robot action was a no-op (collision)", "steps.robot_blocked"),
    Col("render_ref", "reference of the rendered after-image", "steps.render_ref"),
    Col("belief_estimate", "ŵ the robot acted on", "steps.belief_estimate", "feature weights"),
]


ACTIONS = [
    Col("step_id", "step", "steps.id"),
    Col("session_id", "session", "steps.session_id"),
    Col("agent", "robot | human", kind="str"),
    Col("index", "position in the domain's feasible-action order", kind="int"),
    Col("action_key", "feasible action key", kind="str"),
    Col("chosen", "the agent took this action", kind="bool"),
    Col("robot_prob", "π_R(a|s) the robot sampled from (robot rows only)", kind="float",
        unit="probability"),
]


def actions_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """Every feasible action offered to either agent at every step."""
    for s in _steps(db, ids):
        for agent, keys, chosen in (("robot", s.robot_feasible, s.robot_action),
                                    ("human", s.human_feasible, s.human_action)):
            for i, key in enumerate(keys):
                prob = s.robot_probs[i] if agent == "robot" and i < len(s.robot_probs) else None
                yield {
                    "step_id": s.id, "session_id": s.session_id, "agent": agent, "index": i,
                    "action_key": key, "chosen": key == chosen, "robot_prob": prob,
                }


CHOICES = [
    Col("step_id", "step", "steps.id"),
    Col("session_id", "session", "steps.session_id"),
    Col("agent", "robot | human", kind="str"),
    Col("action_key", "chosen action key", kind="str"),
    Col("blocked", "robot choice was blocked by the human's (always false for human)",
        kind="bool"),
]


def choices_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """The two chosen actions of every step."""
    for s in _steps(db, ids):
        yield {"step_id": s.id, "session_id": s.session_id, "agent": "robot",
               "action_key": s.robot_action, "blocked": s.robot_blocked}
        yield {"step_id": s.id, "session_id": s.session_id, "agent": "human",
               "action_key": s.human_action, "blocked": False}


FEEDBACK = [
    Col("step_id", "step", "explicit_feedback.step_id"),
    Col("session_id", "session", "steps.session_id"),
    Col("accepted", "accept (true) / reject (false) button on the robot's action",
        "explicit_feedback.accepted"),
]


def feedback_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """Explicit feedback; steps without a row had none (Study B optional feedback)."""
    query = (select(m.ExplicitFeedback, m.Step.session_id)
             .join(m.Step, m.Step.id == m.ExplicitFeedback.step_id)
             .where(m.Step.session_id.in_(ids)).order_by(m.ExplicitFeedback.step_id))
    for f, sid in db.execute(query):
        yield {"step_id": f.step_id, "session_id": sid, "accepted": f.accepted}


LABELS = [
    Col("step_id", "step", "unchosen_labels.step_id"),
    Col("session_id", "session", "steps.session_id"),
    Col("agent", "whose unchosen action: robot | human", "unchosen_labels.agent"),
    Col("action_key", "the unchosen feasible action", "unchosen_labels.action_key"),
    Col("accepted", "participant's implication label", "unchosen_labels.accepted"),
]


def labels_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """The participant's label of every unchosen action (Study A)."""
    query = (select(m.UnchosenLabel, m.Step.session_id)
             .join(m.Step, m.Step.id == m.UnchosenLabel.step_id)
             .where(m.Step.session_id.in_(ids)).order_by(m.UnchosenLabel.id))
    for lab, sid in db.execute(query):
        yield {"step_id": lab.step_id, "session_id": sid, "agent": lab.agent,
               "action_key": lab.action_key, "accepted": lab.accepted}


DERIVED = [
    Col("update_id", "the update that derived it", "derived_labels.update_id"),
    Col("update_step_id", "step after which that update ran", "learner_updates.step_id"),
    Col("step_id", "step of the labelled action", "derived_labels.step_id"),
    Col("session_id", "session", "learner_updates.session_id"),
    Col("model", "implication model", "derived_labels.model"),
    Col("agent", "robot | human", "derived_labels.agent"),
    Col("action_key", "the unchosen action", "derived_labels.action_key"),
    Col("accepted", "derived label", "derived_labels.accepted"),
]


def derived_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """Derived labels per model, per update (labels of past steps are revised each update)."""
    query = (select(m.DerivedLabel, m.LearnerUpdate)
             .join(m.LearnerUpdate, m.LearnerUpdate.id == m.DerivedLabel.update_id)
             .where(m.LearnerUpdate.session_id.in_(ids)).order_by(m.DerivedLabel.id))
    for d, u in db.execute(query):
        yield {"update_id": d.update_id, "update_step_id": u.step_id, "step_id": d.step_id,
               "session_id": u.session_id, "model": d.model, "agent": d.agent,
               "action_key": d.action_key, "accepted": d.accepted}


UPDATES = [
    Col("update_id", "stable id of the learner update", "learner_updates.id"),
    Col("session_id", "session", "learner_updates.session_id"),
    Col("step_id", "the step after which it ran", "learner_updates.step_id"),
    Col("block_index", "block", "learner_updates.block_index"),
    Col("implication", "implication model", "learner_updates.implication"),
    Col("status", "pending | running | done | failed", "learner_updates.status"),
    Col("attempts", "tries", "learner_updates.attempts"),
    Col("config", "LearnerConfig.to_dict() used", "learner_updates.config"),
    Col("info", "learner diagnostics (loglik, iterations, GP fit flags)", "learner_updates.info"),
    Col("duration_ms", "compute time of the update", "learner_updates.duration_ms", "ms"),
]


BELIEFS = [
    Col("snapshot_id", "stable id of the snapshot", "belief_snapshots.id"),
    Col("session_id", "session", "belief_snapshots.session_id"),
    Col("block_index", "block (belief scope)", "belief_snapshots.block_index"),
    Col("update_id", "update it belongs to (empty for the initial belief)",
        "belief_snapshots.update_id"),
    Col("phase", "initial | before | after", "belief_snapshots.phase"),
    Col("samples", "k unit-norm weight samples", "belief_snapshots.samples", "feature weights"),
    Col("estimate", "ŵ, normalised mean of the samples", "belief_snapshots.estimate",
        "feature weights"),
    Col("iterations", "gradient iterations per sample", "belief_snapshots.iterations",
        "iterations"),
    Col("seed", "block seed", "belief_snapshots.seed"),
    Col("created_at", "when stored", "belief_snapshots.created_at", "ISO 8601 UTC"),
]


SURVEYS = [
    Col("session_id", "session", "survey_answers.session_id"),
    Col("survey", "demographics | post_study | comparison", "survey_answers.survey"),
    Col("question", "question / field name", "survey_answers.question"),
    Col("value", "answer as submitted", "survey_answers.value"),
]


def surveys_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """Demographics and post-study / comparison answers in one long table."""
    for d in db.scalars(select(m.Demographic).where(m.Demographic.session_id.in_(ids))
                        .order_by(m.Demographic.id)):
        yield {"session_id": d.session_id, "survey": "demographics", "question": d.field,
               "value": d.value}
    for a in db.scalars(select(m.SurveyAnswer).where(m.SurveyAnswer.session_id.in_(ids))
                        .order_by(m.SurveyAnswer.id)):
        yield {"session_id": a.session_id, "survey": a.survey, "question": a.question,
               "value": a.value}


TIMINGS = [
    Col("step_id", "step", "steps.id"),
    Col("session_id", "session", "steps.session_id"),
    Col("client_time_action", "browser clock at the action choice", "steps.client_time_action",
        "ISO 8601 (client clock)"),
    Col("client_time_feedback", "browser clock at the feedback submit",
        "steps.client_time_feedback", "ISO 8601 (client clock)"),
    Col("server_time_action", "server time of the action submission",
        "steps.server_time_action", "ISO 8601 UTC"),
    Col("server_time_feedback", "server time of the feedback submission",
        "steps.server_time_feedback", "ISO 8601 UTC"),
    Col("feedback_seconds", "server time from action to feedback submission", kind="float",
        unit="s"),
]


def timings_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """Client and server timestamps per decision."""
    for s in _steps(db, ids):
        gap = None
        if s.server_time_action and s.server_time_feedback:
            gap = (s.server_time_feedback - s.server_time_action).total_seconds()
        yield {"step_id": s.id, "session_id": s.session_id,
               "client_time_action": s.client_time_action,
               "client_time_feedback": s.client_time_feedback,
               "server_time_action": _plain(s.server_time_action),
               "server_time_feedback": _plain(s.server_time_feedback), "feedback_seconds": gap}


EVENTS = [
    Col("event_id", "stable id of the event", "events.id"),
    Col("session_id", "session", "events.session_id"),
    Col("kind", "event kind", "events.kind"),
    Col("position", "page position at the time", "events.position"),
    Col("data", "event detail", "events.data"),
    Col("created_at", "when", "events.created_at", "ISO 8601 UTC"),
]


Rows = Callable[[Session, list[int]], Iterator[dict[str, Any]]]


def _column_rows(model: type, cols: list[Col]) -> Rows:
    """Rows of one model's own columns, named as in `cols` (datetimes as ISO 8601)."""
    attrs = [(c.name, c.source.split(".", 1)[1]) for c in cols]
    assert all(c.source.startswith(f"{model.__tablename__}.") for c in cols), model

    def rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
        query = select(model).where(model.session_id.in_(ids)).order_by(model.id)
        for row in db.scalars(query):
            yield {name: _plain(getattr(row, attr)) for name, attr in attrs}

    return rows


episodes_rows = _column_rows(m.Episode, EPISODES)  # one row per episode
steps_rows = _column_rows(m.Step, STEPS)  # one row per joint step
updates_rows = _column_rows(m.LearnerUpdate, UPDATES)  # one row per learner update
beliefs_rows = _column_rows(m.BeliefSnapshot, BELIEFS)  # every belief snapshot
events_rows = _column_rows(m.Event, EVENTS)  # the sessions' event log

TABLES: dict[str, tuple[list[Col], Rows, str]] = {
    "sessions": (SESSIONS, sessions_rows, "one row per session"),
    "episodes": (EPISODES, episodes_rows, "one row per episode"),
    "steps": (STEPS, steps_rows, "one row per joint step"),
    "actions_offered": (ACTIONS, actions_rows, "every feasible action of each agent per step"),
    "choices": (CHOICES, choices_rows, "the two chosen actions per step"),
    "explicit_feedback": (FEEDBACK, feedback_rows, "accept/reject of the robot's action"),
    "labels": (LABELS, labels_rows, "participant labels of unchosen actions"),
    "derived_labels": (DERIVED, derived_rows, "labels derived by the implication model"),
    "updates": (UPDATES, updates_rows, "learner updates"),
    "belief_snapshots": (BELIEFS, beliefs_rows, "PIE beliefs before/after each update"),
    "surveys": (SURVEYS, surveys_rows, "demographic, post-study and comparison answers"),
    "timings": (TIMINGS, timings_rows, "client and server time per decision"),
    "events": (EVENTS, events_rows, "append-only session event log"),
}


def build(db: Session, study_id: str, exclude_excluded: bool = False) -> dict[str, list[dict]]:
    """Every table of one study; excluded sessions are flagged, or left out on request."""
    ids = _session_ids(db, study_id, exclude_excluded)
    return {name: list(rows(db, ids)) for name, (_, rows, _) in TABLES.items()}
