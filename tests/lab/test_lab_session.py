"""A whole lab-mode Study B session end to end: the server, `implied robot-sim` as a real
WebSocket client, the operator console in Debian's chromium (taps, and the button box as key
presses); what it stored equals a browser session's on the same choices and seed."""

from __future__ import annotations

import re
import subprocess
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from sqlalchemy import create_engine, text

from tests.bots import API, Bot, start, submit
from tests.browser.conftest import launch_chromium
from tests.lab.conftest import (
    LAB_STUDY,
    LAB_STUDY_ID,
    OPERATOR,
    PASSWORD,
    STEP_KINDS,
    walk_to_step,
)
from tests.lab.records import stored
from tests.system import live

pytestmark = pytest.mark.browser
SEED = 20261223
WAIT_MS = 30_000


@pytest.fixture
def lab_server(lab_live, tmp_path) -> Iterator[tuple[live.LiveServer, str]]:
    """The lab server with `implied robot-sim` connected as its robot (a real client)."""
    with (tmp_path / "sim.log").open("w") as log:
        sim = subprocess.Popen(
            [str(live.VENV_BIN / "implied"), "robot-sim", "--url",
             lab_live.url.replace("http", "ws") + "/lab/ws", "--token", lab_live.device_token,
             "--time-scale", "0.01"], cwd=tmp_path, env=live._base_env(),
            stdout=subprocess.DEVNULL, stderr=log)
    try:
        yield lab_live, lab_live.device_token
    finally:
        sim.terminate()
        sim.wait(10)


def _set_seed(db_url: str, token: str) -> None:
    engine = create_engine(db_url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE sessions SET seed = :s WHERE token = :t"),
                     {"s": SEED, "t": token})
    engine.dispose()


def _session_id(db_url: str, token: str) -> int:
    engine = create_engine(db_url)
    with engine.connect() as conn:
        sid = conn.execute(text("SELECT id FROM sessions WHERE token = :t"), {"t": token}).scalar()
    engine.dispose()
    return sid


def _console_step(page, rng: np.random.Generator, choices: list) -> None:
    """One step on the console: tap an action, wait for the robot, press buttons (or not)."""
    from playwright.sync_api import expect

    buttons = page.locator("#lab-live button.lab-action:not([disabled])")
    expect(buttons.first).to_be_visible(timeout=WAIT_MS)
    keys = [b.get_attribute("data-key") for b in buttons.all()]
    key = keys[int(rng.integers(len(keys)))]
    presses = page.locator("#lab-presses tr")
    before = presses.count()
    live = page.locator("#lab-live .lab-live")
    previous = live.get_attribute("data-command")
    page.locator(f'#lab-live button.lab-action[data-key="{key}"]').click()
    expect(live).not_to_have_attribute("data-command", previous, timeout=WAIT_MS)
    # (between closing the old step and sending the new command the part shows no command)
    expect(live).to_have_attribute("data-command", re.compile(r"^s\d+e\d+t\d+a\d+$"),
                                   timeout=WAIT_MS)
    expect(live).to_have_attribute("data-robot", "idle", timeout=WAIT_MS)
    typed = [[], ["g"], ["r"], ["r", "g"]][int(rng.integers(4))]  # "r g": a double press
    for k in typed:
        page.keyboard.press(k)
    expect(presses).to_have_count(before + len(typed), timeout=WAIT_MS)
    last = {"g": "accept", "r": "reject"}[typed[-1]] if typed else None
    expect(page.locator("#lab-feedback")).to_have_text(last or "none", timeout=WAIT_MS)
    choices.append((key, last))


def test_a_lab_session_stores_what_a_browser_session_stores(lab_server, tmp_path,
                                                           _migrated_templates):
    from playwright.sync_api import expect

    server, _token = lab_server
    rng = np.random.default_rng(7)
    bot = Bot(np.random.default_rng(3), feedback_skip=0.0)
    choices: list[tuple[str, str | None]] = []
    with httpx.Client(base_url=server.url, timeout=60) as participant:
        token, page = start(participant, LAB_STUDY_ID)
        _set_seed(server.db_url, token)
        sid = _session_id(server.db_url, token)
        step_page = walk_to_step(participant, token, bot, page)
        for browser in launch_chromium():
            context = browser.new_context(viewport={"width": 1280, "height": 900})
            page = context.new_page()
            page.goto(f"{server.url}/admin/login")
            page.locator("input[name=username]").fill(OPERATOR)
            page.locator("input[name=password]").fill(PASSWORD)
            page.locator("button[type=submit]").click()
            page.wait_for_load_state()
            page.goto(f"{server.url}/admin/lab/{sid}?picture=0")
            while step_page["kind"] != "complete":
                _console_step(page, rng, choices)
                close = page.locator("#lab-close")
                if close.count():
                    expect(close).to_be_enabled(timeout=WAIT_MS)
                    close.click()
                    expect(page.locator("#lab-between")).to_be_visible(timeout=WAIT_MS)
                    step_page = walk_to_step(participant, token, bot)
            context.close()
    lab = stored(server.db_url, sid)
    assert lab["page"] == "complete" and len(lab["steps"]) == len(choices) == 9

    browser_twin = _browser_session(tmp_path, _migrated_templates["sqlite"], choices)
    assert lab["steps"] == browser_twin["steps"]
    assert lab["feedback"] == browser_twin["feedback"] == [
        None if f is None else f == "accept" for _, f in choices]
    assert lab["updates"] == browser_twin["updates"]
    assert lab["snapshots"] == browser_twin["snapshots"]
    assert lab["fitted_beta"] == browser_twin["fitted_beta"]


def _browser_session(tmp_path: Path, template: str, choices: list) -> dict:
    """The same study without [lab], the same seed and choices, through the participant API."""
    import shutil
    import warnings

    db_url = f"sqlite:///{tmp_path / 'web.sqlite'}"
    shutil.copyfile(template, tmp_path / "web.sqlite")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient

    from app.main import create_app
    from tests.conftest import make_settings

    source = LAB_STUDY.read_text().split("\n[lab]")[0].replace('id = "lab_b"', 'id = "web_b"')
    study = tmp_path / "web_b.toml"
    study.write_text(source)
    bot = Bot(np.random.default_rng(3), feedback_skip=0.0)
    with TestClient(create_app(make_settings(db_url, tmp_path, studies=[study]))) as client:
        token, page = start(client, "web_b")
        _set_seed(db_url, token)
        todo = list(choices)
        while page["kind"] != "complete":
            if page["kind"] in STEP_KINDS:
                key, feedback = todo[0]
                payload = ({"action": key} if page["kind"] == "action" else
                           {"feedback": feedback})
                if page["kind"] == "feedback":
                    todo.pop(0)
            else:
                payload = bot.answer(page)
            response = submit(client, token, page, payload)
            assert response.status_code == 200, response.text
            page = response.json()
        assert client.get(f"{API}/sessions/{token}").json()["kind"] == "complete"
        return stored(db_url, _session_id(db_url, token))
