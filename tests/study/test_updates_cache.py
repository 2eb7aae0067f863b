"""Learner updates read only the new step and are handed to the worker threads (issue 26).

The update path remembers each block's history, belief and labels (`beliefs.BlockState`) and a
commit hands its new update to a worker thread. Neither may change a stored row: every row a
warm update stores is the row an update reading everything afresh (an engine with no app's
caches) stores, in step order and out of it (a later update stored first, then rebased).
"""

from __future__ import annotations

import numpy as np
from sqlalchemy import delete, event, select, update

from app.db import models as m
from app.db.engine import make_engine, make_sessionmaker
from app.main import create_app
from app.study import beliefs, updates
from tests.bots import Bot, run_session
from tests.conftest import TestClient
from tests.server.test_bot_sessions import wait_updates_done


def _stored(db) -> dict:
    """The update path's rows (ids of their own left out; the update ids they name kept)."""
    snapshots = db.execute(select(
        m.BeliefSnapshot.update_id, m.BeliefSnapshot.phase, m.BeliefSnapshot.samples,
        m.BeliefSnapshot.estimate, m.BeliefSnapshot.iterations, m.BeliefSnapshot.seed)
        .where(m.BeliefSnapshot.update_id.is_not(None))
        .order_by(m.BeliefSnapshot.update_id, m.BeliefSnapshot.id)).all()
    labels = db.execute(select(
        m.DerivedLabel.update_id, m.DerivedLabel.step_id, m.DerivedLabel.model,
        m.DerivedLabel.agent, m.DerivedLabel.action_key, m.DerivedLabel.accepted)
        .order_by(m.DerivedLabel.update_id, m.DerivedLabel.id)).all()
    runs = db.execute(select(m.LearnerUpdate.id, m.LearnerUpdate.status, m.LearnerUpdate.info)
                      .order_by(m.LearnerUpdate.id)).all()
    return {"snapshots": [tuple(r) for r in snapshots], "labels": [tuple(r) for r in labels],
            "updates": [tuple(r) for r in runs]}


def _undo(db, update_ids: list[int], attempts: int = 0) -> None:
    """What a crash before these updates stored leaves: pending, no labels, no snapshots."""
    db.execute(delete(m.DerivedLabel).where(m.DerivedLabel.update_id.in_(update_ids)))
    db.execute(delete(m.BeliefSnapshot).where(m.BeliefSnapshot.update_id.in_(update_ids)))
    db.execute(update(m.LearnerUpdate).where(m.LearnerUpdate.id.in_(update_ids))
               .values(status="pending", attempts=attempts))
    db.commit()


def _in_step_order(db) -> list[int]:
    return list(db.scalars(select(m.LearnerUpdate.id)
                           .join(m.Step, m.Step.id == m.LearnerUpdate.step_id)
                           .order_by(m.LearnerUpdate.session_id, m.LearnerUpdate.block_index,
                                     m.Step.n)).all())


def _finish_session(client, seed: int) -> None:
    """One whole bot session, its updates done, then the app's update threads stopped."""
    record = run_session(client, "test_a", Bot(np.random.default_rng(seed)))
    assert record.final["kind"] == "complete"
    with client.app.state.sessionmaker() as db:
        session_id = db.scalar(select(m.StudySession.id)
                               .where(m.StudySession.token == record.token))
    assert all(u.status == "done" for u in wait_updates_done(client.app, session_id))
    client.app.state.update_worker.stop()


def test_warm_updates_store_what_reading_everything_stores(app_settings):
    with TestClient(create_app(app_settings)) as client:
        _finish_session(client, 21)
        with client.app.state.sessionmaker() as db:
            warm = _stored(db)
            order = _in_step_order(db)
    assert len(order) > 2
    engine = make_engine(app_settings.database_url)  # attached to no app: no caches
    try:
        with make_sessionmaker(engine)() as db:
            _undo(db, order)
            for update_id in order:
                assert updates.run_update(db, update_id)
            assert _stored(db) == warm
    finally:
        engine.dispose()


def test_a_later_update_stored_first_is_rebased_as_without_the_cache(app_settings):
    """The block's last two updates re-run out of order (the earlier one at its last attempt,
    so the later does not run it first): warm (the app's caches) and cold store the same."""
    stored = []
    engine = make_engine(app_settings.database_url)  # attached to no app: no caches
    try:
        with TestClient(create_app(app_settings)) as client:
            _finish_session(client, 22)
            for make in (client.app.state.sessionmaker, make_sessionmaker(engine)):
                with make() as db:
                    order = _in_step_order(db)
                    earlier, later = order[-2], order[-1]
                    _undo(db, [later])
                    _undo(db, [earlier], attempts=updates.MAX_ATTEMPTS)
                    assert updates.run_update(db, later)
                    assert updates.run_update(db, earlier)
                    stored.append(_stored(db))
    finally:
        engine.dispose()
    assert stored[0] == stored[1]


def test_an_announced_update_runs_without_a_database_poll(app_settings):
    """A commit hands its update to a thread: with the idle poll an hour away, the step's update
    is done and the pending updates were looked for once (at start)."""
    with TestClient(create_app(app_settings)) as client:
        client.app.state.update_worker.stop()
        polls = []

        def count(_conn, _cursor, statement, *_args) -> None:
            if "FROM learner_updates \nWHERE learner_updates.status =" in statement:
                polls.append(statement)

        event.listen(client.app.state.engine, "before_cursor_execute", count)
        worker = updates.UpdateWorker(client.app.state.sessionmaker, workers=2,
                                      poll_seconds=3600)
        worker.start()
        try:
            record = run_session(client, "test_a", Bot(np.random.default_rng(23)))
            with client.app.state.sessionmaker() as db:
                session_id = db.scalar(select(m.StudySession.id)
                                       .where(m.StudySession.token == record.token))
            done = wait_updates_done(client.app, session_id)
        finally:
            worker.stop()
            event.remove(client.app.state.engine, "before_cursor_execute", count)
    assert done and all(u.status == "done" for u in done)
    assert len(polls) == 1


def _block_state(options: int, update_id: int = 1) -> beliefs.BlockState:
    return beliefs.BlockState(upto_n=options - 1, ns=tuple(range(options)),
                              options=tuple(object() for _ in range(options)),
                              refs=tuple((i, "robot") for i in range(options)),
                              update_id=update_id, belief=None, seed=0, labels=None)


def test_remembered_blocks_are_bounded_by_the_options_they_hold():
    """A block's state holds its whole history (a Study A block of ~120 steps: ~600 kB), so the
    states are bounded by the Options they hold in all, least recently used out; a block's newer
    state replaces its old one in the count."""
    cache = beliefs.OptionsCache(blocks=100, block_options=10)
    cache.put_block(1, 0, _block_state(4))
    cache.put_block(2, 0, _block_state(4))
    assert cache.block(1, 0) is not None  # (1, 0) used: (2, 0) is the least recently used
    cache.put_block(3, 0, _block_state(4))  # 12 > 10
    assert cache.block(2, 0) is None
    assert cache.block(1, 0) is not None and cache.block(3, 0) is not None
    cache.put_block(3, 0, _block_state(6, update_id=2))  # 4 + 6: within the budget
    assert cache.block(1, 0) is not None and cache.block(3, 0).update_id == 2
    cache.put_block(4, 0, _block_state(12))  # alone over the budget: the newest is kept alone
    assert [cache.block(s, 0) is None for s in (1, 3, 4)] == [True, True, False]
    cache.put_block(5, 0, _block_state(1))
    assert cache.block(4, 0) is None and cache.block(5, 0) is not None


def test_the_default_block_budget_is_tens_of_thousands_of_options():
    """~2.5 kB per Options (Study A): the default keeps the states to ~100 MB per process, not the
    1-2 GB 4096 whole blocks came to; enough for every block of hundreds of participants at once."""
    cache = beliefs.OptionsCache()
    assert 10_000 <= cache.max_block_options <= 50_000
