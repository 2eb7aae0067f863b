"""What a study stores, enough to replay any session (issue 5 "Server and store").

Participants are opaque ids; recruitment ids live in their own table; no IP address is stored.
JSON columns hold states (``dom.state_to_dict``), feasible sets, probabilities and belief samples.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from app.db.base import Base, utcnow


class Study(Base):
    """A study id (``study_a``) and its display title."""

    __tablename__ = "studies"
    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    title: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class StudyVersion(Base):
    """One config of a study, versioned by the content hash of its file."""

    __tablename__ = "study_versions"
    __table_args__ = (UniqueConstraint("study_id", "content_hash"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id"), index=True)
    content_hash: Mapped[str] = mapped_column(String(64))
    config: Mapped[dict[str, Any]] = mapped_column(JSON)
    source: Mapped[str] = mapped_column(Text)  # the TOML text as loaded
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Participant(Base):
    """A person, known only by an opaque id (and an optional generic label)."""

    __tablename__ = "participants"
    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    label: Mapped[str | None] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class RecruitmentId(Base):
    """A recruitment id (``PROLIFIC_PID``, ``STUDY_ID``, ``SESSION_ID``) of a participant."""

    __tablename__ = "recruitment_ids"
    __table_args__ = (UniqueConstraint("participant_id", "name"),
                      Index("ix_recruitment_ids_name_value", "name", "value"))  # resume by PID
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    participant_id: Mapped[str] = mapped_column(ForeignKey("participants.id"), index=True)
    name: Mapped[str] = mapped_column(String(64))
    value: Mapped[str] = mapped_column(String(200))


class StudySession(Base):
    """One participant's run through one study version; owns the position (oTree style)."""

    __tablename__ = "sessions"
    __table_args__ = {"sqlite_autoincrement": True}  # a withdrawn session's id is never reused
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    token: Mapped[str] = mapped_column(String(64), unique=True)
    participant_id: Mapped[str] = mapped_column(ForeignKey("participants.id"), index=True)
    study_version_id: Mapped[int] = mapped_column(ForeignKey("study_versions.id"), index=True)
    seed: Mapped[int] = mapped_column(BigInteger)
    status: Mapped[str] = mapped_column(String(16), default="active")  # active | completed
    position: Mapped[int] = mapped_column(Integer, default=0)
    page_kind: Mapped[str] = mapped_column(String(32))
    block_index: Mapped[int] = mapped_column(Integer, default=0)
    episode_index: Mapped[int] = mapped_column(Integer, default=0)
    pending: Mapped[dict[str, Any] | None] = mapped_column(JSON)  # chosen actions awaiting feedback
    fitted_beta: Mapped[dict[str, Any] | None] = mapped_column(JSON)  # Study B practice fit
    started_at: Mapped[datetime] = mapped_column(default=utcnow)
    last_activity: Mapped[datetime] = mapped_column(default=utcnow, index=True)
    completed_at: Mapped[datetime | None] = mapped_column()
    completion_code: Mapped[str | None] = mapped_column(String(32))


class Consent(Base):
    """The consent a participant gave: which text version, when."""

    __tablename__ = "consents"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), unique=True)
    version: Mapped[str] = mapped_column(String(64))
    consented_at: Mapped[datetime] = mapped_column(default=utcnow)


class Demographic(Base):
    """One answer of the demographic survey (appendix)."""

    __tablename__ = "demographics"
    __table_args__ = (UniqueConstraint("session_id", "field"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), index=True)
    field: Mapped[str] = mapped_column(String(64))
    value: Mapped[str] = mapped_column(Text)


class Assignment(Base):
    """The balanced cell a session got: condition order, task order and the resulting plan."""

    __tablename__ = "assignments"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), unique=True)
    cell: Mapped[str] = mapped_column(String(200), index=True)
    conditions: Mapped[list[Any]] = mapped_column(JSON)
    task_order: Mapped[list[Any]] = mapped_column(JSON)
    plan: Mapped[list[Any]] = mapped_column(JSON)  # blocks: condition, domain, initial states
    assigned_at: Mapped[datetime] = mapped_column(default=utcnow)


class Episode(Base):
    """One task episode: domain (+VERSION), initial state, the participant's true option, seed."""

    __tablename__ = "episodes"
    __table_args__ = (UniqueConstraint("session_id", "block_index", "episode_index"),
                      {"sqlite_autoincrement": True})  # ids name images: never reused
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), index=True)
    block_index: Mapped[int] = mapped_column(Integer)
    episode_index: Mapped[int] = mapped_column(Integer)
    condition: Mapped[str] = mapped_column(String(64))
    implication: Mapped[str] = mapped_column(String(32))
    practice: Mapped[bool] = mapped_column(Boolean, default=False)
    domain: Mapped[str] = mapped_column(String(32))
    domain_version: Mapped[str] = mapped_column(String(32))
    # distribution, version, behaviour / scene / words hashes, render (app.domains.fingerprint)
    domain_fingerprint: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    initial_state_id: Mapped[str] = mapped_column(String(32))
    initial_state: Mapped[dict[str, Any]] = mapped_column(JSON)
    true_option: Mapped[str | None] = mapped_column(String(64))  # any key the domain names
    true_weights: Mapped[list[Any]] = mapped_column(JSON)
    seed: Mapped[int] = mapped_column(BigInteger)  # the block seed of seed_rng
    current_state: Mapped[dict[str, Any]] = mapped_column(JSON)
    steps_done: Mapped[int] = mapped_column(Integer, default=0)
    status: Mapped[str] = mapped_column(String(16), default="active")  # active | complete | cutoff
    started_at: Mapped[datetime] = mapped_column(default=utcnow)
    completed_at: Mapped[datetime | None] = mapped_column()


class Step(Base):
    """One joint step: state before, both feasible sets and choices, robot probs, state after."""

    __tablename__ = "steps"
    __table_args__ = (UniqueConstraint("episode_id", "t"), {"sqlite_autoincrement": True})
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    episode_id: Mapped[int] = mapped_column(ForeignKey("episodes.id"), index=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), index=True)
    t: Mapped[int] = mapped_column(Integer)  # step index within the episode
    n: Mapped[int] = mapped_column(Integer)  # step index within the block (belief scope)
    state_before: Mapped[dict[str, Any]] = mapped_column(JSON)
    robot_feasible: Mapped[list[Any]] = mapped_column(JSON)
    human_feasible: Mapped[list[Any]] = mapped_column(JSON)
    robot_action: Mapped[str] = mapped_column(String(120))
    human_action: Mapped[str] = mapped_column(String(120))
    robot_probs: Mapped[list[Any]] = mapped_column(JSON)
    robot_blocked: Mapped[bool] = mapped_column(Boolean)
    state_after: Mapped[dict[str, Any]] = mapped_column(JSON)
    render_ref: Mapped[str] = mapped_column(String(64))
    belief_estimate: Mapped[list[Any]] = mapped_column(JSON)  # ŵ the robot acted on
    client_time_action: Mapped[str | None] = mapped_column(String(64))
    client_time_feedback: Mapped[str | None] = mapped_column(String(64))
    server_time_action: Mapped[datetime] = mapped_column()
    server_time_feedback: Mapped[datetime] = mapped_column(default=utcnow)


class ExplicitFeedback(Base):
    """The accept/reject button on the robot's action (absent when the participant gave none)."""

    __tablename__ = "explicit_feedback"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    step_id: Mapped[int] = mapped_column(ForeignKey("steps.id"), unique=True)
    accepted: Mapped[bool] = mapped_column(Boolean)


class UnchosenLabel(Base):
    """The participant's accept/reject label of one unchosen feasible action (Study A)."""

    __tablename__ = "unchosen_labels"
    __table_args__ = (UniqueConstraint("step_id", "agent", "action_key"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    step_id: Mapped[int] = mapped_column(ForeignKey("steps.id"), index=True)
    agent: Mapped[str] = mapped_column(String(8))
    action_key: Mapped[str] = mapped_column(String(120))
    accepted: Mapped[bool] = mapped_column(Boolean)


class LearnerUpdate(Base):
    """The belief update after one step: committed pending with the step, run exactly once."""

    __tablename__ = "learner_updates"
    __table_args__ = (UniqueConstraint("session_id", "step_id"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), index=True)
    step_id: Mapped[int] = mapped_column(ForeignKey("steps.id"))
    block_index: Mapped[int] = mapped_column(Integer)
    implication: Mapped[str] = mapped_column(String(32))
    status: Mapped[str] = mapped_column(String(16), default="pending", index=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    config: Mapped[dict[str, Any]] = mapped_column(JSON)  # LearnerConfig.to_dict()
    info: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error: Mapped[str | None] = mapped_column(Text)
    duration_ms: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column()
    finished_at: Mapped[datetime | None] = mapped_column()


class DerivedLabel(Base):
    """A change of the label the condition's implication model derived for an unchosen action.

    An update's row says: from this update on (in the block's step order) the action is labelled
    `accepted`, or no longer labelled (None). Only labels that differ from the block's previous
    stored update get a row (O(steps) per block); `app.study.derived` folds them back into the
    labels as of any update, exactly as that update derived them.
    """

    __tablename__ = "derived_labels"
    __table_args__ = (UniqueConstraint("update_id", "step_id", "agent", "action_key"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    update_id: Mapped[int] = mapped_column(ForeignKey("learner_updates.id"), index=True)
    step_id: Mapped[int] = mapped_column(ForeignKey("steps.id"))
    model: Mapped[str] = mapped_column(String(32))
    agent: Mapped[str] = mapped_column(String(8))
    action_key: Mapped[str] = mapped_column(String(120))
    accepted: Mapped[bool | None] = mapped_column(Boolean)  # None: no longer labelled


class BeliefSnapshot(Base):
    """A PIE belief: block start ("initial"), or before/after one update."""

    __tablename__ = "belief_snapshots"
    __table_args__ = (UniqueConstraint("session_id", "block_index", "update_id", "phase"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), index=True)
    block_index: Mapped[int] = mapped_column(Integer)
    update_id: Mapped[int | None] = mapped_column(ForeignKey("learner_updates.id"))
    phase: Mapped[str] = mapped_column(String(8))  # initial | before | after
    samples: Mapped[list[Any]] = mapped_column(JSON)
    estimate: Mapped[list[Any]] = mapped_column(JSON)
    iterations: Mapped[list[Any]] = mapped_column(JSON)
    seed: Mapped[int] = mapped_column(BigInteger)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class SurveyAnswer(Base):
    """One answer of the post-study or comparison questions."""

    __tablename__ = "survey_answers"
    __table_args__ = (UniqueConstraint("session_id", "survey", "question"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), index=True)
    survey: Mapped[str] = mapped_column(String(32))
    question: Mapped[str] = mapped_column(String(64))
    value: Mapped[str] = mapped_column(Text)


class Event(Base):
    """Append-only log of what happened in a session (never updated or deleted)."""

    __tablename__ = "events"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int | None] = mapped_column(ForeignKey("sessions.id"), index=True)
    kind: Mapped[str] = mapped_column(String(32))
    position: Mapped[int | None] = mapped_column(Integer)
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class ExportJob(Base):
    """A web export running in the background (issue 12): one active at a time, files in var/.

    `slot` is 1 while the job is queued or running and NULL once it ended; its unique constraint
    lets only one active export exist on either backend (NULLs never collide).
    """

    __tablename__ = "export_jobs"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id"), index=True)
    format: Mapped[str] = mapped_column(String(16))
    options: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    status: Mapped[str] = mapped_column(String(16), default="queued")  # queued|running|done|failed
    slot: Mapped[int | None] = mapped_column(Integer, unique=True)
    progress: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)  # tables and rows written
    requested_by: Mapped[str] = mapped_column(String(64))
    path: Mapped[str | None] = mapped_column(String(500))  # the zip, relative to var_dir
    size_bytes: Mapped[int | None] = mapped_column(BigInteger)
    error: Mapped[str | None] = mapped_column(Text)
    pid: Mapped[int | None] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    heartbeat_at: Mapped[datetime | None] = mapped_column()
    finished_at: Mapped[datetime | None] = mapped_column()
