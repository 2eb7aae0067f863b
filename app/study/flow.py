"""The participant flow as a server-owned state machine (oTree style; binding server contract).

The session row holds the position and the current page kind. Every submission names both; a
mismatch (stale tab, back button, replay, double click) raises StaleSubmission and changes nothing.
Everything one submission writes is committed in one transaction, with the session row locked
(``SELECT ... FOR UPDATE`` on PostgreSQL; SQLite transactions begin IMMEDIATE, see app.db.engine).
"""

from __future__ import annotations

import functools
import weakref
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import bindparam, select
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
    RecruitmentId,
    Step,
    Study,
    StudySession,
    StudyVersion,
    SurveyAnswer,
    UnchosenLabel,
)
from app.study import assignment, beliefs, completion, panel, updates
from app.study.config import FieldSpec, StudyConfig
from app.study.wording import action_entry, state_text

RECRUITMENT_KEYS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")
BOT_LABEL = assignment.BOT_LABEL  # a session label starting so is a pilot bot's (excluded)
BEFORE_ASSIGNMENT = ("consent", "screened_out")
MAX_TEXT = 2000
LAB_KINDS = ("action", "feedback")  # in lab mode submitted by app.lab only
GENERIC_REFUSAL = "This answer could not be used. Please check the page and try again."


@dataclass(frozen=True)
class Page:
    """What the participant sees now: kind, the position every POST must carry, the context."""

    kind: str
    position: int
    context: dict = field(default_factory=dict)


class FlowError(Exception):
    """A submission the server refuses (4xx): nothing was stored."""

    def __init__(self, status: int, message: str, detail: dict | None = None,
                 say: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message  # technical: the JSON API and the log
        self.detail = detail or {}
        self.say = say  # a plain sentence for the participant's page (None: the generic one)

    @property
    def participant_text(self) -> str:
        """What the HTML page shows: a plain sentence, never action keys or field names."""
        return self.say or GENERIC_REFUSAL


class StaleSubmission(Exception):
    """A POST for a page that is not the current one: the caller shows the current page."""


# --- public API -------------------------------------------------------------------------------


def start(db: Session, study_id: str, recruitment: dict[str, str],
          label: str | None) -> tuple[str, Page]:
    """Create participant and session; (token, first page) from one short transaction.

    A start writes only what the consent page needs: the balanced assignment is made when
    consent is given (`_assign`), which also keeps those who never consent from holding a cell.
    The work is app.study.starts' (which starts many at once at a launch); a recruit's earlier
    session (same PROLIFIC_PID) resumes.
    """
    from app.study.starts import StartRequest, start_many

    outcome = start_many(db, [StartRequest(study_id, recruitment, label)])[0]
    if isinstance(outcome, FlowError):
        raise outcome
    return outcome


def start_many(db: Session, requests: list) -> list:
    """Many starts in one transaction (app.study.starts.start_many; the pages call it here)."""
    from app.study.starts import start_many as run

    return run(db, requests)


def first_page(db: Session, sess: StudySession, cfg: StudyConfig) -> Page:
    """The page of a session that has just been created (`sess` need not be ORM-loaded)."""
    return _page_of(_View(db, sess, cfg))


_LATEST = (select(StudyVersion.id, StudyVersion.content_hash)
           .where(StudyVersion.study_id == bindparam("study"))
           .order_by(StudyVersion.id.desc()).limit(1))


def latest_config(db: Session, study_id: str) -> tuple[int, StudyConfig]:
    """The id and config of the version new sessions start with (config from the cache)."""
    row = db.connection().execute(_LATEST, {"study": study_id}).first()
    if row is None:
        raise FlowError(404, f"unknown study {study_id!r}")
    config = _CONFIGS.get((study_id, row.content_hash))
    if config is None:
        config = study_config(db.get(StudyVersion, row.id))
    return row.id, config


def _assign(db: Session, sess: StudySession, cfg: StudyConfig, position: int) -> None:
    """The balanced cell and plan of a session that has just consented (once).

    Runs under a lock of the study row (PostgreSQL; SQLite's write lock serialises anyway) so
    that concurrent consents see each other's cells. The lock is held until the commit, so the
    caller flushes everything else first: under it run only the count and two inserts."""
    db.execute(select(Study.id).where(Study.id == cfg.id).with_for_update())
    if db.scalar(select(Assignment.id).where(Assignment.session_id == sess.id)) is not None:
        return  # assigned at start by an earlier version of the server
    now = utcnow()
    counts = assignment.cell_counts(db, cfg.id, _minutes(cfg.reservation_minutes), now,
                                    cfg.rebalance_excluded, cfg.bots_occupy_cells)
    cell = assignment.choose_cell(cfg, counts)
    plan = assignment.build_plan(cfg, cell, np.random.default_rng([sess.seed, 9]))
    db.add(Assignment(session_id=sess.id, cell=assignment.cell_key(cell),
                      conditions=list(cell[0]), task_order=list(cell[1]), plan=plan,
                      assigned_at=now))
    db.add(Event(session_id=sess.id, kind="assign", position=position,
                 data={"cell": assignment.cell_key(cell), "study_version": sess.study_version_id}))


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


def apply(db: Session, token: str, position: int, kind: str, payload: dict,
          lab: bool = False) -> None:
    """Apply one submission in one transaction (a caller that redirects needs no next page).

    In lab mode the step pages are the operator console's (`app.lab.steps`, ``lab=True``)."""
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
        cfg = _cfg(db, sess)
        if cfg.lab is not None and kind in LAB_KINDS and not lab:
            raise FlowError(409, f"lab mode: the {kind} of a step is recorded on the operator "
                                 "console (/admin/lab/<session>), not by the participant",
                            say="The experimenter records this step. Please follow the robot.")
        finish = handler(db, sess, cfg, payload)
        sess.position += 1
        sess.last_activity = utcnow()
        db.add(Event(session_id=sess.id, kind=f"submit:{kind}", position=position,
                     data={"next": sess.page_kind}))
        if finish is not None:  # work under a study-wide lock: everything else written first
            db.flush()
            finish()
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


# {database: {version id: (study id, content hash)}}: a version row is never changed or deleted
_VERSION_KEYS: weakref.WeakKeyDictionary[Any, dict[int, tuple[str, str]]] = \
    weakref.WeakKeyDictionary()


def _cfg(db: Session, sess: StudySession) -> StudyConfig:
    """The session's config: its version's key is read once per database (each request asked
    for it once or twice), the stored version row (source, JSON) only on a config cache miss."""
    keys = _VERSION_KEYS.get(db.get_bind())
    if keys is None:
        keys = _VERSION_KEYS.setdefault(db.get_bind(), {})
    key = keys.get(sess.study_version_id)
    if key is None:
        row = db.execute(select(StudyVersion.study_id, StudyVersion.content_hash)
                         .where(StudyVersion.id == sess.study_version_id)).one()
        key = keys[sess.study_version_id] = (row[0], row[1])
    config = _CONFIGS.get(key)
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


def session_config(db: Session, sess: StudySession) -> StudyConfig:
    """The validated config of the session's study version (the clip route reads `motion`)."""
    return _cfg(db, sess)


def unfinished(db: Session, study_id: str, token: str, recruitment: dict[str, str]) -> bool:
    """Whether `token` (this browser's resume cookie) names an unfinished session of the study
    that belongs to the same recruit (a different PROLIFIC_PID is a different person)."""
    if not isinstance(token, str) or not 20 <= len(token) <= 64:
        return False
    try:
        read_only(db)
        row = db.execute(
            select(StudySession.id, StudySession.participant_id).join(
                StudyVersion, StudyVersion.id == StudySession.study_version_id)
            .where(StudySession.token == token, StudyVersion.study_id == study_id,
                   StudySession.status == "active")).first()
        pid = None if row is None else db.scalar(select(RecruitmentId.value).where(
            RecruitmentId.participant_id == row.participant_id,
            RecruitmentId.name == "PROLIFIC_PID"))
        db.commit()
    except BaseException:
        db.rollback()
        raise
    wanted = recruitment.get("PROLIFIC_PID")
    return row is not None and (wanted is None or wanted == pid)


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


def _fingerprint(name: str) -> dict[str, str]:
    """The domain's fingerprint, recorded with each episode (computed once per process)."""
    from app.domains import get_plugin
    from app.domains.fingerprint import fingerprint

    return fingerprint(get_plugin(name))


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
    return _page_of(_View(db, sess, _cfg(db, sess)))


def _page_of(view: _View) -> Page:
    sess = view.sess
    context = {"study_title": view.cfg.title, "progress": _progress(view)}
    context.update(_CONTEXTS[sess.page_kind](view))
    return Page(sess.page_kind, sess.position, context)


def _progress(view: _View) -> dict[str, int]:
    if view.sess.page_kind in BEFORE_ASSIGNMENT:  # no plan yet: every cell has as many tasks
        cfg = view.cfg
        tasks = (1 if cfg.design == "between" else len(cfg.conditions)) * len(cfg.tasks)
        return {"task": 0, "tasks": tasks, "episode": 0, "episodes": 0, "step": 0,
                "max_steps": cfg.max_steps, "percent": 0}
    plan, sess = view.plan, view.sess
    tasks = [b for b in plan if not b["practice"]]
    block = plan[min(sess.block_index, len(plan) - 1)]
    task_no = sum(1 for b in plan[: block["index"] + 1] if not b["practice"])
    step = 0
    if sess.page_kind in ("action", "feedback"):
        step = view.episode.steps_done
    return {"task": task_no, "tasks": len(tasks), "episode": sess.episode_index + 1,
            "episodes": len(block["initial_states"]), "step": step,
            "max_steps": view.cfg.max_steps,
            "percent": panel.session_percent(plan, sess.page_kind, sess.block_index,
                                             sess.episode_index, step, view.cfg.max_steps)}


def _fields(specs: list[FieldSpec]) -> list[dict[str, Any]]:
    return [s.model_dump() for s in specs]


def _ctx_consent(view: _View) -> dict[str, Any]:
    return {"consent_text": view.cfg.consent_text, "consent_version": view.cfg.consent_version,
            "can_decline": completion.can_screen_out(view.cfg)}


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
    context = {"title": title.format(n=n), "text": text.format(n=n), "reused_preference": None}
    if block["preference_from"] is not None:  # Study B's second condition: the same preference
        option = view.db.scalars(select(Episode.true_option).where(
            Episode.session_id == view.sess.id,
            Episode.block_index == block["preference_from"]).limit(1)).one()
        context["reused_preference"] = {
            "key": option, "label": panel.option_label(option),
            "text": _domain(block["domain"]).preference_descriptions[option]}
    return context


def _ctx_preference(view: _View) -> dict[str, Any]:
    block = view.plan[view.sess.block_index]
    dom = _domain(block["domain"])
    task = next(t for t in view.cfg.tasks if t.domain == block["domain"])
    options = [{"key": k, "label": panel.option_label(k),
                "description": dom.preference_descriptions[k]} for k in dom.preference_options]
    return {"domain": block["domain"], "domain_title": task.title, "options": options}


def _ctx_action(view: _View) -> dict[str, Any]:
    ep = view.episode
    dom = _domain(ep.domain)
    state = dom.state_from_dict(ep.current_state)
    actions = [action_entry(ep.domain, a.key) for a in dom.feasible_actions(state, "human")]
    return {
        "domain": ep.domain, "state_text": state_text(ep.domain, ep.current_state),
        "state": ep.current_state,
        "image_url": image_url(view.sess.token, ep.id, ep.steps_done),
        "human_actions": actions,
        "forced_wait": [a["key"] for a in actions] == ["WAIT"],  # the only choice is Wait
        "panel": _panel(view, ep.current_state),
    }


def _panel(view: _View, state: dict[str, Any]) -> dict[str, Any]:
    """The task panel's content for the current episode in `state` (app.study.panel)."""
    ep, block = view.episode, view.plan[view.sess.block_index]
    title = next((t.title for t in view.cfg.tasks if t.domain == ep.domain), ep.domain)
    practice_text = view.cfg.practice.preference_text if view.cfg.practice else ""
    content = panel.task_panel(
        _domain(ep.domain), state, title=view.cfg.practice.title if ep.practice else title,
        option=ep.true_option, practice_text=practice_text,
        reused=block["preference_from"] is not None)
    content["instructions"] = {"title": view.cfg.instructions_title,
                               "text": view.cfg.instructions_text}
    return content


def _ctx_feedback(view: _View) -> dict[str, Any]:
    p, cfg = view.sess.pending, view.cfg
    domain = view.episode.domain
    return {
        "domain": domain, "state_after": p["state_after"],
        "before_image_url": image_url(view.sess.token, p["episode_id"], p["t"]),
        "after_image_url": moves_image_url(view.sess.token, p["episode_id"], p["t"]),
        "clip_url": (clip_url(view.sess.token, p["episode_id"], p["t"] + 1) if cfg.motion
                     else None),
        "state_text_before": state_text(domain, view.episode.current_state),
        "state_text_after": state_text(domain, p["state_after"]),
        "human_action": action_entry(domain, p["human_action"]),
        "robot_action": action_entry(domain, p["robot_action"]),
        "robot_blocked": p["robot_blocked"],
        "robot_unchosen": [action_entry(domain, k) for k in _unchosen(p, "robot")],
        "human_unchosen": [action_entry(domain, k) for k in _unchosen(p, "human")],
        "panel": _panel(view, p["state_after"]),
        "label_unchosen": cfg.label_unchosen,
        "label_shortcuts": cfg.label_shortcuts,
        "feedback_optional": cfg.feedback_optional,
    }


def _ctx_survey(name: str):
    def build(view: _View) -> dict[str, Any]:
        return {"fields": _fields(getattr(view.cfg, name))}

    return build


def _ctx_round_done(view: _View) -> dict[str, Any]:
    ep = view.episode
    return {"domain": ep.domain, "round": _round_summary(view, ep),
            "panel": _panel(view, ep.current_state)}


def _ctx_task_done(view: _View) -> dict[str, Any]:
    episodes = view.db.scalars(select(Episode).where(
        Episode.session_id == view.sess.id, Episode.block_index == view.sess.block_index)
        .order_by(Episode.episode_index)).all()
    ctx = _ctx_round_done(view)
    ctx["rounds"] = [_round_summary(view, ep) for ep in episodes]
    ctx["last_task"] = view.sess.block_index + 1 >= len(view.plan)
    return ctx


def _round_summary(view: _View, ep: Episode) -> dict[str, Any]:
    return panel.round_summary(_domain(ep.domain), ep.current_state, number=ep.episode_index + 1,
                               steps=ep.steps_done, cut_off=ep.status == "cutoff",
                               max_steps=view.cfg.max_steps)


def _ctx_quiz(view: _View) -> dict[str, Any]:
    attempts = _quiz_attempts(view.db, view.sess)
    index = sum(1 for a in attempts if a["correct"])
    item = view.cfg.quiz[index]
    last = attempts[-1] if attempts else None
    wrong = last is not None and not last["correct"] and last["item"] == index
    return {
        "number": index + 1, "count": len(view.cfg.quiz), "question": item.question,
        "choices": list(item.choices), "wrong_answer": last["answer"] if wrong else None,
        "explanation": item.explanation if wrong else None,
        "instructions_title": view.cfg.instructions_title,
        "instructions_text": view.cfg.instructions_text,
    }


def _quiz_attempts(db: Session, sess: StudySession) -> list[dict[str, Any]]:
    """The session's comprehension-check answers so far, oldest first (stored as events)."""
    return [dict(d) for d in db.scalars(select(Event.data).where(
        Event.session_id == sess.id, Event.kind == "quiz").order_by(Event.id))]


def _ctx_complete(view: _View) -> dict[str, Any]:
    code = view.sess.completion_code
    return {"completion_code": code, "redirect_url": completion.redirect_url(view.cfg, code)}


def _ctx_screened_out(view: _View) -> dict[str, Any]:
    code = view.sess.completion_code
    return {"screen_out_code": code, "redirect_url": completion.redirect_url(view.cfg, code)}


_CONTEXTS = {
    "consent": _ctx_consent, "demographics": _ctx_demographics,
    "instructions": _ctx_instructions, "practice_intro": _ctx_practice_intro,
    "condition_intro": _ctx_condition_intro, "preference": _ctx_preference,
    "action": _ctx_action, "feedback": _ctx_feedback, "post_study": _ctx_survey("post_study"),
    "comparison": _ctx_survey("comparison"), "complete": _ctx_complete,
    "quiz": _ctx_quiz, "round_done": _ctx_round_done, "task_done": _ctx_task_done,
    "screened_out": _ctx_screened_out,
}


def image_url(token: str, episode_id: int, t: int) -> str:
    """URL of the state before step `t` of an episode (t = steps done + 1: the pending after)."""
    return f"/s/{token}/img/{render_ref(episode_id, t)}.jpg"


def clip_url(token: str, episode_id: int, t: int) -> str:
    """URL of the clip of the step that led to state `t` (the web layer adds .mp4 or .webp)."""
    return f"/s/{token}/clip/{render_ref(episode_id, t)}"


def moves_image_url(token: str, episode_id: int, t: int) -> str:
    """URL of the state after step `t` with that step's moves marked (app.study.images)."""
    return f"/s/{token}/img/e{episode_id}m{t}.jpg"


def render_ref(episode_id: int, t: int) -> str:
    """The stored reference of a rendered state: episode id and step index."""
    return f"e{episode_id}t{t}"


def _unchosen(pending: dict, agent: str) -> list[str]:
    chosen = pending[f"{agent}_action"]
    return [k for k in pending[f"{agent}_feasible"] if k != chosen]


# --- validation helpers -----------------------------------------------------------------------


def check_recruitment(recruitment: dict[str, str], label: str | None) -> None:
    """FlowError 422 unless the recruitment ids and label have the accepted keys and sizes."""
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
        raise FlowError(422, f"please answer: {', '.join(missing)}", {"missing": missing},
                        say="Please answer every question that is not marked optional.")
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
                            {"invalid": [spec.name]},
                            say=f"{spec.label}: please pick one of the listed answers.")
        return str(value)
    if spec.type == "number":
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise FlowError(422, f"{spec.name}: a number is required",
                            {"invalid": [spec.name]},
                            say=f"{spec.label}: please enter a number.") from None
        if isinstance(value, bool) or not np.isfinite(number) or \
                (spec.min is not None and number < spec.min) or \
                (spec.max is not None and number > spec.max):
            raise FlowError(422, f"{spec.name}: must be between {spec.min} and {spec.max}",
                            {"invalid": [spec.name]},
                            say=f"{spec.label}: please enter a number from {spec.min:g} to "
                                f"{spec.max:g}." if spec.min is not None and spec.max is not None
                            else f"{spec.label}: this number is outside the allowed range.")
        return f"{number:g}"
    if not isinstance(value, str) or len(value) > MAX_TEXT:
        raise FlowError(422, f"{spec.name}: text of at most {MAX_TEXT} characters",
                        {"invalid": [spec.name]},
                        say=f"{spec.label}: please write at most {MAX_TEXT} characters.")
    return value


def _client_time(payload: dict) -> str | None:
    value = payload.get("client_time")
    if value is None:
        return None
    try:
        datetime.fromisoformat(str(value).replace("Z", "+00:00"))
    except ValueError:
        raise FlowError(422, "client_time must be an ISO 8601 time",
                        say="The page sent an unreadable time; please reload the page.") from None
    return str(value)[:64]


# --- submission handlers ----------------------------------------------------------------------


def _submit_consent(db, sess, cfg, payload):
    _only_keys(payload, {"consent"})
    if payload.get("consent") is False and completion.can_screen_out(cfg):
        completion.screen_out(db, sess, cfg)  # declined: the screen-out code, nothing else
        return
    if payload.get("consent") is not True:
        raise FlowError(422, "consent is required to take part", {"missing": ["consent"]},
                        say="To take part, please tick the box to say that you agree.")
    db.add(Consent(session_id=sess.id, version=cfg.consent_version))
    sess.page_kind = "demographics"
    return functools.partial(_assign, db, sess, cfg, sess.position)  # apply runs it last


def _submit_demographics(db, sess, cfg, payload):
    answers = _answers(cfg.demographics, payload)
    db.add_all(Demographic(session_id=sess.id, field=k, value=v) for k, v in answers.items())
    sess.page_kind = "instructions"


def _submit_empty(db, sess, cfg, payload):
    _only_keys(payload, set())
    kind = sess.page_kind
    if kind == "instructions":
        if cfg.quiz:
            sess.page_kind = "quiz"
        else:
            _enter_block(db, sess, cfg, 0)
    elif kind == "round_done":
        option = _episode(db, sess).true_option
        sess.episode_index += 1
        _start_episode(db, sess, cfg, option=option)
    elif kind == "task_done":
        _enter_block(db, sess, cfg, sess.block_index + 1)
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
                        {"missing": ["option"]} if option is None else {"unknown": [str(option)]},
                        say="Please choose one of the ways listed on this page.")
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
                        {"unknown": [str(key)], "allowed": human_keys},
                        say="That action is not possible right now. Please choose one of the "
                            "actions listed on this page.")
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
        _end_round(db, sess, cfg, ep)
    else:
        sess.page_kind = "action"


def _explicit(value: Any, optional: bool) -> bool | None:
    if value is None and optional:
        return None
    if value not in ("accept", "reject"):
        allowed = ["accept", "reject"] + (["null"] if optional else [])
        raise FlowError(422, f"feedback on the robot's action must be one of {allowed}",
                        {"missing": ["feedback"]} if value is None else {"invalid": ["feedback"]},
                        say="Please say whether the robot's action was acceptable.")
    return value == "accept"


def _labels(given: Any, unchosen: list[str], required: bool, agent: str) -> dict[str, bool]:
    """Validated labels of unchosen actions: all of them when required, none otherwise."""
    given = {} if given is None else given
    if not isinstance(given, dict):
        raise FlowError(422, f"{agent}_labels must be an object of action key → true/false",
                        say=_LABELS_SAY)
    unknown = sorted(str(k) for k in given if k not in unchosen)
    if not required and given:
        unknown = sorted(str(k) for k in given)
    missing = [k for k in unchosen if k not in given] if required else []
    if unknown or missing:
        what = "missing labels" if missing else "labels for actions that were not offered"
        raise FlowError(422, f"{agent} actions: {what}: {missing or unknown}",
                        {"missing": missing, "unknown": unknown, "agent": agent},
                        say=_LABELS_SAY if missing else "Some answers were about actions this "
                            "page did not offer. Please answer the questions shown.")
    bad = sorted(k for k, v in given.items() if not isinstance(v, bool))
    if bad:
        raise FlowError(422, f"{agent} labels must be true (accept) or false (reject): {bad}",
                        {"invalid": bad, "agent": agent},
                        say="Each answer must be Acceptable or Not acceptable.")
    return dict(given)


def _submit_quiz(db, sess, cfg, payload):
    """One comprehension-check answer: stored; a right one moves on, a wrong one explains."""
    _only_keys(payload, {"answer"})
    index = sum(1 for a in _quiz_attempts(db, sess) if a["correct"])
    item = cfg.quiz[index]
    answer = payload.get("answer")
    if answer not in item.choices:
        raise FlowError(422, f"unknown answer {answer!r}; choose one of {list(item.choices)}",
                        {"missing": ["answer"]} if answer is None else {"invalid": ["answer"]},
                        say="Please choose one of the answers shown.")
    correct = answer == item.correct
    db.add(Event(session_id=sess.id, kind="quiz", position=sess.position,
                 data={"item": index, "question": item.question, "answer": answer,
                       "correct": correct}))
    if correct and index + 1 >= len(cfg.quiz):
        _enter_block(db, sess, cfg, 0)


_LABELS_SAY = "Please answer every question about the other actions."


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
    "quiz": _submit_quiz, "round_done": _submit_empty, "task_done": _submit_empty,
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
        domain_fingerprint=_fingerprint(block["domain"]), initial_state_id=state_id,
        initial_state=dom.state_to_dict(state), true_option=option,
        true_weights=[float(w) for w in weights], seed=block_seed,
        current_state=dom.state_to_dict(state),
    ))
    if sess.episode_index == 0:
        beliefs.store_initial(db, sess.id, sess.block_index, len(dom.feature_names), block_seed,
                              cfg.learning.weight_samples)
    sess.page_kind = "action"


def _end_round(db, sess, cfg, ep: Episode) -> None:
    """A finished episode: its summary page ("Round j done", or "Task done" after the last)."""
    block = _plan(db, sess)[sess.block_index]
    last = sess.episode_index + 1 >= len(block["initial_states"])
    if last and block["practice"] and cfg.practice.fit_beta:
        sess.fitted_beta = beliefs.fit_practice_beta(db, sess, cfg, ep)
        db.add(Event(session_id=sess.id, kind="beta_fit", position=sess.position,
                     data=dict(sess.fitted_beta)))
    sess.page_kind = "task_done" if last else "round_done"
    db.add(Event(session_id=sess.id, kind=sess.page_kind, position=sess.position + 1,
                 data={"episode_id": ep.id, "block_index": ep.block_index,
                       "episode_index": ep.episode_index, "steps": ep.steps_done,
                       "status": ep.status}))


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

