"""Admin test helpers: an app with the admin router, accounts, logging in through the form."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

PASSWORD = "correct horse battery"
_CSRF = re.compile(r'name="csrf_token" value="([^"]+)"')


def admin_app(settings):
    """create_app(settings) with the admin router (included here until create_app does it)."""
    from app.admin.routes import router
    from app.main import create_app

    app = create_app(settings)
    if not any(getattr(r, "path", "").startswith("/admin/") for r in app.routes):
        app.include_router(router)
    return app


@pytest.fixture
def client(app_settings):
    """TestClient with lifespan on a fresh DB, an admin and an experimenter account."""
    from app.admin.auth import create_user

    with TestClient(admin_app(app_settings)) as c:
        with c.app.state.sessionmaker() as db:
            create_user(db, "alice", PASSWORD, "admin")
            create_user(db, "eve", PASSWORD, "experimenter")
            db.commit()
        yield c


def login(client, username: str = "alice", password: str = PASSWORD):
    """Log in through the form; returns the response of the POST."""
    page = client.get("/admin/login")
    token = _CSRF.search(page.text).group(1)
    return client.post("/admin/login", data={"username": username, "password": password,
                                             "csrf_token": token}, follow_redirects=False)


def csrf_of(client) -> str:
    """The CSRF token printed in the dashboard for the logged-in account."""
    return _CSRF.search(client.get("/admin/").text).group(1)


def run_bot(client, seed: int = 0):
    """One bot participant through the test Study A; returns its SessionRecord."""
    from tests.bots import Bot, run_session

    return run_session(client, "test_a", Bot(np.random.default_rng(seed)))


def session_id_of(client, token: str) -> int:
    """The database id of a participant token."""
    from sqlalchemy import select

    from app.db.models import StudySession

    with client.app.state.sessionmaker() as db:
        return db.scalar(select(StudySession.id).where(StudySession.token == token))


@pytest.fixture
def db_url(tmp_path):
    """SQLite only here (the schema and its PostgreSQL run are covered by the migration tests)."""
    from tests.conftest import migrate

    url = f"sqlite:///{tmp_path / 'admin.sqlite'}"
    migrate(url)
    return url


def finished_export(client, response, tries: int = 600) -> bytes:
    """Follow an export POST's redirect to its job, wait for it to finish, download the zip."""
    import time

    assert response.status_code == 303, response.text
    status_url = response.headers["location"]
    for _ in range(tries):
        page = client.get(status_url)
        assert page.status_code == 200
        if "status-done" in page.text:
            download = client.get(f"{status_url}/download")
            assert download.status_code == 200
            assert download.headers["content-type"] == "application/zip"
            return download.content
        assert "status-failed" not in page.text, page.text
        time.sleep(0.1)
    raise AssertionError("the export job did not finish")
