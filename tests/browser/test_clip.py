"""The feedback page's motion clip in Debian's chromium against a live server: it plays to the
end (muted autoplay) and offers a replay; reduced motion keeps the stills; a failed clip falls
back to the stills without showing an error."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import numpy as np
import pytest

from tests.bots import Bot, run_session
from tests.browser.conftest import launch_chromium
from tests.system import live

pytestmark = pytest.mark.browser
WAIT_MS = 60_000
VIDEO = "video[data-clip]"


@pytest.fixture(scope="module")
def browser() -> Iterator:
    """Chromium that autoplays muted video without a user gesture, as the page expects."""
    yield from launch_chromium(("--autoplay-policy=no-user-gesture-required",))


@pytest.fixture(scope="module")
def feedback_url(tmp_path_factory) -> Iterator[str]:
    """A live server and a session a bot walked to its first feedback page."""
    tmp = tmp_path_factory.mktemp("clip")
    with live.sqlite_server(tmp) as server, httpx.Client(base_url=server.url) as client:
        record = run_session(client, "sys_a", Bot(np.random.default_rng(2)), stop_at="feedback")
        yield f"{server.url}/s/{record.token}"


def test_the_clip_plays_to_the_end_and_replays(browser, feedback_url):
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(feedback_url)
    video = page.locator(VIDEO)
    assert video.get_attribute("poster").endswith(".jpg")  # the After picture until it plays
    page.wait_for_function(f"() => document.querySelector('{VIDEO}').ended", timeout=WAIT_MS)
    assert page.evaluate(f"() => document.querySelector('{VIDEO}').muted")
    assert page.evaluate(f"() => document.querySelector('{VIDEO}').duration") >= 1.4
    replay = page.get_by_role("button", name="Replay the step")
    replay.click()
    page.wait_for_function(f"() => document.querySelector('{VIDEO}').ended", timeout=WAIT_MS)
    assert not errors


def test_reduced_motion_shows_the_stills(browser, feedback_url):
    context = browser.new_context(reduced_motion="reduce")
    page = context.new_page()
    page.goto(feedback_url)
    page.wait_for_load_state("load")
    assert page.locator(VIDEO).is_hidden()
    assert page.locator(".scene img").nth(1).is_visible()
    assert page.evaluate(f"() => document.querySelector('{VIDEO}').currentSrc") == ""
    context.close()


def test_a_failed_clip_falls_back_to_the_stills_silently(browser, feedback_url):
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.route("**/clip/**", lambda route: route.fulfill(status=503, body="unavailable"))
    page.goto(feedback_url)
    page.wait_for_function(f"() => document.querySelector('{VIDEO}').hidden", timeout=WAIT_MS)
    assert page.locator(".scene img").nth(1).is_visible()
    assert page.get_by_role("button", name="Replay the step").is_hidden()
    assert "unavailable" not in page.content() and not errors
