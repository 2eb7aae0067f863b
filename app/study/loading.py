"""Load study files into the DB at start: one StudyVersion per distinct content hash."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db.admin_models import AdminUser
from app.db.models import Study, StudyVersion
from app.domains import get_plugin
from app.domains.registry import DomainError
from app.study.config import StudyConfig, check_study, load_study_file
from app.study.versions import analysed, differences

log = logging.getLogger(__name__)


def load_studies(db: Session, paths: Iterable[Path]) -> dict[str, StudyConfig]:
    """Validate every file, store new versions, return {study id: config}.

    A study whose domain is not installed, fails to load or lacks a layer serving needs is
    refused (logged with the reason) and the others are served; any other error stops the start.
    """
    loaded = {}
    try:
        for path in paths:
            config, source, digest = load_study_file(Path(path))
            try:
                check_study(config)
            except DomainError as error:
                log.error("study %s (%s) refused: %s", config.id, path, error)
                continue
            _fingerprint_domains(config)
            store_version(db, config, source, digest, origin=str(path))
            _warn_unknown_experimenters(db, config)
            loaded[config.id] = config
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return loaded


def store_version(db: Session, config: StudyConfig, source: str, digest: str,
                  origin: str = "an upload") -> StudyVersion:
    """The StudyVersion of (study, digest), created (and logged) when the content is new.

    Several server processes may start at once on a fresh database: each insert runs in a
    savepoint, and losing the race to another process's insert just means reading its row
    (only the process that inserted logs the new version).
    """
    if db.get(Study, config.id) is None:
        _insert_once(db, Study(id=config.id, title=config.title))
    db.get(Study, config.id).title = config.title
    query = select(StudyVersion).where(StudyVersion.study_id == config.id,
                                       StudyVersion.content_hash == digest)
    if db.scalars(query).first() is None:
        previous = db.scalars(select(StudyVersion).where(StudyVersion.study_id == config.id)
                              .order_by(StudyVersion.id.desc()).limit(1)).first()
        dumped = config.model_dump(mode="json")
        if _insert_once(db, StudyVersion(study_id=config.id, content_hash=digest,
                                         config=dumped, source=source)):
            _log_new_version(db.scalars(query).one(), previous, dumped, origin)
    return db.scalars(query).one()


def _log_new_version(new: StudyVersion, previous: StudyVersion | None, config: dict,
                     origin: str) -> None:
    """Say that a study file's content is a new version, and what of the analysis changed."""
    head = (f"study {new.study_id!r}: new version {new.id} (config {new.content_hash[:12]}) "
            f"from {origin}")
    if previous is None:
        log.info("%s", head)
        return
    changed = differences([analysed(previous.config), analysed(config)])
    log.warning("%s; new sessions run it instead of version %d (config %s); %s", head,
                previous.id, previous.content_hash[:12],
                f"analysed settings changed: {', '.join(changed)} (implied evaluate will not "
                "pool the two without --pool-versions)" if changed
                else "only texts, codes or recruitment settings changed")


def _warn_unknown_experimenters(db: Session, config: StudyConfig) -> None:
    """Say when the study file names experimenters who have no account (yet): they see nothing
    until `implied create-admin` makes one, and the study stays closed to the others."""
    listed = set(config.experimenters or ())
    missing = listed - set(db.scalars(select(AdminUser.username)
                                      .where(AdminUser.username.in_(listed))))
    if missing:
        log.warning("study %r: experimenters %s have no account yet", config.id,
                    ", ".join(sorted(missing)))


def _insert_once(db: Session, row: object) -> bool:
    """Insert `row` unless a concurrent transaction inserted the same key first (False)."""
    try:
        with db.begin_nested():
            db.add(row)
    except IntegrityError:
        return False
    return True


def _fingerprint_domains(config: StudyConfig) -> None:
    """Compute the fingerprints episodes record now, not in a participant's first request."""
    # looked up when called (tests replace it)
    from app.domains.fingerprint import fingerprint

    domains = {t.domain for t in config.tasks} | (
        {config.practice.domain} if config.practice is not None else set())
    for name in sorted(domains):
        fingerprint(get_plugin(name))
