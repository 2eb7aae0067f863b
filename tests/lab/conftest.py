"""Lab-mode helpers: the lab Study B, an operator login, a device token, the participant's own
pages walked by a bot up to the first step the console records."""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from tests.bots import API, Bot, start, submit

LAB_STUDY = Path(__file__).parent / "studies" / "lab_b.toml"
LAB_STUDY_ID = "lab_b"
OPERATOR, PASSWORD = "operator", "correct horse battery"
STEP_KINDS = ("action", "feedback")
_CSRF = re.compile(r'name="csrf_token" value="([^"]+)"')


def login(client: Any, username: str = OPERATOR) -> str:
    """Log in through the form; returns the CSRF token of the login."""
    page = client.get("/admin/login")
    token = _CSRF.search(page.text).group(1)
    response = client.post("/admin/login", data={"username": username, "password": PASSWORD,
                                                 "csrf_token": token}, follow_redirects=False)
    assert response.status_code == 303, response.text
    return _CSRF.search(client.get("/admin/").text).group(1)


def walk_to_step(client: Any, token: str, bot: Bot, page: dict[str, Any] | None = None) -> dict:
    """Answer the participant's own pages until a step (or the end); returns that page."""
    page = page or client.get(f"{API}/sessions/{token}").json()
    while page["kind"] not in (*STEP_KINDS, "complete"):
        response = submit(client, token, page, bot.answer(page))
        assert response.status_code == 200, response.text
        page = response.json()
    return page


def session_id(db: Any, token: str) -> int:
    from sqlalchemy import select

    from app.db.models import StudySession

    return db.scalar(select(StudySession.id).where(StudySession.token == token))


@pytest.fixture
def lab_client(db_url, tmp_path):
    """TestClient on the lab study with an operator account and a device token."""
    from app.admin.auth import create_user
    from app.lab import devices
    from app.main import create_app
    from tests.conftest import make_settings

    settings = make_settings(db_url, tmp_path, studies=[LAB_STUDY])
    with TestClient(create_app(settings)) as client:
        with client.app.state.sessionmaker() as db:
            create_user(db, OPERATOR, PASSWORD, "experimenter")
            client.device_token = devices.issue(db, LAB_STUDY_ID, "test", "panda")
            db.commit()
        client.csrf = login(client)
        yield client


def start_lab_session(client: Any, seed: int = 1) -> tuple[str, int, Bot]:
    """A lab session walked to its first step: (token, session id, the participant's bot)."""
    bot = Bot(np.random.default_rng(seed), feedback_skip=0.0)
    token, page = start(client, LAB_STUDY_ID)
    walk_to_step(client, token, bot, page)
    with client.app.state.sessionmaker() as db:
        return token, session_id(db, token), bot


@pytest.fixture
def lab_live(tmp_path, _migrated_templates):
    """A real server process on a copy of the migrated SQLite template, with the lab study, an
    operator account and a device token (made in-process: no CLI start-up per test)."""
    import shutil

    from sqlalchemy import create_engine
    from sqlalchemy.orm import Session

    from app.admin.auth import create_user
    from app.lab import devices
    from tests.system import live

    path = tmp_path / "lab.sqlite"
    shutil.copyfile(_migrated_templates["sqlite"], path)
    url = f"sqlite:///{path}"
    with live.LiveServer(url, tmp_path / "server", studies=[LAB_STUDY]) as server:
        engine = create_engine(url)
        with Session(engine) as db:
            create_user(db, OPERATOR, PASSWORD, "experimenter")
            server.device_token = devices.issue(db, LAB_STUDY_ID, "test", "robot-sim")
            db.commit()
        engine.dispose()
        yield server
