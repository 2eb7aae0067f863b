"""Issue 11 in Debian's chromium: the task panel on every step page of all three domains, its
update after a placement, the comprehension check, the instructions dialog, and no internal key
in any visible text over every page kind and every action label shown."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from app.domains import get_domain
from app.domains.names import item_name
from tests.conftest import SERVER_STUDIES, make_settings, migrate
from tests.participant_words import internal_words
from tests.web.test_browser import _serve

pytestmark = pytest.mark.browser
WAIT_MS = 30_000


def _long(name: str, tmp: Path, steps: int) -> Path:
    """A test study with one round per task and `steps` steps: long enough to place items."""
    source = (SERVER_STUDIES / f"test_{name}.toml").read_text()
    source = source.replace(f'id = "test_{name}"', f'id = "long_{name}"')
    source = re.sub(r"max_steps = \d+", f"max_steps = {steps}", source)
    source = re.sub(r"episodes = \d+", "episodes = 1", source)
    path = tmp / f"long_{name}.toml"
    path.write_text(source)
    return path


@pytest.fixture
def server(tmp_path) -> Iterator[str]:
    uvicorn = pytest.importorskip("uvicorn")
    from app.main import create_app

    url = f"sqlite:///{tmp_path / 'panel.sqlite'}"
    migrate(url)
    studies = [_long("a", tmp_path, 10), _long("b", tmp_path, 6)]
    for port in _serve(uvicorn, create_app(make_settings(url, tmp_path, studies=studies)), 20):
        yield f"http://127.0.0.1:{port}"


def kind_of(page) -> str:
    if page.query_selector("#completion-code"):
        return "complete"
    return page.get_attribute("form#step-form input[name=kind]", "value")


def position_of(page) -> str:
    return page.get_attribute("form#step-form input[name=position]", "value") or ""


def submit_and_wait(page) -> None:
    before = position_of(page)
    page.click("form#step-form button[type=submit]")
    page.wait_for_function(
        "p => document.querySelector('#completion-code') || "
        "(document.querySelector('form#step-form input[name=position]') || {}).value !== p",
        arg=before, timeout=WAIT_MS)


def seen_text(page) -> str:
    """Everything a participant reads or hears on the page (minus ids shown on purpose)."""
    text = page.evaluate("""() => {
        const parts = [document.body.innerText];
        document.querySelectorAll('[alt], [title], [aria-label]').forEach(e =>
            parts.push(e.getAttribute('alt') || '', e.getAttribute('title') || '',
                       e.getAttribute('aria-label') || ''));
        return parts.join(' ');
    }""")
    code = page.query_selector("#completion-code")
    if code:
        text = text.replace(code.inner_text(), " ")
    return re.sub(r"Consent form version \S+", " ", text)


def needed_names(page, domain: str) -> list[str]:
    """The names of the recipe's items still needed (from the panel's rows), for a builder."""
    spec = getattr(get_domain(domain), "spec", None)
    if spec is None:
        return []
    rows = page.locator("[data-recipe-row].needed .recipe-item").all_inner_texts()
    return [item_name(domain, kind) for kind in spec.goal_class for row in rows
            if row.split(" ", 1)[1] in (item_name(domain, kind), item_name(domain, kind, True))]


def choose_action(page, domain: str) -> None:
    """A participant who builds: put on the product / into a bin, else take what the recipe
    still needs (block sorting: any block), else wait."""
    labels = page.eval_on_selector_all(
        "input[name=action]", "els => els.map(e => e.closest('label').innerText)")
    needed = needed_names(page, domain)
    takes = [f"{name} from the shared workspace" for name in needed] + [
        "from the middle area", "from the right area"]
    for words in (" on the sandwich", " on the pizza", "into the red bin", "into the green bin",
                  *takes):
        for i, label in enumerate(labels):
            if words in label:
                page.check(f"input[name=action] >> nth={i}")
                return
    page.check("input[name=action] >> nth=0")


def answer(page, kind: str, domain: str = "") -> None:
    """Fill the shown page like a participant (first sensible choice everywhere)."""
    if kind == "consent":
        page.check("input[name=consent]")
    elif kind == "quiz":
        note = page.query_selector("#quiz-explanation")
        wrong = note.get_attribute("data-wrong-answer") if note else None
        radios = page.query_selector_all("input[name=answer]")
        next(r for r in radios if r.get_attribute("value") != wrong).check()
    elif kind == "action":
        choose_action(page, domain)
    else:
        names = page.eval_on_selector_all("input[type=radio]", "els => els.map(e => e.name)")
        for name in dict.fromkeys(names):
            page.check(f'input[type=radio][name="{name}"] >> nth=0')
        for field in page.query_selector_all("input[type=number]"):
            field.fill("30")


def panel_checks(page, domain: str, option: str | None, practice: bool) -> int:
    """The panel shows the preference verbatim (block sorting: as the rule); its done count."""
    panel = page.locator('aside[aria-label="Your task"]')
    assert panel.count() == 1
    text = panel.inner_text()
    dom = get_domain(domain)
    if practice:
        assert "Cheese before sauce" in text
    else:
        assert f"{option}. " in text and dom.preference_descriptions[option] in text
    if not hasattr(dom, "spec"):
        assert dom.preference_descriptions[option] in panel.locator("[data-rule]").inner_text()
    return int(panel.locator("[data-panel-done]").inner_text())


def recipe_of(page, base: str) -> dict[str, int]:
    token = page.url.rsplit("/", 1)[1]
    ctx = page.request.get(f"{base}/api/v1/sessions/{token}").json()["context"]
    return ctx.get("state", ctx.get("state_after", {})).get("recipe", {})


def walk(page, base: str, study: str) -> dict:
    """One whole session in the browser, checking every page; what it saw."""
    page.goto(f"{base}/start/{study}")
    assert internal_words(seen_text(page)) == []
    page.click("button[type=submit]")
    page.wait_for_selector("form#step-form", timeout=WAIT_MS)
    seen: dict = {"kinds": [], "updates": [], "domains": set(), "quiz": []}
    option: dict[str, str] = {}
    last_action: tuple[int, str] | None = None
    for _ in range(400):
        kind = kind_of(page)
        seen["kinds"].append(kind)
        assert internal_words(seen_text(page)) == [], (kind, internal_words(seen_text(page)))
        if kind == "complete":
            return seen
        if kind == "quiz":
            seen["quiz"].append(bool(page.query_selector("#quiz-explanation")))
        if kind in ("action", "feedback"):
            domain = page.evaluate("document.querySelector('aside.task-panel h2').innerText")
            dom_name = {"Making a sandwich": "sandwich", "Sorting blocks into bins":
                        "block_sorting"}.get(domain.removeprefix("Your task: "), "pizza")
            seen["domains"].add(dom_name)
            practice = "Practice" in domain
            done = panel_checks(page, dom_name, option.get(dom_name), practice)
            if dom_name != "block_sorting":  # every recipe class with its count
                rows = " ".join(page.locator("[data-recipe-row]").all_inner_texts())
                for cls, n in recipe_of(page, base).items():
                    kind_key = next(k for k, c in get_domain(dom_name).spec.goal_class.items()
                                    if c == cls)
                    assert f"{n} {item_name(dom_name, kind_key, plural=n != 1)}" in rows
            if kind == "action":
                answer(page, kind, dom_name)
                last_action = (done, page.locator("input[name=action]:checked").evaluate(
                    "e => e.closest('label').innerText"))
                submit_and_wait(page)
                continue
            label = last_action[1] if last_action else ""
            if re.search(r"on the (sandwich|pizza)|into the (red|green) bin", label):
                seen["updates"].append((dom_name, last_action[0], done))
        if kind == "preference":
            answer(page, kind)
            title = page.locator("h1").inner_text()
            dom_name = "block_sorting" if "block" in title.lower() else (
                "pizza" if "pizza" in title.lower() else "sandwich")
            option[dom_name] = page.get_attribute("input[name=option]:checked", "value")
            submit_and_wait(page)
            continue
        answer(page, kind)
        submit_and_wait(page)
    raise AssertionError(f"no completion page: {seen['kinds'][-10:]}")


def test_study_a_panel_quiz_and_words_in_chromium(server, browser):
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    seen = walk(page, server, "long_a")
    assert seen["domains"] == {"sandwich", "block_sorting"}
    assert seen["quiz"] == [False, True]  # wrong first: the explanation, then the right answer
    assert {"quiz", "task_done", "action", "feedback", "preference"} <= set(seen["kinds"])
    # the panel's count after a placement never lags, and moves on in both domains (an item
    # beyond the recipe's need, or the robot's move in the same step, may change it by 0 or 2)
    assert all(after >= before for _, before, after in seen["updates"])
    assert {d for d, before, after in seen["updates"] if after > before} == seen["domains"]
    assert errors == []


def test_study_b_panel_for_pizza_in_chromium(server, browser):
    page = browser.new_page(viewport={"width": 390, "height": 844})
    seen = walk(page, server, "long_b")
    assert seen["domains"] == {"pizza"}
    assert {"practice_intro", "condition_intro", "comparison", "task_done"} <= set(seen["kinds"])


def test_the_instructions_reopen_as_a_dialog_without_leaving_the_page(server, browser):
    page = browser.new_page()
    page.goto(f"{server}/start/long_a")
    page.click("button[type=submit]")
    for _ in range(10):
        page.wait_for_selector("form#step-form", timeout=WAIT_MS)
        kind = kind_of(page)
        if kind == "action":
            break
        answer(page, kind)
        submit_and_wait(page)
    url, position = page.url, position_of(page)
    assert not page.is_visible("#instructions-dialog")
    page.click("text=Read the instructions again")
    page.wait_for_selector("#instructions-dialog[open]")
    assert page.is_visible("#instructions-dialog") and "How the study works" in \
        page.inner_text("#instructions-dialog")
    page.click("#instructions-dialog >> text=Close")
    page.wait_for_selector("#instructions-dialog", state="hidden")
    assert (page.url, position_of(page), kind_of(page)) == (url, position, "action")
