"""Session lookups and the config caches the flow reads on every request.

A session row is found by its token (``populate_existing``: never an earlier load); a study
version's validated config is cached by study id and content hash, and a version's key once per
database, because a version row is never changed or deleted.
"""

from __future__ import annotations

import functools
import weakref
from dataclasses import dataclass
from typing import Any

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from app.db.engine import read_only
from app.db.models import Assignment, Episode, RecruitmentId, StudySession, StudyVersion
from app.study.config import StudyConfig
from app.study.errors import FlowError

_CONFIGS: dict[tuple[str, str], StudyConfig] = {}

# {database: {version id: (study id, content hash)}}: a version row is never changed or deleted
_VERSION_KEYS: weakref.WeakKeyDictionary[Any, dict[int, tuple[str, str]]] = \
    weakref.WeakKeyDictionary()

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


def session_by_token(db: Session, token: str, lock: bool = False) -> StudySession:
    """The session row for `token`, locked for update when asked (FlowError 404 if none)."""
    if not _token_shaped(token):
        raise FlowError(404, "unknown session")
    query = (select(StudySession).where(StudySession.token == token)
             .execution_options(populate_existing=True))  # never trust an earlier load
    if lock:
        query = query.with_for_update()
    sess = db.scalars(query).first()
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
    return isinstance(token, str) and 20 <= len(token) <= 64


def plan_of(db: Session, sess: StudySession) -> list[dict[str, Any]]:
    """The session's plan of blocks (its assignment's)."""
    return db.scalars(select(Assignment.plan).where(Assignment.session_id == sess.id)).one()


def current_episode(db: Session, sess: StudySession) -> Episode:
    """The episode the session is in now."""
    return db.scalars(select(Episode).where(
        Episode.session_id == sess.id, Episode.block_index == sess.block_index,
        Episode.episode_index == sess.episode_index)).one()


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
