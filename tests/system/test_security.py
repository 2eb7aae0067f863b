"""Security against a live server: session isolation, admin-only routes, CSRF, escaping,
unguessable tokens, cookie flags, login rate limit.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from http.cookies import SimpleCookie

import httpx
import numpy as np
import pytest

from tests.bots import API, Bot
from tests.system import live
from tests.system.adminlogin import csrf_field, login, page_csrf

pytestmark = pytest.mark.slow  # minutes on 2 cores: out of the fast tier (docs/testing.md)

ADMIN, PASSWORD = "labadmin", "correct horse battery staple"
XSS = {
    "label": "<script>alert('label')</script>",
    "PROLIFIC_PID": '"><img src=x onerror=alert(1)>',
    "comments": "<script>alert('survey')</script><b onmouseover=alert(2)>x</b>",
}
URLSAFE = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_")


@pytest.fixture(scope="module")
def admin_server(server) -> live.LiveServer:
    """The module's live server with an admin account made by ``implied create-admin``."""
    mounted = httpx.get(f"{server.url}/admin/login").status_code
    assert mounted == 200, f"/admin/login answers {mounted}: is the admin router in create_app?"
    live.create_admin(server.db_url, ADMIN, PASSWORD)
    live.create_admin(server.db_url, "ratelimited", PASSWORD)
    return server


@pytest.fixture
def client(server) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server.url, timeout=30) as c:
        yield c


def _start(client: httpx.Client, recruitment: dict | None = None,
           label: str | None = None) -> tuple[str, dict]:
    response = client.post(f"{API}/studies/{live.TINY_STUDY_ID}/sessions",
                           json={"recruitment": recruitment or {}, "label": label})
    assert response.status_code == 201, response.text
    return response.json()["token"], response.json()["page"]


def _walk(client: httpx.Client, token: str, page: dict, until: str, seed: int = 0,
          answers: dict | None = None) -> dict:
    bot = Bot(np.random.default_rng(seed))
    while page["kind"] != until:
        payload = bot.answer(page)
        if page["kind"] in ("post_study", "demographics") and answers:
            payload.update({k: v for k, v in answers.items() if k in payload})
        response = client.post(f"{API}/sessions/{token}/submit", json={
            "position": page["position"], "kind": page["kind"], "payload": payload})
        assert response.status_code == 200, response.text
        page = response.json()
    return page


# --- participant sessions are isolated --------------------------------------------------------


def test_a_token_cannot_read_or_write_another_session(client):
    """A's token sees only A's page; B's images are 404 under A's token; A's replay of B's page
    position changes neither session."""
    token_a, page_a = _start(client)
    token_b, page_b = _start(client)
    page_b = _walk(client, token_b, page_b, "feedback", seed=1)
    got_a = client.get(f"{API}/sessions/{token_a}").json()
    assert (got_a["kind"], got_a["position"]) == ("consent", 0)
    assert client.get(f"{API}/session", headers={"Authorization": f"Bearer {token_a}"}
                      ).json()["position"] == 0
    ref = page_b["context"]["after_image_url"].rsplit("/", 1)[1]
    assert client.get(page_b["context"]["after_image_url"]).status_code == 200
    assert client.get(f"/s/{token_a}/img/{ref}").status_code == 404
    response = client.post(f"{API}/sessions/{token_a}/submit", json={
        "position": page_b["position"], "kind": "feedback",
        "payload": {"feedback": "accept", "robot_labels": {}, "human_labels": {}}})
    assert response.status_code == 409
    assert response.json()["page"]["position"] == 0  # A's own page comes back, not B's
    now_b = client.get(f"{API}/sessions/{token_b}").json()
    assert (now_b["kind"], now_b["position"]) == ("feedback", page_b["position"])
    html_a = client.get(f"/s/{token_a}")
    assert token_b not in html_a.text and "consent" in html_a.text.lower()


def test_session_tokens_are_unguessable(client):
    """Tokens are distinct, URL-safe and carry at least 128 bits (6 bits per character)."""
    tokens = [_start(client)[0] for _ in range(20)]
    assert len(set(tokens)) == len(tokens)
    for token in tokens:
        assert set(token) <= URLSAFE
        assert len(token) * math.log2(len(URLSAFE)) >= 128
    # and they are not sequential or shared-prefix: no common prefix longer than chance
    prefix = min(len(_common_prefix(a, b)) for a, b in zip(tokens, tokens[1:], strict=False))
    assert prefix <= 3


def _common_prefix(a: str, b: str) -> str:
    n = 0
    while n < min(len(a), len(b)) and a[n] == b[n]:
        n += 1
    return a[:n]


def test_participant_pages_are_private(client):
    """Session pages and API answers are never cached and never leak the token as a referrer;
    any cookie the participant side sets is HttpOnly and SameSite."""
    token, _ = _start(client)
    start = client.post(f"/start/{live.TINY_STUDY_ID}", data={"label": "p1"},
                        follow_redirects=False)
    assert start.status_code == 303
    responses = [start, client.get(f"/start/{live.TINY_STUDY_ID}"), client.get("/")]
    for url in (f"/s/{token}", f"{API}/sessions/{token}"):
        response = client.get(url)
        responses.append(response)
        assert response.headers["cache-control"] == "no-store"
        assert response.headers["referrer-policy"] == "no-referrer"
        assert response.headers["x-content-type-options"] == "nosniff"
    for response in responses:
        for name, morsel in _set_cookies(response).items():
            assert morsel["httponly"] and morsel["samesite"].lower() in ("lax", "strict"), name


# --- escaping of free text --------------------------------------------------------------------


def _assert_escaped(html: str, *payloads: str) -> None:
    for raw in payloads:
        assert raw not in html, f"unescaped {raw!r}"
    assert not re.search(r"<script>alert", html), "a script tag from input was rendered"


def test_participant_input_echoed_in_error_messages_is_escaped(client):
    """Bad form answers that the page quotes back (option, action, label keys) come back escaped."""
    token, page = _start(client)
    page = _walk(client, token, page, "demographics")
    evil = "<script>alert('x')</script>"
    response = client.post(f"/s/{token}", data={
        "position": str(page["position"]), "kind": "demographics", "gender": evil,
        "age": "30", "robotics_familiarity": "3", "robot_interaction_frequency": "Daily"})
    assert 400 <= response.status_code < 500
    _assert_escaped(response.text, evil)
    page = _walk(client, token, page, "feedback")
    response = client.post(f"/s/{token}", data={
        "position": str(page["position"]), "kind": "feedback", "feedback": "accept",
        f"robot_label:{evil}": "accept"})
    assert 400 <= response.status_code < 500
    _assert_escaped(response.text, evil)


def test_free_text_comes_back_escaped_on_admin_pages(admin_server, client):
    """Labels and survey answers with HTML/JS show as text on every admin page; a recruitment id
    with HTML is refused at the start (issue 20: ids have a safe shape)."""
    refused = client.post(f"{API}/studies/{live.TINY_STUDY_ID}/sessions",
                          json={"recruitment": {"PROLIFIC_PID": XSS["PROLIFIC_PID"]}})
    assert refused.status_code == 422 and "PROLIFIC_PID" in refused.text
    token, page = _start(client, {"PROLIFIC_PID": "5f00000000000000000000e1"}, XSS["label"])
    _walk(client, token, page, "complete", seed=3, answers={"comments": XSS["comments"]})
    with httpx.Client(base_url=admin_server.url, timeout=30) as admin:
        assert login(admin, ADMIN, PASSWORD).status_code == 303
        study = admin.get(f"/admin/studies/{live.TINY_STUDY_ID}")
        assert study.status_code == 200
        _assert_escaped(study.text, *XSS.values())
        assert "&lt;script&gt;alert(" in study.text  # the label is shown, as text
        links = sorted(set(re.findall(r'href="(/admin/sessions/\d+)"', study.text)))
        assert links
        for link in links:
            _assert_escaped(admin.get(link).text, *XSS.values())
        _assert_escaped(admin.get(f"/admin/studies/{live.TINY_STUDY_ID}/sessions").text,
                        *XSS.values())
        _assert_escaped(admin.get("/admin/audit").text, *XSS.values())


# --- the admin area ---------------------------------------------------------------------------


def _admin_routes() -> list[tuple[str, str]]:
    """(method, path) of every admin route except the login form itself."""
    from app.admin.routes import router

    found = []
    for route in router.routes:
        for method in sorted(getattr(route, "methods", ()) - {"HEAD"}):
            if route.path != "/admin/login":
                found.append((method, route.path))
    return found


def _concrete(path: str, session_id: int) -> str:
    return (path.replace("{study_id}", live.TINY_STUDY_ID)
            .replace("{session_id}", str(session_id)).replace("{block}", "0")
            .replace("{chart}", "belief").replace("{ref}", "e1t0"))


def _a_session_id(db_url: str) -> int:
    from sqlalchemy import create_engine, select
    from sqlalchemy.orm import Session

    from app.db.models import StudySession

    engine = create_engine(db_url)
    with Session(engine) as db:
        found = db.scalars(select(StudySession.id).limit(1)).one()
    engine.dispose()
    return found


def _refused(response: httpx.Response) -> bool:
    if response.status_code in (401, 403):
        return True
    return response.status_code in (302, 303, 307) and \
        response.headers.get("location", "").split("?")[0].endswith("/admin/login")


def test_every_admin_route_needs_an_admin_session(admin_server, client):
    """No cookie, a participant token (as bearer or cookie), a forged cookie: all refused."""
    token, _ = _start(client)
    sid = _a_session_id(admin_server.db_url)
    routes = _admin_routes()
    assert len(routes) >= 8
    assert client.get("/admin/login").status_code == 200, "admin area not mounted"
    attempts = [{}, {"headers": {"Authorization": f"Bearer {token}"}},
                {"cookies": {"implied_admin": token}},
                {"cookies": {"implied_admin": "eyJhbGciOi.forged.cookie"}}]
    for method, path in routes:
        for extra in attempts:
            with httpx.Client(base_url=admin_server.url, timeout=30, **{
                    k: v for k, v in extra.items() if k == "cookies"}) as anon:
                response = anon.request(method, _concrete(path, sid), follow_redirects=False,
                                        headers={"accept": "text/html",
                                                 **extra.get("headers", {})},
                                        data={"format": "csv", "confirm": "WITHDRAW",
                                              "reason": "test", "note": "x"}
                                        if method == "POST" else None)
            assert _refused(response), (method, path, extra, response.status_code)
    assert _a_session_id(admin_server.db_url) == sid  # the withdrawal attempts deleted nothing


def test_admin_posts_need_the_csrf_token(admin_server, client):
    """Logged in, a POST without or with a wrong CSRF token is 403; with the right one it works."""
    token, page = _start(client)
    with httpx.Client(base_url=admin_server.url, timeout=30) as admin:
        login_form = admin.get("/admin/login")
        bad_login = admin.post("/admin/login", data={
            "username": ADMIN, "password": PASSWORD, "csrf_token": "wrong"},
            follow_redirects=False)
        assert login_form.status_code == 200 and bad_login.status_code == 403
        assert login(admin, ADMIN, PASSWORD).status_code == 303
        right = page_csrf(admin)
        url = f"/admin/studies/{live.TINY_STUDY_ID}/export"
        for given in ({}, {"csrf_token": "0" * len(right)}, {"csrf_token": ""}):
            response = admin.post(url, data={"format": "csv", **given})
            assert response.status_code == 403, (given, response.status_code)
        assert admin.post(url, data={"format": "csv"},
                          headers={"X-CSRF-Token": "nope"}).status_code == 403
        ok = admin.post(url, data={"format": "csv", "csrf_token": right})
        assert ok.status_code == 303 and ok.headers["location"].startswith("/admin/exports/")
        again = admin.post(url, data={"format": "csv"}, headers={"X-CSRF-Token": right})
        assert again.status_code in (303, 409)  # accepted; 409 while the first one still runs


def _set_cookies(response: httpx.Response) -> dict[str, SimpleCookie]:
    out = {}
    for header in response.headers.get_list("set-cookie"):
        cookie = SimpleCookie()
        cookie.load(header)
        for name in cookie:
            out[name] = cookie[name]
    return out


def test_admin_cookies_are_httponly_and_samesite(admin_server):
    """The login-CSRF and session cookies are HttpOnly and SameSite=Lax/Strict; the session id
    behind the cookie has at least 128 bits."""
    with httpx.Client(base_url=admin_server.url, timeout=30) as admin:
        form = admin.get("/admin/login")
        response = login(admin, ADMIN, PASSWORD)
    cookies = {**_set_cookies(form), **_set_cookies(response)}
    session = [c for name, c in cookies.items() if name == "implied_admin" and c.value]
    assert session, cookies.keys()
    for name, morsel in cookies.items():
        if not morsel.value:
            continue  # a deletion
        assert morsel["httponly"], name
        assert morsel["samesite"].lower() in ("lax", "strict"), name
    from itsdangerous import URLSafeTimedSerializer

    sid = URLSafeTimedSerializer(live.SECRET, salt="implied-admin-session").loads(
        session[0].value)
    assert len(sid) * 6 >= 128


def test_login_is_rate_limited(admin_server):
    """After the allowed failures even the right password is refused (429) for a while."""
    with httpx.Client(base_url=admin_server.url, timeout=30) as admin:
        statuses = [login(admin, "ratelimited", f"wrong-{i}").status_code for i in range(5)]
        assert statuses == [401] * 5
        locked = login(admin, "ratelimited", PASSWORD)
        assert locked.status_code == 429
        assert "implied_admin" not in _set_cookies(locked) or \
            not _set_cookies(locked)["implied_admin"].value
        assert csrf_field(locked.text)  # the form is shown again, with a fresh token
        assert login(admin, ADMIN, PASSWORD).status_code == 303  # other accounts unaffected
