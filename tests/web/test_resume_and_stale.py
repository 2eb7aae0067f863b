"""One browser, one session: the welcome page resumes this browser's unfinished session (cookie),
and an answer for a page that is no longer current is refused once with a plain notice."""

from __future__ import annotations

from sqlalchemy import func, select, update

from app.db import models as m
from tests.web.htmlform import parse_form


def sessions(client) -> int:
    with client.app.state.sessionmaker() as db:
        return db.scalar(select(func.count()).select_from(m.StudySession))


def begin(client, study_id: str = "test_a", **ids: str) -> str:
    """Open the welcome page, press Begin; the session URL path."""
    page = client.get(f"/start/{study_id}", params=ids)
    form = parse_form(page.text)
    response = client.post(form.action, data=form.defaults())
    assert response.status_code == 200 and "/s/" in response.url.path
    return response.url.path


def test_lab_mode_welcome_page_and_begin_resume_the_same_session(app_client):
    url = begin(app_client)
    again = app_client.get("/start/test_a", follow_redirects=False)
    assert again.status_code == 303 and again.headers["location"] == url
    assert app_client.get("/", follow_redirects=True).url.path == url  # landing page too
    second = app_client.post("/start/test_a", data={"label": ""}, follow_redirects=False)
    assert second.status_code == 303 and second.headers["location"] == url
    assert sessions(app_client) == 1


def test_a_finished_session_or_another_recruit_starts_a_new_one(app_client):
    first = begin(app_client, PROLIFIC_PID="AAA111")
    other = begin(app_client, PROLIFIC_PID="BBB222")  # same browser, another Prolific id
    assert other != first and sessions(app_client) == 2
    with app_client.app.state.sessionmaker() as db:
        db.execute(update(m.StudySession).values(status="completed"))
        db.commit()
    welcome = app_client.get("/start/test_a", follow_redirects=False)
    assert welcome.status_code == 200 and "Begin" in welcome.text


def test_a_stale_answer_is_not_stored_and_the_current_page_says_so_once(app_client):
    url = begin(app_client)
    html = app_client.get(url).text
    form = parse_form(html)
    consent = form.defaults() | {"consent": "yes"}
    assert "already been answered" not in app_client.post(url, data=consent).text
    replay = app_client.post(url, data=consent, follow_redirects=False)  # Back, then resend
    assert replay.status_code == 303
    shown = app_client.get(url)
    assert 'id="notice"' in shown.text and "already been answered" in shown.text
    assert 'name="kind" value="demographics"' in shown.text
    assert "already been answered" not in app_client.get(url).text
    with app_client.app.state.sessionmaker() as db:
        assert db.scalar(select(func.count()).select_from(m.Consent)) == 1
