"""The dashboard's export as a background job (issue 12): never built inside a request.

`request_job` records a queued job; at most one is active at a time (the unique `slot`), a second
request is refused with the running one. `launch` starts ``python -m app.export.jobs`` in its own
process (off the study server's GIL and memory), which streams the export from one snapshot into
``var_dir/exports/<id>/``, zips it file by file, and reports progress and a heartbeat in the job
row; a job whose heartbeat stops is marked failed at the next request.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import subprocess
import sys
import threading
import time
from datetime import timedelta
from pathlib import Path
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.config import Settings
from app.db.admin_models import AdminUser, AuditEntry
from app.db.base import as_utc, utcnow
from app.db.engine import make_engine, make_sessionmaker
from app.db.models import ExportJob
from app.files import private_dir

log = logging.getLogger(__name__)
ACTIVE = ("queued", "running")
STALE_AFTER = timedelta(seconds=120)  # no heartbeat this long: the job's process is gone
HEARTBEAT_SECONDS = 1.0
EXPORTS = "exports"


def job_dir(var_dir: Path, job_id: int) -> Path:
    """Where job `job_id` writes (its zip stays there for download)."""
    return Path(var_dir) / EXPORTS / str(job_id)


def active_job(db: Session) -> ExportJob | None:
    """The queued or running export, if any."""
    return db.scalars(select(ExportJob).where(ExportJob.status.in_(ACTIVE))
                      .order_by(ExportJob.id).limit(1)).first()


def fail_stale(db: Session, now: Any = None) -> int:
    """Mark active jobs without a heartbeat for `STALE_AFTER` failed (the caller commits)."""
    now = now or utcnow()
    failed = 0
    for job in db.scalars(select(ExportJob).where(ExportJob.status.in_(ACTIVE))):
        last = as_utc(job.heartbeat_at or job.created_at)
        if now - last > STALE_AFTER:
            job.status, job.slot, job.finished_at = "failed", None, now
            job.error = f"no progress for {int(STALE_AFTER.total_seconds())} s: process ended"
            failed += 1
    return failed


def request_job(db: Session, study_id: str, fmt: str, options: dict[str, Any],
                requested_by: str) -> tuple[ExportJob, bool]:
    """(job, True) for a new queued job, or (the active one, False) when one is running.

    Commits. The unique slot makes the refusal hold across processes and on both backends.
    """
    try:
        fail_stale(db)
        db.commit()
        job = ExportJob(study_id=study_id, format=fmt, options=options, status="queued",
                        slot=1, progress={}, requested_by=requested_by)
        db.add(job)
        db.commit()
        return job, True
    except IntegrityError:
        db.rollback()
    running = active_job(db)
    db.commit()
    if running is None:  # it ended between the insert and the look-up: try once more
        return request_job(db, study_id, fmt, options, requested_by)
    return running, False


def launch(job_id: int, url: str, var_dir: Path) -> subprocess.Popen:
    """Start the job's own process (``python -m app.export.jobs``); a thread reaps it."""
    env = {**os.environ, "IMPLIED_DATABASE_URL": url}
    process = subprocess.Popen(
        [sys.executable, "-m", "app.export.jobs", "--job", str(job_id), "--var-dir",
         str(var_dir)], env=env, cwd=Path(__file__).resolve().parents[2],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True)
    threading.Thread(target=process.wait, name=f"export-job-{job_id}", daemon=True).start()
    return process


class _Reporter:
    """Progress and heartbeat into the job row, at most once per `HEARTBEAT_SECONDS`."""

    def __init__(self, factory: sessionmaker[Session], job_id: int) -> None:
        self.factory, self.job_id = factory, job_id
        self.tables: dict[str, int] = {}
        self._last = 0.0

    def __call__(self, table: str, rows: int, force: bool = False) -> None:
        self.tables[table] = rows
        now = time.monotonic()
        if force or now - self._last >= HEARTBEAT_SECONDS:
            self._last = now
            self.write(progress={"tables": dict(self.tables), "current": table})

    def write(self, **values: Any) -> None:
        with self.factory() as db:  # a short write transaction of its own
            db.execute(update(ExportJob).where(ExportJob.id == self.job_id)
                       .values(heartbeat_at=utcnow(), **values))
            db.commit()


def run_job(factory: sessionmaker[Session], job_id: int, var_dir: Path) -> str:
    """Run a queued job to the end; returns its final status."""
    # deferred: loads scipy
    from app.export.study import export_study
    from app.export.writers import zip_to

    with factory() as db:
        claimed = db.execute(update(ExportJob).where(ExportJob.id == job_id,
                                                     ExportJob.status == "queued")
                             .values(status="running", pid=os.getpid(),
                                     heartbeat_at=utcnow())).rowcount
        job = db.get(ExportJob, job_id)
        db.commit()
    if claimed != 1:
        return job.status if job else "missing"
    report = _Reporter(factory, job_id)
    base = job_dir(var_dir, job_id)
    files = base / "files"
    try:
        shutil.rmtree(base, ignore_errors=True)
        private_dir(base.parent)  # var_dir/exports and the job's folder 0700: study data
        private_dir(base)
        with factory() as db:
            counts = export_study(db, job.study_id, files, job.format,
                                  bool(job.options.get("exclude_excluded")),
                                  job.options.get("derived", "final"), report,
                                  identified=bool(job.options.get("identified")))
        report("zip", 0, force=True)
        target = zip_to(files, base / f"{job.study_id}-export-{job.format}.zip",
                        lambda name: report("zip", 0))
        shutil.rmtree(files, ignore_errors=True)
        report.write(status="done", slot=None, finished_at=utcnow(),
                     path=str(target.relative_to(var_dir)), size_bytes=target.stat().st_size,
                     progress={"tables": counts, "current": None})
        return "done"
    except Exception as exc:  # recorded for the dashboard; the study server is unaffected
        log.exception("export job %s of study %r failed", job_id, job.study_id)
        shutil.rmtree(base, ignore_errors=True)  # nothing of a failed export stays on disk
        error = f"{type(exc).__name__}: {exc}"[:2000]
        report.write(status="failed", slot=None, finished_at=utcnow(), error=error)
        _audit_failure(factory, job, error)
        return "failed"


def _audit_failure(factory: sessionmaker[Session], job: ExportJob, error: str) -> None:
    """The audit entry of a failed job, in the requester's name and role (an AuditEntry row,
    as app.admin.audit.record writes it: the export process sits below the admin layer)."""
    with factory() as db:
        role = db.scalar(select(AdminUser.role).where(AdminUser.username == job.requested_by))
        db.add(AuditEntry(actor=job.requested_by, role=role or "unknown", action="export_failed",
                          target=f"study:{job.study_id}", detail={
                              "format": job.format, "job": job.id, "error": error,
                              **job.options}))
        db.commit()


def main(argv: list[str] | None = None) -> int:
    """``python -m app.export.jobs --job ID --var-dir DIR`` (database from IMPLIED_DATABASE_URL)."""
    parser = argparse.ArgumentParser(description="run one dashboard export job")
    parser.add_argument("--job", type=int, required=True)
    parser.add_argument("--var-dir", type=Path, required=True)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    engine = make_engine(Settings().database_url)
    try:
        status = run_job(make_sessionmaker(engine), args.job, args.var_dir)
    finally:
        engine.dispose()
    return 0 if status == "done" else 1


if __name__ == "__main__":
    sys.exit(main())
