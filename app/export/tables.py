"""The catalog of every export table: names, columns, rows and what each holds, read in order.

The long tables are app.export.long's, the study files and questions app.export.answers', the
wide table app.export.wide's; an identified export adds the recruitment ids and payments
(app.export.identified). `stream` yields the tables one by one, each rows consumed before the next.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from functools import partial
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import models as m
from app.db.admin_models import SessionExclusion
from app.export import answers, wide
from app.export.columns import Col, Described
from app.export.features import FEATURES, features_rows
from app.export.identified import IDENTIFIED_TABLES
from app.export.lab import LAB_COMMANDS, LAB_PRESSES, lab_commands_rows, lab_presses_rows
from app.export.long import (
    ACTIONS,
    BELIEFS,
    CHOICES,
    DERIVED,
    DERIVED_HISTORY,
    DERIVED_MODES,
    EPISODES,
    EVENTS,
    FEEDBACK,
    LABELS,
    QUESTIONS,
    QUIZ,
    SESSIONS,
    STEPS,
    STUDY_VERSIONS,
    SURVEYS,
    TIMINGS,
    UPDATES,
    actions_rows,
    beliefs_rows,
    choices_rows,
    derived_history_rows,
    derived_rows,
    episodes_rows,
    events_rows,
    feedback_rows,
    labels_rows,
    quiz_rows,
    sessions_rows,
    steps_rows,
    surveys_rows,
    timings_rows,
    updates_rows,
)
from app.export.options import OPTIONS, options_rows
from app.export.rows import Rows


def session_ids(db: Session, study_id: str, exclude_excluded: bool = False) -> list[int]:
    """The study's sessions in id order (without the excluded ones on request)."""
    query = (
        select(m.StudySession.id)
        .join(m.StudyVersion, m.StudyVersion.id == m.StudySession.study_version_id)
        .where(m.StudyVersion.study_id == study_id)
    )
    if exclude_excluded:
        excluded = select(SessionExclusion.session_id)
        query = query.where(m.StudySession.id.not_in(excluded))
    return list(db.scalars(query.order_by(m.StudySession.id)))


TABLES: dict[str, tuple[list[Col], Rows, str]] = {
    "sessions": (SESSIONS, sessions_rows, "one row per session"),
    "episodes": (EPISODES, episodes_rows, "one row per episode"),
    "steps": (STEPS, steps_rows, "one row per joint step"),
    "actions_offered": (ACTIONS, actions_rows, "every feasible action of each agent per step"),
    "choices": (CHOICES, choices_rows, "the two chosen actions per step"),
    "explicit_feedback": (FEEDBACK, feedback_rows, "accept/reject of the robot's action"),
    "labels": (LABELS, labels_rows, "participant labels of unchosen actions"),
    "derived_labels": (DERIVED, derived_rows,
                       "the implication model's final label of every unchosen action, one row "
                       "each (as of its block's last update): the table to analyse; every "
                       "earlier revision is in derived_label_history"),
    "derived_label_history": (DERIVED_HISTORY, derived_history_rows,
                              "every revision of the derived labels, per update (IMPLIED "
                              "relabels past steps as it learns): for how labels changed, not "
                              "for the final labels (use derived_labels)"),
    "updates": (UPDATES, updates_rows, "learner updates"),
    "belief_snapshots": (BELIEFS, beliefs_rows, "PIE beliefs before/after each update"),
    "surveys": (SURVEYS, surveys_rows, "demographic, post-study and comparison answers"),
    "timings": (TIMINGS, timings_rows, "client and server time per decision"),
    "quiz_attempts": (QUIZ, quiz_rows, "comprehension-check answers after the instructions"),
    "events": (EVENTS, events_rows, "append-only session event log"),
    "lab_commands": (LAB_COMMANDS, lab_commands_rows,
                     "lab mode: robot commands (the outbox) and their outcomes"),
    "lab_presses": (LAB_PRESSES, lab_presses_rows,
                    "lab mode: every feedback button press and the step it judged"),
    "features": (FEATURES, features_rows,
                 "the feature names of the weight vectors, in vector order, per domain"),
    "study_versions": (STUDY_VERSIONS, answers.versions_rows,
                       "the study files (config versions) the sessions ran"),
    "questions": (QUESTIONS, answers.questions_rows,
                  "every question's wording and choices per config version"),
    "options": (OPTIONS, options_rows,
                "the words participants saw for every preference option (per config version "
                "and task) and every action key the steps offered"),
    # participants_wide's full column list depends on the study: see `columns`
    "participants_wide": (wide.FIXED, wide.rows, "one row per session (participant), wide: "
                          "session fields, per-block summaries and every survey answer"),
}


def columns(name: str, data: dict[str, list[dict]] | None = None, db: Session | None = None,
            ids: list[int] | None = None) -> list[Col]:
    """The columns of table `name`: the wide table's depend on the study, so they come from
    the export's `questions` and `episodes` tables (`data`) or from the database (`db`, `ids`)."""
    if name != "participants_wide":
        return TABLES[name][0] if name in TABLES else IDENTIFIED_TABLES[name][0]
    if db is not None:
        return wide.columns_for(db, ids or [])
    return wide.columns((data or {}).get("questions", []), (data or {}).get("episodes", []))


def stream(db: Session, study_id: str, exclude_excluded: bool = False, derived: str = "final",
           names: Iterable[str] | None = None, identified: bool = False,
           ) -> Iterator[tuple[str, Iterator[dict[str, Any]]]]:
    """(name, rows) of every table of one study, in order; consume each rows before the next.

    Excluded sessions are flagged, or left out on request; `derived` is "final" or "all" (see
    `derived_history_rows`). Read inside one snapshot transaction (`app.db.engine.snapshot`).
    """
    if derived not in DERIVED_MODES:
        raise ValueError(f"unknown derived mode {derived!r}; valid: {', '.join(DERIVED_MODES)}")
    ids = session_ids(db, study_id, exclude_excluded)
    wanted = set(TABLES if names is None else names)
    for name, (_, rows, _) in TABLES.items():
        if name not in wanted:
            continue
        if name == "participants_wide":  # its columns are known before its rows
            yield name, Described(wide.columns_for(db, ids), rows(db, ids))
            continue
        history = rows is derived_history_rows
        yield name, (partial(rows, which=derived) if history else rows)(db, ids)
    if identified:  # recruitment ids and payments (app.export.identified)
        for name, (_, rows, _) in IDENTIFIED_TABLES.items():
            yield name, rows(db, ids)


def build(db: Session, study_id: str, exclude_excluded: bool = False,
          derived: str = "final", names: Iterable[str] | None = None,
          identified: bool = False) -> dict[str, list[dict]]:
    """The tables (default: every one) of one study in memory; see `stream`."""
    return {name: list(rows) for name, rows in
            stream(db, study_id, exclude_excluded, derived, names, identified)}


def describe(name: str) -> str:
    """What table `name` holds, in a few words (de-identified or identified table)."""
    return (TABLES.get(name) or IDENTIFIED_TABLES[name])[2]
