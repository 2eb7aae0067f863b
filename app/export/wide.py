"""``participants_wide``: one row per session, like oTree's "all apps wide" table.

The session's own fields, then one group of columns per block (``block1.condition``, ...), the
quiz summary and one column per survey question (``demographics.age``, ``post_study.comments``).
Its columns depend on the study (its questions and number of blocks), so they are computed from
the export's own ``questions`` and ``episodes`` tables; the long tables remain the source of
truth and the dashboard's Data page shows the same rows.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterator
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.db import models as m
from app.export.answers import QUIZ, questions_rows
from app.export.columns import Col
from app.export.long import SESSIONS, episodes_rows, quiz_rows, sessions_rows, surveys_rows
from app.learning.metrics import l2_error

SESSION_FIELDS = ("session_id", "participant_id", "participant_label", "study_id",
                  "study_version_id", "status", "completion_code", "cell", "conditions",
                  "task_order", "started_at", "completed_at", "excluded", "exclusion_reason")

FIXED = [
    Col("minutes", "minutes from session start to completion (to last activity if not completed)",
        kind="float", unit="min"),
    Col("steps", "joint steps taken in the task blocks (practice excluded)", kind="int",
        unit="steps"),
    Col("quiz.attempts", "comprehension-check answers given (wrong ones repeat the item)",
        kind="int"),
    Col("quiz.wrong", "wrong comprehension-check answers", kind="int"),
]

BLOCK = [  # (suffix, meaning, kind, unit)
    ("domain", "task domain of the block", "str", ""),
    ("condition", "condition name of the block", "str", ""),
    ("implication", "implication model the robot learned with", "str", ""),
    ("practice", "practice block (Study B)", "bool", ""),
    ("true_option", "preference option the participant chose (A-F in the paper's domains)", "str",
     ""),
    ("episodes", "episodes played", "int", ""),
    ("steps", "joint steps taken", "int", "steps"),
    ("feedback", "explicit feedback given (accept or reject)", "int", ""),
    ("accepted", "robot actions accepted", "int", ""),
    ("final_l2", "‖ŵ − w_true‖ after the block's last belief update", "float", "L2 error"),
]


def _session_cols() -> list[Col]:
    by_name = {c.name: c for c in SESSIONS}
    return [by_name[n] for n in SESSION_FIELDS]


def block_count(episodes: list[dict[str, Any]]) -> int:
    """Number of blocks any exported session has (block columns 1..n)."""
    return 1 + max((int(e["block_index"]) for e in episodes), default=-1)


_SPEC = ("wording", "type", "choices", "required", "min", "max")  # what makes two questions one


def answer_columns(questions: list[dict[str, Any]]) -> list[Col]:
    """One column per (survey, question) over the study versions, first version first; a
    question that differs between versions (a 1–7 scale made 1–8) gets one column per form,
    ``post_study.rating.v2`` for the form first asked in study version 2 (issue 21)."""
    forms: dict[str, dict[str, list[dict[str, Any]]]] = {}  # name -> spec -> its questions
    for q in questions:
        if q["survey"] == QUIZ:
            continue
        spec = json.dumps({k: q.get(k) for k in _SPEC}, sort_keys=True)
        forms.setdefault(f"{q['survey']}.{q['question']}", {}).setdefault(spec, []).append(q)
    cols = []
    for name, by_spec in forms.items():
        for same in by_spec.values():
            versions = [q["study_version_id"] for q in same]
            label = "study version" + ("s " if len(versions) > 1 else " ")
            cols.append(Col(
                f"{name}.v{versions[0]}" if len(by_spec) > 1 else name,
                f"answer to: {same[0]['wording']} ({label}{', '.join(map(str, versions))})",
                kind="float" if same[0]["type"] == "number" else "str",
                question={**same[0], "versions": versions}))
    return cols


def _number(text: Any) -> float | None:
    """A number question's answer (stored as submitted text) as a number; None when blank."""
    try:
        return None if text in (None, "") else float(text)
    except (TypeError, ValueError):
        return None


def _answer_column(cols: list[Col]) -> dict[tuple[str, int], str]:
    """(survey.question, study version id) -> the wide column holding that version's answer."""
    return {(f"{c.question['survey']}.{c.question['question']}", v): c.name
            for c in cols if c.question for v in c.question["versions"]}


def columns(questions: list[dict[str, Any]], episodes: list[dict[str, Any]]) -> list[Col]:
    """The wide table's columns for an export with these questions and episodes."""
    blocks = [Col(f"block{b + 1}.{suffix}", f"{meaning} (block {b + 1})", kind=kind, unit=unit)
              for b in range(block_count(episodes)) for suffix, meaning, kind, unit in BLOCK]
    return _session_cols() + FIXED + blocks + answer_columns(questions)


def columns_for(db: Session, ids: list[int]) -> list[Col]:
    """`columns` of the sessions `ids` (what an export of them holds)."""
    return columns(list(questions_rows(db, ids)), list(episodes_rows(db, ids)))


def rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One row per session, columns as `columns` gives them for the same sessions."""
    episodes = list(episodes_rows(db, ids))
    cols = columns(list(questions_rows(db, ids)), episodes)
    blocks = _blocks(db, ids, episodes)
    answers: dict[int, dict[str, str]] = defaultdict(dict)
    for a in surveys_rows(db, ids):
        answers[a["session_id"]][f"{a['survey']}.{a['question']}"] = a["value"]
    quiz: dict[int, list[bool]] = defaultdict(list)
    for q in quiz_rows(db, ids):
        quiz[q["session_id"]].append(bool(q["correct"]))
    where = _answer_column(cols)
    numbers = [c for c in cols if c.question and c.kind == "float"]
    for s in sessions_rows(db, ids):
        sid = s["session_id"]
        end = s["completed_at"] or s["last_activity"]
        row = {n: s[n] for n in SESSION_FIELDS}
        row |= {"minutes": (end - s["started_at"]).total_seconds() / 60.0,
                "steps": sum(b["steps"] for b in blocks[sid].values() if not b["practice"]),
                "quiz.attempts": len(quiz[sid]), "quiz.wrong": quiz[sid].count(False)}
        for b, values in blocks[sid].items():
            row |= {f"block{b + 1}.{k}": v for k, v in values.items()}
        version = s["study_version_id"]
        row |= {where.get((key, version), key): value for key, value in answers[sid].items()}
        row |= {c.name: _number(row.get(c.name)) for c in numbers}
        yield {c.name: row.get(c.name) for c in cols}


def _blocks(db: Session, ids: list[int], episodes: list[dict[str, Any]]
            ) -> dict[int, dict[int, dict[str, Any]]]:
    """Per session, per block: the BLOCK values."""
    feedback = dict(db.execute(
        select(m.Step.episode_id, func.count(m.ExplicitFeedback.id))
        .join(m.ExplicitFeedback, m.ExplicitFeedback.step_id == m.Step.id)
        .where(m.Step.session_id.in_(ids)).group_by(m.Step.episode_id)).all())
    accepted = dict(db.execute(
        select(m.Step.episode_id, func.count(m.ExplicitFeedback.id))
        .join(m.ExplicitFeedback, m.ExplicitFeedback.step_id == m.Step.id)
        .where(m.Step.session_id.in_(ids), m.ExplicitFeedback.accepted.is_(True))
        .group_by(m.Step.episode_id)).all())
    last = {}  # (session, block) -> estimate of the newest "after" snapshot
    for sid, block, estimate in db.execute(
            select(m.BeliefSnapshot.session_id, m.BeliefSnapshot.block_index,
                   m.BeliefSnapshot.estimate)
            .where(m.BeliefSnapshot.session_id.in_(ids), m.BeliefSnapshot.phase == "after")
            .order_by(m.BeliefSnapshot.id)):
        last[(sid, block)] = estimate
    out: dict[int, dict[int, dict[str, Any]]] = defaultdict(dict)
    for e in episodes:
        sid, b = e["session_id"], e["block_index"]
        block = out[sid].setdefault(b, {
            "domain": e["domain"], "condition": e["condition"], "implication": e["implication"],
            "practice": e["practice"], "true_option": e["true_option"], "episodes": 0,
            "steps": 0, "feedback": 0, "accepted": 0, "final_l2": None})
        block["episodes"] += 1
        block["steps"] += int(e["steps_done"] or 0)
        block["feedback"] += int(feedback.get(e["episode_id"], 0))
        block["accepted"] += int(accepted.get(e["episode_id"], 0))
        estimate = last.get((sid, b))
        if estimate is not None and e["true_weights"]:
            block["final_l2"] = float(l2_error(np.asarray(estimate, float),
                                               np.asarray(e["true_weights"], float)))
    return out

