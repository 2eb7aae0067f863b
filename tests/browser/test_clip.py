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
def server(tmp_path_factory) -> Iterator[live.LiveServer]:
    with live.sqlite_server(tmp_path_factory.mktemp("clip")) as srv:
        yield srv


def walked_to(server: live.LiveServer, kind: str, seed: int) -> str:
    """The URL of a session a bot walked to its first page of `kind`."""
    with httpx.Client(base_url=server.url) as client:
        record = run_session(client, "sys_a", Bot(np.random.default_rng(seed)), stop_at=kind)
    return f"{server.url}/s/{record.token}"


@pytest.fixture(scope="module")
def feedback_url(server) -> str:
    """A session a bot walked to its first feedback page."""
    return walked_to(server, "feedback", 2)


def test_the_clip_plays_to_the_end_and_replays(browser, feedback_url):
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(feedback_url)
    video = page.locator(VIDEO)
    # the Before picture until it plays: the clip starts there, so the picture never jumps back
    assert video.get_attribute("poster") == page.locator(".scene img").first.get_attribute("src")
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


PLAYING = (f"() => {{ const v = document.querySelector('{VIDEO}');"
           " return v && !v.paused && v.currentTime > 0 }")


def test_a_clip_not_ready_yet_is_asked_again_and_plays(browser, feedback_url):
    """A busy server answers 503 "not ready yet" after its wait bound and renders on into its
    cache (issue 26): the page keeps the still, asks again a little later, then plays the clip."""
    page = browser.new_page()
    asked: list[str] = []

    def first_refused(route):
        asked.append(route.request.url)
        if len(asked) == 1:
            route.fulfill(status=503, body="not ready yet")
        else:
            route.continue_()

    page.route("**/clip/**", first_refused)
    page.goto(feedback_url)
    page.wait_for_function(f"() => document.querySelector('{VIDEO}').hidden", timeout=WAIT_MS)
    assert page.locator(".scene img").nth(1).is_visible()  # the still while it waits
    page.wait_for_function(PLAYING, timeout=WAIT_MS)
    assert len(asked) >= 2 and "try=1" in asked[-1]
    assert page.locator(".scene img").nth(1).is_hidden()
CLIP_BOX = f"""() => {{ const r = document.querySelector('{VIDEO}').getBoundingClientRect();
    return [r.top, r.bottom, innerHeight,
            document.querySelector('[data-clip-loading]').hidden] }}"""


def test_on_a_phone_the_clip_plays_in_view_after_do_this(browser, server):
    """Issue 23: after "Do this" at 390x844 the page opens on the pictures, the clip plays there."""
    ctx = browser.new_context(viewport={"width": 390, "height": 844}, is_mobile=True,
                              has_touch=True)
    try:
        page = ctx.new_page()
        page.goto(walked_to(server, "action", 3))
        page.locator("form#step-form input[name=action]").first.check()
        page.locator("form#step-form button[type=submit]").click()
        page.wait_for_function(PLAYING, timeout=WAIT_MS)
        top, bottom, height, loading_hidden = page.evaluate(CLIP_BOX)
        assert top >= 0 and bottom <= height  # the whole clip box is on the screen
        assert loading_hidden  # the loading sign went away once it played
    finally:
        ctx.close()


def test_a_clip_below_the_fold_waits_until_it_is_scrolled_into_view(browser, feedback_url):
    ctx = browser.new_context(viewport={"width": 390, "height": 300}, is_mobile=True)
    try:
        page = ctx.new_page()
        page.goto(feedback_url)
        page.wait_for_function(f"() => document.querySelector('{VIDEO}').readyState >= 2",
                               timeout=WAIT_MS)  # it has arrived, yet
        assert page.evaluate(f"() => document.querySelector('{VIDEO}').currentTime") == 0
        assert not page.evaluate(PLAYING)  # it has not started off screen
        page.locator(VIDEO).scroll_into_view_if_needed()
        page.wait_for_function(PLAYING, timeout=WAIT_MS)
    finally:
        ctx.close()
