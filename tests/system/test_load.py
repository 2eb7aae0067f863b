"""Concurrent participants over HTTP on a real server: no 5xx, the DB holds exactly what was sent.

SQLite runs one uvicorn worker (the embedded set-up); PostgreSQL runs gunicorn with two uvicorn
workers, so two processes write the same sessions' tables at once.
"""

from __future__ import annotations

import copy
import os
import threading

import httpx
import numpy as np
import pytest

from tests.bots import API, Bot
from tests.system import live
from tests.system.checks import check_all, wait_for_updates
from tests.system.driver import Ledger, Recorder, Sent, run_participants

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
    print(f"\nload: {n} participants, {len(recorder.rows)} requests, 5xx 0, "
          f"submitted {sum(expected.values())} records, stored {sum(stored.values())}")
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
    """N participants at once on SQLite: every step, label and snapshot stored exactly once; then
    every page of one session answered by 8 identical simultaneous POSTs (a double-clicking
    participant, a retrying proxy): each answer stored once."""
    with live.sqlite_server(tmp_path) as server:
        _run_and_check(server, N, seed=11)
        _identical_posts(server)


@pytest.mark.postgres
def test_postgres_two_workers(tmp_path):
    """N participants at once on PostgreSQL behind gunicorn with two uvicorn workers; then the
    identical-POST race, where the two workers compete for the session row."""
    if not live.postgres_admin_url():
        pytest.skip("IMPLIED_TEST_POSTGRES_URL is not set")
    with live.postgres_server(tmp_path, workers=2) as server:
        _run_and_check(server, N, seed=12)
        _identical_posts(server)


def _identical_posts(server: live.LiveServer, copies: int = 8) -> None:
    """The same feedback POSTed `copies` times at once: one 200, the rest 409, one step stored."""
    with httpx.Client(base_url=server.url, timeout=30) as client:
        data = client.post(f"{API}/studies/{live.TINY_STUDY_ID}/sessions", json={}).json()
        token, page, bot = data["token"], data["page"], Bot(np.random.default_rng(3))
        ledger = Ledger(token)
        while page["kind"] != "complete":
            payload = bot.answer(page)
            body = {"position": page["position"], "kind": page["kind"], "payload": payload}
            barrier = threading.Barrier(copies)
            results: list[httpx.Response] = []

            def post(body=body, barrier=barrier, results=results) -> None:
                with httpx.Client(base_url=server.url, timeout=60) as c:
                    barrier.wait()
                    results.append(c.post(f"{API}/sessions/{token}/submit", json=body))

            threads = [threading.Thread(target=post) for _ in range(copies)]
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            codes = sorted(r.status_code for r in results)
            assert codes == [200] + [409] * (copies - 1), (page["kind"], codes)
            ledger.sent.append(Sent(page["kind"], page["position"], payload, acked=True))
            page = next(r for r in results if r.status_code == 200).json()
    wait_for_updates(server.db_url)
    problems, expected, stored = check_all(server.db_url, [ledger])
    assert problems == [] and stored == expected




@pytest.mark.postgres
def test_workers_loading_the_studies_at_once_on_a_fresh_database(monkeypatch):
    """Each gunicorn worker runs load_studies at start; two at once on a fresh DB must both
    succeed (seen live: one worker failed with UniqueViolation on pk_studies, and gunicorn shut
    down with "Worker failed to boot")."""
    if not live.postgres_admin_url():
        pytest.skip("IMPLIED_TEST_POSTGRES_URL is not set")
    from sqlalchemy.orm import Session

    from app.db.engine import make_engine
    from app.study import loading

    barrier = threading.Barrier(2, timeout=10)
    original = loading.store_version

    def in_step(*args, **kwargs):
        barrier.wait()  # both workers look for the study before either has committed it
        return original(*args, **kwargs)

    monkeypatch.setattr(loading, "store_version", in_step)
    with live.fresh_postgres() as url:
        live.migrate(url)
        engine = make_engine(url)
        errors: list[BaseException] = []

        def worker() -> None:
            try:
                with Session(engine) as db:
                    loading.load_studies(db, [live.TINY_STUDY])
            except BaseException as exc:  # reported below
                errors.append(exc)

        threads = [threading.Thread(target=worker) for _ in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        engine.dispose()
    assert errors == []
