"""The live session page: the pending step as soon as it exists, polling that answers 204 until
something changes, and no participant token anywhere in the admin pages."""

from __future__ import annotations

import re

import numpy as np
from sqlalchemy import select

from app.db.admin_models import AuditEntry
from app.db.models import StudySession
from tests.admin.conftest import login, session_id_of
from tests.bots import Bot, continue_session, run_session, submit


def _tokens(client) -> list[str]:
    with client.app.state.sessionmaker() as db:
        return list(db.scalars(select(StudySession.token)))


def test_pending_step_is_shown_live_and_no_page_holds_a_participant_token(client):
    bot = Bot(np.random.default_rng(3))
    record = run_session(client, "test_a", bot, stop_at="feedback")
    run_session(client, "test_a", Bot(np.random.default_rng(4)))  # another, finished session
    sid = session_id_of(client, record.token)
    login(client)
    page = client.get(f"/admin/sessions/{sid}")
    assert page.status_code == 200
    pending = record.final["context"]
    assert 'id="pending-step"' in page.text
    assert pending["human_action"]["key"] in page.text
    assert pending["robot_action"]["key"] in page.text
    stamp = re.search(r'data-stamp="([^"]+)"', page.text).group(1)

    pages = [page.text, client.get("/admin/studies/test_a").text, client.get("/admin/").text,
             client.get(f"/admin/sessions/{sid}/live").text, client.get("/admin/audit").text]
    tokens = _tokens(client)
    assert len(tokens) == 2
    for html in pages:
        for token in tokens:
            assert token not in html
    assert "/s/" not in page.text  # no participant route at all

    unchanged = client.get(f"/admin/sessions/{sid}/live", params={"since": stamp})
    assert unchanged.status_code == 204
    response = submit(client, record.token, record.final, bot.answer(record.final))
    assert response.status_code == 200
    changed = client.get(f"/admin/sessions/{sid}/live", params={"since": stamp})
    assert changed.status_code == 200 and "<html" not in changed.text
    assert 'id="pending-step"' not in changed.text  # the step was answered
    assert pending["robot_action"]["key"] in changed.text  # now in the step history
    continue_session(client, record, response.json(), bot, stop_at="feedback")

    ref = re.search(rf"/admin/sessions/{sid}/img/(e\d+t\d+)\.jpg",
                    client.get(f"/admin/sessions/{sid}").text).group(1)
    image = client.get(f"/admin/sessions/{sid}/img/{ref}.jpg")
    assert image.status_code == 200 and image.content[:2] == b"\xff\xd8"
    assert client.get(f"/admin/sessions/{sid}/img/e999999t0.jpg").status_code == 404
    with client.app.state.sessionmaker() as db:
        seen = list(db.scalars(select(AuditEntry).where(AuditEntry.action == "view_image")))
    assert [(e.target, e.detail["ref"]) for e in seen] == [(f"session:{sid}", ref)]
