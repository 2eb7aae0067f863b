"""The intros and surveys: instructions, the comprehension quiz, the practice and condition
intros, and the final comparison and post-study surveys."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.models import Event, StudySession, SurveyAnswer
from app.domains import get_domain, get_plugin
from app.study import completion
from app.study.errors import FlowError
from app.study.forms import no_fields, required_choice, survey_form
from app.study.kinds import PageKind
from app.study.pages.entry import fields, survey_bot
from app.study.refs import reach_image_url
from app.study.sessions import View
from app.study.task_panel import option_label
from app.study.transitions import after_intro, enter_block, reused_option, start_episode
from app.study.validation import answers, only_keys
from app.study.wording import reach_text


def _instructions_context(view: View) -> dict[str, Any]:
    return {"title": view.cfg.instructions_title, "text": view.cfg.instructions_text,
            "reach_pictures": reach_pictures(view)}


def reach_pictures(view: View) -> list[dict[str, str]]:
    """One who-reaches-what picture per task domain whose scene says who reaches which place
    (issue 23: judging a hand-off depends on it), with its words for the alt text."""
    pictures, seen = [], set()
    for k, task in enumerate(view.cfg.tasks):
        reach = getattr(get_plugin(task.domain).scene, "REACH", None) if task.domain not in seen \
            else None
        seen.add(task.domain)
        if reach:
            pictures.append({"url": reach_image_url(view.sess.token, k), "domain": task.domain,
                             "title": task.title, "text": reach_text(task.domain, reach)})
    return pictures


def _submit_instructions(db, sess, cfg, payload):
    only_keys(payload, set())
    if cfg.quiz:
        sess.page_kind = "quiz"
    else:
        enter_block(db, sess, cfg, 0)


def quiz_attempts(db: Session, sess: StudySession) -> list[dict[str, Any]]:
    """The session's comprehension-check answers so far, oldest first (stored as events)."""
    return [dict(d) for d in db.scalars(select(Event.data).where(
        Event.session_id == sess.id, Event.kind == "quiz").order_by(Event.id))]


def _quiz_context(view: View) -> dict[str, Any]:
    attempts = quiz_attempts(view.db, view.sess)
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


def _submit_quiz(db, sess, cfg, payload):
    """One comprehension-check answer: stored; a right one moves on, a wrong one explains."""
    only_keys(payload, {"answer"})
    index = sum(1 for a in quiz_attempts(db, sess) if a["correct"])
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
        enter_block(db, sess, cfg, 0)


def _quiz_form(fields: Mapping[str, str], context: Mapping[str, Any]) -> dict:
    return {"answer": required_choice(fields, "answer", "Please choose an answer.")}


def _practice_context(view: View) -> dict[str, Any]:
    return {"title": view.cfg.practice.title, "text": view.cfg.practice.text}


def _submit_practice_intro(db, sess, cfg, payload):
    only_keys(payload, set())
    start_episode(db, sess, cfg, option=None)


def _condition_context(view: View) -> dict[str, Any]:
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
        option = reused_option(view.db, view.sess, block)
        context["reused_preference"] = {
            "key": option, "label": option_label(option),
            "text": get_domain(block["domain"]).preference_descriptions[option]}
    return context


def _submit_condition_intro(db, sess, cfg, payload):
    only_keys(payload, set())
    after_intro(db, sess, cfg)


def _survey_context(name: str):
    def build(view: View) -> dict[str, Any]:
        context: dict[str, Any] = {"fields": fields(getattr(view.cfg, name))}
        if name == "comparison":  # what "Method 1" / "Method 2" were (issue 23)
            context["methods"] = methods(view.plan)
            context["after_practice"] = any(b["practice"] for b in view.plan)
        return context

    return build


def _submit_survey(db, sess, cfg, payload):
    survey = sess.page_kind
    given = answers(getattr(cfg, survey), payload)
    db.add_all(SurveyAnswer(session_id=sess.id, survey=survey, question=k, value=v)
               for k, v in given.items())
    if survey == "comparison" and cfg.post_study:
        sess.page_kind = "post_study"
    else:
        completion.complete(db, sess, cfg)


def methods(plan: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per method in the order experienced: its number, its rounds and the first one's number."""
    out: dict[int, dict[str, Any]] = {}
    done = 0
    for block in plan:
        if block["practice"]:
            continue
        n = block.get("condition_number") or 0
        rounds = len(block["initial_states"])
        entry = out.setdefault(n, {"number": n, "rounds": 0, "first": done + 1})
        entry["rounds"] += rounds
        done += rounds
    return [out[n] for n in sorted(out)]


def _survey(name: str) -> PageKind:
    return PageKind(name, "survey.html", _survey_context(name), "after", submit=_submit_survey,
                    form=survey_form, bot=survey_bot)


KINDS = (
    PageKind("instructions", "instructions.html", _instructions_context, "before",
             submit=_submit_instructions, form=no_fields),
    PageKind("quiz", "quiz.html", _quiz_context, "before", submit=_submit_quiz, form=_quiz_form,
             bot=lambda bot, ctx: {"answer": bot.quiz(ctx)}),
    PageKind("practice_intro", "instructions.html", _practice_context, "intro",
             submit=_submit_practice_intro, form=no_fields),
    PageKind("condition_intro", "instructions.html", _condition_context, "intro",
             submit=_submit_condition_intro, form=no_fields),
    _survey("comparison"),
    _survey("post_study"),
)
