"""A real participant and a real experimenter in Debian's chromium against a live server.

The participant clicks through the tiny Study A (consent → completion code), answers a step that
is also open in an outdated second tab, reloads a half-filled feedback page and presses Back after
a submission; the database must hold exactly the answers
the server acknowledged. An admin made with ``implied create-admin`` logs in, watches the session
move on the dashboard (htmx refresh), and downloads the export. Every page kind is screenshotted to
``artifacts/screenshots/``.
"""

from __future__ import annotations

import csv
import io
import zipfile
from collections.abc import Iterator

import pytest
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.db.models import Episode, ExplicitFeedback, Step, StudySession, UnchosenLabel
from tests.system import live

pytestmark = pytest.mark.browser
SHOTS = live.REPO / "artifacts" / "screenshots"
ADMIN, PASSWORD = "browseradmin", "a long enough password"
PID = "BROWSER_PID_1"
WAIT_MS = 30_000


@pytest.fixture
def server(tmp_path) -> Iterator[live.LiveServer]:
    with live.sqlite_server(tmp_path) as srv:
        live.create_admin(srv.db_url, ADMIN, PASSWORD)
        yield srv


def images_loaded(page) -> None:
    """Wait until every picture on the page has arrived and decoded (JPEGs render on demand)."""
    page.wait_for_function(
        "() => Array.from(document.images).every(i => i.complete && i.naturalWidth > 0)",
        timeout=WAIT_MS)


def shot(page, name: str) -> None:
    images_loaded(page)
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"), full_page=True)


def state(page) -> tuple[str, int]:
    """(kind, position) of the page shown; ("complete", -1) on the completion page."""
    if page.locator("#completion-code").count():
        return "complete", -1
    form = page.locator("form#step-form")
    return (form.locator("input[name=kind]").get_attribute("value"),
            int(form.locator("input[name=position]").get_attribute("value")))


def click_submit(page) -> None:
    """Click the page's submit button and wait until another step (or the code) is shown."""
    before = state(page)
    page.locator("form#step-form button[type=submit]").click()
    page.wait_for_function(
        """([kind, pos]) => {
            if (document.querySelector('#completion-code')) return true;
            const p = document.querySelector('form#step-form input[name=position]');
            const k = document.querySelector('form#step-form input[name=kind]');
            return p && k && (p.value !== String(pos) || k.value !== kind);
        }""", arg=list(before), timeout=WAIT_MS)
    page.wait_for_load_state()


def fill(page, kind: str, n: int) -> dict:
    """Answer the shown page by clicking (text only where a field needs it); what was chosen."""
    chosen: dict = {}
    if kind == "consent":
        page.locator("input[name=consent]").check()
    elif kind in ("demographics", "post_study"):
        for group in page.locator("fieldset.field").all():
            radios = group.locator("input[type=radio]")
            radios.nth(n % radios.count()).check()
        for number in page.locator("input[type=number]").all():
            number.fill("34")
        for text in page.locator("textarea, input[type=text]").all():
            text.fill("Fine <b>robot</b> & co")
    elif kind in ("preference", "action"):
        name = "option" if kind == "preference" else "action"
        radios = page.locator(f"input[name='{name}']")
        choice = radios.nth(n % radios.count())
        choice.check()
        chosen[name] = choice.get_attribute("value")
    elif kind == "quiz":  # the first answer not yet explained as wrong
        chosen["answer"] = quiz_answer(page)
    elif kind == "feedback":
        verdict = "accept" if n % 2 == 0 else "reject"
        page.locator(f"input[name=feedback][value={verdict}]").check()
        chosen["feedback"] = verdict
        for i, row in enumerate(page.locator("fieldset.label-row").all()):
            radio = row.locator("input[type=radio]").nth((n + i) % 2)
            radio.check()
            agent, key = radio.get_attribute("name").split(":", 1)
            chosen[(agent.removesuffix("_label"), key)] = radio.get_attribute("value") == "accept"
    return chosen


def quiz_answer(page) -> str:
    """Tick the first quiz choice that is not the one the explanation says was wrong."""
    note = page.locator("#quiz-explanation")
    wrong = note.get_attribute("data-wrong-answer") if note.count() else None
    radio = next(r for r in page.locator("input[name=answer]").all()
                 if r.get_attribute("value") != wrong)
    radio.check()
    return radio.get_attribute("value")


def participant_run(page, base: str) -> tuple[str, list[tuple[str, int, dict]]]:
    """Consent to completion with a second tab, a reload and a Back; (code, acknowledged
    answers)."""
    page.goto(f"{base}/start/{live.TINY_STUDY_ID}?PROLIFIC_PID={PID}")
    shot(page, "start")
    page.locator("button[type=submit]").click()
    page.wait_for_selector("form#step-form")
    acked: list[tuple[str, int, dict]] = []
    seen: set[str] = set()
    reloaded = went_back = two_tabs = False
    for n in range(200):
        kind, position = state(page)
        if kind not in seen:
            seen.add(kind)
            shot(page, kind)
        if kind == "complete":
            return page.locator("#completion-code").inner_text().strip(), acked
        if kind == "action" and not two_tabs:  # the same step open in a second tab
            two_tabs = True
            stale = page.context.new_page()
            stale.goto(page.url)
            assert state(stale) == (kind, position)
        chosen = fill(page, kind, n)
        if kind == "feedback" and not reloaded:
            page.reload()  # half-filled page: the server shows the same step again
            reloaded = True
            assert state(page) == (kind, position)
            chosen = fill(page, kind, n)
        click_submit(page)
        after = state(page)
        if after[1] == position + 1 or after[0] == "complete":
            acked.append((kind, position, chosen))
        if kind == "action" and two_tabs and not stale.is_closed():
            fill(stale, kind, n + 1)  # answering the outdated tab changes nothing
            click_submit(stale)
            assert state(stale) == after
            shot(stale, "stale_tab")
            stale.close()
        if kind == "feedback" and not went_back and after[0] == "action":
            went_back = True
            page.go_back()
            page.wait_for_load_state()
            back_kind, back_pos = state(page)
            shot(page, "after_back")
            assert back_pos <= after[1]  # never ahead of the server
            if (back_kind, back_pos) != after:  # an old page: submitting it must change nothing
                fill(page, back_kind, n)
                click_submit(page)
                assert state(page) == after
    raise AssertionError("participant did not finish")


def stored(db_url: str, token: str) -> tuple[StudySession, list[tuple[str, bool, dict]]]:
    engine = create_engine(db_url)
    with Session(engine) as db:
        sess = db.scalars(select(StudySession).where(StudySession.token == token)).one()
        db.expunge(sess)
        rows = []
        for step in db.scalars(select(Step).join(Episode, Episode.id == Step.episode_id)
                               .where(Step.session_id == sess.id)
                               .order_by(Episode.block_index, Step.t)).all():
            fb = db.scalars(select(ExplicitFeedback.accepted)
                            .where(ExplicitFeedback.step_id == step.id)).all()
            labels = {(a, k): v for a, k, v in db.execute(
                select(UnchosenLabel.agent, UnchosenLabel.action_key, UnchosenLabel.accepted)
                .where(UnchosenLabel.step_id == step.id)).all()}
            rows.append((step.human_action, fb, labels))
    engine.dispose()
    return sess, rows


def expected_steps(acked: list[tuple[str, int, dict]]) -> list[tuple[str, list, dict]]:
    actions = [c["action"] for k, _, c in acked if k == "action"]
    feedback = [c for k, _, c in acked if k == "feedback"]
    return [(a, [f["feedback"] == "accept"], {k: v for k, v in f.items() if k != "feedback"})
            for a, f in zip(actions, feedback, strict=True)]


def admin_login(page, base: str) -> None:
    response = page.goto(f"{base}/admin/")
    assert response.status == 200, f"/admin/ answers {response.status}: admin router mounted?"
    page.wait_for_selector("input[name=username]")
    shot(page, "admin_login")
    page.locator("input[name=username]").fill(ADMIN)
    page.locator("input[name=password]").fill(PASSWORD)
    page.locator("button[type=submit]").click()
    page.wait_for_load_state()


def test_participant_clicks_through_and_admin_sees_and_exports(browser, server, tmp_path):
    """The whole study by clicks, reload + Back in the middle; the admin's open study page shows
    the finished session without a reload (htmx), then the session page and the export."""
    participant = browser.new_context(viewport={"width": 1100, "height": 900})
    admin = browser.new_context(viewport={"width": 1400, "height": 900}, accept_downloads=True)
    p, a = participant.new_page(), admin.new_page()
    try:
        admin_login(a, server.url)
        shot(a, "admin_dashboard")
        a.locator(f"a[href$='/admin/studies/{live.TINY_STUDY_ID}']").first.click()
        a.wait_for_selector("#sessions")
        assert "Sessions (0)" in a.locator("#sessions").inner_text()

        code, acked = participant_run(p, server.url)
        token = p.url.rstrip("/").rsplit("/", 1)[1]
        sess, rows = stored(server.db_url, token)
        assert sess.completion_code == code and sess.page_kind == "complete"
        assert rows == expected_steps(acked)  # no lost, duplicated or altered step or label
        assert sess.position == len(acked)

        from playwright.sync_api import expect

        row = a.locator("#sessions tr", has_text=sess.participant_id)
        expect(row).to_contain_text("completed", timeout=WAIT_MS)  # refreshed itself, no reload
        shot(a, "admin_study")
        a.locator(f"a[href$='/admin/sessions/{sess.id}']").first.click()
        a.wait_for_load_state()
        shot(a, "admin_session")
        a.go_back()
        a.wait_for_selector("#sessions")
        a.locator("form[action$='/export'] button[type=submit]").click()  # a background job
        link = a.locator("a[href$='/download']")
        expect(link).to_be_visible(timeout=WAIT_MS)  # the status page refreshed itself (htmx)
        shot(a, "admin_export")
        with a.expect_download() as download:
            link.click()
        path = tmp_path / "export.zip"
        download.value.save_as(path)
        with zipfile.ZipFile(path) as zf:
            steps = list(csv.DictReader(io.StringIO(zf.read("steps.csv").decode())))
            sessions = list(csv.DictReader(io.StringIO(zf.read("sessions.csv").decode())))
        assert len(steps) == len(rows)
        assert len(sessions) == 1
    finally:
        participant.close()
        admin.close()
