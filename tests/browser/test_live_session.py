"""The admin's live session page in Debian's chromium: a participant's new step (pending, then
in the history) appears without a reload, and no participant token is in the page."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import numpy as np
import pytest
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.db.models import StudySession
from tests.bots import Bot, run_session, submit
from tests.browser.test_participant_admin import (
    ADMIN,
    PASSWORD,
    WAIT_MS,
    admin_login,
    shot,
)
from tests.system import live

pytestmark = pytest.mark.browser


@pytest.fixture
def server(tmp_path) -> Iterator[live.LiveServer]:
    with live.sqlite_server(tmp_path) as srv:
        live.create_admin(srv.db_url, ADMIN, PASSWORD)
        yield srv


def _session_id(db_url: str, token: str) -> int:
    engine = create_engine(db_url)
    with Session(engine) as db:
        sid = db.scalar(select(StudySession.id).where(StudySession.token == token))
    engine.dispose()
    return sid


def test_live_session_page_shows_a_new_step_without_a_reload(browser, server):  # noqa: F811
    from playwright.sync_api import expect

    bot = Bot(np.random.default_rng(5))
    with httpx.Client(base_url=server.url, timeout=60) as participant:
        record = run_session(participant, live.TINY_STUDY_ID, bot, stop_at="action")
        sid = _session_id(server.db_url, record.token)
        context = browser.new_context(viewport={"width": 1400, "height": 900})
        page = context.new_page()
        try:
            admin_login(page, server.url)
            page.goto(f"{server.url}/admin/sessions/{sid}")
            page.wait_for_selector("#live")
            page.evaluate("window.__notReloaded = true")
            assert page.locator("#pending-step").count() == 0
            assert page.locator("#step-history tr.step-row").count() == 0

            action = record.final
            response = submit(participant, record.token, action, bot.answer(action))
            assert response.status_code == 200
            feedback = response.json()
            pending = page.locator("#pending-step")
            expect(pending).to_be_visible(timeout=WAIT_MS)
            expect(pending.locator(".robot-action")).to_have_text(
                feedback["context"]["robot_action"]["key"])
            expect(pending.locator(".human-action")).to_have_text(
                feedback["context"]["human_action"]["key"])
            shot(page, "admin_session_pending")

            assert submit(participant, record.token, feedback,
                          bot.answer(feedback)).status_code == 200
            expect(page.locator("#step-history tr.step-row")).to_have_count(1, timeout=WAIT_MS)
            expect(page.locator("#pending-step")).to_have_count(0, timeout=WAIT_MS)
            assert page.evaluate("window.__notReloaded === true")  # same document throughout
            assert record.token not in page.content()
        finally:
            context.close()
