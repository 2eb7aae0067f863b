"""The step pages: the preference a task starts with, the action, the feedback on both actions,
and the round and task summaries between rounds (Algorithm 1's loop, one step per two pages)."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from datetime import datetime
from typing import Any

from sqlalchemy import insert, select
from sqlalchemy.orm import Session

from app.db.base import utcnow
from app.db.models import (
    Episode,
    ExplicitFeedback,
    LearnerUpdate,
    Step,
    UnchosenLabel,
)
from app.domains import get_domain
from app.domains.feasible import feasible
from app.study import assignment, beliefs, task_panel, updates
from app.study.errors import FlowError
from app.study.forms import no_fields, parse_feedback, required_choice, with_client_time
from app.study.kinds import PageKind
from app.study.pending import PendingStep, pending_of
from app.study.refs import block_image_url, clip_url, image_url, moves_image_url, render_ref
from app.study.runtime import runtime_of
from app.study.sessions import (
    View,
    _token_shaped,
    current_episode,
    episode_and_steps_before,
    keep_episode,
    plan_of,
)
from app.study.transitions import end_round, enter_block, start_episode
from app.study.validation import client_time, only_keys
from app.study.wording import action_entry, state_text

_LABELS_SAY = "Please answer every question about the other actions."
BOT_ACTION_TIME = "2026-01-01T00:00:00+00:00"


def panel(view: View, state: dict[str, Any]) -> dict[str, Any]:
    """The task panel's content for the current episode in `state` (app.study.task_panel)."""
    ep, block = view.episode, view.plan[view.sess.block_index]
    task = assignment.block_task(view.cfg, view.plan[ep.block_index])
    title = task.title if task is not None else ep.domain
    practice_text = view.cfg.practice.preference_text if view.cfg.practice else ""
    content = task_panel.task_panel(
        get_domain(ep.domain), state, title=view.cfg.practice.title if ep.practice else title,
        option=ep.true_option, practice_text=practice_text,
        reused=block["preference_from"] is not None)
    content["instructions"] = {"title": view.cfg.instructions_title,
                               "text": view.cfg.instructions_text}
    return content


# --- preference ----------------------------------------------------------------------------------


def _preference_context(view: View) -> dict[str, Any]:
    block = view.plan[view.sess.block_index]
    dom = get_domain(block["domain"])
    task = assignment.block_task(view.cfg, block)
    options = [{"key": k, "label": task_panel.option_label(k),
                "description": dom.preference_descriptions[k]} for k in offered(task, dom)]
    first = dom.state_to_dict(dom.initial_state(block["initial_states"][0]))
    # the table the task starts from, so the options are chosen seeing it (issue 23)
    return {"domain": block["domain"], "domain_title": task.title, "options": options,
            "image_url": block_image_url(view.sess.token, view.sess.block_index),
            "state_text": state_text(block["domain"], first)}


def offered(task: Any, dom: Any) -> list[str]:
    """The preference options a task offers: its own list, else all of its domain's."""
    return list(task.options) if task is not None and task.options else list(
        dom.preference_options)


def _submit_preference(db, sess, cfg, payload):
    only_keys(payload, {"option"})
    block = plan_of(db, sess)[sess.block_index]
    options = offered(assignment.block_task(cfg, block), get_domain(block["domain"]))
    option = payload.get("option")
    if option not in options:
        raise FlowError(422, f"unknown option {option!r}; choose one of {options}",
                        {"missing": ["option"]} if option is None else {"unknown": [str(option)]},
                        say="Please choose one of the ways listed on this page.")
    start_episode(db, sess, cfg, option=option)


def _preference_form(fields: Mapping[str, str], context: Mapping[str, Any]) -> dict:
    return {"option": required_choice(fields, "option", "Please choose one of the options.")}


def _preference_bot(bot: Any, ctx: dict[str, Any]) -> dict[str, Any]:
    return {"option": bot.prefer([o["key"] for o in ctx["options"]])}


def step_state_text(domain: str, state: dict[str, Any]) -> str:
    """`state_text`, remembered: a state is put in words three times (the action page, its
    feedback page's Before, the previous feedback page's After), and it reads only the state's
    locations (its list values)."""
    try:
        return _locations_text(domain, tuple(
            (k, tuple(v)) for k, v in state.items() if isinstance(v, list)))
    except TypeError:  # a location holding something unhashable: put in words each time
        return state_text(domain, state)


@functools.lru_cache(maxsize=4096)
def _locations_text(domain: str, locations: tuple[tuple[str, tuple[Any, ...]], ...]) -> str:
    return state_text(domain, {k: list(v) for k, v in locations})


# --- action --------------------------------------------------------------------------------------


def _action_context(view: View) -> dict[str, Any]:
    ep = view.episode
    dom = get_domain(ep.domain)
    state = dom.state_from_dict(ep.current_state)
    actions = [action_entry(ep.domain, a.key) for a in feasible(dom, state, "human")]
    return {
        "domain": ep.domain, "state_text": step_state_text(ep.domain, ep.current_state),
        "state": ep.current_state,
        "image_url": image_url(view.sess.token, ep.id, ep.steps_done),
        "human_actions": actions,
        "forced_wait": [a["key"] for a in actions] == ["WAIT"],  # the only choice is Wait
        "feedback_optional": view.cfg.feedback_optional,  # the forced-wait note's last words
        "panel": panel(view, ep.current_state),
    }


def await_previous_update(db: Session, token: str) -> None:
    """Before acting, let the previous step's update finish (bounded wait, then run it here).

    The session's id and block are read with the open updates, after the wait holds its
    wake-up condition (a snapshot taken before would miss a store)."""
    if not _token_shaped(token):
        raise FlowError(404, "unknown session")
    if not updates.wait_for_session(db, token, runtime_of(db).settings.update_wait_seconds):
        raise FlowError(404, "unknown session")


def _submit_action(db, sess, cfg, payload):
    only_keys(payload, {"action", "client_time"})
    ep, steps_before = episode_and_steps_before(db, sess)
    dom = get_domain(ep.domain)
    state = dom.state_from_dict(ep.current_state)
    human_keys = [a.key for a in feasible(dom, state, "human")]
    key = payload.get("action")
    if key not in human_keys:
        raise FlowError(422, f"illegal action {key!r}; legal: {human_keys}",
                        {"unknown": [str(key)], "allowed": human_keys},
                        say="That action is not possible right now. Please choose one of the "
                            "actions listed on this page.")
    block = plan_of(db, sess)[sess.block_index]
    belief = beliefs.current(db, sess.id, sess.block_index)
    n = steps_before + ep.steps_done  # the block's step: the seed index of its draws
    robot = beliefs.robot_choice(dom, state, beliefs.learner_config(cfg, sess, block), belief,
                                 ep.seed, n)
    new_state, blocked = dom.step_outcome(state, robot["key"], key)
    sess.pending = PendingStep(
        episode_id=ep.id, t=ep.steps_done, n=n,
        human_action=key, human_feasible=human_keys,
        robot_action=robot["key"], robot_feasible=robot["keys"],
        robot_probs=robot["probs"], robot_blocked=bool(blocked),
        estimate=[float(x) for x in belief.estimate],
        state_after=dom.state_to_dict(new_state),
        client_time_action=client_time(payload),
        server_time_action=utcnow().isoformat(),
    ).to_json()
    sess.page_kind = "feedback"


def _action_form(fields: Mapping[str, str], context: Mapping[str, Any]) -> dict:
    action = required_choice(fields, "action", "Please choose your next action.")
    return with_client_time({"action": action}, fields)


def _action_bot(bot: Any, ctx: dict[str, Any]) -> dict[str, Any]:
    return {"action": bot.action(ctx), "client_time": BOT_ACTION_TIME}


# --- feedback ------------------------------------------------------------------------------------


def _feedback_context(view: View) -> dict[str, Any]:
    p, cfg = pending_of(view.sess), view.cfg
    domain = view.episode.domain
    return {
        "domain": domain, "state_after": p.state_after,
        "before_image_url": image_url(view.sess.token, p.episode_id, p.t),
        "after_image_url": moves_image_url(view.sess.token, p.episode_id, p.t),
        "clip_url": clip_url(view.sess.token, p.episode_id, p.t + 1) if cfg.motion else None,
        "state_text_before": step_state_text(domain, view.episode.current_state),
        "state_text_after": step_state_text(domain, p.state_after),
        "human_action": action_entry(domain, p.human_action),
        "robot_action": action_entry(domain, p.robot_action),
        "robot_blocked": p.robot_blocked,
        "robot_unchosen": [action_entry(domain, k) for k in p.unchosen("robot")],
        "human_unchosen": [action_entry(domain, k) for k in p.unchosen("human")],
        "panel": panel(view, p.state_after),
        "label_unchosen": cfg.label_unchosen,
        "label_shortcuts": cfg.label_shortcuts,
        "feedback_optional": cfg.feedback_optional,
    }


_INSERT_STEP = insert(Step.__table__).returning(Step.__table__.c.id)
_INSERT_FEEDBACK = insert(ExplicitFeedback.__table__)
_INSERT_LABELS = insert(UnchosenLabel.__table__)
_INSERT_UPDATE = insert(LearnerUpdate.__table__).returning(LearnerUpdate.__table__.c.id)


def _submit_feedback(db, sess, cfg, payload):
    only_keys(payload, {"feedback", "robot_labels", "human_labels", "client_time"})
    p = pending_of(sess)
    accepted = _explicit(payload.get("feedback"), cfg.feedback_optional)
    labels = {agent: _labels(payload.get(f"{agent}_labels"), p.unchosen(agent),
                             cfg.label_unchosen, agent)
              for agent in ("robot", "human")}
    ep = keep_episode(db, db.get(Episode, p.episode_id))
    # the step's rows as plain inserts (no ORM object needs them: two unit-of-work flushes less)
    step_id = db.execute(_INSERT_STEP, dict(
        episode_id=ep.id, session_id=sess.id, t=p.t, n=p.n,
        state_before=ep.current_state, robot_feasible=p.robot_feasible,
        human_feasible=p.human_feasible, robot_action=p.robot_action,
        human_action=p.human_action, robot_probs=p.robot_probs,
        robot_blocked=p.robot_blocked, state_after=p.state_after,
        render_ref=render_ref(ep.id, p.t + 1), belief_estimate=p.estimate,
        client_time_action=p.client_time_action, client_time_feedback=client_time(payload),
        server_time_action=datetime.fromisoformat(p.server_time_action),
        server_time_feedback=utcnow(),
    )).scalar_one()
    if accepted is not None:
        db.execute(_INSERT_FEEDBACK, {"step_id": step_id, "accepted": accepted})
    rows = [{"step_id": step_id, "agent": agent, "action_key": k, "accepted": v}
            for agent, given in labels.items() for k, v in sorted(given.items())]
    if rows:  # one executemany in this order (ids as one insert each gave), no RETURNING
        db.execute(_INSERT_LABELS, rows)
    block = plan_of(db, sess)[sess.block_index]
    lcfg = beliefs.learner_config(cfg, sess, block)
    update_id = db.execute(_INSERT_UPDATE, dict(
        session_id=sess.id, step_id=step_id, block_index=sess.block_index,
        implication=lcfg.implication, status="pending", config=lcfg.to_dict())).scalar_one()
    updates.announce(db, update_id)
    ep.current_state = p.state_after
    ep.steps_done += 1
    sess.pending = None
    dom = get_domain(ep.domain)
    finished = dom.is_complete(dom.state_from_dict(ep.current_state))
    if finished or ep.steps_done >= cfg.max_steps:
        ep.status = "complete" if finished else "cutoff"
        ep.completed_at = utcnow()
        end_round(db, sess, cfg, ep)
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


def _labels(given: Any, offered: list[str], required: bool, agent: str) -> dict[str, bool]:
    """Validated labels of unchosen actions: all of them when required, none otherwise."""
    given = {} if given is None else given
    if not isinstance(given, dict):
        raise FlowError(422, f"{agent}_labels must be an object of action key → true/false",
                        say=_LABELS_SAY)
    unknown = sorted(str(k) for k in given if k not in offered)
    if not required and given:
        unknown = sorted(str(k) for k in given)
    missing = [k for k in offered if k not in given] if required else []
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


# --- round and task summaries --------------------------------------------------------------------


def _round_summary(view: View, ep: Episode) -> dict[str, Any]:
    return task_panel.round_summary(
        get_domain(ep.domain), ep.current_state, number=ep.episode_index + 1,
        steps=ep.steps_done, cut_off=ep.status == "cutoff", max_steps=view.cfg.max_steps)


def _round_done_context(view: View) -> dict[str, Any]:
    ep = view.episode
    return {"domain": ep.domain, "round": _round_summary(view, ep),
            "panel": panel(view, ep.current_state)}


def _task_done_context(view: View) -> dict[str, Any]:
    ctx = _round_done_context(view)  # first: the episode in hand, before a read begins anew
    episodes = view.db.scalars(select(Episode).where(
        Episode.session_id == view.sess.id, Episode.block_index == view.sess.block_index)
        .order_by(Episode.episode_index)).all()
    ctx["rounds"] = [_round_summary(view, ep) for ep in episodes]
    ctx["last_task"] = view.sess.block_index + 1 >= len(view.plan)
    return ctx


def _submit_round_done(db, sess, cfg, payload):
    only_keys(payload, set())
    option = current_episode(db, sess).true_option
    sess.episode_index += 1
    start_episode(db, sess, cfg, option=option)


def _submit_task_done(db, sess, cfg, payload):
    only_keys(payload, set())
    enter_block(db, sess, cfg, sess.block_index + 1)


# the two pages of a step (the lab's console records both: app.lab)
ACTION = PageKind("action", "action.html", _action_context, "step", submit=_submit_action,
                  form=_action_form, bot=_action_bot, before_submit=await_previous_update,
                  makes_clip=True, in_lab_by_operator=True)
FEEDBACK = PageKind("feedback", "feedback.html", _feedback_context, "step",
                    submit=_submit_feedback, form=parse_feedback,
                    bot=lambda bot, ctx: bot.feedback(ctx), in_lab_by_operator=True)

KINDS = (
    PageKind("preference", "preference.html", _preference_context, "task",
             submit=_submit_preference, form=_preference_form, bot=_preference_bot),
    ACTION,
    FEEDBACK,
    PageKind("round_done", "summary.html", _round_done_context, "round_over",
             submit=_submit_round_done, form=no_fields),
    PageKind("task_done", "summary.html", _task_done_context, "round_over",
             submit=_submit_task_done, form=no_fields),
)
