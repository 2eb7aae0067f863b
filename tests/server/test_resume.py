"""A restart mid-step resumes every session where it was and re-runs interrupted updates."""

from __future__ import annotations

import numpy as np
from sqlalchemy import delete, select, update

from app.db import models as m
from app.main import create_app
from tests.bots import Bot, continue_session, run_session
from tests.conftest import TestClient
from tests.server.test_bot_sessions import check_stored, wait_updates_done


def test_restart_mid_step_resumes_and_reruns_the_update(app_settings):
    bot = Bot(np.random.default_rng(11), simulated=True)
    with TestClient(create_app(app_settings)) as client:
        record = run_session(client, "test_a", bot, stop_at="feedback")
        page = record.final
        payload = bot.answer(page)
        response = client.post(f"/api/v1/sessions/{record.token}/submit", json={
            "position": page["position"], "kind": "feedback", "payload": payload})
        assert response.status_code == 200
        from tests.bots import Submitted

        record.submissions.append(Submitted("feedback", page["position"], payload,
                                            page["context"]))
        next_page = response.json()
        wait_updates_done(client.app, 1)
        factory = client.app.state.sessionmaker
        # what a kill -9 between the worker's claim and its final commit leaves behind
        with factory() as db:
            upd = db.scalars(select(m.LearnerUpdate)).one()
            db.execute(delete(m.DerivedLabel).where(m.DerivedLabel.update_id == upd.id))
            db.execute(delete(m.BeliefSnapshot).where(m.BeliefSnapshot.update_id == upd.id))
            db.execute(update(m.LearnerUpdate).where(m.LearnerUpdate.id == upd.id)
                       .values(status="running", finished_at=None))
            db.commit()
    with TestClient(create_app(app_settings)) as client:
        updates = wait_updates_done(client.app, 1)
        assert [u.status for u in updates] == ["done"]
        assert updates[0].attempts == 2
        with client.app.state.sessionmaker() as db:
            phases = sorted(db.scalars(select(m.BeliefSnapshot.phase).where(
                m.BeliefSnapshot.update_id == updates[0].id)).all())
        assert phases == ["after", "before"]
        assert client.get(f"/api/v1/sessions/{record.token}").json() == next_page
        record = continue_session(client, record, next_page, bot)
        assert record.final["kind"] == "complete"
        check_stored(client.app, record, "test_a")


def test_the_rerun_gives_the_same_belief(app_settings):
    """Updates are deterministic from the block seed, so a re-run stores what the first did."""
    bot = Bot(np.random.default_rng(12))
    with TestClient(create_app(app_settings)) as client:
        record = run_session(client, "test_a", bot, stop_at="feedback")
        page = record.final
        client.post(f"/api/v1/sessions/{record.token}/submit", json={
            "position": page["position"], "kind": "feedback", "payload": bot.answer(page)})
        wait_updates_done(client.app, 1)
        factory = client.app.state.sessionmaker
        with factory() as db:
            upd = db.scalars(select(m.LearnerUpdate)).one()
            first = db.scalars(select(m.BeliefSnapshot.samples).where(
                m.BeliefSnapshot.update_id == upd.id, m.BeliefSnapshot.phase == "after")).one()
            db.execute(delete(m.DerivedLabel).where(m.DerivedLabel.update_id == upd.id))
            db.execute(delete(m.BeliefSnapshot).where(m.BeliefSnapshot.update_id == upd.id))
            db.execute(update(m.LearnerUpdate).values(status="pending"))
            db.commit()
        wait_updates_done(client.app, 1)
        with factory() as db:
            again = db.scalars(select(m.BeliefSnapshot.samples).where(
                m.BeliefSnapshot.update_id == upd.id, m.BeliefSnapshot.phase == "after")).one()
    assert np.array_equal(np.asarray(first), np.asarray(again))


def test_reopening_the_study_link_with_the_same_prolific_id_resumes(app_client):
    """A participant who closed the tab gets their own session back, not a second assignment
    (by the same Prolific SESSION_ID: the PID alone is refused, issue 20)."""
    ids = {"PROLIFIC_PID": "5f1e2d3c4b5a697887766554", "STUDY_ID": "s1",
           "SESSION_ID": "5f1e2d3c4b5a6978877665aa"}
    first = app_client.post("/api/v1/studies/test_a/sessions", json={"recruitment": ids})
    assert first.status_code == 201, first.text
    token = first.json()["token"]
    page = first.json()["page"]
    moved = app_client.post(f"/api/v1/sessions/{token}/submit", json={
        "position": page["position"], "kind": "consent", "payload": {"consent": True}})
    assert moved.status_code == 200, moved.text
    again = app_client.post("/api/v1/studies/test_a/sessions", json={"recruitment": ids})
    assert again.json()["token"] == token
    assert again.json()["page"] == moved.json()
    bare = app_client.post("/api/v1/studies/test_a/sessions", json={"recruitment": {
        "PROLIFIC_PID": ids["PROLIFIC_PID"], "STUDY_ID": "s1"}})
    assert bare.status_code == 409 and token not in bare.text
    other = app_client.post("/api/v1/studies/test_a/sessions",
                            json={"recruitment": {"PROLIFIC_PID": "another"}})
    assert other.json()["token"] != token
    with app_client.app.state.sessionmaker() as db:
        assert len(db.scalars(select(m.StudySession)).all()) == 2
