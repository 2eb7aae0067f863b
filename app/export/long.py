"""The long-format export tables, joined by stable ids (session_id, episode_id, step_id, update_id).

Each table is a list of `Col` specs (name, source column, unit, meaning) plus a query that yields
its rows; the data dictionary is generated from the same specs and the models' column types.
Times are timezone-aware UTC datetimes in the rows (the writers give ISO 8601 with offset in
CSV/JSON Lines and native timestamps in Parquet). Recruitment ids are not in these tables (they
identify people; app.export.identified). The completion code is a study-wide code, or the
session's own. Rows are generated lazily and queries stream in batches (`yield_per`), so a
writer holds one batch at a time, never a whole table (issue 12).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import models as m
from app.db.admin_models import SessionExclusion
from app.db.base import as_utc, utcnow
from app.export import rows as shared
from app.export.columns import UTC, Col
from app.export.rows import batched, column_rows, plain
from app.study import derived as derived_store
from app.study.status import reservation_of, session_status

WEIGHTS = "feature weights, in the order of the features table (per domain)"

DERIVED_MODES = ("final", "all")


def _steps(db: Session, ids: list[int], *columns: Any) -> Iterator[Any]:
    """The steps' id, session_id and `columns` (attribute access by column name), streamed."""
    query = select(m.Step.id, m.Step.session_id, *columns).where(m.Step.session_id.in_(ids))
    return iter(batched(db, query.order_by(m.Step.id)))


SESSIONS = [
    Col("session_id", "stable id of the session", "sessions.id"),
    Col("participant_id", "opaque participant id", "sessions.participant_id"),
    Col("study_id", "study id", "study_versions.study_id"),
    Col("study_version_id", "config version the session ran", "sessions.study_version_id"),
    Col("config_hash", "content hash of that config", "study_versions.content_hash"),
    Col("seed", "session seed; block b uses seed + b", "sessions.seed"),
    Col("participant_label", "label given at session start (e.g. a bot or pilot marker)",
        "participants.label"),
    Col("status", "active | completed | screened_out (refused consent) | abandoned (active and "
        "idle longer than the study's reservation window when exported, the dashboard's rule)",
        kind="str"),
    Col("stored_status", "status as stored: active | completed", "sessions.status"),
    Col("completion_code", "code shown at completion (the study's fixed code or a random one)",
        "sessions.completion_code"),
    Col("page_kind", "page the participant is on (or last was on)", "sessions.page_kind"),
    Col("position", "server-owned page counter", "sessions.position"),
    Col("cell", "balanced assignment cell", "assignments.cell"),
    Col("conditions", "condition per block, in order", "assignments.conditions"),
    Col("task_order", "task (domain) order", "assignments.task_order"),
    Col("consent_version", "consent text version agreed to", "consents.version"),
    Col("consented_at", "when consent was given", "consents.consented_at", UTC),
    Col("started_at", "session start", "sessions.started_at", UTC),
    Col("last_activity", "last request of the participant", "sessions.last_activity",
        UTC),
    Col("completed_at", "completion time", "sessions.completed_at", UTC),
    Col("excluded", "marked excluded by an experimenter", kind="bool"),
    Col("exclusion_reason", "test | bot | inattentive | other", "session_exclusions.reason"),
    Col("exclusion_note", "free-text reason", "session_exclusions.note"),
]


def sessions_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One row per session with its assignment, consent and exclusion."""
    now = utcnow()
    query = (
        select(m.StudySession, m.StudyVersion, m.Assignment, m.Consent, SessionExclusion,
               m.Participant.label)
        .join(m.StudyVersion, m.StudyVersion.id == m.StudySession.study_version_id)
        .join(m.Participant, m.Participant.id == m.StudySession.participant_id)
        .outerjoin(m.Assignment, m.Assignment.session_id == m.StudySession.id)
        .outerjoin(m.Consent, m.Consent.session_id == m.StudySession.id)
        .outerjoin(SessionExclusion, SessionExclusion.session_id == m.StudySession.id)
        .where(m.StudySession.id.in_(ids)).order_by(m.StudySession.id)
    )
    for s, v, a, c, x, label in db.execute(query):
        idle = (now - as_utc(s.last_activity)).total_seconds()
        row = {
            "session_id": s.id, "participant_id": s.participant_id, "participant_label": label,
            "study_id": v.study_id, "study_version_id": v.id, "config_hash": v.content_hash,
            "seed": s.seed, "status": session_status(s.status, idle, reservation_of(v.config)),
            "stored_status": s.status,
            "completion_code": s.completion_code, "page_kind": s.page_kind,
            "position": s.position, "cell": a.cell if a else None,
            "conditions": a.conditions if a else None, "task_order": a.task_order if a else None,
            "consent_version": c.version if c else None,
            "consented_at": plain(c.consented_at) if c else None,
            "started_at": plain(s.started_at), "last_activity": plain(s.last_activity),
            "completed_at": plain(s.completed_at), "excluded": x is not None,
            "exclusion_reason": x.reason if x else None, "exclusion_note": x.note if x else None,
        }
        yield {col.name: row[col.name] for col in SESSIONS}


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
    Col("domain_fingerprint", "the domain plugin's distribution, version and behaviour / scene / "
        "words fingerprints when the episode began (docs/adding-a-domain.md)",
        "episodes.domain_fingerprint"),
    Col("initial_state_id", "initial state id", "episodes.initial_state_id"),
    Col("initial_state", "initial state (domain state_to_dict)", "episodes.initial_state"),
    Col("true_option", "preference option the participant chose (A-F in the paper's domains)",
        "episodes.true_option"),
    Col("true_weights", "unit weight vector of that option", "episodes.true_weights",
        WEIGHTS),
    Col("seed", "block seed of seed_rng", "episodes.seed"),
    Col("status", "active | complete | cutoff", "episodes.status"),
    Col("steps_done", "steps taken", "episodes.steps_done", "steps"),
    Col("started_at", "episode start", "episodes.started_at", UTC),
    Col("completed_at", "episode end", "episodes.completed_at", UTC),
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
    Col("belief_estimate", "ŵ the robot acted on", "steps.belief_estimate", WEIGHTS),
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
    for s in _steps(db, ids, m.Step.robot_feasible, m.Step.human_feasible, m.Step.robot_action,
                    m.Step.human_action, m.Step.robot_probs):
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
    for s in _steps(db, ids, m.Step.robot_action, m.Step.robot_blocked, m.Step.human_action):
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
    for f, sid in batched(db, query):
        yield {"step_id": f.step_id, "session_id": sid, "accepted": f.accepted}


# the participant's answer for an unchosen action, as the page put it ("Acceptable" / "Not
# acceptable"); the database column is unchosen_labels.accepted (issue 21 item 8: plain words)
ACCEPTABLE = ("the participant's answer for this action they did not take: true = marked "
              "\"Acceptable\", false = \"Not acceptable\"")

LABELS = [
    Col("step_id", "step", "unchosen_labels.step_id"),
    Col("session_id", "session", "steps.session_id"),
    Col("agent", "whose unchosen action: robot | human", "unchosen_labels.agent"),
    Col("action_key", "the unchosen feasible action (its words: the options table)",
        "unchosen_labels.action_key"),
    Col("acceptable", ACCEPTABLE, "unchosen_labels.accepted"),
]


def labels_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """The participant's label of every unchosen action (Study A)."""
    query = (select(m.UnchosenLabel, m.Step.session_id)
             .join(m.Step, m.Step.id == m.UnchosenLabel.step_id)
             .where(m.Step.session_id.in_(ids)).order_by(m.UnchosenLabel.id))
    for lab, sid in batched(db, query):
        yield {"step_id": lab.step_id, "session_id": sid, "agent": lab.agent,
               "action_key": lab.action_key, "acceptable": lab.accepted}


_DERIVED_KEYS = [
    Col("session_id", "session", "learner_updates.session_id"),
    Col("block_index", "block", "learner_updates.block_index"),
    Col("model", "implication model", "learner_updates.implication"),
    Col("step_id", "step of the labelled unchosen action", "derived_labels.step_id"),
    Col("agent", "whose unchosen action: robot | human", "derived_labels.agent"),
    Col("action_key", "the unchosen action", "derived_labels.action_key"),
]
DERIVED = [
    Col("update_id", "the block's last update, as of which the label holds", "learner_updates.id"),
    Col("update_step_id", "step after which that update ran", "learner_updates.step_id"),
    *_DERIVED_KEYS,
    Col("acceptable", "the model's final label: true = the unchosen action counts as "
        "acceptable evidence, false = as not acceptable (as of the block's last update)",
        kind="bool"),
]
DERIVED_HISTORY = [
    Col("update_id", "the update", "learner_updates.id"),
    Col("update_step_id", "step after which that update ran", "learner_updates.step_id"),
    *_DERIVED_KEYS,
    Col("acceptable", "the label as of this update (true = acceptable, false = not "
        "acceptable; empty: the update no longer labels the action)", kind="bool"),
    Col("changed", "true when this update set or changed the label (the first label counts); "
        "false rows only in an export with --derived all", kind="bool"),
]


def _derived_row(u: dict[str, Any], key: tuple[int, str, str], value: bool | None
                 ) -> dict[str, Any]:
    return {"update_id": u["update_id"], "update_step_id": u["step_id"],
            "session_id": u["session_id"], "block_index": u["block_index"], "model": u["model"],
            "step_id": key[0], "agent": key[1], "action_key": key[2], "acceptable": value}


def derived_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One final derived label per unchosen action: as of its block's last update."""
    for u, labels, last in derived_store.stream(db, ids, shared.BATCH):
        if last:
            for key in sorted(labels):
                yield _derived_row(u, key, labels[key])


def derived_history_rows(db: Session, ids: list[int], which: str = "final"
                         ) -> Iterator[dict[str, Any]]:
    """Every revision of the derived labels (IMPLIED relabels past steps at every update).

    ``final``: per update, the labels it set or changed (a revision, or a label it dropped);
    ``all``: every update's labels of the whole history, unchanged ones too (O(steps²) rows
    per block).
    """
    if which not in DERIVED_MODES:
        raise ValueError(f"unknown derived mode {which!r}; valid: {', '.join(DERIVED_MODES)}")
    block, previous = None, {}
    for u, labels, _ in derived_store.stream(db, ids, shared.BATCH):
        if (u["session_id"], u["block_index"]) != block:
            block, previous = (u["session_id"], u["block_index"]), {}
        changes = derived_store.diff(previous, labels)
        for key in sorted(set(labels) | set(changes) if which == "all" else changes):
            yield {**_derived_row(u, key, labels.get(key)), "changed": key in changes}
        previous = dict(labels)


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
    Col("samples", "k unit-norm weight samples", "belief_snapshots.samples", WEIGHTS),
    Col("estimate", "ŵ, normalised mean of the samples", "belief_snapshots.estimate",
        WEIGHTS),
    Col("iterations", "gradient iterations per sample", "belief_snapshots.iterations",
        "iterations"),
    Col("seed", "block seed", "belief_snapshots.seed"),
    Col("created_at", "when stored", "belief_snapshots.created_at", UTC),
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
        "ISO 8601 text as the browser sent it (client clock)"),
    Col("client_time_feedback", "browser clock at the feedback submit",
        "steps.client_time_feedback", "ISO 8601 text as the browser sent it (client clock)"),
    Col("server_time_action", "server time of the action submission",
        "steps.server_time_action", UTC),
    Col("server_time_feedback", "server time of the feedback submission",
        "steps.server_time_feedback", UTC),
    Col("feedback_seconds", "server time from action to feedback submission", kind="float",
        unit="s"),
]


def timings_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """Client and server timestamps per decision."""
    for s in _steps(db, ids, m.Step.client_time_action, m.Step.client_time_feedback,
                    m.Step.server_time_action, m.Step.server_time_feedback):
        gap = None
        if s.server_time_action and s.server_time_feedback:
            gap = (s.server_time_feedback - s.server_time_action).total_seconds()
        yield {"step_id": s.id, "session_id": s.session_id,
               "client_time_action": s.client_time_action,
               "client_time_feedback": s.client_time_feedback,
               "server_time_action": plain(s.server_time_action),
               "server_time_feedback": plain(s.server_time_feedback), "feedback_seconds": gap}


EVENTS = [
    Col("event_id", "stable id of the event", "events.id"),
    Col("session_id", "session", "events.session_id"),
    Col("kind", "event kind", "events.kind"),
    Col("position", "page position at the time", "events.position"),
    Col("data", "event detail", "events.data"),
    Col("created_at", "when", "events.created_at", UTC),
]


QUIZ = [
    Col("event_id", "stable id of the attempt (its event)", "events.id"),
    Col("session_id", "session", "events.session_id"),
    Col("position", "page position of the attempt", "events.position"),
    Col("item", "quiz item index in the study file (0-based)", kind="int"),
    Col("question", "the question as shown", kind="str"),
    Col("answer", "the choice the participant gave", kind="str"),
    Col("correct", "the answer was the right one (a wrong one is followed by another try)",
        kind="bool"),
    Col("created_at", "when", "events.created_at", UTC),
]


def quiz_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """Every comprehension-check attempt (events of kind "quiz"), oldest first."""
    query = (select(m.Event.id, m.Event.session_id, m.Event.position, m.Event.data,
                    m.Event.created_at)
             .where(m.Event.session_id.in_(ids), m.Event.kind == "quiz").order_by(m.Event.id))
    for e in batched(db, query):
        yield {"event_id": e.id, "session_id": e.session_id, "position": e.position,
               "item": e.data.get("item"), "question": e.data.get("question"),
               "answer": e.data.get("answer"), "correct": e.data.get("correct"),
               "created_at": plain(e.created_at)}


episodes_rows = column_rows(m.Episode, EPISODES)  # one row per episode
steps_rows = column_rows(m.Step, STEPS)  # one row per joint step
updates_rows = column_rows(m.LearnerUpdate, UPDATES)  # one row per learner update
beliefs_rows = column_rows(m.BeliefSnapshot, BELIEFS)  # every belief snapshot
events_rows = column_rows(m.Event, EVENTS)  # the sessions' event log

STUDY_VERSIONS = [
    Col("study_version_id", "config version", "study_versions.id"),
    Col("study_id", "study id", "study_versions.study_id"),
    Col("content_hash", "sha256 of the study file's text", "study_versions.content_hash"),
    Col("created_at", "when this version was loaded", "study_versions.created_at", UTC),
    Col("source", "the study file (TOML) exactly as loaded", "study_versions.source"),
]

QUESTIONS = [
    Col("study_version_id", "config version that asks it", "study_versions.id"),
    Col("survey", "demographics | post_study | comparison | quiz", kind="str"),
    Col("position", "order on its page (from 1)", kind="int"),
    Col("question", "question / field name (quiz: q1, q2, ... for items 0, 1, ...)", kind="str"),
    Col("wording", "the text shown to the participant", kind="str"),
    Col("type", "select | number | text", kind="str"),
    Col("choices", "the choices of a select question, in order", kind="json"),
    Col("required", "an answer is required", kind="bool"),
    Col("min", "smallest number accepted (number questions)", kind="float"),
    Col("max", "largest number accepted (number questions)", kind="float"),
    Col("correct", "the right answer (quiz items)", kind="str"),
]
