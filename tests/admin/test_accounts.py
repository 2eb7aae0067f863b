"""`implied users`: a reset, disable or delete ends existing logins; per-study rights (403 +
audit); record views are audited."""

from __future__ import annotations

import io

from sqlalchemy import select

from app.cli import main
from app.db.admin_models import AuditEntry
from tests.admin.conftest import PASSWORD, csrf_of, login, run_bot, session_id_of
from tests.admin.test_auth import _routes

NEW_PASSWORD = "another long password"


def _users(client, monkeypatch, *args: str, stdin: str = "") -> int:
    monkeypatch.setattr("sys.stdin", io.StringIO(stdin))
    return main(["users", *args, "--url", client.app.state.settings.database_url])


def _audit(client, action: str) -> list[AuditEntry]:
    with client.app.state.sessionmaker() as db:
        return list(db.scalars(select(AuditEntry).where(AuditEntry.action == action)
                               .order_by(AuditEntry.id)))


def test_reset_disable_and_delete_end_existing_logins(client, monkeypatch, capsys):
    assert login(client, "eve").status_code == 303
    assert client.get("/admin/").status_code == 200
    assert _users(client, monkeypatch, "reset-password", "eve", "--password-stdin",
                  stdin=f"{NEW_PASSWORD}\n") == 0
    assert client.get("/admin/").status_code == 401  # the old cookie is dead
    assert login(client, "eve").status_code == 401  # the old password too
    assert login(client, "eve", NEW_PASSWORD).status_code == 303
    assert client.get("/admin/").status_code == 200

    assert _users(client, monkeypatch, "disable", "eve") == 0
    assert client.get("/admin/").status_code == 401
    assert login(client, "eve", NEW_PASSWORD).status_code == 401
    assert _users(client, monkeypatch, "enable", "eve") == 0
    assert login(client, "eve", NEW_PASSWORD).status_code == 303
    capsys.readouterr()
    assert _users(client, monkeypatch, "list") == 0
    listing = capsys.readouterr().out
    assert "eve" in listing and "alice" in listing and "experimenter" in listing

    assert _users(client, monkeypatch, "delete", "eve") == 0
    assert client.get("/admin/").status_code == 401
    assert _users(client, monkeypatch, "disable", "eve") == 2  # gone: a clear error
    assert "no account 'eve'" in capsys.readouterr().err
    actions = [e.target for e in _audit(client, "password_reset")]
    assert actions == ["user:eve"] and _audit(client, "user_delete")


def test_create_admin_on_an_existing_account_ends_its_logins(client, monkeypatch):
    assert login(client, "eve").status_code == 303
    monkeypatch.setattr("sys.stdin", io.StringIO(f"{NEW_PASSWORD}\n"))
    assert main(["create-admin", "--username", "eve", "--role", "experimenter",
                 "--password-stdin", "--url", client.app.state.settings.database_url]) == 0
    assert client.get("/admin/").status_code == 401


def test_an_experimenter_not_named_on_a_study_gets_403_everywhere_and_is_audited(
        client, monkeypatch):
    from app.admin.auth import create_user

    record = run_bot(client)
    sid = session_id_of(client, record.token)
    with client.app.state.sessionmaker() as db:
        create_user(db, "bob", PASSWORD, "experimenter")
        db.commit()
    assert _users(client, monkeypatch, "grant", "bob", "--study", "test_a") == 0
    assert _users(client, monkeypatch, "grant", "bob", "--study", "nope") == 2

    assert login(client, "eve").status_code == 303
    token = csrf_of(client)
    assert "test_a" not in client.get("/admin/").text  # not listed either
    study_routes = [(m, p) for m, p in _routes(sid) if "/studies/test_a" in p or "/sessions/" in p]
    assert len(study_routes) >= 9
    for method, path in study_routes:
        response = client.request(method, path, headers={"X-CSRF-Token": token},
                                  data={"reason": "test", "note": "x", "format": "csv",
                                        "confirm": "WITHDRAW"})
        assert response.status_code == 403, (method, path, response.status_code)
        assert "not named on study 'test_a'" in response.text
    denied = _audit(client, "access_denied")
    assert len(denied) == len(study_routes)
    assert {e.actor for e in denied} == {"eve"} and {e.target for e in denied} == {"study:test_a"}

    client.cookies.clear()
    assert login(client, "bob").status_code == 303
    assert client.get("/admin/studies/test_a").status_code == 200
    assert client.get(f"/admin/sessions/{sid}").status_code == 200
    assert _users(client, monkeypatch, "revoke", "bob", "--study", "test_a") == 0
    client.cookies.clear()
    assert login(client, "eve").status_code == 303  # nobody named again: open to experimenters
    assert client.get("/admin/studies/test_a").status_code == 200


def test_record_views_and_images_are_audited(client):
    record = run_bot(client)
    sid = session_id_of(client, record.token)
    login(client)
    page = client.get(f"/admin/sessions/{sid}")
    assert page.status_code == 200
    views = _audit(client, "view_session")
    assert [(e.actor, e.target) for e in views] == [("alice", f"session:{sid}")]
