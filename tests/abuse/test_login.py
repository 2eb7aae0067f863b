"""Logins off the write path, bounded password checks, throttles an attacker cannot aim."""

from __future__ import annotations

import threading
from datetime import timedelta

import numpy as np

from app.admin import auth, login
from app.db.base import utcnow
from tests.admin.conftest import PASSWORD
from tests.admin.conftest import login as log_in
from tests.bots import Bot, start, submit


def _blocking_verify(monkeypatch):
    """verify_password that waits until released (a verification held 'in progress')."""
    entered, release = threading.Event(), threading.Event()
    real = auth.verify_password

    def slow(password_hash: str, password: str) -> bool:
        entered.set()
        release.wait(20)
        return real(password_hash, password)

    monkeypatch.setattr(auth, "verify_password", slow)
    return entered, release


def _settings(**overrides):
    return auth.AdminSettings(_env_file=None, **{"login_refusal_delay_seconds": 0, **overrides})


def test_a_participant_write_completes_while_a_login_is_being_verified(client, monkeypatch):
    entered, release = _blocking_verify(monkeypatch)
    answers: list = []
    attacker = threading.Thread(target=lambda: answers.append(log_in(client, "alice", "nope")))
    attacker.start()
    try:
        assert entered.wait(20), "the login never reached its password check"
        written: list = []

        def participant() -> None:
            token, page = start(client, "test_a")
            written.append(submit(client, token, page, Bot(np.random.default_rng(0)).answer(page)))

        writer = threading.Thread(target=participant)
        writer.start()
        writer.join(10)
        finished = not writer.is_alive()
    finally:
        release.set()
        attacker.join(20)
    assert finished, "the participant's write waited for the login's password check"
    assert written[0].status_code == 200, written[0].text
    assert answers[0].status_code == 401


def test_a_full_check_queue_answers_429_at_once(client, monkeypatch):
    entered, release = _blocking_verify(monkeypatch)
    client.app.state.admin_settings = _settings()
    client.app.state.password_checks = login.PasswordChecks(workers=1, queue=0)
    first: list = []
    holder = threading.Thread(target=lambda: first.append(log_in(client, "alice", "nope")))
    holder.start()
    try:
        assert entered.wait(20)
        refused = log_in(client, "eve", PASSWORD)
    finally:
        release.set()
        holder.join(20)
    assert refused.status_code == 429 and refused.headers["Retry-After"] == "1"
    assert first[0].status_code == 401
    assert log_in(client, "eve", PASSWORD).status_code == 303  # the slot is free again


def test_throttles_lock_pairs_and_addresses_but_only_slow_a_username():
    settings = _settings(login_max_failures=5, login_max_failures_client=50,
                         login_max_failures_user=20, login_user_max_delay_seconds=60)
    now = utcnow()
    calm = {"pair": (0, None), "client": (0, None), "user": (0, None)}
    assert login.wait_seconds(calm, settings, now) == 0
    assert login.wait_seconds({**calm, "pair": (5, now)}, settings, now) == 900
    assert login.wait_seconds({**calm, "client": (50, now)}, settings, now) == 900
    # a username under attack from many addresses: a delay (doubling, capped), never a lock
    assert login.wait_seconds({**calm, "user": (19, now)}, settings, now) == 0
    assert login.wait_seconds({**calm, "user": (23, now)}, settings, now) == 8
    assert login.wait_seconds({**calm, "user": (500, now)}, settings, now) == 60
    later = now + timedelta(seconds=61)
    assert login.wait_seconds({**calm, "user": (500, now)}, settings, later) == 0


def test_failures_from_other_addresses_do_not_lock_the_owner_out(client):
    from app.admin import ratelimit

    key = client.app.state.secret_key
    client.app.state.admin_settings = _settings()
    with client.app.state.sessionmaker() as db:  # 30 failures for alice from 30 addresses
        for i in range(30):
            ratelimit.record(db, [ratelimit.attempt_key(key, "alice", f"10.0.0.{i}"),
                                  ratelimit.attempt_key(key, "alice"),
                                  ratelimit.client_key(key, f"10.0.0.{i}")], False, 900)
        db.commit()
    refused = log_in(client, "alice")  # the last failure was just now: the delay applies
    assert refused.status_code == 429 and int(refused.headers["Retry-After"]) <= 60
    with client.app.state.sessionmaker() as db:  # ... and once it has passed, she logs in
        from sqlalchemy import update

        from app.db.admin_models import LoginAttempt

        db.execute(update(LoginAttempt).values(at=utcnow() - timedelta(seconds=120)))
        db.commit()
    assert log_in(client, "alice").status_code == 303


def test_random_usernames_from_one_address_are_limited_per_address(client, monkeypatch):
    monkeypatch.setattr(auth, "check_password", lambda _hash, _password: (False, None))  # no argon2
    client.app.state.admin_settings = _settings(login_max_failures_client=3)
    statuses = [log_in(client, f"user{i}", "wrong").status_code for i in range(4)]
    assert statuses == [401, 401, 401, 429]


def test_the_address_comes_from_the_trusted_proxy_header_only(client):
    from starlette.requests import Request

    from app.web.client import client_address, is_https

    def request(peer: str, headers: dict[str, str]) -> Request:
        raw = [(k.lower().encode(), v.encode()) for k, v in headers.items()]
        return Request({"type": "http", "app": client.app, "client": (peer, 1), "headers": raw,
                        "scheme": "http", "path": "/", "server": ("x", 80), "query_string": b""})

    forwarded = {"X-Forwarded-For": "1.2.3.4, 5.6.7.8", "X-Forwarded-Proto": "https"}
    settings = client.app.state.settings
    assert settings.trusted_proxy_header is None  # default: the headers are ignored
    assert client_address(request("127.0.0.1", forwarded)) == "127.0.0.1"
    assert not is_https(request("127.0.0.1", forwarded))
    client.app.state.settings = settings.model_copy(
        update={"trusted_proxy_header": "X-Forwarded-For"})
    try:
        assert client_address(request("127.0.0.1", forwarded)) == "5.6.7.8"
        assert is_https(request("127.0.0.1", forwarded))
        assert client_address(request("9.9.9.9", forwarded)) == "9.9.9.9"  # not the proxy
        assert not is_https(request("9.9.9.9", forwarded))
    finally:
        client.app.state.settings = settings
