"""Concurrent participants over HTTP on a real server: no 5xx, the DB holds exactly what was sent.

SQLite runs one uvicorn worker (the embedded set-up); PostgreSQL runs gunicorn with two uvicorn
workers, so two processes write the same sessions' tables at once.
"""

from __future__ import annotations

import copy
import os

import pytest

from tests.system import live
from tests.system.checks import check_all, wait_for_updates
from tests.system.driver import Recorder, run_participants

pytestmark = pytest.mark.slow
N = int(os.environ.get("IMPLIED_TEST_LOAD_N", "8"))


def _run_and_check(server: live.LiveServer, n: int, seed: int) -> None:
    recorder = Recorder()
    ledgers = run_participants(server.url, live.TINY_STUDY_ID, n, seed, recorder)
    assert recorder.server_errors() == [], server.log()
    assert len(ledgers) == n
    assert len({lg.token for lg in ledgers}) == n
    statuses = wait_for_updates(server.db_url)
    assert set(statuses) == {"done"}, statuses
    problems, expected, stored = check_all(server.db_url, ledgers)
    assert problems == []
    assert stored == expected
    assert expected["steps"] >= 2 * n and expected["labels"] > 0  # the sessions did real work
    _checker_sees_a_lost_label(server, ledgers[0])


def _checker_sees_a_lost_label(server: live.LiveServer, ledger) -> None:
    """The comparison is not vacuous: a ledger with one label flipped no longer matches."""
    forged = copy.deepcopy(ledger)
    feedback = next(s for s in forged.sent if s.kind == "feedback" and s.payload["robot_labels"])
    key = next(iter(feedback.payload["robot_labels"]))
    feedback.payload["robot_labels"][key] = not feedback.payload["robot_labels"][key]
    problems, _, _ = check_all(server.db_url, [forged])
    assert any("labels" in p for p in problems), problems


def test_sqlite_one_worker(tmp_path):
    """N participants at once on SQLite: every step, label and snapshot stored exactly once."""
    with live.sqlite_server(tmp_path) as server:
        _run_and_check(server, N, seed=11)


@pytest.mark.postgres
def test_postgres_two_workers(tmp_path):
    """N participants at once on PostgreSQL behind gunicorn with two uvicorn workers."""
    if not live.postgres_admin_url():
        pytest.skip("IMPLIED_TEST_POSTGRES_URL is not set")
    with live.postgres_server(tmp_path, workers=2) as server:
        _run_and_check(server, N, seed=12)
