"""kill -9 under load: sessions resume at their step, acked answers are stored exactly once, and
learner updates a kill interrupted are completed after the restart.

Participants run whole sessions back to back while the server is SIGKILLed at seeded random
moments and restarted on the same DB. A participant whose request dies asks for its current page:
it must be the page it was on, or the next one when the lost request had committed.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.db.models import LearnerUpdate
from tests.system import live
from tests.system.checks import check_all, engine_for, wait_for_updates
from tests.system.driver import Recorder, run_during

pytestmark = pytest.mark.slow
KILLS = int(os.environ.get("IMPLIED_TEST_KILLS", "10"))
N = 4


def _open_updates(db_url: str) -> int:
    engine = engine_for(db_url)
    try:
        with Session(engine) as db:
            return db.scalar(select(func.count()).select_from(LearnerUpdate)
                             .where(LearnerUpdate.status.in_(("pending", "running"))))
    finally:
        engine.dispose()


def _kill_loop(server: live.LiveServer, rng: np.random.Generator, report: dict) -> None:
    """KILLS times: let the load run a random while, SIGKILL, note open updates, restart."""
    for _ in range(KILLS):
        time.sleep(float(rng.uniform(0.2, 1.0)))
        server.kill()
        report["open_at_kill"].append(_open_updates(server.db_url))
        server.start()


def _kill_run(server: live.LiveServer, seed: int) -> None:
    rng = np.random.default_rng(seed)
    recorder = Recorder()
    report: dict = {"open_at_kill": []}
    ledgers = run_during(server.url, live.TINY_STUDY_ID, N, seed, recorder,
                         lambda: _kill_loop(server, rng, report), resilient=True, patience=90)
    assert server.starts == KILLS + 1
    assert recorder.server_errors() == [], server.log()
    statuses = wait_for_updates(server.db_url)
    assert set(statuses) == {"done"}, statuses  # interrupted updates were completed
    problems, expected, stored = check_all(server.db_url, ledgers)
    assert problems == []
    assert stored == expected
    resumed = sum(lg.resumed for lg in ledgers)
    lost_acks = sum(1 for lg in ledgers for s in lg.sent if not s.acked)
    print(f"\nfaults: {KILLS} kills, {len(ledgers)} sessions, {resumed} resumes, "
          f"{lost_acks} committed-but-unacked submissions, open updates at kills "
          f"{report['open_at_kill']}, submitted {dict(expected)} stored {dict(stored)}")
    assert resumed > 0  # the kills did hit participants mid-session
    assert sum(report["open_at_kill"]) > 0  # and left learner updates to finish after restart


def test_sqlite_kill9(tmp_path):
    """SQLite, one uvicorn worker, killed KILLS times under load."""
    with live.sqlite_server(tmp_path) as server:
        _kill_run(server, seed=21)


@pytest.mark.postgres
def test_postgres_kill9(tmp_path):
    """PostgreSQL, gunicorn with two uvicorn workers, killed KILLS times under load."""
    if not live.postgres_admin_url():
        pytest.skip("IMPLIED_TEST_POSTGRES_URL is not set")
    with live.postgres_server(tmp_path, workers=2) as server:
        _kill_run(server, seed=22)
