"""Session starts in batches: one transaction and a few multi-row inserts for many starts.

At a study's launch hundreds of starts arrive within a second. One start is a handful of short
statements; as a transaction each, the starts would queue one by one for SQLite's write lock (and
on both databases each pay its own BEGIN/COMMIT and statement overheads; docs/server.md, "Why the
code is shaped so"). `start_many` makes the starts that are waiting
at the same moment in one transaction (a group commit, app.web.start_queue collects them), with
one INSERT per table for all of them (on PostgreSQL one statement for all tables). Each start's
outcome is its own: a refused start (unknown study, wrong STUDY_ID) is returned as its FlowError
and the others go on.

A recruit (study, PROLIFIC_PID) gets one session however often and however concurrently the
study link is opened; on PostgreSQL an advisory lock per recruit (taken in key order: no deadlock
between batches of two processes) serialises starts of the same recruit across transactions.

A PROLIFIC_PID is no secret (participants reuse it across labs; experimenters and logs see it),
so it never hands out a session by itself (issue 20, docs/participant_flow.md "Resuming"): the
earlier session resumes for the browser that holds its token (the resume cookie) or, while it is
unfinished, for a start carrying the same Prolific SESSION_ID as the start that made it (two
starts of one recruit in a batch likewise). Any other start of that recruit is refused (409,
`STARTED_ELSEWHERE`): neither the token nor a completion code leaves the server.
"""

from __future__ import annotations

import functools
import hashlib
import json
import secrets
from dataclasses import dataclass
from typing import Any
from uuid import uuid4

from sqlalchemy import bindparam, select, text
from sqlalchemy.dialects import postgresql
from sqlalchemy.orm import Session, aliased

from app.db.admin_models import SessionExclusion
from app.db.base import utcnow
from app.db.models import Event, Participant, RecruitmentId, StudySession, StudyVersion
from app.study import completion, limits
from app.study.assignment import BOT_LABEL
from app.study.config import StudyConfig
from app.study.current import current_page, first_page
from app.study.errors import FlowError
from app.study.kinds import Page
from app.study.sessions import latest_config
from app.study.validation import check_recruitment


@dataclass(frozen=True)
class StartRequest:
    """One start: the study, the recruiter's ids and the optional generic label."""

    study_id: str
    recruitment: dict[str, str]
    label: str | None = None
    resume_token: str | None = None  # the browser's resume cookie of this study, if any


@dataclass(frozen=True)
class _Earlier:
    """A recruit's first session: what decides whether a start may resume it."""

    token: str
    active: bool
    session_id: str | None  # the Prolific SESSION_ID of the start that made it


STARTED_ELSEWHERE = (
    "This study was already started with this Prolific ID in another browser or on another "
    "device, so it cannot be opened here (your answers are safe). Please go back to the "
    "browser where you started it, or message the researchers through Prolific (or the "
    "contact in your invitation) if you cannot.")


def may_resume(req: StartRequest, earlier: _Earlier) -> bool:
    """The rule of the module docstring: the session's own browser, or the same SESSION_ID."""
    if req.resume_token is not None and req.resume_token == earlier.token:
        return True
    given = req.recruitment.get("SESSION_ID")
    return earlier.active and given is not None and given == earlier.session_id


Outcome = tuple[str, Page] | FlowError  # (token, first page) or the refusal


def start_many(db: Session, requests: list[StartRequest]) -> list[Outcome]:
    """Start every request in one transaction; outcomes in the order of `requests`.

    Raises (after a rollback) only on a database error, which then concerns the whole batch."""
    outcomes: list[Outcome | None] = [None] * len(requests)
    try:
        configs: dict[str, tuple[int, StudyConfig] | FlowError] = {}
        valid: list[int] = []
        for i, req in enumerate(requests):
            try:
                _check(db, req, configs)
                valid.append(i)
            except FlowError as exc:
                outcomes[i] = exc
        _lock_recruits(db, [requests[i] for i in valid])
        tokens = _earlier_tokens(db, [requests[i] for i in valid])
        new: list[tuple[int, StudySession, StudyConfig]] = []
        resumed: list[int] = []
        for i in valid:
            req = requests[i]
            key = _recruit(req)
            if key is not None and key in tokens:
                if may_resume(req, tokens[key]):
                    resumed.append(i)
                else:
                    outcomes[i] = FlowError(409, STARTED_ELSEWHERE,
                                                 {"reason": "started_elsewhere"})
                continue
            version_id, cfg = configs[req.study_id]  # type: ignore[misc]
            sess = _new_session(version_id)
            if key is not None:  # a second start of this recruit in the batch: the same rule
                tokens[key] = _Earlier(sess.token, True, req.recruitment.get("SESSION_ID"))
            new.append((i, sess, cfg))
        _insert(db, [(requests[i], sess) for i, sess, _ in new])
        for i, sess, cfg in new:
            outcomes[i] = (sess.token, first_page(db, sess, cfg))
        db.commit()
    except BaseException:
        db.rollback()
        raise
    for i in resumed:  # after the commit: a reader's transaction each (rare: links reopened)
        token = tokens[_recruit(requests[i])].token  # type: ignore[index]
        outcomes[i] = (token, current_page(db, token))
    return outcomes  # type: ignore[return-value]


def _check(db: Session, req: StartRequest,
           configs: dict[str, tuple[int, StudyConfig] | FlowError]) -> None:
    """FlowError unless `req` may start (its study's latest version is put in `configs`)."""
    check_recruitment(req.recruitment, req.label)
    if req.study_id not in configs:
        try:
            configs[req.study_id] = latest_config(db, req.study_id)
        except FlowError as exc:
            configs[req.study_id] = exc
    found = configs[req.study_id]
    if isinstance(found, FlowError):
        raise found
    limits.check_start(found[1], req.recruitment, req.label)  # 422 naming the field
    wrong_study = completion.check_study_id(found[1], req.recruitment)
    if wrong_study:
        raise FlowError(422, wrong_study, {"invalid": ["STUDY_ID"]})


def _recruit(req: StartRequest) -> tuple[str, str] | None:
    """(study, PROLIFIC_PID): the identity a reopened link resumes by (a label is none)."""
    pid = req.recruitment.get("PROLIFIC_PID")
    return (req.study_id, pid) if pid else None


def _lock_recruits(db: Session, requests: list[StartRequest]) -> None:
    """PostgreSQL: serialise only the starts of the same recruits (SQLite's write lock does)."""
    if db.get_bind().dialect.name != "postgresql":
        return
    keys = sorted({_lock_key(k) for k in map(_recruit, requests) if k is not None})
    if keys:
        db.execute(_ADVISORY, {"keys": keys})


def _lock_key(recruit: tuple[str, str]) -> int:
    digest = hashlib.sha256(f"{recruit[0]}\0{recruit[1]}".encode()).digest()
    return int.from_bytes(digest[:8], "big", signed=True)


_ADVISORY = text("SELECT count(pg_advisory_xact_lock(k)) FROM "
                 "(SELECT unnest(CAST(:keys AS bigint[])) AS k ORDER BY 1) AS ordered")


def _earlier_tokens(db: Session, requests: list[StartRequest]
                    ) -> dict[tuple[str, str], _Earlier]:
    """{(study, PID): the recruit's first session} for the recruits of `requests`."""
    by_study: dict[str, set[str]] = {}
    for recruit in filter(None, map(_recruit, requests)):
        by_study.setdefault(recruit[0], set()).add(recruit[1])
    found: dict[tuple[str, str], _Earlier] = {}
    conn = db.connection()
    for study_id, pids in by_study.items():
        rows = conn.execute(_EARLIER, {"study": study_id, "pids": sorted(pids)})
        for pid, token, status, session_id in rows:  # by id: a recruit's first session wins
            found.setdefault((study_id, pid), _Earlier(token, status == "active", session_id))
    return found


_SESSION_ID = aliased(RecruitmentId)
_EARLIER = (
    select(RecruitmentId.value, StudySession.token, StudySession.status, _SESSION_ID.value)
    .join(StudySession, StudySession.participant_id == RecruitmentId.participant_id)
    .join(StudyVersion, StudyVersion.id == StudySession.study_version_id)
    .outerjoin(_SESSION_ID, (_SESSION_ID.participant_id == RecruitmentId.participant_id)
               & (_SESSION_ID.name == "SESSION_ID"))
    .where(StudyVersion.study_id == bindparam("study"), RecruitmentId.name == "PROLIFIC_PID",
           RecruitmentId.value.in_(bindparam("pids", expanding=True)))
    .order_by(StudySession.id)
)


def _new_session(version_id: int) -> StudySession:
    """A session object (not added to the ORM session: it is inserted in bulk)."""
    now = utcnow()
    return StudySession(
        token=secrets.token_urlsafe(32), participant_id=uuid4().hex,
        study_version_id=version_id, seed=secrets.randbits(62), status="active", position=0,
        page_kind="consent", block_index=0, episode_index=0, started_at=now, last_activity=now)


def _insert(db: Session, rows: list[tuple[StartRequest, StudySession]]) -> None:
    """Participants, recruitment ids, sessions, start events (and bot exclusions) of `rows`,
    one multi-row INSERT per table (PostgreSQL: one statement); sets each session's id."""
    if not rows:
        return
    conn = db.connection()
    participants = [{"id": s.participant_id, "label": r.label, "created_at": s.started_at}
                    for r, s in rows]
    ids = [{"participant_id": s.participant_id, "name": k, "value": v}
           for r, s in rows for k, v in sorted(r.recruitment.items())]
    sessions = [_session_row(s) for _, s in rows]
    events = [{"token": s.token, "kind": "start", "position": 0,
               "data": {"study_version": s.study_version_id}, "created_at": s.started_at}
              for _, s in rows]
    if conn.dialect.name == "postgresql":
        session_ids = _insert_postgresql(conn, participants, ids, sessions, events)
    else:
        session_ids = _insert_rows(conn, participants, ids, sessions, events)
    for _, sess in rows:
        sess.id = session_ids[sess.token]
    bots = [{"session_id": s.id, "reason": "bot", "note": f"started by implied bots ({r.label})",
             "excluded_by": "implied bots", "at": s.started_at}
            for r, s in rows if r.label and r.label.startswith(BOT_LABEL)]
    if bots:
        conn.execute(_INSERT_EXCLUSION, bots)


def _insert_rows(conn: Any, participants: list[dict], ids: list[dict], sessions: list[dict],
                 events: list[dict]) -> dict[str, int]:
    """{token: session id}: the rows inserted one executemany per table (SQLite runs them in
    process, so statement count costs little there)."""
    conn.execute(_INSERT_PARTICIPANT, participants)
    if ids:
        conn.execute(_INSERT_RECRUITMENT, ids)
    result = conn.execute(_INSERT_SESSION, sessions)
    session_ids = dict(zip((s["token"] for s in sessions), result.scalars().all(), strict=True))
    conn.execute(_INSERT_EVENT, [
        {"session_id": session_ids[e["token"]], **{k: v for k, v in e.items() if k != "token"}}
        for e in events])
    return session_ids


def _insert_postgresql(conn: Any, participants: list[dict], ids: list[dict],
                       sessions: list[dict], events: list[dict]) -> dict[str, int]:
    """{token: session id}: all rows in one statement of column arrays (``unnest``).

    psycopg's executemany sends a statement per row (150 for 50 starts) and the sessions'
    multi-row VALUES is re-parsed for every batch; at a launch the batch's thread waits for the
    GIL after each of them, behind the event loop taking in the burst. One statement is one
    round trip with a fixed text that psycopg prepares once."""
    params = {**_columns("p", participants, _PARTICIPANT_COLUMNS),
              **_columns("r", ids, _RECRUITMENT_COLUMNS),
              **_columns("s", sessions, _SESSION_COLUMNS),
              **_columns("e", [{**e, "data": json.dumps(e["data"])} for e in events],
                         _EVENT_COLUMNS)}
    return {token: session_id for session_id, token in conn.execute(_insert_all_sql(), params)}


def _columns(prefix: str, rows: list[dict], columns: tuple[str, ...]) -> dict[str, list]:
    """Column arrays of `rows`, named ``<prefix>_<column>`` (the statement's parameters)."""
    return {f"{prefix}_{c}": [row[c] for row in rows] for c in columns}


@functools.cache
def _insert_all_sql() -> Any:
    """The one-statement insert of a batch: data-modifying CTEs over ``unnest`` of the column
    arrays; foreign keys are checked at the statement's end, when every row exists."""
    dialect = postgresql.dialect()

    def unnest(prefix: str, tables: tuple[Any, ...], columns: tuple[str, ...]) -> str:
        """unnest(CAST(:<prefix>_<c> AS <type of c in the first table having it>[]), ...)"""
        types = [next(t.c[c].type for t in tables if c in t.c).compile(dialect=dialect)
                 for c in columns]
        return "unnest({})".format(", ".join(
            f"CAST(:{prefix}_{c} AS {kind}[])" for c, kind in zip(columns, types, strict=True)))

    def insert(prefix: str, table: Any, columns: tuple[str, ...]) -> str:
        return (f"INSERT INTO {table.name} ({', '.join(columns)}) "
                f"SELECT * FROM {unnest(prefix, (table,), columns)}")

    participants, recruitment = Participant.__table__, RecruitmentId.__table__
    sessions, events = StudySession.__table__, Event.__table__
    data_columns = tuple(c for c in _EVENT_COLUMNS if c != "token")
    return text(
        f"WITH p AS ({insert('p', participants, _PARTICIPANT_COLUMNS)}), "
        f"r AS ({insert('r', recruitment, _RECRUITMENT_COLUMNS)}), "
        f"s AS ({insert('s', sessions, _SESSION_COLUMNS)} RETURNING id, token), "
        f"e AS (INSERT INTO {events.name} (session_id, {', '.join(data_columns)}) "
        f"SELECT s.id, {', '.join('d.' + c for c in data_columns)} "
        f"FROM s JOIN {unnest('e', (events, sessions), _EVENT_COLUMNS)} "
        f"AS d({', '.join(_EVENT_COLUMNS)}) USING (token)) "
        f"SELECT id, token FROM s")


def _session_row(sess: StudySession) -> dict[str, Any]:
    return {c: getattr(sess, c) for c in _SESSION_COLUMNS}


_SESSION_COLUMNS = ("token", "participant_id", "study_version_id", "seed", "status", "position",
                    "page_kind", "block_index", "episode_index", "started_at", "last_activity")
_PARTICIPANT_COLUMNS = ("id", "label", "created_at")
_RECRUITMENT_COLUMNS = ("participant_id", "name", "value")
_EVENT_COLUMNS = ("token", "kind", "position", "data", "created_at")  # token: to join on
_INSERT_PARTICIPANT = Participant.__table__.insert()
_INSERT_RECRUITMENT = RecruitmentId.__table__.insert()
_INSERT_SESSION = StudySession.__table__.insert().returning(
    StudySession.__table__.c.id, sort_by_parameter_order=True)
_INSERT_EVENT = Event.__table__.insert()
_INSERT_EXCLUSION = SessionExclusion.__table__.insert()
