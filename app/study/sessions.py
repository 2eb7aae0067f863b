"""Session lookups and the caches the flow reads on every request.

A session row is found by its token (``populate_existing``: never an earlier load); a study
version's validated config is cached by study id and content hash, and a version's key once per
database, because a version row is never changed or deleted. A session's plan is cached per
database once a transaction that read it has committed: an assignment row is written once (at
consent) and never changed, and the key holds the token, so a withdrawn session's id never finds
another's plan. The episodes a transaction loaded or created are kept on its `Session` (until
the next transaction begins), so the page built after a submission's commit reads none again.
"""

from __future__ import annotations

import functools
import threading
import weakref
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

from sqlalchemy import and_, bindparam, event, func, select
from sqlalchemy.orm import Session, aliased

from app.db.engine import read_only
from app.db.models import Assignment, Episode, RecruitmentId, StudySession, StudyVersion
from app.study.config import StudyConfig
from app.study.errors import FlowError

_CONFIGS: dict[tuple[str, str], StudyConfig] = {}

# {database: {version id: (study id, content hash)}}: a version row is never changed or deleted
_VERSION_KEYS: weakref.WeakKeyDictionary[Any, dict[int, tuple[str, str]]] = \
    weakref.WeakKeyDictionary()

PLAN_CACHE_SIZE = 20_000  # sessions whose plans a process keeps (a plan is ~1-3 kB)
# {database: {(session id, token): plan}}, least recently used first
_PLANS: weakref.WeakKeyDictionary[Any, OrderedDict[tuple[int, str], list[dict[str, Any]]]] = \
    weakref.WeakKeyDictionary()
_PLANS_LOCK = threading.Lock()  # request threads share `_PLANS` (a lookup and an eviction race)
_READ_PLANS = "implied_read_plans"  # Session.info: plans this transaction read (cached at commit)
_EPISODES = "implied_episodes"  # Session.info: {(session id, block, episode): this transaction's}
_BEFORE = "implied_steps_before"  # Session.info: {(session id, block, episode): earlier steps}

_LATEST = (select(StudyVersion.id, StudyVersion.content_hash)
           .where(StudyVersion.study_id == bindparam("study"))
           .order_by(StudyVersion.id.desc()).limit(1))


def study_config(version: StudyVersion) -> StudyConfig:
    """The validated config of a stored study version (cached by study id and content hash)."""
    key = (version.study_id, version.content_hash)
    config = _CONFIGS.get(key)
    if config is None:
        config = _CONFIGS[key] = StudyConfig.model_validate(version.config)
    return config


def latest_config(db: Session, study_id: str) -> tuple[int, StudyConfig]:
    """The id and config of the version new sessions start with (config from the cache)."""
    row = db.connection().execute(_LATEST, {"study": study_id}).first()
    if row is None:
        raise FlowError(404, f"unknown study {study_id!r}")
    config = _CONFIGS.get((study_id, row.content_hash))
    if config is None:
        config = study_config(db.get(StudyVersion, row.id))
    return row.id, config


def session_config(db: Session, sess: StudySession) -> StudyConfig:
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


_BY_TOKEN = (select(StudySession).where(StudySession.token == bindparam("token"))
             .execution_options(populate_existing=True))  # never trust an earlier load
_BY_TOKEN_LOCKED = _BY_TOKEN.with_for_update()


def session_by_token(db: Session, token: str, lock: bool = False) -> StudySession:
    """The session row for `token`, locked for update when asked (FlowError 404 if none)."""
    if not _token_shaped(token):
        raise FlowError(404, "unknown session")
    query = _BY_TOKEN_LOCKED if lock else _BY_TOKEN  # built once: no cache key per request
    sess = db.scalars(query, {"token": token}).first()
    if sess is None:
        raise FlowError(404, "unknown session")
    return sess


def unfinished(db: Session, study_id: str, token: str, recruitment: dict[str, str]) -> bool:
    """Whether `token` (this browser's resume cookie) names an unfinished session of the study
    that belongs to the same recruit (a different PROLIFIC_PID is a different person)."""
    if not _token_shaped(token):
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


def _token_shaped(token: Any) -> bool:
    """Whether `token` can be a session token at all (anything else is unknown unread)."""
    return isinstance(token, str) and 20 <= len(token) <= 64


_PLAN = select(Assignment.plan).where(Assignment.session_id == bindparam("session"))
_EPISODE = select(Episode).where(
    Episode.session_id == bindparam("session"), Episode.block_index == bindparam("block"),
    Episode.episode_index == bindparam("episode"))
_EARLIER = aliased(Episode)
_STEPS_BEFORE = select(func.coalesce(func.sum(_EARLIER.steps_done), 0)).where(
    _EARLIER.session_id == Episode.session_id, _EARLIER.block_index == Episode.block_index,
    _EARLIER.episode_index < Episode.episode_index).scalar_subquery()
_EPISODE_AND_BEFORE = select(Episode, _STEPS_BEFORE).where(_EPISODE.whereclause)
# a step page's submission: the session row (locked), its episode and the block's earlier steps
_LOCKED_WITH_EPISODE = (
    select(StudySession, Episode, _STEPS_BEFORE)
    .outerjoin(Episode, and_(Episode.session_id == StudySession.id,
                             Episode.block_index == StudySession.block_index,
                             Episode.episode_index == StudySession.episode_index))
    .where(StudySession.token == bindparam("token"))
    .with_for_update(of=StudySession)  # PostgreSQL: the session row only (SQLite: IMMEDIATE)
    .execution_options(populate_existing=True))


def plan_of(db: Session, sess: StudySession) -> list[dict[str, Any]]:
    """The session's plan of blocks (its assignment's; read once per process and database).

    Callers only read it: the cached list is shared by every request of the session."""
    plans = _plans(db)
    key = (sess.id, sess.token)
    with _PLANS_LOCK:  # another thread's commit may evict this very key between the two
        plan = plans.get(key)
        if plan is not None:
            plans.move_to_end(key)
    if plan is not None:
        return plan
    plan = db.scalars(_PLAN, {"session": sess.id}).one()
    db.info.setdefault(_READ_PLANS, {})[key] = plan  # cached once this transaction commits
    return plan


def _plans(db: Session) -> OrderedDict[tuple[int, str], list[dict[str, Any]]]:
    bind = db.get_bind()
    plans = _PLANS.get(bind)
    if plans is None:
        plans = _PLANS.setdefault(bind, OrderedDict())
    return plans


@event.listens_for(Session, "after_commit")
def _cache_read_plans(db: Session) -> None:
    """A plan read in a committed transaction is committed: cache it (bounded, oldest out)."""
    read = db.info.pop(_READ_PLANS, None)
    if read:
        plans = _plans(db)
        with _PLANS_LOCK:
            plans.update(read)
            while len(plans) > PLAN_CACHE_SIZE:
                plans.popitem(last=False)


@event.listens_for(Session, "after_begin")
def _new_transaction(db: Session, _transaction: Any, _connection: Any) -> None:
    """What an earlier transaction read is not this one's: an uncommitted plan (one rolled
    back), and the episodes it loaded."""
    _forget(db)


@event.listens_for(Session, "after_soft_rollback")
def _rolled_back(db: Session, _previous: Any) -> None:
    """A rolled back transaction's (or savepoint's) reads and rows are nobody's."""
    _forget(db)


def _forget(db: Session) -> None:
    for key in (_READ_PLANS, _EPISODES, _BEFORE):
        db.info.pop(key, None)


def keep_episode(db: Session, ep: Episode) -> Episode:
    """Keep `ep` (loaded or created in this transaction) for the rest of it and the page built
    after its commit (a session's identity map holds unchanged rows only weakly)."""
    db.info.setdefault(_EPISODES, {})[(ep.session_id, ep.block_index, ep.episode_index)] = ep
    return ep


def current_episode(db: Session, sess: StudySession) -> Episode:
    """The episode the session is in now (this transaction's, if it loaded or created it)."""
    kept = db.info.get(_EPISODES, {}).get((sess.id, sess.block_index, sess.episode_index))
    if kept is not None:
        return kept
    ep = db.scalars(_EPISODE, {"session": sess.id, "block": sess.block_index,
                               "episode": sess.episode_index}).one()
    return keep_episode(db, ep)


def episode_and_steps_before(db: Session, sess: StudySession) -> tuple[Episode, int]:
    """The current episode and the steps of the block's earlier episodes, in one statement
    (none when `locked_with_episode` read them in this transaction)."""
    key = (sess.id, sess.block_index, sess.episode_index)
    before = db.info.get(_BEFORE, {}).get(key)
    if before is None or key not in db.info.get(_EPISODES, {}):
        ep, before = db.execute(_EPISODE_AND_BEFORE, {
            "session": sess.id, "block": sess.block_index, "episode": sess.episode_index}).one()
        keep_episode(db, ep)
    return db.info[_EPISODES][key], int(before)


def locked_with_episode(db: Session, token: str) -> StudySession:
    """`session_by_token(lock=True)` for a step page's submission: the current episode and the
    block's earlier steps come with the row, in the same statement (kept for the transaction)."""
    if not _token_shaped(token):
        raise FlowError(404, "unknown session")
    row = db.execute(_LOCKED_WITH_EPISODE, {"token": token}).first()
    if row is None:
        raise FlowError(404, "unknown session")
    sess, ep, before = row
    if ep is not None:
        keep_episode(db, ep)
        db.info.setdefault(_BEFORE, {})[(sess.id, sess.block_index, sess.episode_index)] = \
            int(before)
    return sess


@dataclass(eq=False)
class View:
    """What one page view reads: the plan and the current episode are each loaded at most once."""

    db: Session
    sess: StudySession
    cfg: StudyConfig

    @functools.cached_property
    def plan(self) -> list[dict[str, Any]]:
        return plan_of(self.db, self.sess)

    @functools.cached_property
    def episode(self) -> Episode:
        return current_episode(self.db, self.sess)
