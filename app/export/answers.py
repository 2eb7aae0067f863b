"""What participants were asked and answered: study file text, question wording, quiz attempts.

The question rows come from the stored config of every study version the exported sessions ran
(`study_versions.config`), so an answer in `surveys` joins its wording and choices on
(study_version_id, survey, question). The comprehension quiz's items (issue 11) have no names,
so they are ``q1``, ``q2``, ... for items 0, 1, ...; its attempts are `tables.quiz_rows`.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import models as m
from app.db.base import as_utc
from app.export.long import quiz_rows

SURVEYS = ("demographics", "post_study", "comparison")  # StudyConfig fields of FieldSpec lists
QUIZ = "quiz"  # StudyConfig field of the comprehension-check items


def versions(db: Session, ids: list[int]) -> list[m.StudyVersion]:
    """The study versions the sessions `ids` ran, oldest first."""
    used = select(m.StudySession.study_version_id).where(m.StudySession.id.in_(ids))
    return list(db.scalars(select(m.StudyVersion).where(m.StudyVersion.id.in_(used))
                          .order_by(m.StudyVersion.id)))


def question_specs(config: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """Every question of one stored config: surveys in page order, then the quiz items."""
    for survey in SURVEYS:
        for i, f in enumerate(config.get(survey) or []):
            yield {"survey": survey, "position": i + 1, "question": f["name"],
                   "wording": f["label"], "type": f["type"], "choices": f.get("choices"),
                   "required": bool(f.get("required", True)), "min": f.get("min"),
                   "max": f.get("max"), "correct": None}
    for i, item in enumerate(config.get(QUIZ) or []):
        yield {"survey": QUIZ, "position": i + 1, "question": f"q{i + 1}",
               "wording": item["question"], "type": "select", "choices": item["choices"],
               "required": True, "min": None, "max": None, "correct": item["correct"]}


def questions_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One row per question per study version: wording, type, choices, bounds."""
    for v in versions(db, ids):
        for q in question_specs(v.config):
            yield {"study_version_id": v.id, **q}


def versions_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One row per study version the sessions ran, with the study file's text."""
    for v in versions(db, ids):
        yield {"study_version_id": v.id, "study_id": v.study_id, "content_hash": v.content_hash,
               "created_at": as_utc(v.created_at), "source": v.source}


def session_answers(db: Session, session_id: int, config: dict[str, Any]) -> dict[str, Any]:
    """One session's answers with each question's wording, for the dashboard.

    ``surveys[survey]`` lists (question, wording, answer, free_text) in page order, answers
    to questions the config no longer has last; ``quiz`` lists the attempts (quiz_attempts).
    """
    given: dict[str, dict[str, str]] = {s: {} for s in SURVEYS}
    for d in db.scalars(select(m.Demographic).where(m.Demographic.session_id == session_id)
                        .order_by(m.Demographic.id)):
        given["demographics"][d.field] = d.value
    for a in db.scalars(select(m.SurveyAnswer).where(m.SurveyAnswer.session_id == session_id)
                        .order_by(m.SurveyAnswer.id)):
        given.setdefault(a.survey, {})[a.question] = a.value
    specs = [q for q in question_specs(config) if q["survey"] != QUIZ]
    surveys: dict[str, list[dict[str, Any]]] = {}
    for survey, answers in given.items():
        asked = [q for q in specs if q["survey"] == survey]
        rows = [{"question": q["question"], "wording": q["wording"],
                 "answer": answers.get(q["question"]), "free_text": q["type"] == "text"}
                for q in asked]
        known = {q["question"] for q in asked}
        rows += [{"question": k, "wording": "", "answer": v, "free_text": True}
                 for k, v in answers.items() if k not in known]
        if rows:
            surveys[survey] = rows
    return {"surveys": surveys, "quiz": list(quiz_rows(db, [session_id]))}
