"""Every admin route refuses anonymous users and participants; CSRF; login rate limit; cookies."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from app.admin.routes import router
from app.db.admin_models import AuditEntry, AuditLogIsAppendOnly
from tests.admin.conftest import PASSWORD, csrf_of, login, run_bot, session_id_of


def _routes(session_id: int) -> list[tuple[str, str]]:
    """(method, concrete path) of every admin route except the login form itself."""
    values = {"study_id": "test_a", "session_id": str(session_id), "block": "0",
              "chart": "belief", "ref": "e1t0", "fmt": "mp4"}
    out = []
    for route in router.routes:
        path = route.path
        for name, value in values.items():
            path = path.replace("{" + name + "}", value)
        for method in route.methods:
            if path != "/admin/login":
                out.append((method, path))
    return out


def test_every_route_refuses_anonymous_and_participant_tokens(client):
    record = run_bot(client)
    sid = session_id_of(client, record.token)
    routes = _routes(sid)
    assert len(routes) >= 12
    for method, path in routes:
        plain = client.request(method, path, follow_redirects=False)
        assert plain.status_code == 401, (method, path, plain.status_code)
    client.cookies.set("implied_admin", record.token, path="/admin")
    for method, path in routes:
        as_participant = client.request(
            method, path, follow_redirects=False,
            headers={"Authorization": f"Bearer {record.token}"},
        )
        assert as_participant.status_code == 401, (method, path)
    client.cookies.clear()
    browser = client.get("/admin/", headers={"Accept": "text/html"}, follow_redirects=False)
    assert browser.status_code == 303 and browser.headers["location"].startswith("/admin/login")
    htmx = client.get("/admin/studies/test_a/sessions", headers={"HX-Request": "true"})
    assert htmx.status_code == 401 and htmx.headers["HX-Redirect"].startswith("/admin/login")


def test_login_sets_a_hardened_cookie_and_logout_revokes_it(client):
    response = login(client)
    assert response.status_code == 303
    cookie = response.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=lax" in cookie and "Path=/admin" in cookie
    assert "Secure" not in cookie  # IMPLIED_ADMIN_COOKIE_SECURE turns it on
    stolen = client.cookies.get("implied_admin")
    assert client.get("/admin/").status_code == 200
    assert client.post("/admin/logout", data={"csrf_token": csrf_of(client)},
                       follow_redirects=False).status_code == 303
    client.cookies.set("implied_admin", stolen, path="/admin")
    assert client.get("/admin/", follow_redirects=False).status_code == 401


def test_forged_cookie_is_refused(client):
    client.cookies.set("implied_admin", "eyJmb3JnZWQiOnRydWV9.x.y", path="/admin")
    assert client.get("/admin/").status_code == 401


def test_posts_without_a_valid_csrf_token_are_rejected(client):
    login(client)
    token = csrf_of(client)
    for data, headers in (({}, {}), ({"csrf_token": "wrong"}, {}), ({}, {"X-CSRF-Token": "x"})):
        r = client.post("/admin/audit/export", data=data, headers=headers)
        assert r.status_code == 403
    assert client.post("/admin/audit/export", data={"csrf_token": token}).status_code == 200
    r = client.post("/admin/audit/export", data={"format": "jsonl"},
                    headers={"X-CSRF-Token": token})  # what htmx sends via hx-headers
    assert r.status_code == 200


def test_login_form_needs_its_csrf_cookie(client):
    client.get("/admin/login")
    r = client.post("/admin/login", data={"username": "alice", "password": PASSWORD,
                                          "csrf_token": "guess"}, follow_redirects=False)
    assert r.status_code == 403


def test_login_is_rate_limited_even_for_the_right_password(client, monkeypatch):
    for _ in range(5):
        assert login(client, password="wrong password").status_code == 401
    assert login(client).status_code == 429
    assert login(client, "eve").status_code == 303  # other accounts are unaffected
    with client.app.state.sessionmaker() as db:
        actions = [e.action for e in db.scalars(select(AuditEntry).order_by(AuditEntry.id))]
    assert actions.count("login_failed") == 5 and actions.count("login") == 1


def test_audit_log_is_append_only(client):
    login(client)
    with client.app.state.sessionmaker() as db:
        entry = db.scalars(select(AuditEntry)).first()
        entry.actor = "mallory"
        with pytest.raises(AuditLogIsAppendOnly):
            db.commit()
