"""The identified part of an export: recruitment ids joined to sessions, and the payments table.

The default export is de-identified: participants appear only by their opaque participant id.
``implied export --identified`` (and the admins' dashboard choice) adds these two tables, which
name people (PROLIFIC_PID) and what they are paid, and the lists Prolific's bulk tools take
(approve, review, bonus); handle them as personal data. Bots are not in the payments.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import models as m
from app.db.admin_models import SessionExclusion
from app.db.base import as_utc, utcnow
from app.export.columns import UTC, Col
from app.export.rows import Rows, plain
from app.study.assignment import BOT_LABEL
from app.study.config import StudyConfig
from app.study.sessions import study_config
from app.study.status import session_status

RECRUITMENT = [
    Col("session_id", "stable id of the session", "sessions.id"),
    Col("participant_id", "opaque participant id (the de-identified export's only id)",
        "sessions.participant_id"),
    Col("PROLIFIC_PID", "Prolific participant id", kind="str"),
    Col("STUDY_ID", "Prolific study id of the link", kind="str"),
    Col("SESSION_ID", "Prolific session id of the link", kind="str"),
    Col("label", "generic participant label given at start", "participants.label"),
    Col("status", "active | completed | screened_out | abandoned", kind="str"),
    Col("completion_code", "code shown at the end (completion or screen-out)",
        "sessions.completion_code"),
]

PAYMENTS = [
    Col("PROLIFIC_PID", "Prolific participant id", kind="str"),
    Col("session_id", "stable id of the session", "sessions.id"),
    Col("status", "active | completed | screened_out | abandoned", kind="str"),
    Col("completion_code", "code the participant was shown", "sessions.completion_code"),
    Col("excluded", "marked excluded from the analysis by an experimenter", kind="bool"),
    Col("exclusion_reason", "test | bot | inattentive | other (empty: not excluded)", kind="str"),
    Col("exclusion_note", "the experimenter's free-text reason", kind="str"),
    Col("decision", "approve (completed, not excluded) | review (completed but excluded: approve "
        "or reject by Prolific's rules) | screened_out (returned with the screen-out code) | "
        "not_completed (abandoned) | in_progress (active)", kind="str"),
    Col("started_at", "session start", "sessions.started_at", UTC),
    Col("finished_at", "completion / screen-out time, else last activity", unit=UTC,
        kind="datetime"),
    Col("minutes", "minutes from start to finish (or to the last activity)", unit="min",
        kind="float"),
    Col("bonus", "bonus by the study file's [prolific.bonus] rule: completed and not excluded "
        "sessions (excluded: 0 until reviewed)", kind="float"),
    Col("currency", "currency of the bonus", kind="str"),
]


def status_of(sess: m.StudySession, now: datetime, reservation_minutes: float) -> str:
    """The stored status, with an active session idle past its study's reservation window as
    abandoned (the dashboard's rule)."""
    return session_status(sess.status, (now - as_utc(sess.last_activity)).total_seconds(),
                          60.0 * reservation_minutes)


def minutes(sess: m.StudySession) -> float:
    """Time spent: start to completion, else start to the last activity."""
    end = sess.completed_at or sess.last_activity
    return round((as_utc(end) - as_utc(sess.started_at)).total_seconds() / 60, 2)


def bonus(cfg: StudyConfig | None, status: str, spent: float) -> float | None:
    """The [prolific.bonus] rule: fixed + per_minute beyond after_minutes, capped (completed)."""
    rule = cfg.prolific.bonus if cfg is not None and cfg.prolific is not None else None
    if rule is None:
        return None
    if status != "completed":
        return 0.0
    amount = rule.fixed + rule.per_minute * max(0.0, spent - rule.after_minutes)
    return round(min(amount, rule.max) if rule.max is not None else amount, 2)


def decision(status: str, excluded: bool) -> str:
    """What to do with the Prolific submission of a session (the payments table's rule)."""
    if status == "completed":
        return "review" if excluded else "approve"
    return {"screened_out": "screened_out", "active": "in_progress"}.get(status, "not_completed")


def _sessions(db: Session, ids: list[int]):
    ids_by_participant: dict[str, dict[str, str]] = {}
    query = (select(m.StudySession, m.Participant, m.StudyVersion)
             .join(m.Participant, m.Participant.id == m.StudySession.participant_id)
             .join(m.StudyVersion, m.StudyVersion.id == m.StudySession.study_version_id)
             .where(m.StudySession.id.in_(ids)).order_by(m.StudySession.id))
    rows = list(db.execute(query))
    people = {p.id for _, p, _ in rows}
    for r in db.scalars(select(m.RecruitmentId).where(m.RecruitmentId.participant_id.in_(people))):
        ids_by_participant.setdefault(r.participant_id, {})[r.name] = r.value
    for s, p, v in rows:
        yield s, p, study_config(v), ids_by_participant.get(p.id, {})


def recruitment_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One row per session: its recruitment ids, label, status and code."""
    now = utcnow()
    for s, p, cfg, rec in _sessions(db, ids):
        yield {"session_id": s.id, "participant_id": p.id,
               "PROLIFIC_PID": rec.get("PROLIFIC_PID"), "STUDY_ID": rec.get("STUDY_ID"),
               "SESSION_ID": rec.get("SESSION_ID"), "label": p.label,
               "status": status_of(s, now, cfg.reservation_minutes),
               "completion_code": s.completion_code}


def payments_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One row per session but the bots' (label ``bot:…``): who (PID), status, code, the
    exclusion, what to do with the submission, minutes and the rule's bonus (excluded: 0)."""
    now = utcnow()
    exclusions = {x.session_id: x for x in db.scalars(
        select(SessionExclusion).where(SessionExclusion.session_id.in_(ids)))}
    for s, p, cfg, rec in _sessions(db, ids):
        if p.label and p.label.startswith(BOT_LABEL):
            continue  # no one to pay
        status, spent, x = status_of(s, now, cfg.reservation_minutes), minutes(s), \
            exclusions.get(s.id)
        rule = cfg.prolific.bonus if cfg.prolific is not None else None
        due = bonus(cfg, status, spent)
        yield {"PROLIFIC_PID": rec.get("PROLIFIC_PID"), "session_id": s.id, "status": status,
               "completion_code": s.completion_code, "excluded": x is not None,
               "exclusion_reason": x.reason if x else None, "exclusion_note": x.note if x else None,
               "decision": decision(status, x is not None), "started_at": plain(s.started_at),
               "finished_at": plain(s.completed_at or s.last_activity), "minutes": spent,
               "bonus": 0.0 if x is not None and due is not None else due,
               "currency": rule.currency if rule else None}


# Prolific's bulk tools (submissions page): "Bulk approve" takes participant ids one per line,
# "Bulk bonus payment" lines of ``participant_id,amount``; rejections are made one by one with a
# reason, so the excluded are listed for review.
LISTS = {"prolific-approve.txt": "approve", "prolific-review.txt": "review",
         "prolific-bonus.csv": "bonus"}


def prolific_lists(rows: Iterable[dict[str, Any]]) -> dict[str, str]:
    """The approve, review and bonus lists of payments rows, as Prolific's bulk tools take them
    (sessions without a PROLIFIC_PID are not in them)."""
    rows = [r for r in rows if r["PROLIFIC_PID"]]
    approve = [r["PROLIFIC_PID"] for r in rows if r["decision"] == "approve"]
    review = [r["PROLIFIC_PID"] for r in rows if r["decision"] == "review"]
    bonus_lines = [f"{r['PROLIFIC_PID']},{r['bonus']:.2f}" for r in rows
                   if r["decision"] == "approve" and r["bonus"]]
    return {name: "".join(f"{line}\n" for line in lines) for name, lines in
            zip(LISTS, (approve, review, bonus_lines), strict=True)}


def write_lists(db: Session, ids: list[int], out: Path) -> list[str]:
    """Write `prolific_lists` into an export folder; returns the file names."""
    for name, text in prolific_lists(payments_rows(db, ids)).items():
        (out / name).write_text(text)
    return list(LISTS)


IDENTIFIED_TABLES: dict[str, tuple[list[Col], Rows, str]] = {
    "recruitment": (RECRUITMENT, recruitment_rows,
                    "recruitment ids per session (identified export only)"),
    "payments": (PAYMENTS, payments_rows,
                 "who to approve and pay: one row per session (identified export only)"),
}
