"""Who may see whom: one walk over every admin route as an experimenter of another study.

The walk reads the app's route table, so a route added later is walked too: whatever it answers
for study B's ids or an identified export must be a refusal, and no answer may carry a
PROLIFIC_PID, study B's audit notes, a global audit entry or a link to an identified zip. It runs
twice: rights granted in the database (`implied users grant`), and rights written in the study
files (`experimenters = [...]`), whatever the database grants say.
"""

from __future__ import annotations

import hashlib
import itertools
import re

import pytest
from sqlalchemy import select

from app.admin import audit
from app.admin.accounts import grant
from app.admin.auth import create_user
from app.db.admin_models import SessionExclusion
from app.db.models import ExportJob
from app.study.config import parse_study
from app.study.loading import store_version
from tests.admin.conftest import PASSWORD, csrf_of, login, session_id_of
from tests.bots import start
from tests.conftest import SERVER_STUDIES

PID_A, PID_B = "5fa0a0a0a0a0a0a0a0a0a0a1", "5fb0b0b0b0b0b0b0b0b0b0b2"
NOTE_B, GLOBAL_NAME = "note-about-b-7f3e", "failed-user-9c1d"
SKIP = {"/admin/login", "/admin/logout"}  # the walk's own login stays up


def name_in_file(db, study: str, usernames: list[str]) -> None:
    """A new version of a test study whose file names `usernames` as its experimenters."""
    source = (f"experimenters = {usernames!r}\n".replace("'", '"')
              + (SERVER_STUDIES / f"{study}.toml").read_text())
    store_version(db, parse_study(source), source, hashlib.sha256(source.encode()).hexdigest())


def _fixtures(client, rights: str = "grant") -> dict[str, dict[str, object]]:
    """Study A (eve's) and B (bob's) with a recruit each, an identified export of A, an audit
    entry about B and a global one; {param: {"mine"/"other": value}}. `rights`: "grant"
    (database grants) or "file" (each study file's `experimenters` list, no grant at all)."""
    token_a, _ = start(client, "test_a", {"PROLIFIC_PID": PID_A})
    token_b, _ = start(client, "test_b", {"PROLIFIC_PID": PID_B})
    session_a, session_b = session_id_of(client, token_a), session_id_of(client, token_b)
    var = client.app.state.settings.var_dir
    (var / "exports").mkdir(parents=True, exist_ok=True)
    (var / "exports" / "a.zip").write_bytes(b"PK identified")
    with client.app.state.sessionmaker() as db:
        create_user(db, "bob", PASSWORD, "experimenter")
        if rights == "grant":
            grant(db, "eve", "test_a", "test")
            grant(db, "bob", "test_b", "test")
        else:
            name_in_file(db, "test_a", ["eve"])
            name_in_file(db, "test_b", ["bob"])
        identified = ExportJob(study_id="test_a", format="csv", options={"identified": True},
                               status="done", requested_by="alice", path="exports/a.zip",
                               size_bytes=13)
        plain_b = ExportJob(study_id="test_b", format="csv", options={}, status="done",
                            requested_by="bob", path="exports/a.zip", size_bytes=13)
        db.add_all([identified, plain_b,
                    SessionExclusion(session_id=session_b, reason="other", note=NOTE_B,
                                     excluded_by="bob")])
        audit.record(db, "bob", "experimenter", "exclude", f"session:{session_b}",
                     reason="other", note=NOTE_B)
        audit.record(db, GLOBAL_NAME, "-", "login_failed")
        db.commit()
        jobs = {"mine": identified.id, "other": plain_b.id}
    return {"study_id": {"mine": "test_a", "other": "test_b"},
            "session_id": {"mine": session_a, "other": session_b},
            "job_id": jobs}, identified.id


FIXED = {"ref": "0-0", "fmt": "webp", "block": "0", "chart": "belief", "table": "steps",
         "format": "csv"}


def _routes(routes, prefix: str = ""):
    """(path, methods) of every HTTP route, through included routers at any depth."""
    for route in routes:
        inner = getattr(route, "original_router", None)
        if inner is not None:
            yield from _routes(inner.routes, prefix + route.include_context.prefix)
        elif getattr(route, "methods", None):
            yield prefix + route.path, set(route.methods)


def _urls(path: str, params: dict[str, dict[str, object]]) -> list[tuple[str, bool]]:
    """(url, whether it names study B's or an identified export's data) for every choice."""
    names = re.findall(r"{(\w+)(?::\w+)?}", path)
    varying = [n for n in names if n in params]
    out = []
    for choice in itertools.product(("mine", "other"), repeat=len(varying)):
        chosen = dict(zip(varying, choice, strict=True))
        url = path
        for name in names:
            value = params[name][chosen[name]] if name in chosen else FIXED[name]
            url = re.sub(r"\{" + name + r"(?::\w+)?\}", str(value), url)
        out.append((url, "other" in choice or "job_id" in chosen))  # A's job is identified
    return out or [(path, False)]


@pytest.mark.parametrize("rights", ["grant", "file"])
def test_an_experimenter_of_another_study_sees_nothing_of_it_nor_anything_identified(
        client, rights):
    params, identified_job = _fixtures(client, rights)
    login(client, "x-" + GLOBAL_NAME, "wrong")  # one more global entry (a failed login)
    assert login(client, "eve").status_code == 303
    token = csrf_of(client)
    secrets = [PID_A, PID_B, NOTE_B, GLOBAL_NAME, f"/exports/{identified_job}/download"]
    walked = 0
    for path, methods in _routes(client.app.routes):
        if not path.startswith("/admin") or path in SKIP:
            continue
        for method in sorted(methods - {"HEAD"}):
            for url, forbidden in _urls(path, params):
                form = {"csrf_token": token, "identified": "true", "format": "csv",
                        "reason": "other", "note": "walk", "source": "id = 1"}
                response = (client.get(url, follow_redirects=False) if method == "GET" else
                            client.post(url, data=form, follow_redirects=False))
                walked += 1
                where = f"{method} {url} -> {response.status_code}"
                assert response.status_code < 500, where
                if forbidden:  # refused (422: a form the walk cannot fill, refused unread)
                    assert response.status_code in (403, 422), where
                body = response.content.decode(errors="replace")
                leaked = [s for s in secrets if s in body]
                assert not leaked, f"{where} shows {leaked}"
    assert walked > 30, walked
    with client.app.state.sessionmaker() as db:  # B's data is as it was
        assert db.scalar(select(SessionExclusion.note)
                         .where(SessionExclusion.session_id == params["session_id"]["other"])
                         ) == NOTE_B


def test_an_admin_sees_pids_identified_exports_and_every_audit_entry(client):
    params, identified_job = _fixtures(client)
    login(client, "alice")
    study = client.get("/admin/studies/test_a").text
    assert PID_A in study and f"/exports/{identified_job}/download" in study
    assert client.get(f"/admin/exports/{identified_job}/download").status_code == 200
    log = client.get("/admin/audit").text
    assert NOTE_B in log and GLOBAL_NAME in log


def test_a_study_file_list_closes_the_study_and_adds_to_the_grants(client, monkeypatch, capsys):
    from app.cli import main

    with client.app.state.sessionmaker() as db:
        create_user(db, "bob", PASSWORD, "experimenter")
        name_in_file(db, "test_b", [])  # the list, empty: admins only, whatever else
        db.commit()
    assert login(client, "eve").status_code == 303
    assert client.get("/admin/studies/test_b").status_code == 403
    assert "test_b" not in client.get("/admin/").text
    assert client.get("/admin/studies/test_a").status_code == 200  # no list, no grant: open
    url = client.app.state.settings.database_url
    assert main(["users", "grant", "eve", "--study", "test_b", "--url", url]) == 0
    assert client.get("/admin/studies/test_b").status_code == 200  # file ∪ grants
    with client.app.state.sessionmaker() as db:
        name_in_file(db, "test_b", ["bob"])
        db.commit()
    client.cookies.clear()
    login(client, "alice")
    line = re.search(r"Experimenters named on this study: ([^<]*)\.",
                     client.get("/admin/studies/test_b").text).group(1)
    assert line == "bob, eve (study file: bob; granted: eve)"
    capsys.readouterr()
    assert main(["users", "revoke", "bob", "--study", "test_b", "--url", url]) == 0
    assert "still named by the study file" in capsys.readouterr().out
    client.cookies.clear()
    login(client, "bob")
    assert client.get("/admin/studies/test_b").status_code == 200
