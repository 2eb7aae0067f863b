"""Server-owned position: refresh, back button, double submit, stale and concurrent POSTs."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from sqlalchemy import func, select

from app.db import models as m
from app.db.base import Base
from app.study import flow
from tests.bots import Bot, run_session, submit

API = "/api/v1"


def row_counts(app) -> dict[str, int]:
    """Rows per table: what a refused request must leave unchanged."""
    with app.state.sessionmaker() as db:
        return {t.name: db.scalar(select(func.count()).select_from(t))
                for t in Base.metadata.sorted_tables}


def to_kind(client, kind: str, seed: int = 1):
    """A session walked by a random bot up to the first page of `kind`."""
    record = run_session(client, "test_a", Bot(np.random.default_rng(seed)), stop_at=kind)
    return record.token, record.final


def test_refresh_shows_the_same_page(app_client):
    token, page = to_kind(app_client, "action")
    again = app_client.get(f"{API}/sessions/{token}").json()
    assert again == page


def test_back_button_post_changes_nothing_and_returns_current(app_client):
    token, page = to_kind(app_client, "action")
    old = {"position": page["position"] - 1, "kind": "preference", "payload": {"option": "B"}}
    before = row_counts(app_client.app)
    response = app_client.post(f"{API}/sessions/{token}/submit", json=old)
    assert response.status_code == 409
    assert response.json()["page"] == page
    assert row_counts(app_client.app) == before


def test_double_submit_stores_one_step(app_client):
    token, page = to_kind(app_client, "feedback")
    payload = Bot(np.random.default_rng(0)).answer(page)
    first = submit(app_client, token, page, payload)
    second = submit(app_client, token, page, payload)
    assert first.status_code == 200 and second.status_code == 409
    assert second.json()["page"] == first.json()
    assert row_counts(app_client.app)["steps"] == 1


def test_wrong_kind_at_current_position_is_stale(app_client):
    token, page = to_kind(app_client, "action")
    response = app_client.post(f"{API}/sessions/{token}/submit", json={
        "position": page["position"], "kind": "feedback", "payload": {}})
    assert response.status_code == 409


@pytest.mark.parametrize("kind", ["action", "feedback"])
def test_eight_concurrent_identical_posts_store_once(app_client, kind):
    token, page = to_kind(app_client, kind)
    payload = Bot(np.random.default_rng(0)).answer(page)
    factory = app_client.app.state.sessionmaker
    barrier = threading.Barrier(8)
    outcomes: list[str] = []

    def post() -> None:
        with factory() as db:
            barrier.wait()
            try:
                flow.submit(db, token, page["position"], page["kind"], payload)
                outcomes.append("ok")
            except flow.StaleSubmission:
                outcomes.append("stale")

    threads = [threading.Thread(target=post) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert sorted(outcomes) == ["ok"] + ["stale"] * 7
    counts = row_counts(app_client.app)
    assert counts["steps"] == (1 if kind == "feedback" else 0)
    with factory() as db:
        sess = db.scalars(select(m.StudySession).where(m.StudySession.token == token)).one()
    assert sess.position == page["position"] + 1
