"""A PROLIFIC_PID is no bearer credential: only the session's browser or its SESSION_ID resume."""

from __future__ import annotations

from sqlalchemy import update

from app.db import models as m
from tests.web.htmlform import parse_form

PID, SESSION = "5f00000000000000000000aa", "5f00000000000000000000bb"
API = "/api/v1/studies/test_a/sessions"


def _begin(client, **query: str):
    """The start form of test_a with `query` in the link, submitted; the response (or the
    form's own redirect when this browser's session resumes at once)."""
    page = client.get("/start/test_a", params=query, follow_redirects=False)
    if page.status_code == 303:
        return page
    form = parse_form(page.text)
    return client.post(form.action, data=form.defaults(), follow_redirects=False)


def test_a_known_pid_from_a_fresh_browser_gets_neither_token_nor_completion_code(app_client):
    first = _begin(app_client, PROLIFIC_PID=PID, SESSION_ID=SESSION)
    assert first.status_code == 303
    own_url = first.headers["location"]
    token = own_url.rsplit("/", 1)[-1]
    with app_client.app.state.sessionmaker() as db:
        db.execute(update(m.StudySession).values(status="completed", page_kind="complete",
                                                 completion_code="C0DE1234"))
        db.commit()
    app_client.cookies.clear()  # a fresh browser with the participant's link
    for attempt in (_begin(app_client, PROLIFIC_PID=PID),
                    _begin(app_client, PROLIFIC_PID=PID, SESSION_ID=SESSION),  # completed
                    app_client.post(API, json={"recruitment": {"PROLIFIC_PID": PID}})):
        assert attempt.status_code == 409, attempt.text
        assert token not in attempt.text and "C0DE1234" not in attempt.text
        assert "another browser" in attempt.text
    assert "location" not in attempt.headers


def test_the_own_browser_and_the_same_session_id_resume(app_client):
    first = _begin(app_client, PROLIFIC_PID=PID, SESSION_ID=SESSION)
    own_url = first.headers["location"]
    again = _begin(app_client, PROLIFIC_PID=PID)  # same browser: its resume cookie
    assert again.status_code == 303 and again.headers["location"] == own_url
    api = app_client.post(API, json={"recruitment": {"PROLIFIC_PID": PID,
                                                     "SESSION_ID": SESSION}})
    assert api.status_code == 201 and api.json()["token"] == own_url.rsplit("/", 1)[-1]
    other = app_client.post(API, json={"recruitment": {"PROLIFIC_PID": PID,
                                                       "SESSION_ID": "5f00000000000000000000cc"}})
    assert other.status_code == 409
