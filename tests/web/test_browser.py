"""The pages with JavaScript on (htmx boost, study.js) in chromium, against the fake flow."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest

from tests.web.conftest import pages_app
from tests.web.fakeflow import TOKEN, FakeFlow, one_page_each

pytestmark = pytest.mark.browser
CHROMIUM = "/usr/bin/chromium"
KINDS = [p.kind for p in one_page_each()]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(uvicorn, app, timeout: float, **options) -> Iterator[int]:
    """Serve `app` with uvicorn in a thread; yields its port once started, stops it after."""
    port = free_port()
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error", ws="none",
                            http="h11", **options)
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.started, "uvicorn did not start"
    yield port
    server.should_exit = True
    thread.join(timeout=timeout)


@pytest.fixture
def served(monkeypatch) -> Iterator[tuple[str, FakeFlow]]:
    """The pages app on a local port (uvicorn in a thread) with a fresh fake flow."""
    uvicorn = pytest.importorskip("uvicorn")
    fake = FakeFlow(one_page_each())
    monkeypatch.setattr("app.web.pages.flow", fake)
    for port in _serve(uvicorn, pages_app(), 10, lifespan="off"):
        yield f"http://127.0.0.1:{port}/s/{TOKEN}", fake


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    import os

    if not os.path.exists(CHROMIUM):
        pytest.skip("no chromium")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


def test_boosted_forms_refusals_and_back_button(served, browser):
    url, fake = served
    fake.index = KINDS.index("preference")
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    assert page.evaluate("typeof htmx") == "object"
    page.check("input[name=option][value=C]")
    page.click("button[type=submit]")
    page.wait_for_selector("input[name=kind][value=action]", state="attached")
    assert fake.submitted == [(3, "preference", {"option": "C"})]

    page.go_back()  # the server owns the position: back lands on the current page
    page.wait_for_selector("input[name=kind][value=action]", state="attached")
    assert len(fake.submitted) == 1

    fake.index = KINDS.index("feedback")
    page.reload()
    page.check("input[name=feedback][value=accept]")
    page.click("text=Mark the rest acceptable >> nth=0")  # study.js: fills robot rows only
    page.evaluate("document.querySelectorAll('[required]').forEach(e => e.required = false)")
    page.click("button[type=submit]")
    page.wait_for_selector("#error")  # the 422 page is swapped in, answers kept
    assert "Do pick ham workspace" in page.inner_text("#error")
    checked = page.evaluate("document.querySelectorAll('input[name^=robot_label]:checked').length")
    assert checked == 3
    assert len(fake.submitted) == 1 and errors == []


def test_double_click_sends_one_answer_with_the_client_time(served, browser):
    url, fake = served
    fake.index = KINDS.index("feedback")
    page = browser.new_page()
    page.goto(url)
    page.check("input[name=feedback][value=reject]")
    for button in page.query_selector_all("text=Mark the rest not acceptable"):
        button.click()
    page.dblclick("button[type=submit]")
    page.wait_for_selector("input[name=kind][value=comparison]", state="attached")
    page.wait_for_timeout(300)
    assert len(fake.submitted) == 1
    payload = fake.submitted[-1][2]
    assert payload["feedback"] == "reject" and "T" in payload["client_time"]
    assert set(payload["robot_labels"].values()) == {False}


@pytest.fixture
def real_server(tmp_path) -> Iterator[str]:
    """The real app (test studies, fresh SQLite DB) served by uvicorn in a thread."""
    uvicorn = pytest.importorskip("uvicorn")
    from app.main import create_app
    from tests.conftest import make_settings, migrate

    url = f"sqlite:///{tmp_path / 'browser.sqlite'}"
    migrate(url)
    for port in _serve(uvicorn, create_app(make_settings(url, tmp_path)), 20):
        yield f"http://127.0.0.1:{port}"


def answer_page(page) -> str:
    """Fill the current form like a participant (first choice everywhere) and submit it."""
    kind = page.get_attribute("input[name=kind]", "value")
    for box in page.query_selector_all("input[type=checkbox]"):
        box.check()
    names = page.eval_on_selector_all("input[type=radio]", "els => els.map(e => e.name)")
    wrong = page.eval_on_selector_all("#quiz-explanation",
                                      "els => els.map(e => e.dataset.wrongAnswer)")
    for name in dict.fromkeys(names):
        radios = page.query_selector_all(f'input[type=radio][name="{name}"]')
        next(r for r in radios if r.get_attribute("value") not in wrong).check()
    for field in page.query_selector_all("input[type=number]"):
        field.fill("30")
    page.click("button[type=submit]")
    return kind


@pytest.mark.slow
def test_a_study_b_session_in_the_browser(real_server, browser):
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{real_server}/start/test_b?PROLIFIC_PID=abc123")
    page.click("button[type=submit]")
    kinds = []
    for _ in range(200):
        page.wait_for_selector("#completion-code, input[name=kind]", state="attached")
        if page.query_selector("#completion-code"):
            break
        before = page.get_attribute("input[name=position]", "value")
        kinds.append(answer_page(page))
        page.wait_for_function(
            "p => !document.querySelector('input[name=position]') || "
            "document.querySelector('input[name=position]').value !== p", arg=before)
        if kinds[-1] == "action":  # the step's pictures are real JPEGs from the server
            page.wait_for_function("() => [...document.querySelectorAll('.scene img')]"
                                   ".every(i => i.complete && i.naturalWidth > 0)")
    assert page.query_selector("#completion-code"), kinds
    assert {"practice_intro", "condition_intro", "feedback", "comparison"} <= set(kinds)
    assert errors == []
