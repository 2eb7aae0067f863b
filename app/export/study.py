"""One study's export from one consistent snapshot, streamed table by table to files."""

from __future__ import annotations

from functools import partial
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.engine import snapshot
from app.db.models import Episode, StudySession, StudyVersion
from app.export import tables, writers
from app.export.identified import write_lists


def recorded_domains(db: Session, study_id: str) -> dict[str, list[dict]]:
    """Per domain, every distinct fingerprint its episodes recorded (the export manifest's)."""
    rows = db.execute(select(Episode.domain, Episode.domain_fingerprint)
                      .join(StudySession, StudySession.id == Episode.session_id)
                      .join(StudyVersion, StudyVersion.id == StudySession.study_version_id)
                      .where(StudyVersion.study_id == study_id))
    found: dict[str, list[dict]] = {}
    for domain, fingerprint in rows:
        seen = found.setdefault(domain, [])
        if fingerprint is not None and fingerprint not in seen:
            seen.append(fingerprint)
    return found


def export_study(db: Session, study_id: str, out: Path, fmt: str, exclude_excluded: bool = False,
                 derived: str = "final", progress: writers.Progress | None = None,
                 identified: bool = False) -> dict[str, int]:
    """Write the study's export into `out`; returns rows per table.

    Everything is read in one snapshot transaction (SQLite: deferred, WAL; PostgreSQL:
    REPEATABLE READ READ ONLY), so a participant's submission during the export neither waits
    for it nor shows up half in it. `db` must not be inside a transaction.
    """
    snapshot(db)
    extra = None
    if identified:  # the Prolific bulk lists (approve, review, bonus) beside the tables

        extra = partial(write_lists, db, tables.session_ids(db, study_id, exclude_excluded))
    try:
        return writers.write_export(
            tables.stream(db, study_id, exclude_excluded, derived, identified=identified), out,
            fmt, study_id, exclude_excluded, progress, extra, derived=derived,
            identified=identified, domains=recorded_domains(db, study_id))
    finally:
        db.rollback()  # ends the read-only snapshot
