"""The step pages in Debian's chromium against a live server: nothing lost in the browser,
readable pictures, the layout on a desktop and a phone, keyboard use and focus after a swap."""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator

import pytest
from playwright.sync_api import Error as PlaywrightError
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from app.db.models import Step, StudySession, UnchosenLabel
from tests.system import live

pytestmark = pytest.mark.browser
DESKTOP = {"width": 1280, "height": 900}
PHONE = {"width": 390, "height": 844}
FRAME = (1280, 960)  # the server's render size: the item labels' size depends on it
WAIT_MS = 30_000
PANEL = 'aside[aria-label="Your task"]'  # the task panel (issue 11 item 1)


@pytest.fixture(scope="module")
def server(tmp_path_factory) -> Iterator[live.LiveServer]:
    """One live server for the module; every test starts its own session in a new context."""
    env = {"IMPLIED_RENDER_WIDTH": str(FRAME[0]), "IMPLIED_RENDER_HEIGHT": str(FRAME[1])}
    with live.sqlite_server(tmp_path_factory.mktemp("steps"), extra_env=env) as srv:
        yield srv


@pytest.fixture
def context(browser):
    # the still pictures are what these tests measure: with motion the clip plays over the After
    # picture (tests/browser/test_clip.py covers that), so the participant asked for no motion
    ctx = browser.new_context(viewport=DESKTOP, reduced_motion="reduce")
    yield ctx
    ctx.close()


def kind_of(page) -> str:
    return page.locator("form#step-form input[name=kind]").get_attribute("value")


def position_of(page) -> int:
    return int(page.locator("form#step-form input[name=position]").get_attribute("value"))


def pictures_loaded(page) -> None:
    page.wait_for_function(
        "() => Array.from(document.images).every(i => i.complete && i.naturalWidth > 0)",
        timeout=WAIT_MS)


def answer(page, attempt: int = 0) -> None:
    """Fill the shown step form without submitting it: the first choice everywhere, the next one
    on the next attempt at the same kind of page (a quiz question answered wrongly comes back)."""
    form = page.locator("form#step-form")
    for box in form.locator("input[type=checkbox]").all():
        box.check()
    names = form.locator("input[type=radio]").evaluate_all("els => els.map(e => e.name)")
    for name in dict.fromkeys(names):
        group = form.locator(f'input[type=radio][name="{name}"]')
        group.nth(attempt % group.count()).check()
    for number in form.locator("input[type=number]").all():
        number.fill("30")


def submit(page) -> None:
    """Submit and wait until another page (or the completion code) is shown."""
    before = position_of(page)
    page.locator("form#step-form button[type=submit]").click()
    wait_past(page, before)


def wait_past(page, position: int) -> None:
    page.wait_for_function(
        "p => document.querySelector('#completion-code') || Number((document.querySelector("
        "'form#step-form input[name=position]') || {}).value) !== p", arg=position,
        timeout=WAIT_MS)


def begin(context, base: str):
    """A new lab-mode session (no recruitment id) in `context`; returns its page."""
    page = context.new_page()
    page.goto(f"{base}/start/{live.TINY_STUDY_ID}")
    page.locator("button[type=submit]").click()
    page.wait_for_selector("form#step-form")
    return page


def go_to(page, kind: str) -> None:
    """Answer pages until one of `kind` is shown."""
    previous, attempt = "", 0
    for _ in range(40):
        shown = kind_of(page)
        if shown == kind:
            pictures_loaded(page)
            return
        attempt = attempt + 1 if shown == previous else 0
        previous = shown
        answer(page, attempt)
        submit(page)
    raise AssertionError(f"no {kind} page reached")


def token_of(page) -> str:
    return page.url.split("/s/", 1)[1].split("?")[0].strip("/")


def db_session(server) -> Session:
    return Session(create_engine(server.db_url))


def steps_of(server, token: str) -> list[Step]:
    with db_session(server) as db:
        sess = db.scalars(select(StudySession).where(StudySession.token == token)).one()
        steps = db.scalars(select(Step).where(Step.session_id == sess.id)).all()
        db.expunge_all()
        return list(steps)


def label_choices(page) -> dict[str, str]:
    return page.locator("form#step-form input[type=radio]:checked").evaluate_all(
        "els => Object.fromEntries(els.map(e => [e.name, e.value]))")


# --- nothing lost in the browser ----------------------------------------------------------------


def test_reload_keeps_ticked_labels_until_the_page_is_answered(server, context):
    page = begin(context, server.url)
    go_to(page, "feedback")
    position = position_of(page)
    page.locator("input[name=feedback][value=reject]").check()
    rows = page.locator("fieldset.label-row")
    assert rows.count() >= 2
    rows.nth(0).locator("input[value=reject]").check()
    rows.nth(1).locator("input[value=accept]").check()
    ticked = label_choices(page)
    page.reload()
    pictures_loaded(page)
    assert label_choices(page) == ticked
    answer_rest(page)
    submit(page)
    page.wait_for_function(  # the answered page's draft is dropped once the next one is shown
        "p => Object.keys(sessionStorage).every(k => !k.startsWith('implied-') ||"
        " !k.includes(':' + p + ':'))", arg=position, timeout=WAIT_MS)
    assert page.evaluate("Object.keys(sessionStorage).length") <= 1


def answer_rest(page) -> None:
    """Tick the first choice of every group still unanswered."""
    names = page.locator("form#step-form input[type=radio]").evaluate_all(
        "els => els.map(e => e.name)")
    for name in dict.fromkeys(names):
        if not page.locator(f'input[type=radio][name="{name}"]:checked').count():
            page.locator(f'input[type=radio][name="{name}"]').first.check()


def fail(route, how: str) -> None:
    """A dropped connection, or a proxy's 502 page (not one of ours)."""
    if route.request.method != "POST":
        route.continue_()
    elif how == "abort":
        route.abort("connectionfailed")
    else:
        route.fulfill(status=502, content_type="text/html", body="<h1>502 Bad Gateway</h1>")


@pytest.mark.parametrize("how", ["abort", "502"])
def test_a_failed_send_says_so_keeps_the_answers_and_the_retry_stores_one_step(server, context,
                                                                                how):
    page = begin(context, server.url)
    go_to(page, "feedback")
    token, position = token_of(page), position_of(page)
    answer(page)
    page.locator("fieldset.label-row").last.locator("input[value=reject]").check()
    entered = label_choices(page)
    page.route("**/s/*", lambda route: fail(route, how))
    page.locator("form#step-form button[type=submit]").click()
    box = page.locator("#send-error")
    box.wait_for(state="visible", timeout=WAIT_MS)
    assert "not been sent" in box.inner_text() and box.get_attribute("role") == "alert"
    assert position_of(page) == position and label_choices(page) == entered
    assert steps_of(server, token) == []
    page.unroute("**/s/*")
    page.locator("#send-error button[data-retry]").click()
    wait_past(page, position)
    steps = steps_of(server, token)
    assert len(steps) == 1
    with db_session(server) as db:
        labels = dict(db.execute(select(UnchosenLabel.agent + ":" + UnchosenLabel.action_key,
                                        UnchosenLabel.accepted)
                                 .where(UnchosenLabel.step_id == steps[0].id)).all())
    expected = {k.replace("_label:", ":", 1): v == "accept" for k, v in entered.items()
                if "_label:" in k}
    assert labels == expected


def test_a_second_tabs_answer_is_not_stored_and_the_page_says_so(server, context):
    page = begin(context, server.url)
    go_to(page, "action")
    other = context.new_page()
    other.goto(page.url)
    pictures_loaded(other)
    actions = page.locator("input[name=action]")
    page.locator("input[name=action]").first.check()
    chosen = actions.first.get_attribute("value")
    submit(page)
    assert kind_of(page) == "feedback"
    other.locator("input[name=action]").last.check()
    other.locator("form#step-form button[type=submit]").click()
    notice = other.locator("#notice")
    notice.wait_for(timeout=WAIT_MS)
    assert "already been answered" in notice.inner_text()
    assert "not stored" in notice.inner_text()
    assert kind_of(other) == "feedback" and position_of(other) == position_of(page)
    with db_session(server) as db:
        sess = db.scalars(select(StudySession).where(
            StudySession.token == token_of(page))).one()
        assert sess.pending["human_action"] == chosen
    other.reload()  # said once, not on every later view
    assert other.locator("#notice").count() == 0


def test_the_welcome_page_resumes_this_browsers_session_in_lab_mode(server, context):
    page = begin(context, server.url)
    answer(page)
    submit(page)
    token, position = token_of(page), position_of(page)
    page.go_back()
    page.wait_for_selector("form#step-form")
    # to the welcome page's URL: the server sends the current page instead (the redirect
    # replaces the navigation Playwright waits for, which it may report as aborted)
    with contextlib.suppress(PlaywrightError):
        page.go_back()
    page.wait_for_selector("form#step-form")
    assert token_of(page) == token and position_of(page) == position
    page.goto(f"{server.url}/start/{live.TINY_STUDY_ID}")
    assert token_of(page) == token and position_of(page) == position
    with db_session(server) as db:
        participant = db.scalar(select(StudySession.participant_id)
                                .where(StudySession.token == token))
        assert db.scalar(select(func.count()).select_from(StudySession)
                         .where(StudySession.participant_id == participant)) == 1


# --- accessibility -------------------------------------------------------------------------------


def test_keyboard_only_feedback_page_and_focus_on_the_new_heading(server, context):
    page = begin(context, server.url)
    go_to(page, "feedback")
    position = position_of(page)
    groups = set(page.locator("form#step-form input[type=radio]").evaluate_all(
        "els => els.map(e => e.name)"))
    for n in range(200):
        page.keyboard.press("Tab")
        focused = page.evaluate("() => { const e = document.activeElement;"
                                " return [e.tagName, e.type || '', e.name || ''] }")
        if focused[1] == "radio":
            page.keyboard.press("Space" if n % 2 else "ArrowRight")  # arrows move and check
        elif focused[0] == "BUTTON" and focused[1] == "submit":
            break
    answered = set(label_choices(page))
    assert answered == groups
    page.keyboard.press("Enter")
    wait_past(page, position)
    page.wait_for_function("() => document.activeElement.tagName === 'H1'", timeout=WAIT_MS)
    heading = page.evaluate("document.activeElement.textContent").strip()
    assert heading and page.evaluate("document.activeElement.closest('main') !== null")
    live_text = page.locator("#announcer")
    page.wait_for_function("h => document.getElementById('announcer').textContent.includes(h)",
                           arg=heading.split()[-1], timeout=WAIT_MS)
    assert live_text.get_attribute("aria-live") == "polite"
    said = page.evaluate("document.getElementById('announcer').textContent")
    assert re.match(r"[abcd][A-Z]", said) is None, said  # no badge letter glued to the heading


def test_every_control_has_a_label_and_accept_reject_are_not_colour_only(server, context):
    page = begin(context, server.url)
    go_to(page, "feedback")
    unlabelled = page.evaluate("""() => Array.from(document.querySelectorAll(
        'input:not([type=hidden]), select, textarea, button')).filter(e =>
        !(e.labels && e.labels.length) && !e.getAttribute('aria-label') &&
        !e.textContent.trim()).map(e => e.outerHTML)""")
    assert unlabelled == []
    for row in page.locator("fieldset.label-row").all():
        words = row.locator("label").all_inner_texts()
        assert any("✓" in w and "Acceptable" in w for w in words)
        assert any("✗" in w and "Not acceptable" in w for w in words)


# --- pictures ------------------------------------------------------------------------------------


def shown_label_px(page, selector: str) -> list[float]:
    """The item labels' height in CSS px as shown: their size in the frame, scaled as shown."""
    from app.render.overlay import label_sizes

    label = label_sizes(FRAME[1])[0]
    return [label * img["shown"] / img["natural"] for img in page.locator(selector).evaluate_all(
        "els => els.map(i => ({shown: i.getBoundingClientRect().width,"
        " natural: i.naturalWidth}))")]


def test_item_labels_are_at_least_11px_in_the_page_and_in_the_dialog(server, context):
    page = begin(context, server.url)
    go_to(page, "action")
    assert min(shown_label_px(page, ".stage img")) >= 11
    answer(page)
    submit(page)
    pictures_loaded(page)
    sizes = shown_label_px(page, ".stage img")
    assert len(sizes) == 2 and min(sizes) >= 11
    page.locator("a[data-zoom]").last.click()
    dialog = page.locator("dialog#zoom[open]")
    dialog.wait_for()
    page.wait_for_function("() => document.querySelector('dialog#zoom img').complete")
    assert min(shown_label_px(page, "dialog#zoom img")) >= 11
    assert page.url.endswith(token_of(page))  # the picture opened inside the page
    page.keyboard.press("Escape")
    assert page.locator("dialog#zoom[open]").count() == 0


# --- layout --------------------------------------------------------------------------------------


def in_view(page, selector: str) -> list[bool]:
    return page.locator(selector).evaluate_all(
        "els => els.map(e => { const r = e.getBoundingClientRect();"
        " return r.top >= 0 && r.bottom <= innerHeight && r.left >= 0 && r.right <= innerWidth"
        " && r.height > 0 })")


def count_layout_shift(page) -> None:
    """From the next frames on, sum every layout shift of the page in `window.__shift`, also those
    within 500 ms of the last click (no input follows: any shift is the page's own)."""
    page.evaluate("""async () => {
        await new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)));
        window.__shift = 0; const start = performance.now();
        new PerformanceObserver(l => l.getEntries().forEach(e => {
          if (e.startTime >= start) window.__shift += e.value; }))
        .observe({type: 'layout-shift', buffered: true}); }""")


def test_pictures_and_task_panel_stay_in_view_while_the_last_label_is_given(server, context):
    # Issue 23 item 9: the shift is counted from when the feedback page is shown, its pictures
    # held back until then (a slow network): the swap that replaces the action page after a
    # click is a page change, and counted as a "shift" only when the server took over 500 ms.
    page = begin(context, server.url)
    go_to(page, "action")
    held: list = []
    holding = [True]
    page.route("**/img/**", lambda r: held.append(r) if holding[0] else r.continue_())
    answer(page)
    submit(page)
    assert kind_of(page) == "feedback"
    count_layout_shift(page)
    for _ in range(500):  # each call lets Playwright hand over the intercepted requests
        if len(held) >= 2:
            break
        page.evaluate("0")
    assert len(held) >= 2  # both pictures were still on their way when the page was shown
    holding[0] = False
    for route in held:
        route.continue_()
    pictures_loaded(page)
    last = page.locator("fieldset.label-row").last
    last.scroll_into_view_if_needed()
    assert page.evaluate("window.scrollY") > 0  # the form is taller than the screen
    assert in_view(page, "fieldset.label-row >> nth=-1") == [True]
    assert in_view(page, ".stage img") == [True, True]
    assert in_view(page, PANEL) == [True] * page.locator(PANEL).count()
    assert page.evaluate("window.__shift") < 0.01  # pictures reserve their box: no jumps


@pytest.mark.parametrize("size", [(1280, 800), (1366, 768)])
def test_do_this_is_in_view_without_scrolling_on_a_laptop(server, browser, size):
    ctx = browser.new_context(viewport={"width": size[0], "height": size[1]},
                              reduced_motion="reduce")
    try:
        page = begin(ctx, server.url)
        for _ in range(8):  # an action page with a long list (block sorting: 7 choices at first)
            go_to(page, "action")
            if page.locator("form#step-form input[name=action]").count() >= 6:
                break
            answer(page)
            submit(page)
        assert page.locator("form#step-form input[name=action]").count() >= 6
        assert page.evaluate("window.scrollY") == 0
        assert in_view(page, "form#step-form button[type=submit]") == [True]
    finally:
        ctx.close()


def test_phone_keeps_thumbnails_and_preference_in_view_while_labelling(server, browser):
    ctx = browser.new_context(viewport=PHONE, is_mobile=True, has_touch=True,
                              device_scale_factor=2, reduced_motion="reduce")
    try:
        page = begin(ctx, server.url)
        go_to(page, "feedback")
        page.locator("fieldset.label-row").last.scroll_into_view_if_needed()
        assert page.evaluate("window.scrollY") > 1000  # the label cards run far below the pictures
        assert in_view(page, "fieldset.label-row >> nth=-1") == [True]
        assert in_view(page, "[data-strip] img") == [True, True]
        assert in_view(page, "[data-strip-preference]") == [True]
        words = page.locator("[data-strip-preference]").inner_text()
        assert page.locator(f"{PANEL} [data-preference] q").inner_text() in words
        strip = page.locator("[data-strip]").bounding_box()
        card = page.locator("fieldset.label-row").last.bounding_box()
        assert card["y"] >= strip["y"] + strip["height"]  # the card is not under the strip
    finally:
        ctx.close()


@pytest.mark.parametrize("kind", ["action", "feedback"])
def test_phone_layout_has_no_sideways_scroll_and_44px_tap_targets(server, browser, kind):
    ctx = browser.new_context(viewport=PHONE, is_mobile=True, has_touch=True,
                              device_scale_factor=2)
    try:
        page = begin(ctx, server.url)
        go_to(page, kind)
        assert page.evaluate("document.documentElement.scrollWidth") <= PHONE["width"]
        targets = page.locator("form#step-form input[type=radio]").evaluate_all(
            "els => els.map(e => { const r = (e.closest('label') || e).getBoundingClientRect();"
            " return [e.name + '=' + e.value, r.width, r.height] })")
        small = [t for t in targets if t[1] < 44 or t[2] < 44]
        assert targets and small == []
        # panel and pictures above the form; on the feedback page the pictures (the clip) first,
        # where the page opens after "Do this" (issue 23)
        first = [".stage", PANEL] if kind == "feedback" else [PANEL, ".stage"]
        order = page.evaluate("""s => s.map(q => document.querySelector(q))
            .filter(e => e).map(e => e.getBoundingClientRect().top)""", [*first, ".work"])
        assert len(order) == 3 and order == sorted(order)
    finally:
        ctx.close()


def phone_context(browser):
    return browser.new_context(viewport=PHONE, is_mobile=True, has_touch=True,
                               device_scale_factor=2, reduced_motion="reduce")


def test_a_label_left_out_shows_its_whole_card_highlighted(server, browser):
    ctx = phone_context(browser)
    try:
        page = begin(ctx, server.url)
        go_to(page, "feedback")
        answer(page)
        rows = page.locator("fieldset.label-row")
        middle = rows.nth(rows.count() // 2)
        for radio in middle.locator("input[type=radio]").all():  # answer all but this one
            radio.evaluate("e => { e.checked = false; }")
        page.evaluate("() => window.scrollTo(0, 0)")
        page.locator("form#step-form button[type=submit]").click()
        assert "unanswered" in middle.get_attribute("class")
        assert in_view(page, "fieldset.label-row.unanswered") == [True]  # question and pair
        strip = page.locator("[data-strip]").bounding_box()
        assert middle.bounding_box()["y"] >= strip["y"] + strip["height"]  # not under the strip
        middle.locator("input[value=accept]").check()
        assert "unanswered" not in middle.get_attribute("class")
    finally:
        ctx.close()


@pytest.mark.parametrize("kind", ["action", "feedback"])
def test_a_phone_lists_where_everything_is_under_the_picture_at_11px_or_more(server, browser,
                                                                              kind):
    """Issue 23: the picture's own labels are ~5 CSS px at 390 px; a per-place legend under the
    picture (the action page's, the feedback page's After) says the same in 13 px words."""
    ctx = phone_context(browser)
    try:
        page = begin(ctx, server.url)
        go_to(page, kind)
        figure = page.locator(".stage figure.scene").last
        assert max(shown_label_px(page, ".stage figure.scene img")) < 11  # too small to read
        legend = figure.locator("[data-legend]")
        assert legend.is_visible()
        sizes = legend.locator("li").evaluate_all(
            "els => els.map(e => parseFloat(getComputedStyle(e).fontSize))")
        assert len(sizes) >= 3 and min(sizes) >= 11
        alt = figure.locator("img").get_attribute("alt")
        lines = legend.locator("li").all_inner_texts()
        assert all(line.strip() in alt for line in lines)  # the picture's places, in its words
        page.set_viewport_size(DESKTOP)  # wide: the labels in the picture are 11 px or more
        assert legend.is_hidden()
    finally:
        ctx.close()


def test_a_1_to_7_scale_is_one_row_of_44px_boxes_on_a_phone(server, browser):
    ctx = phone_context(browser)
    try:
        page = begin(ctx, server.url)
        go_to(page, "demographics")
        boxes = page.locator(".choices.scale").first.locator("label.choice").evaluate_all(
            "els => els.map(e => { const r = e.getBoundingClientRect();"
            " return [r.top, r.width, r.height] })")
        assert len(boxes) == 7
        assert len({round(top) for top, _, _ in boxes}) == 1  # one line
        assert min(w for _, w, _ in boxes) >= 44 and min(h for _, _, h in boxes) >= 44
        assert page.evaluate("document.documentElement.scrollWidth") <= PHONE["width"]
    finally:
        ctx.close()
