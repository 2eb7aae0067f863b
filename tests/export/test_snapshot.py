"""Readers never stall participants, and an export reads one snapshot (issue 12), both backends.

An export's snapshot transaction is held open half-way (sessions table read) while the
participant answers two more pages; each answer commits at once (with the old ``BEGIN IMMEDIATE``
reader it waited out the 30 s busy timeout and failed with "database is locked"), and the rest of
the export still shows the session as it was at the snapshot, not torn.
"""

from __future__ import annotations

import warnings

import numpy as np
from sqlalchemy import event

from app.db.engine import snapshot
from app.export import tables
from tests.admin.conftest import PASSWORD, admin_app, login, run_bot, session_id_of
from tests.bots import Bot, run_session, submit
from tests.conftest import make_settings
from tests.export.conftest import wait_for_updates

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient


def _answer(client, token: str, bot: Bot, page: dict) -> dict:
    response = submit(client, token, page, bot.answer(page))
    assert response.status_code == 200, response.text  # no 5xx, no lock error
    return response.json()


def _to_next(client, token: str, bot: Bot, page: dict, kind: str) -> dict:
    page = _answer(client, token, bot, page)
    while page["kind"] != kind:
        page = _answer(client, token, bot, page)
    return page


def test_a_submission_during_an_export_commits_and_the_export_is_its_snapshot(db_url, tmp_path):
    with TestClient(admin_app(make_settings(db_url, tmp_path))) as client:
        bot = Bot(np.random.default_rng(4))
        record = run_session(client, "test_a", bot, stop_at="feedback")
        page = _to_next(client, record.token, bot, record.final, "feedback")  # one step stored
        factory = client.app.state.sessionmaker
        with factory() as db:
            snapshot(db)
            stream = tables.stream(db, "test_a")
            name, rows = next(stream)
            sessions_then = list(rows)  # the snapshot is taken here
            assert name == "sessions" and len(sessions_then) == 1
            page = _to_next(client, record.token, bot, page, "feedback")  # commits step 2
            page = _answer(client, record.token, bot, page)  # commits step 3
            rest = {name: list(rows) for name, rows in stream}
            db.rollback()
        with factory() as db:
            now = tables.build(db, "test_a")
    position_then = sessions_then[0]["position"]
    assert now["sessions"][0]["position"] > position_then
    assert len(now["steps"]) == len(rest["steps"]) + 2 == 3
    step_ids = {s["step_id"] for s in rest["steps"]}
    for table in ("labels", "explicit_feedback", "choices", "actions_offered", "timings"):
        assert {r["step_id"] for r in rest[table]} == step_ids, table  # nothing of steps 2-3
    assert all(e["position"] is None or e["position"] <= position_then for e in rest["events"])
    done = {u["update_id"] for u in rest["updates"] if u["status"] == "done"}
    assert {d["update_id"] for d in rest["derived_labels"]} <= done


def test_dashboard_views_never_take_the_write_lock(db_url, tmp_path):
    """Every admin GET reads through a deferred transaction (SQLite) / plain reads (PostgreSQL)."""
    with TestClient(admin_app(make_settings(db_url, tmp_path))) as client:
        from app.admin.auth import create_user

        with client.app.state.sessionmaker() as db:
            create_user(db, "alice", PASSWORD, "admin")
            db.commit()
        sid = session_id_of(client, run_bot(client).token)
        assert login(client).status_code == 303
        wait_for_updates(client)  # the learner's own writes are not the dashboard's
        statements: list[str] = []

        def record(_conn, _cursor, statement, *_args) -> None:
            statements.append(statement)

        engine = client.app.state.engine
        event.listen(engine, "before_cursor_execute", record)
        try:
            for url in ("/admin/", "/admin/studies/test_a", "/admin/studies/test_a/sessions",
                        f"/admin/sessions/{sid}", f"/admin/sessions/{sid}/blocks/0/belief.svg",
                        f"/admin/sessions/{sid}/blocks/0/f1.svg", "/admin/audit", "/healthz"):
                response = client.get(url)
                assert response.status_code == 200, (url, response.status_code)
        finally:
            event.remove(engine, "before_cursor_execute", record)
    assert any(s.lstrip().upper().startswith("SELECT") for s in statements)
    writes = [s for s in statements if s.split(None, 1)[0].upper() in
              ("INSERT", "UPDATE", "DELETE")]
    # the one write: the session page view is audited (issue 13), in a short write transaction
    # of its own after the page's reads
    assert len(writes) == 1 and writes[0].upper().startswith("INSERT INTO AUDIT_LOG")
    assert len([s for s in statements if "IMMEDIATE" in s.upper()]) <= 1
