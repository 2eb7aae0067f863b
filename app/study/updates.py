"""Learner updates off the request path, exactly once per (session, step).

The feedback submission commits a ``learner_updates`` row (pending) together with the step. Any
executor (the worker pool, or a request that waited too long) may compute it — the computation is
deterministic from the block seed — but only the one whose final transaction still finds it not
done stores derived labels (as changes, `app.study.derived`), the before/after snapshots and
``done``. On start, running rows left by a killed process go back to pending and are re-run.
"""

from __future__ import annotations

import bisect
import contextlib
import logging
import multiprocessing
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import and_, bindparam, event, insert, select, update
from sqlalchemy.orm import Session, sessionmaker

from app.db.base import utcnow
from app.db.engine import read_only
from app.db.models import BeliefSnapshot, LearnerUpdate, Step, StudySession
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


_LU = LearnerUpdate.__table__
# statements built once (building one costs more than running it on SQLite)
_CLAIM = (
    update(_LU)
    .where(_LU.c.id == bindparam("update_id"),
           _LU.c.status.in_(bindparam("from_status", expanding=True)))
    .values(status="running", attempts=_LU.c.attempts + 1,
            started_at=bindparam("now", type_=_LU.c.started_at.type))
    .returning(_LU.c.id, _LU.c.session_id, _LU.c.block_index, _LU.c.step_id, _LU.c.implication,
               _LU.c.config))
_BLOCK_UPDATES = (
    select(_LU.c.id, Step.__table__.c.n, _LU.c.status, _LU.c.attempts)
    .select_from(_LU.join(Step.__table__, Step.__table__.c.id == _LU.c.step_id))
    .where(_LU.c.session_id == bindparam("session_id"), _LU.c.block_index == bindparam("block"))
    .order_by(Step.__table__.c.n))
_DONE = (
    update(_LU).where(_LU.c.id == bindparam("update_id"), _LU.c.status != "done")
    .values(status="done", finished_at=bindparam("now", type_=_LU.c.finished_at.type),
            duration_ms=bindparam("duration_ms", type_=_LU.c.duration_ms.type),
            info=bindparam("info", type_=_LU.c.info.type), error=None))
_LOCK_SESSION = select(StudySession.__table__.c.id).where(
    StudySession.__table__.c.id == bindparam("session_id")).with_for_update()
_INSERT_SNAPSHOTS = insert(BeliefSnapshot.__table__)
_OPEN = (select(_LU.c.id).where(_LU.c.session_id == bindparam("session_id"),
                               _LU.c.block_index == bindparam("block"),
                               _LU.c.status.in_(("pending", "running")))
         .order_by(_LU.c.id))
_SS = StudySession.__table__
# a session's id and block with the block's open updates (one row of NULL update when none)
_SESSION_OPEN = (select(_SS.c.id, _SS.c.block_index, _LU.c.id.label("update_id"))
                 .select_from(_SS.outerjoin(_LU, and_(
                     _LU.c.session_id == _SS.c.id, _LU.c.block_index == _SS.c.block_index,
                     _LU.c.status.in_(("pending", "running")))))
                 .where(_SS.c.token == bindparam("token")).order_by(_LU.c.id))
_PENDING = (select(_LU.c.id).where(_LU.c.status == "pending").order_by(_LU.c.id)
            .limit(bindparam("limit")))


@dataclass(frozen=True)
class Job:
    """A claimed update: what it needs of its learner_updates row (the claim returns it)."""

    id: int
    session_id: int
    block_index: int
    step_id: int
    implication: str
    config: dict


@dataclass(frozen=True)
class Inputs:
    """What one read transaction gives an update: its block step, the belief it starts from,
    the history and, when known, the labels it is stored relative to."""

    n: int
    before: Any
    seed: int
    options: list
    refs: list
    ns: list[int]
    previous: tuple[int | None, Any] | None  # (last stored update before n, its labels)


def _claim(db: Session, update_id: int, from_status: tuple[str, ...]) -> Job | None:
    """Mark an update running (one more attempt); None when it is done or not in from_status."""
    try:
        row = db.connection().execute(_CLAIM, {"update_id": update_id,
                                               "from_status": list(from_status),
                                               "now": utcnow()}).first()
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return None if row is None else Job(*row)


def run_update(db: Session, update_id: int, executor: Executor | None = None,
               claimed: Job | None = None) -> bool:
    """Compute and store one update; True when this call stored it (False: already done).

    `claimed`: the caller's claim of it. With `executor` (a process pool) the computation runs
    there, off this process's GIL.
    """
    job = claimed or _claim(db, update_id, from_status=("pending", "running", "failed"))
    if job is None:
        return False
    inputs = _read(db, job, executor)
    config = LearnerConfig.from_dict(job.config)
    started = time.perf_counter()
    try:
        if executor is not None:
            result = executor.submit(compute, config, inputs.options, inputs.before, inputs.seed,
                                     inputs.n).result()
        else:
            result = compute(config, inputs.options, inputs.before, inputs.seed, inputs.n)
    except Exception as exc:  # a learner bug must not lose the step: record it, retry later
        log.exception("learner update %s failed", update_id)
        _record_failure(db, update_id, exc)
        return False
    duration_ms = (time.perf_counter() - started) * 1000
    return _store(db, job, inputs, result, duration_ms)


def _read(db: Session, job: Job, executor: Executor | None, earlier_first: bool = True
          ) -> Inputs:
    """The update's inputs, in one read transaction (committed rows that never change); first
    the block's earlier open updates are run, so that it starts from its predecessor's belief."""
    try:
        read_only(db)  # reads take no write lock (SQLite WAL)
        rows = db.connection().execute(_BLOCK_UPDATES, {"session_id": job.session_id,
                                                        "block": job.block_index}).all()
        n = next(un for uid, un, _, _ in rows if uid == job.id)
        earlier = [uid for uid, un, status, attempts in rows
                   if un < n and status in ("pending", "running") and attempts < MAX_ATTEMPTS]
        if earlier_first and earlier:
            db.commit()
        else:
            previous = next((uid for uid, un, status, _ in reversed(rows)
                             if un < n and status == "done"), None)
            inputs = _inputs(db, job, n, previous)
            db.commit()
            return inputs
    except BaseException:
        db.rollback()
        raise
    for update_id in earlier:
        run_update(db, update_id, executor)
    return _read(db, job, executor, earlier_first=False)


def _inputs(db: Session, job: Job, n: int, previous: int | None) -> Inputs:
    """Belief, history and labels of an update at block step `n`: from the block's remembered
    state where it still holds (its history up to a step; its belief and labels as of the
    block's last stored update `previous`), the rest read."""
    cache = runtime_of(db).options_cache
    state = cache.block(job.session_id, job.block_index) if cache is not None else None
    if state is None:
        options, refs, ns = beliefs.history_steps(db, job.session_id, job.block_index, upto_n=n)
    else:
        keep = bisect.bisect_right(state.ns, n)
        options, refs, ns = (list(state.options[:keep]), list(state.refs[:keep]),
                             list(state.ns[:keep]))
        if state.upto_n < n:
            more = beliefs.history_steps(db, job.session_id, job.block_index, upto_n=n,
                                         after_n=state.upto_n)
            options, refs, ns = options + more[0], refs + more[1], ns + more[2]
    if state is not None and state.update_id == previous:
        before, seed = state.belief, state.seed
        known = None if state.labels is None else (previous, state.labels)
    else:
        before, seed = beliefs.belief_before(db, job.session_id, job.block_index, n)
        known = None
    return Inputs(n, before, seed, options, refs, ns, known)


def _store(db: Session, job: Job, inputs: Inputs, result: Any, duration_ms: float) -> bool:
    """Mark the update done and store its labels (as changes) and snapshots, in one transaction."""
    labels = derived.from_refs(inputs.refs, result.labels)
    snapshots = [beliefs.snapshot_values(belief, job.session_id, job.block_index, phase,
                                         inputs.seed, job.id)
                 for phase, belief in (("before", inputs.before), ("after", result.belief))]
    try:
        conn = db.connection()
        if conn.dialect.name == "postgresql":
            # one storer per session at a time (a row lock; SQLite's BEGIN IMMEDIATE already
            # serialises writers): the label changes are relative to the block's stored updates
            conn.execute(_LOCK_SESSION, {"session_id": job.session_id})
        claimed = conn.execute(_DONE, {"update_id": job.id, "now": utcnow(),
                                       "duration_ms": duration_ms,
                                       "info": _jsonable(result.info)}).rowcount
        if claimed != 1:
            db.rollback()
            return False
        derived.store(db, job, inputs.n, labels, inputs.previous)
        conn.execute(_INSERT_SNAPSHOTS, snapshots)
        db.commit()
    except BaseException:
        db.rollback()
        raise
    _remember(db, job, inputs, labels, snapshots[1])
    finished = runtime_of(db).update_done
    if finished is not None:
        with finished:
            finished.notify_all()
    return True


def _remember(db: Session, job: Job, inputs: Inputs, labels: derived.Labels,
              after: dict[str, Any]) -> None:
    """Keep the block's state as of this stored update for its next one."""
    cache = runtime_of(db).options_cache
    if cache is None:
        return
    cache.put_block(job.session_id, job.block_index, beliefs.BlockState(
        upto_n=inputs.n, ns=tuple(inputs.ns), options=tuple(inputs.options),
        refs=tuple(inputs.refs), update_id=job.id,
        belief=beliefs.stored_belief(after["samples"], after["iterations"]), seed=inputs.seed,
        labels=labels))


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
    return list(db.connection().execute(_OPEN, {"session_id": session_id,
                                                "block": block}).scalars())


def wait_or_run(db: Session, session_id: int, block: int, wait_seconds: float) -> None:
    """Wait (bounded) for the block's open updates, then run whatever is still open here."""
    _wait_then_run(db, lambda: open_updates(db, session_id, block), wait_seconds)


def wait_for_session(db: Session, token: str, wait_seconds: float) -> bool:
    """`wait_or_run` for the session of `token` (False: no such session, nothing run). Its id
    and block are read with its open updates in one statement (one transaction less than
    reading them first), under the wait's lock like every check."""
    found: list[tuple[int, int] | None] = []

    def read() -> list[int]:
        if found:
            return open_updates(db, *found[0]) if found[0] is not None else []
        rows = db.connection().execute(_SESSION_OPEN, {"token": token}).all()
        found.append((rows[0][0], rows[0][1]) if rows else None)
        return [row[2] for row in rows if row[2] is not None]

    _wait_then_run(db, read, wait_seconds)
    return bool(found) and found[0] is not None


def _wait_then_run(db: Session, read: Callable[[], list[int]], wait_seconds: float) -> None:
    deadline = time.monotonic() + wait_seconds
    finished = runtime_of(db).update_done
    while True:
        # the check runs under the condition's lock, so a store that commits after it cannot
        # notify before this thread waits (a lost wake-up cost a whole 0.25 s timeout, issue 24)
        with finished if finished is not None else contextlib.nullcontext():
            try:
                read_only(db)
                pending = read()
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


_POLL = -1  # a queue entry: look in the database for pending updates
_STOP = -2  # a queue entry: the thread ends


class UpdateWorker:
    """A small thread pool that runs pending updates.

    A commit that adds updates hands their ids to the threads (a queue), so a thread claims
    exactly the update it was given: no database poll per update, and one thread woken per
    update, not all of them. The database is still polled, by one thread at a time and at most
    every `poll_seconds` while the threads are idle, for what no commit here announced: updates a
    killed process left, retries of failed ones, and updates whose thread failed.
    """

    def __init__(self, factory: sessionmaker[Session], workers: int = 1,
                 poll_seconds: float = 1.0, processes: int = 0):
        self.factory = factory
        self.workers = max(1, workers)
        self.processes = processes
        self._executor: Executor | None = None
        self.poll_seconds = poll_seconds
        self._queue: queue.SimpleQueue[int] = queue.SimpleQueue()
        self._queued: set[int] = set()  # ids in the queue (a poll does not queue them again)
        self._polled = 0.0  # (time.monotonic) of the last poll
        self._poll_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        event.listen(factory, "after_commit", self._after_commit)

    def _after_commit(self, session: Session) -> None:
        for update_id in session.info.pop(_ANNOUNCED, ()):
            self._queued.add(update_id)
            self._queue.put(update_id)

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
        self._polled = 0.0
        self._queue.put(_POLL)
        for i in range(self.workers):
            thread = threading.Thread(target=self._loop, args=(self._queue,),
                                      name=f"learner-update-{i}", daemon=True)
            thread.start()
            self._threads.append(thread)

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the threads after their current update."""
        for _ in self._threads:
            self._queue.put(_STOP)
        for thread in self._threads:
            thread.join(timeout)
        self._threads.clear()
        self._queue = queue.SimpleQueue()  # a restart begins with a poll, not old entries
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
        if event.contains(self.factory, "after_commit", self._after_commit):
            event.remove(self.factory, "after_commit", self._after_commit)

    def _loop(self, entries: queue.SimpleQueue[int]) -> None:
        while True:
            try:
                update_id = entries.get(timeout=self.poll_seconds)
            except queue.Empty:
                update_id = None  # idle: time to look for what nobody announced
            if update_id == _STOP:
                return
            try:
                if update_id is None or update_id == _POLL:
                    self._poll(force=update_id == _POLL)
                else:
                    self._queued.discard(update_id)
                    self._run_announced(update_id)
                    self._poll()  # (under steady load no thread is idle for long)
            except Exception:
                log.exception("update worker iteration failed")

    def _run_announced(self, update_id: int) -> None:
        """Claim and run the update a commit announced (unless another executor has it)."""
        with self.factory() as db:
            job = _claim(db, update_id, from_status=("pending",))
            if job is not None:
                run_update(db, update_id, self._executor, claimed=job)

    def _poll(self, force: bool = False) -> None:
        """Queue the oldest pending updates (one thread at a time, at most every `poll_seconds`
        unless forced)."""
        if not self._poll_lock.acquire(blocking=False):
            return
        try:
            if not force and time.monotonic() - self._polled < self.poll_seconds:
                return
            with self.factory() as db:
                read_only(db)
                candidates = db.connection().execute(_PENDING, {"limit": self.workers}).all()
                db.commit()
            self._polled = time.monotonic()
        finally:
            self._poll_lock.release()
        for (update_id,) in candidates:
            if update_id not in self._queued:
                self._queued.add(update_id)
                self._queue.put(update_id)
