"""The dashboard at a laptop's 1280x900 in Debian's chromium: the sessions table fits the window
(no horizontal scroll, every column shown), the export and payments controls keep one line each,
a session without a completion code shows a dash with a text for screen readers (not an empty code
box), and the live part of the session page is a section with its own heading."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import numpy as np
import pytest

from tests.bots import Bot, run_session
from tests.browser.test_participant_admin import ADMIN, PASSWORD, admin_login, shot
from tests.system import live

pytestmark = pytest.mark.browser
LAPTOP = {"width": 1280, "height": 900}
NO_CODE = "no completion code"
ON_A_STEP = "60a1b2c3d4e5f60718293a4b"  # the PROLIFIC_PID of the session still on a step


@pytest.fixture
def server(tmp_path) -> Iterator[live.LiveServer]:
    with live.sqlite_server(tmp_path) as srv:
        live.create_admin(srv.db_url, ADMIN, PASSWORD)
        yield srv


def _sessions(url: str) -> None:
    """A finished recruit (its code), one still on a step, one without any recruitment id: the
    widest values a row holds (24-character PROLIFIC_PID, a long label, 32-character ids)."""
    with httpx.Client(base_url=url, timeout=60) as client:
        run_session(client, live.TINY_STUDY_ID, Bot(np.random.default_rng(1)),
                    {"PROLIFIC_PID": "5f0c2a9be1d34c7a8b6e4f21"})
        run_session(client, live.TINY_STUDY_ID, Bot(np.random.default_rng(2)),
                    {"PROLIFIC_PID": ON_A_STEP}, stop_at="action")
        run_session(client, live.TINY_STUDY_ID, Bot(np.random.default_rng(3)), stop_at="consent")


def test_sessions_table_fits_a_laptop_window_and_live_part_has_a_heading(browser, server):
    _sessions(server.url)
    context = browser.new_context(viewport=LAPTOP)
    page = context.new_page()
    try:
        admin_login(page, server.url)
        page.goto(f"{server.url}/admin/studies/{live.TINY_STUDY_ID}")
        page.wait_for_selector("#sessions")
        shot(page, "admin_study_1280")
        width = page.evaluate("document.scrollingElement.scrollWidth")
        assert width <= page.evaluate("window.innerWidth"), f"page {width} px wide"
        table = page.locator("table#session-table")
        right = table.evaluate("t => t.getBoundingClientRect().right")
        assert right <= page.evaluate("document.documentElement.clientWidth")
        assert table.evaluate("t => t.scrollWidth <= t.parentElement.clientWidth")
        assert table.locator("tr.session").count() == 3
        for row in page.locator(".export-fields").all():  # each row of export controls: one line
            boxes = row.evaluate("r => [...r.children].map(c => {"
                                 "const b = c.getBoundingClientRect(); return [b.top, b.bottom]})")
            assert max(t for t, _ in boxes) < min(b for _, b in boxes), \
                f"export controls wrap: {row.inner_text()!r}"

        codes = table.locator("td.completion")
        shown = [c.locator("code").inner_text().strip() for c in codes.all()
                 if c.locator("code").count()]
        assert len(shown) == 1 and shown[0]  # the finished recruit's code
        missing = [c for c in codes.all() if c.locator("code").count() == 0]
        assert len(missing) == 2
        for cell in missing:  # a dash, and words for a screen reader; no empty code box
            assert cell.locator(".visually-hidden").inner_text() == NO_CODE
            assert cell.locator("[aria-hidden=true]").inner_text() == "–"

        table.locator("tr.session", has_text=ON_A_STEP).locator("a").first.click()
        page.wait_for_selector("#live")
        shot(page, "admin_session_1280")
        live_part = page.locator("section#live")
        heading = live_part.locator("h2").first
        assert heading.inner_text().strip().startswith("Live")
        labelled = live_part.get_attribute("aria-labelledby")
        assert labelled and heading.get_attribute("id") == labelled
        assert page.evaluate("document.scrollingElement.scrollWidth <= window.innerWidth")
    finally:
        context.close()
