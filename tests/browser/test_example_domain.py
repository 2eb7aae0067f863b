"""The example domain package's study in Debian's chromium: a participant completes a step."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.browser.test_step_pages import answer, go_to, kind_of, pictures_loaded, submit
from tests.system import live

pytestmark = pytest.mark.browser
STUDY = Path(__file__).resolve().parents[2] / "examples" / "toolbox_domain" / "studies" / \
    "toolbox.toml"


@pytest.fixture(scope="module")
def server(tmp_path_factory) -> Iterator[live.LiveServer]:
    with live.sqlite_server(tmp_path_factory.mktemp("toolbox"), studies=[STUDY]) as srv:
        yield srv


def test_a_step_of_the_toolbox_study_in_chromium(server, browser):
    context = browser.new_context(viewport={"width": 1280, "height": 900},
                                  reduced_motion="reduce")
    page = context.new_page()
    page.goto(f"{server.url}/start/toolbox")
    page.locator("button[type=submit]").click()
    page.wait_for_selector("form#step-form")
    go_to(page, "preference")
    assert "Heavy tools (hammer, wrench) go into the toolbox first" in page.content()
    answer(page)
    submit(page)
    go_to(page, "action")
    panel = page.locator('aside[aria-label="Your task"]').inner_text()
    assert "Pack all 5 tools into the toolbox" in panel
    assert re.search(r"In the toolbox: [01] of 5 tools", panel), panel
    assert "your preference: how to pack" in panel.lower()
    assert page.get_by_text("Wait (do nothing this step)").count() == 1  # the platform's words
    answer(page)
    submit(page)  # the joint step is recorded; the feedback page shows what happened
    assert kind_of(page) == "feedback"
    pictures_loaded(page)
    text = page.locator("main").inner_text()
    keys = [m.group(0) for m in re.finditer(r"\S*_\S*", text)]
    assert keys == [], keys  # no internal keys reach the participant
    context.close()
