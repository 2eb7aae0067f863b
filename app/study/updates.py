"""Learner updates off the request path, exactly once per (session, step).

The feedback submission commits a ``learner_updates`` row (pending) together with the step. Any
executor (the worker pool, or a request that waited too long) may compute it — the computation is
deterministic from the block seed — but only the one whose final transaction still finds it not
done stores derived labels (as changes, `app.study.derived`), the before/after snapshots and
``done``. On start, running rows left by a killed process go back to pending and are re-run.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import threading
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

import numpy as np
from sqlalchemy import event, select, update
from sqlalchemy.orm import Session, sessionmaker

from app.db.base import utcnow
from app.db.engine import read_only
from app.db.models import LearnerUpdate, Step, StudySession
from app.learning.learner import LearnerConfig
from app.learning.learner import update as pie_update
from app.learning.policy import PURPOSE_UPDATE, seed_rng
from app.study import beliefs, derived
from app.study.runtime import runtime_of

log = logging.getLogger(__name__)
MAX_ATTEMPTS = 3
_ANNOUNCED = "implied_new_updates"


def _warm_learner() -> None:
    """Import the learner, and compile its ascent, in a fresh pool process before its first
    update."""
    # warm-up: importing is the point
    import app.learning.learner  # noqa: F401
    import app.learning.policy  # noqa: F401
    from app.learning import ascent

    ascent.warm()


def announce(db: Session, update_id: int) -> None:
    """Mark that this transaction created an update (the worker is woken after commit)."""
    db.info.setdefault(_ANNOUNCED, []).append(update_id)


def compute(config: Any, options: list, before: Any, seed: int, n: int):
    """The learner update itself (module level, so a process pool can run it).

    Live conditions never use an LLM model (`app.study.config.check_learning` refuses them),
    so no LLM context travels here.
    """
    return pie_update(config, options, before, seed_rng(seed, PURPOSE_UPDATE, n))


def _claim(db: Session, update_id: int, from_status: tuple[str, ...]) -> bool:
    """Mark an update running (one more attempt); False when it is done or not in from_status."""
    try:
        claimed = db.execute(
            update(LearnerUpdate)
            .where(LearnerUpdate.id == update_id, LearnerUpdate.status.in_(from_status))
            .values(status="running", attempts=LearnerUpdate.attempts + 1, started_at=utcnow())
        ).rowcount
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return claimed == 1


def run_update(db: Session, update_id: int, executor: Executor | None = None,
               claimed: bool = False) -> bool:
    """Compute and store one update; True when this call stored it (False: already done).

    With `executor` (a process pool) the computation runs there, off this process's GIL.
    """
    try:
        read_only(db)
        upd = db.get(LearnerUpdate, update_id, populate_existing=True)
        if upd is None or upd.status == "done":
            db.commit()
            return False
        step = db.get(Step, upd.step_id)
        db.commit()
    except BaseException:
        db.rollback()
        raise
    _run_predecessors(db, upd, step, executor)
    if not claimed and not _claim(db, update_id, from_status=("pending", "running", "failed")):
        return False
    try:
        read_only(db)  # reads take no write lock (SQLite WAL)
        before_row = beliefs.latest_snapshot(db, upd.session_id, upd.block_index, before_n=step.n)
        before = beliefs.to_belief(before_row)
        options, refs = beliefs.history(db, upd.session_id, upd.block_index, upto_n=step.n)
        seed = before_row.seed
        config = LearnerConfig.from_dict(upd.config)
        db.commit()
    except BaseException:
        db.rollback()
        raise
    started = time.perf_counter()
    try:
        if executor is not None:
            result = executor.submit(compute, config, options, before, seed, step.n).result()
        else:
            result = compute(config, options, before, seed, step.n)
    except Exception as exc:  # a learner bug must not lose the step: record it, retry later
        log.exception("learner update %s failed", update_id)
        _record_failure(db, update_id, exc)
        return False
    duration_ms = (time.perf_counter() - started) * 1000
    return _store(db, upd, step.n, refs, result, before, seed, duration_ms)


def _run_predecessors(db: Session, upd: LearnerUpdate, step: Step,
                      executor: Executor | None = None) -> None:
    """Earlier updates of the same block first, so each starts from its predecessor's belief."""
    try:
        read_only(db)
        earlier = db.scalars(
            select(LearnerUpdate.id).join(Step, Step.id == LearnerUpdate.step_id)
            .where(LearnerUpdate.session_id == upd.session_id,
                   LearnerUpdate.block_index == upd.block_index, Step.n < step.n,
                   LearnerUpdate.status.in_(("pending", "running")),
                   LearnerUpdate.attempts < MAX_ATTEMPTS)
            .order_by(Step.n)).all()
        db.commit()
    except BaseException:
        db.rollback()
        raise
    for update_id in earlier:
        run_update(db, update_id, executor)


def _store(db: Session, upd: LearnerUpdate, n: int, refs: list, result: Any, before: Any,
           seed: int, duration_ms: float) -> bool:
    """Mark the update done and store its labels (as changes) and snapshots, in one transaction."""
    try:
        # one storer per session at a time (PostgreSQL row lock; SQLite's BEGIN IMMEDIATE already
        # serialises writers): the label changes are relative to the block's stored updates
        db.execute(select(StudySession.id).where(StudySession.id == upd.session_id)
                   .with_for_update())
        claimed = db.execute(
            update(LearnerUpdate)
            .where(LearnerUpdate.id == upd.id, LearnerUpdate.status != "done")
            .values(status="done", finished_at=utcnow(), duration_ms=duration_ms,
                    info=_jsonable(result.info), error=None)
        ).rowcount
        if claimed != 1:
            db.rollback()
            return False
        derived.store(db, upd, n, derived.from_refs(refs, result.labels))
        db.add(beliefs.snapshot_row(before, upd.session_id, upd.block_index, "before", seed,
                                    upd.id))
        db.add(beliefs.snapshot_row(result.belief, upd.session_id, upd.block_index, "after",
                                    seed, upd.id))
        db.commit()
    except BaseException:
        db.rollback()
        raise
    finished = runtime_of(db).update_done
    if finished is not None:
        with finished:
            finished.notify_all()
    return True


def _record_failure(db: Session, update_id: int, exc: Exception) -> None:
    try:
        upd = db.get(LearnerUpdate, update_id, populate_existing=True)
        if upd.status != "done":
            upd.error = f"{type(exc).__name__}: {exc}"[:2000]
            upd.status = "failed" if upd.attempts >= MAX_ATTEMPTS else "pending"
        db.commit()
    except BaseException:
        db.rollback()
        raise


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def open_updates(db: Session, session_id: int, block: int) -> list[int]:
    """Ids of the block's updates not yet done (pending or running), oldest first."""
    return list(db.scalars(
        select(LearnerUpdate.id).where(
            LearnerUpdate.session_id == session_id, LearnerUpdate.block_index == block,
            LearnerUpdate.status.in_(("pending", "running")))
        .order_by(LearnerUpdate.id)).all())


def wait_or_run(db: Session, session_id: int, block: int, wait_seconds: float) -> None:
    """Wait (bounded) for the block's open updates, then run whatever is still open here."""
    deadline = time.monotonic() + wait_seconds
    finished = runtime_of(db).update_done
    while True:
        # the check runs under the condition's lock, so a store that commits after it cannot
        # notify before this thread waits (a lost wake-up cost a whole 0.25 s timeout, issue 24)
        with finished if finished is not None else contextlib.nullcontext():
            try:
                read_only(db)
                pending = open_updates(db, session_id, block)
                db.commit()
            except BaseException:
                db.rollback()
                raise
            remaining = deadline - time.monotonic()
            if not pending or remaining <= 0:
                break
            # woken when this process stores an update; the timeout covers other processes
            if finished is not None:
                finished.wait(min(remaining, 0.25))
        if finished is None:
            time.sleep(min(remaining, 0.05))
    for update_id in pending:
        run_update(db, update_id)


class UpdateWorker:
    """A small thread pool that runs pending updates; woken after each commit that adds one."""

    def __init__(self, factory: sessionmaker[Session], workers: int = 1,
                 poll_seconds: float = 1.0, processes: int = 0):
        self.factory = factory
        self.workers = max(1, workers)
        self.processes = processes
        self._executor: Executor | None = None
        self.poll_seconds = poll_seconds
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        event.listen(factory, "after_commit", self._after_commit)

    def _after_commit(self, session: Session) -> None:
        if session.info.pop(_ANNOUNCED, None):
            self._wake.set()

    def start(self) -> None:
        """Requeue updates a killed process left running, then start the threads."""
        with self.factory() as db:
            db.execute(update(LearnerUpdate).where(LearnerUpdate.status == "running")
                       .values(status="pending"))
            db.commit()
        if self.processes > 0 and self._executor is None:
            self._executor = ProcessPoolExecutor(
                self.processes, mp_context=multiprocessing.get_context("spawn"),
                initializer=_warm_learner)
            for _ in range(self.processes):  # spawn now, not on the first participant's update
                self._executor.submit(_warm_learner).result()
        self._stop.clear()
        self._wake.set()
        for i in range(self.workers):
            thread = threading.Thread(target=self._loop, name=f"learner-update-{i}", daemon=True)
            thread.start()
            self._threads.append(thread)

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the threads after their current update."""
        self._stop.set()
        self._wake.set()
        for thread in self._threads:
            thread.join(timeout)
        self._threads.clear()
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
        if event.contains(self.factory, "after_commit", self._after_commit):
            event.remove(self.factory, "after_commit", self._after_commit)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                worked = self._run_one()
            except Exception:
                log.exception("update worker iteration failed")
                worked = False
            if not worked:
                self._wake.wait(self.poll_seconds)
                self._wake.clear()

    def _run_one(self) -> bool:
        """Claim the oldest pending update and run it; False when there was none."""
        with self.factory() as db:
            read_only(db)
            candidates = db.scalars(
                select(LearnerUpdate.id).where(LearnerUpdate.status == "pending")
                .order_by(LearnerUpdate.id).limit(self.workers)).all()
            db.commit()
            for update_id in candidates:
                if _claim(db, update_id, from_status=("pending",)):
                    run_update(db, update_id, self._executor, claimed=True)
                    return True
        return False
