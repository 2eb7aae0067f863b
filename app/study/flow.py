"""The participant flow as a server-owned state machine (oTree style; binding server contract).

The session row holds the position and the current page kind. Every submission names both; a
mismatch (stale tab, back button, replay, double click) raises StaleSubmission and changes nothing.
Everything one submission writes is committed in one transaction, with the session row locked
(``SELECT ... FOR UPDATE`` on PostgreSQL; SQLite transactions begin IMMEDIATE, see app.db.engine).
"""

from __future__ import annotations

import functools
import secrets
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any
from uuid import uuid4

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.base import utcnow
from app.db.engine import read_only
from app.db.models import (
    Assignment,
    Consent,
    Demographic,
    Episode,
    Event,
    ExplicitFeedback,
    LearnerUpdate,
    Participant,
    RecruitmentId,
    Step,
    StudySession,
    StudyVersion,
    SurveyAnswer,
    UnchosenLabel,
)
from app.study import assignment, beliefs, completion, updates
from app.study.config import FieldSpec, StudyConfig
from app.study.wording import action_entry

RECRUITMENT_KEYS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")
MAX_TEXT = 2000


@dataclass(frozen=True)
class Page:
    """What the participant sees now: kind, the position every POST must carry, the context."""

    kind: str
    position: int
    context: dict = field(default_factory=dict)


class FlowError(Exception):
    """A submission the server refuses (4xx): nothing was stored."""

    def __init__(self, status: int, message: str, detail: dict | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.detail = detail or {}


class StaleSubmission(Exception):
    """A POST for a page that is not the current one: the caller shows the current page."""


# --- public API -------------------------------------------------------------------------------


def start_session(db: Session, study_id: str, recruitment: dict[str, str],
                  label: str | None) -> str:
    """Create participant, session and balanced assignment; returns the session token."""
    _check_recruitment(recruitment, label)
    try:
        version = db.scalars(
            select(StudyVersion).where(StudyVersion.study_id == study_id)
            .order_by(StudyVersion.id.desc()).limit(1).with_for_update()
        ).first()
        if version is None:
            raise FlowError(404, f"unknown study {study_id!r}")
        resumed = _resume_token(db, study_id, recruitment)
        if resumed is not None:
            db.commit()
            return resumed
        cfg = study_config(version)
        participant = Participant(id=uuid4().hex, label=label)
        db.add(participant)
        db.add_all(RecruitmentId(participant_id=participant.id, name=k, value=v)
                   for k, v in sorted(recruitment.items()))
        now = utcnow()
        sess = StudySession(
            token=secrets.token_urlsafe(32), participant_id=participant.id,
            study_version_id=version.id, seed=secrets.randbits(62), position=0,
            page_kind="consent", started_at=now, last_activity=now,
        )
        db.add(sess)
        db.flush()
        reservation = _minutes(cfg.reservation_minutes)
        counts = assignment.cell_counts(db, study_id, reservation, now)
        cell = assignment.choose_cell(cfg, counts)
        plan = assignment.build_plan(cfg, cell, np.random.default_rng([sess.seed, 9]))
        db.add(Assignment(session_id=sess.id, cell=assignment.cell_key(cell),
                          conditions=list(cell[0]), task_order=list(cell[1]), plan=plan))
        db.add(Event(session_id=sess.id, kind="start", position=0,
                     data={"cell": assignment.cell_key(cell), "study_version": version.id}))
        token = sess.token
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return token


def current_page(db: Session, token: str) -> Page:
    """The page the participant is on (unknown token → FlowError 404)."""
    try:
        read_only(db)
        sess = _session(db, token)
        page = _page(db, sess)
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return page


def submit(db: Session, token: str, position: int, kind: str, payload: dict) -> Page:
    """Apply one submission in one transaction and return the next page."""
    apply(db, token, position, kind, payload)
    return current_page(db, token)  # built after the commit: the write lock is held briefly


def apply(db: Session, token: str, position: int, kind: str, payload: dict) -> None:
    """Apply one submission in one transaction (a caller that redirects needs no next page)."""
    if not isinstance(payload, dict):
        raise FlowError(422, "payload must be an object")
    if kind == "action":
        _await_previous_update(db, token)
    try:
        sess = _session(db, token, lock=True)
        if sess.position != position or sess.page_kind != kind:
            raise StaleSubmission(f"expected {sess.page_kind} at {sess.position}")
        handler = _HANDLERS.get(kind)
        if handler is None:
            raise FlowError(422, f"page {kind!r} takes no submission")
        handler(db, sess, _cfg(db, sess), payload)
        sess.position += 1
        sess.last_activity = utcnow()
        db.add(Event(session_id=sess.id, kind=f"submit:{kind}", position=position,
                     data={"next": sess.page_kind}))
        db.commit()
    except BaseException:
        db.rollback()
        raise


# --- configs and lookups ----------------------------------------------------------------------


_CONFIGS: dict[tuple[str, str], StudyConfig] = {}


def study_config(version: StudyVersion) -> StudyConfig:
    """The validated config of a stored study version (cached by study id and content hash)."""
    key = (version.study_id, version.content_hash)
    config = _CONFIGS.get(key)
    if config is None:
        config = _CONFIGS[key] = StudyConfig.model_validate(version.config)
    return config


def _cfg(db: Session, sess: StudySession) -> StudyConfig:
    """The session's config; the stored version row (source, JSON) is read only on a cache miss."""
    key = db.execute(select(StudyVersion.study_id, StudyVersion.content_hash)
                     .where(StudyVersion.id == sess.study_version_id)).one()
    config = _CONFIGS.get(tuple(key))
    if config is None:
        config = study_config(db.get(StudyVersion, sess.study_version_id))
    return config


def _session(db: Session, token: str, lock: bool = False) -> StudySession:
    if not isinstance(token, str) or not 20 <= len(token) <= 64:
        raise FlowError(404, "unknown session")
    query = (select(StudySession).where(StudySession.token == token)
             .execution_options(populate_existing=True))  # never trust an earlier load
    if lock:
        query = query.with_for_update()
    sess = db.scalars(query).first()
    if sess is None:
        raise FlowError(404, "unknown session")
    return sess


def session_by_token(db: Session, token: str) -> StudySession:
    """The session row for `token` (FlowError 404 if none): used by the image route."""
    return _session(db, token)


def _plan(db: Session, sess: StudySession) -> list[dict[str, Any]]:
    return db.scalars(select(Assignment.plan).where(Assignment.session_id == sess.id)).one()


def _episode(db: Session, sess: StudySession) -> Episode:
    return db.scalars(select(Episode).where(
        Episode.session_id == sess.id, Episode.block_index == sess.block_index,
        Episode.episode_index == sess.episode_index)).one()


def _minutes(m: float):
    from datetime import timedelta

    return timedelta(minutes=m)


def _domain(name: str):
    from app.domains import get_domain

    return get_domain(name)


# --- page contexts ----------------------------------------------------------------------------


@dataclass(eq=False)
class _View:
    """What one page view reads: the plan and the current episode are each loaded at most once."""

    db: Session
    sess: StudySession
    cfg: StudyConfig

    @functools.cached_property
    def plan(self) -> list[dict[str, Any]]:
        return _plan(self.db, self.sess)

    @functools.cached_property
    def episode(self) -> Episode:
        return _episode(self.db, self.sess)


def _page(db: Session, sess: StudySession) -> Page:
    view = _View(db, sess, _cfg(db, sess))
    context = {"study_title": view.cfg.title, "progress": _progress(view)}
    context.update(_CONTEXTS[sess.page_kind](view))
    return Page(sess.page_kind, sess.position, context)


def _progress(view: _View) -> dict[str, int]:
    plan, sess = view.plan, view.sess
    tasks = [b for b in plan if not b["practice"]]
    block = plan[min(sess.block_index, len(plan) - 1)]
    task_no = sum(1 for b in plan[: block["index"] + 1] if not b["practice"])
    step = 0
    if sess.page_kind in ("action", "feedback"):
        step = view.episode.steps_done
    return {"task": task_no, "tasks": len(tasks), "episode": sess.episode_index + 1,
            "episodes": len(block["initial_states"]), "step": step}


def _fields(specs: list[FieldSpec]) -> list[dict[str, Any]]:
    return [s.model_dump() for s in specs]


def _ctx_consent(view: _View) -> dict[str, Any]:
    return {"consent_text": view.cfg.consent_text, "consent_version": view.cfg.consent_version}


def _ctx_demographics(view: _View) -> dict[str, Any]:
    return {"fields": _fields(view.cfg.demographics)}


def _ctx_instructions(view: _View) -> dict[str, Any]:
    return {"title": view.cfg.instructions_title, "text": view.cfg.instructions_text}


def _ctx_practice_intro(view: _View) -> dict[str, Any]:
    return {"title": view.cfg.practice.title, "text": view.cfg.practice.text}


def _ctx_condition_intro(view: _View) -> dict[str, Any]:
    block = view.plan[view.sess.block_index]
    spec = view.cfg.condition(block["condition"])
    n = block["condition_number"]
    title = spec.intro_title or f"Part {n}: robot learning method {n}"
    text = spec.intro_text or (
        f"You now work with the robot using learning method {n}. The robot starts again "
        "without knowing your preference: it has forgotten everything from before."
    )
    return {"title": title.format(n=n), "text": text.format(n=n)}


def _ctx_preference(view: _View) -> dict[str, Any]:
    block = view.plan[view.sess.block_index]
    dom = _domain(block["domain"])
    task = next(t for t in view.cfg.tasks if t.domain == block["domain"])
    options = [{"key": k, "description": dom.preference_descriptions[k]}
               for k in dom.preference_options]
    return {"domain": block["domain"], "domain_title": task.title, "options": options}


def _ctx_action(view: _View) -> dict[str, Any]:
    ep = view.episode
    dom = _domain(ep.domain)
    state = dom.state_from_dict(ep.current_state)
    return {
        "domain": ep.domain, "state_text": dom.describe(state), "state": ep.current_state,
        "image_url": image_url(view.sess.token, ep.id, ep.steps_done),
        "human_actions": [action_entry(a.key) for a in dom.feasible_actions(state, "human")],
    }


def _ctx_feedback(view: _View) -> dict[str, Any]:
    p, cfg = view.sess.pending, view.cfg
    return {
        "domain": view.episode.domain, "state_after": p["state_after"],
        "before_image_url": image_url(view.sess.token, p["episode_id"], p["t"]),
        "after_image_url": image_url(view.sess.token, p["episode_id"], p["t"] + 1),
        "human_action": action_entry(p["human_action"]),
        "robot_action": action_entry(p["robot_action"]),
        "robot_blocked": p["robot_blocked"],
        "robot_unchosen": [action_entry(k) for k in _unchosen(p, "robot")],
        "human_unchosen": [action_entry(k) for k in _unchosen(p, "human")],
        "label_unchosen": cfg.label_unchosen,
        "label_shortcuts": cfg.label_shortcuts,
        "feedback_optional": cfg.feedback_optional,
    }


def _ctx_survey(name: str):
    def build(view: _View) -> dict[str, Any]:
        return {"fields": _fields(getattr(view.cfg, name))}

    return build


def _ctx_complete(view: _View) -> dict[str, Any]:
    code = view.sess.completion_code
    return {"completion_code": code, "redirect_url": completion.redirect_url(view.cfg, code)}


_CONTEXTS = {
    "consent": _ctx_consent, "demographics": _ctx_demographics,
    "instructions": _ctx_instructions, "practice_intro": _ctx_practice_intro,
    "condition_intro": _ctx_condition_intro, "preference": _ctx_preference,
    "action": _ctx_action, "feedback": _ctx_feedback, "post_study": _ctx_survey("post_study"),
    "comparison": _ctx_survey("comparison"), "complete": _ctx_complete,
}


def image_url(token: str, episode_id: int, t: int) -> str:
    """URL of the state before step `t` of an episode (t = steps done + 1: the pending after)."""
    return f"/s/{token}/img/{render_ref(episode_id, t)}.jpg"


def render_ref(episode_id: int, t: int) -> str:
    """The stored reference of a rendered state: episode id and step index."""
    return f"e{episode_id}t{t}"


def _unchosen(pending: dict, agent: str) -> list[str]:
    chosen = pending[f"{agent}_action"]
    return [k for k in pending[f"{agent}_feasible"] if k != chosen]


# --- validation helpers -----------------------------------------------------------------------


def _resume_token(db: Session, study_id: str, recruitment: dict[str, str]) -> str | None:
    """This recruit's earlier session of the study: reopening the study link resumes it."""
    pid = recruitment.get("PROLIFIC_PID")
    if not pid:
        return None  # a generic label is not an identity; only the recruiter's id resumes
    return db.scalars(
        select(StudySession.token)
        .join(StudyVersion, StudyVersion.id == StudySession.study_version_id)
        .join(RecruitmentId, RecruitmentId.participant_id == StudySession.participant_id)
        .where(StudyVersion.study_id == study_id, RecruitmentId.name == "PROLIFIC_PID",
               RecruitmentId.value == pid)
        .order_by(StudySession.id).limit(1)
    ).first()


def _check_recruitment(recruitment: dict[str, str], label: str | None) -> None:
    if not isinstance(recruitment, dict):
        raise FlowError(422, "recruitment ids must be an object")
    unknown = sorted(set(recruitment) - set(RECRUITMENT_KEYS))
    if unknown:
        raise FlowError(422, f"unknown recruitment ids {unknown}; allowed: {RECRUITMENT_KEYS}",
                        {"unknown": unknown})
    for key, value in recruitment.items():
        if not isinstance(value, str) or not 0 < len(value) <= 200:
            raise FlowError(422, f"{key} must be a text of 1-200 characters")
    if label is not None and (not isinstance(label, str) or len(label) > 200):
        raise FlowError(422, "label must be a text of at most 200 characters")


def _only_keys(payload: dict, allowed: set[str]) -> None:
    unknown = sorted(str(k) for k in set(payload) - allowed)
    if unknown:
        raise FlowError(422, f"unknown fields {unknown}; allowed: {sorted(allowed)}",
                        {"unknown": unknown})


def _answers(specs: list[FieldSpec], payload: dict) -> dict[str, str]:
    """Validated survey answers as text; FlowError 422 lists missing and unknown fields."""
    by_name = {s.name: s for s in specs}
    _only_keys(payload, set(by_name))
    missing = [s.name for s in specs if s.required and payload.get(s.name) in (None, "")]
    if missing:
        raise FlowError(422, f"please answer: {', '.join(missing)}", {"missing": missing})
    answers = {}
    for name, value in payload.items():
        if value in (None, ""):
            continue
        answers[name] = _answer(by_name[name], value)
    return answers


def _answer(spec: FieldSpec, value: Any) -> str:
    if spec.type == "select":
        if str(value) not in spec.choices:
            raise FlowError(422, f"{spec.name}: {value!r} is not one of {spec.choices}",
                            {"invalid": [spec.name]})
        return str(value)
    if spec.type == "number":
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise FlowError(422, f"{spec.name}: a number is required",
                            {"invalid": [spec.name]}) from None
        if isinstance(value, bool) or not np.isfinite(number) or \
                (spec.min is not None and number < spec.min) or \
                (spec.max is not None and number > spec.max):
            raise FlowError(422, f"{spec.name}: must be between {spec.min} and {spec.max}",
                            {"invalid": [spec.name]})
        return f"{number:g}"
    if not isinstance(value, str) or len(value) > MAX_TEXT:
        raise FlowError(422, f"{spec.name}: text of at most {MAX_TEXT} characters",
                        {"invalid": [spec.name]})
    return value


def _client_time(payload: dict) -> str | None:
    value = payload.get("client_time")
    if value is None:
        return None
    try:
        datetime.fromisoformat(str(value).replace("Z", "+00:00"))
    except ValueError:
        raise FlowError(422, "client_time must be an ISO 8601 time") from None
    return str(value)[:64]


# --- submission handlers ----------------------------------------------------------------------


def _submit_consent(db, sess, cfg, payload):
    _only_keys(payload, {"consent"})
    if payload.get("consent") is not True:
        raise FlowError(422, "consent is required to take part", {"missing": ["consent"]})
    db.add(Consent(session_id=sess.id, version=cfg.consent_version))
    sess.page_kind = "demographics"


def _submit_demographics(db, sess, cfg, payload):
    answers = _answers(cfg.demographics, payload)
    db.add_all(Demographic(session_id=sess.id, field=k, value=v) for k, v in answers.items())
    sess.page_kind = "instructions"


def _submit_empty(db, sess, cfg, payload):
    _only_keys(payload, set())
    kind = sess.page_kind
    if kind == "instructions":
        _enter_block(db, sess, cfg, 0)
    elif kind == "condition_intro":
        _after_intro(db, sess, cfg)
    else:  # practice_intro
        _start_episode(db, sess, cfg, option=None)


def _submit_preference(db, sess, cfg, payload):
    _only_keys(payload, {"option"})
    block = _plan(db, sess)[sess.block_index]
    options = list(_domain(block["domain"]).preference_options)
    option = payload.get("option")
    if option not in options:
        raise FlowError(422, f"unknown option {option!r}; choose one of {options}",
                        {"missing": ["option"]} if option is None else {"unknown": [str(option)]})
    _start_episode(db, sess, cfg, option=option)


def _submit_action(db, sess, cfg, payload):
    _only_keys(payload, {"action", "client_time"})
    ep = _episode(db, sess)
    dom = _domain(ep.domain)
    state = dom.state_from_dict(ep.current_state)
    human_keys = [a.key for a in dom.feasible_actions(state, "human")]
    key = payload.get("action")
    if key not in human_keys:
        raise FlowError(422, f"illegal action {key!r}; legal: {human_keys}",
                        {"unknown": [str(key)], "allowed": human_keys})
    block = _plan(db, sess)[sess.block_index]
    belief = beliefs.current(db, sess.id, sess.block_index)
    n = _block_step(db, ep)
    robot = beliefs.robot_choice(dom, state, beliefs.learner_config(cfg, sess, block), belief,
                                 ep.seed, n)
    new_state, blocked = dom.step_outcome(state, robot["key"], key)
    sess.pending = {
        "episode_id": ep.id, "t": ep.steps_done, "n": n,
        "human_action": key, "human_feasible": human_keys,
        "robot_action": robot["key"], "robot_feasible": robot["keys"],
        "robot_probs": robot["probs"], "robot_blocked": bool(blocked),
        "estimate": [float(x) for x in belief.estimate],
        "state_after": dom.state_to_dict(new_state),
        "client_time_action": _client_time(payload),
        "server_time_action": utcnow().isoformat(),
    }
    sess.page_kind = "feedback"


def _submit_feedback(db, sess, cfg, payload):
    _only_keys(payload, {"feedback", "robot_labels", "human_labels", "client_time"})
    p = sess.pending
    accepted = _explicit(payload.get("feedback"), cfg.feedback_optional)
    labels = {agent: _labels(payload.get(f"{agent}_labels"), _unchosen(p, agent),
                             cfg.label_unchosen, agent)
              for agent in ("robot", "human")}
    ep = db.get(Episode, p["episode_id"])
    step = Step(
        episode_id=ep.id, session_id=sess.id, t=p["t"], n=p["n"],
        state_before=ep.current_state, robot_feasible=p["robot_feasible"],
        human_feasible=p["human_feasible"], robot_action=p["robot_action"],
        human_action=p["human_action"], robot_probs=p["robot_probs"],
        robot_blocked=p["robot_blocked"], state_after=p["state_after"],
        render_ref=render_ref(ep.id, p["t"] + 1), belief_estimate=p["estimate"],
        client_time_action=p["client_time_action"], client_time_feedback=_client_time(payload),
        server_time_action=datetime.fromisoformat(p["server_time_action"]),
        server_time_feedback=utcnow(),
    )
    db.add(step)
    db.flush()
    if accepted is not None:
        db.add(ExplicitFeedback(step_id=step.id, accepted=accepted))
    db.add_all(UnchosenLabel(step_id=step.id, agent=agent, action_key=k, accepted=v)
               for agent, given in labels.items() for k, v in sorted(given.items()))
    block = _plan(db, sess)[sess.block_index]
    lcfg = beliefs.learner_config(cfg, sess, block)
    update = LearnerUpdate(session_id=sess.id, step_id=step.id, block_index=sess.block_index,
                           implication=lcfg.implication, status="pending", config=lcfg.to_dict())
    db.add(update)
    db.flush()
    updates.announce(db, update.id)
    ep.current_state = p["state_after"]
    ep.steps_done += 1
    sess.pending = None
    dom = _domain(ep.domain)
    finished = dom.is_complete(dom.state_from_dict(ep.current_state))
    if finished or ep.steps_done >= cfg.max_steps:
        ep.status = "complete" if finished else "cutoff"
        ep.completed_at = utcnow()
        _next_episode(db, sess, cfg, ep)
    else:
        sess.page_kind = "action"


def _explicit(value: Any, optional: bool) -> bool | None:
    if value is None and optional:
        return None
    if value not in ("accept", "reject"):
        allowed = ["accept", "reject"] + (["null"] if optional else [])
        raise FlowError(422, f"feedback on the robot's action must be one of {allowed}",
                        {"missing": ["feedback"]} if value is None else {"invalid": ["feedback"]})
    return value == "accept"


def _labels(given: Any, unchosen: list[str], required: bool, agent: str) -> dict[str, bool]:
    """Validated labels of unchosen actions: all of them when required, none otherwise."""
    given = {} if given is None else given
    if not isinstance(given, dict):
        raise FlowError(422, f"{agent}_labels must be an object of action key → true/false")
    unknown = sorted(str(k) for k in given if k not in unchosen)
    if not required and given:
        unknown = sorted(str(k) for k in given)
    missing = [k for k in unchosen if k not in given] if required else []
    if unknown or missing:
        what = "missing labels" if missing else "labels for actions that were not offered"
        raise FlowError(422, f"{agent} actions: {what}: {missing or unknown}",
                        {"missing": missing, "unknown": unknown, "agent": agent})
    bad = sorted(k for k, v in given.items() if not isinstance(v, bool))
    if bad:
        raise FlowError(422, f"{agent} labels must be true (accept) or false (reject): {bad}",
                        {"invalid": bad, "agent": agent})
    return dict(given)


def _submit_survey(db, sess, cfg, payload):
    survey = sess.page_kind
    answers = _answers(getattr(cfg, survey), payload)
    db.add_all(SurveyAnswer(session_id=sess.id, survey=survey, question=k, value=v)
               for k, v in answers.items())
    if survey == "comparison" and cfg.post_study:
        sess.page_kind = "post_study"
    else:
        completion.complete(db, sess, cfg)


_HANDLERS = {
    "consent": _submit_consent, "demographics": _submit_demographics,
    "instructions": _submit_empty, "practice_intro": _submit_empty,
    "condition_intro": _submit_empty, "preference": _submit_preference,
    "action": _submit_action, "feedback": _submit_feedback,
    "comparison": _submit_survey, "post_study": _submit_survey,
}


# --- transitions ------------------------------------------------------------------------------


def _enter_block(db, sess, cfg, index: int) -> None:
    """Go to block `index`'s first page, or to the final surveys after the last block."""
    plan = _plan(db, sess)
    if index >= len(plan):
        sess.block_index = len(plan) - 1
        _final_surveys(db, sess, cfg)
        return
    sess.block_index, sess.episode_index = index, 0
    block = plan[index]
    if block["practice"]:
        sess.page_kind = "practice_intro"
    elif block["condition_intro"]:
        sess.page_kind = "condition_intro"
    else:
        _after_intro(db, sess, cfg)


def _after_intro(db, sess, cfg) -> None:
    block = _plan(db, sess)[sess.block_index]
    if block["preference_from"] is None:
        sess.page_kind = "preference"
    else:
        source = db.scalars(select(Episode.true_option).where(
            Episode.session_id == sess.id, Episode.block_index == block["preference_from"])
            .limit(1)).one()
        _start_episode(db, sess, cfg, option=source)


def _start_episode(db, sess, cfg, option: str | None) -> None:
    """Create the current episode (and the block's initial belief when it is the first)."""
    block = _plan(db, sess)[sess.block_index]
    dom = _domain(block["domain"])
    state_id = block["initial_states"][sess.episode_index]
    state = dom.initial_state(int(state_id) if state_id.isdigit() else state_id)
    if block["practice"]:
        weights = beliefs.practice_weights(dom, cfg.practice.weights)
    else:
        weights = np.asarray(dom.preference_options[option], dtype=float)
    block_seed = beliefs.block_seed(sess.seed, sess.block_index)
    db.add(Episode(
        session_id=sess.id, block_index=sess.block_index, episode_index=sess.episode_index,
        condition=block["condition"], implication=block["implication"],
        practice=block["practice"], domain=dom.NAME, domain_version=str(dom.VERSION),
        initial_state_id=state_id, initial_state=dom.state_to_dict(state), true_option=option,
        true_weights=[float(w) for w in weights], seed=block_seed,
        current_state=dom.state_to_dict(state),
    ))
    if sess.episode_index == 0:
        beliefs.store_initial(db, sess.id, sess.block_index, len(dom.feature_names), block_seed,
                              cfg.learning.weight_samples)
    sess.page_kind = "action"


def _next_episode(db, sess, cfg, ep: Episode) -> None:
    plan = _plan(db, sess)
    block = plan[sess.block_index]
    if sess.episode_index + 1 < len(block["initial_states"]):
        sess.episode_index += 1
        _start_episode(db, sess, cfg, option=ep.true_option)
        return
    if block["practice"] and cfg.practice.fit_beta:
        sess.fitted_beta = beliefs.fit_practice_beta(db, sess, cfg, ep)
        db.add(Event(session_id=sess.id, kind="beta_fit", position=sess.position,
                     data=dict(sess.fitted_beta)))
    _enter_block(db, sess, cfg, sess.block_index + 1)


def _final_surveys(db, sess, cfg) -> None:
    if cfg.comparison:
        sess.page_kind = "comparison"
    elif cfg.post_study:
        sess.page_kind = "post_study"
    else:
        completion.complete(db, sess, cfg)


def _block_step(db, ep: Episode) -> int:
    """Steps done in this block before the current one (the seed index of the block's draws)."""
    from sqlalchemy import func

    done = db.scalar(select(func.coalesce(func.sum(Episode.steps_done), 0)).where(
        Episode.session_id == ep.session_id, Episode.block_index == ep.block_index,
        Episode.episode_index < ep.episode_index))
    return int(done) + ep.steps_done


# --- waiting for the learner ------------------------------------------------------------------


def _await_previous_update(db: Session, token: str) -> None:
    """Before acting, let the previous step's update finish (bounded wait, then run it here)."""
    try:
        read_only(db)
        sess = _session(db, token)
        sess_id, block = sess.id, sess.block_index
        wait = db.info.get("update_wait_seconds", 5.0)
        db.commit()
    except BaseException:
        db.rollback()
        raise
    updates.wait_or_run(db, sess_id, block, wait)

