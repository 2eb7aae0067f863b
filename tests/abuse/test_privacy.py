"""Privacy defaults: account names and passwords, Secure cookies behind a TLS proxy."""

from __future__ import annotations

import pytest

from app.admin.passwords import password_problem, username_problem
from tests.web.htmlform import parse_form


@pytest.mark.parametrize("password", ["12345678", " " * 12, "short", "123456789012",
                                      "Password1234", "aaaaaaaaaaaaaaa", "alice-the-admin"])
def test_weak_passwords_are_refused_with_what_is_allowed(password):
    problem = password_problem(password, "alice-the-admin")
    assert problem and ("characters" in problem or "common" in problem or "blank" in problem
                        or "username" in problem)


def test_a_long_uncommon_password_and_valid_usernames_pass():
    assert password_problem("correct horse battery", "alice") is None
    assert username_problem("alice.b@lab-1") is None
    for bad in ("", " ", "a b", "x" * 65, "<b>", "=cmd"):
        assert username_problem(bad), bad


def test_the_cli_refuses_an_empty_username(monkeypatch, tmp_path, capsys):
    import io

    from app.cli import main

    monkeypatch.setattr("sys.stdin", io.StringIO("correct horse battery\n"))
    assert main(["create-admin", "--username", "", "--password-stdin", "--url",
                 f"sqlite:///{tmp_path / 'x.sqlite'}"]) == 2
    assert "username" in capsys.readouterr().err


def test_cookies_are_secure_behind_a_trusted_tls_proxy(app_client):
    settings = app_client.app.state.settings
    app_client.app.state.settings = settings.model_copy(
        update={"trusted_proxy_header": "X-Forwarded-For",
                "trusted_proxies": ["testclient"]})  # the TestClient's peer name
    try:
        https = {"X-Forwarded-For": "203.0.113.9", "X-Forwarded-Proto": "https"}
        form = parse_form(app_client.get("/start/test_a").text)
        started = app_client.post(form.action, data=form.defaults(), headers=https,
                                  follow_redirects=False)
        assert started.status_code == 303
        assert "secure" in started.headers["set-cookie"].lower()
        login = app_client.get("/admin/login", headers=https)
        assert "secure" in login.headers["set-cookie"].lower()
        plain = app_client.get("/admin/login")
        assert "secure" not in plain.headers["set-cookie"].lower()
    finally:
        app_client.app.state.settings = settings


def _access_line(flt) -> str:
    import logging

    record = logging.LogRecord("uvicorn.access", logging.INFO, "", 0, '%s - "%s %s HTTP/%s" %d',
                               ("203.0.113.5:5555", "GET",
                                "/start/study_a?PROLIFIC_PID=5f0123456789abcdef012345", "1.1",
                                200), None)
    flt.filter(record)
    return record.getMessage()


def test_the_access_log_holds_no_address_or_recruitment_id_unless_turned_on(app_client):
    import logging

    from app.web.access_log import AccessPrivacy

    installed = [f for f in logging.getLogger("uvicorn.access").filters
                 if isinstance(f, AccessPrivacy)]
    assert len(installed) == 1  # the app's lifespan put it there, defaults off
    line = _access_line(installed[0])
    assert line == '- - "GET /start/study_a HTTP/1.1" 200'
    loud = _access_line(AccessPrivacy(addresses=True, queries=True))
    assert "203.0.113.5" in loud and "PROLIFIC_PID=5f0123456789abcdef012345" in loud


def test_a_withdrawn_sessions_id_is_never_given_to_a_new_participant(app_client):
    from sqlalchemy import select

    from app.admin.withdraw import withdraw_session
    from app.db.models import StudySession
    from app.study.starts import StartRequest, start_many

    factory = app_client.app.state.sessionmaker
    with factory() as db:
        start_many(db, [StartRequest("test_a", {}) for _ in range(2)])
        newest = db.scalar(select(StudySession.id).order_by(StudySession.id.desc()))
        withdraw_session(db, newest)
        db.commit()
        start_many(db, [StartRequest("test_a", {})])
        assert db.scalar(select(StudySession.id).order_by(StudySession.id.desc())) > newest
