"""One login attempt, off the write path: read, verify (bounded), then a short write.

Issue 20: the old login ran in a writer's transaction, so on SQLite it held the process's write
queue through argon2 (~0.65 s) and every participant's write waited behind a login flood. Now:

1. a read-only transaction looks up the account and the failure counts (never the write lock);
2. argon2 runs in a small executor (`PasswordChecks`): at most `login_checks` at once, at most
   `login_queue` waiting, beyond that a 429 at once (a flood cannot queue unbounded CPU work);
3. a short write transaction stores the attempt rows, the audit entry and, on success, the login.

Throttles (before any password is checked, so they leak nothing):
- (username, client address): `login_max_failures` failures in the window lock that pair only;
- client address over all usernames: `login_max_failures_client` (random usernames per attempt);
- username from any address: never a lock (an attacker could aim one at a known account), a
  delay that doubles per failure past `login_max_failures_user`, capped at
  `login_user_max_delay_seconds`: the account's owner waits at most that long between tries.
The client address is `app.web.client.client_address` (a trusted proxy's header, else the peer).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import select
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request

from app.admin import audit, auth, ratelimit
from app.admin.deps import admin_settings, secret
from app.db.admin_models import AdminUser
from app.db.base import as_utc, utcnow
from app.db.engine import read_only
from app.web.client import client_address


class ChecksBusy(Exception):
    """Every password-check slot (running and queued) is taken: answer 429."""


def _lower_priority(nice: int) -> None:
    """Run this thread (and argon2's lane threads, which inherit it) at a higher nice value:
    on a busy machine participants' requests get the CPU first (Linux nice is per thread)."""
    with contextlib.suppress(AttributeError, OSError):  # not Linux: full priority
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + nice))


class PasswordChecks:
    """argon2 in its own few threads with a bounded queue (argon2-cffi releases the GIL)."""

    def __init__(self, workers: int, queue: int, nice: int = 10) -> None:
        self._pool = ThreadPoolExecutor(max(1, workers), thread_name_prefix="argon2",
                                        initializer=_lower_priority, initargs=(nice,))
        self._slots = threading.BoundedSemaphore(max(1, workers) + max(0, queue))

    async def run(self, fn: Any, *args: Any) -> Any:
        """`fn(*args)` in the executor; ChecksBusy when running + waiting checks are at the cap."""
        if not self._slots.acquire(blocking=False):
            raise ChecksBusy
        try:
            return await asyncio.wrap_future(self._pool.submit(fn, *args))
        finally:
            self._slots.release()

    def full(self) -> bool:
        """Whether a check started now would be refused (a hint: `run` decides)."""
        return self._slots._value <= 0  # noqa: SLF001 (BoundedSemaphore has no public peek)

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


def password_checks(request: Request) -> PasswordChecks:
    """The app's executor, made on first use from the admin settings."""
    state = request.app.state
    if getattr(state, "password_checks", None) is None:
        settings = admin_settings(request)
        state.password_checks = PasswordChecks(settings.login_checks, settings.login_queue,
                                               settings.login_nice)
    return state.password_checks


@dataclass(frozen=True)
class Result:
    """What the route answers: a login id (success), or why not (status 401 / 429)."""

    status: int
    session_id: str | None = None
    username: str = ""
    role: str = ""
    retry_after: int = 0


@dataclass(frozen=True)
class _Account:
    id: int
    username: str
    role: str
    password_hash: str


def _keys(request: Request, username: str) -> dict[str, str]:
    key, client = secret(request), client_address(request)
    return {"pair": ratelimit.attempt_key(key, username, client),
            "user": ratelimit.attempt_key(key, username),
            "client": ratelimit.client_key(key, client)}


def _lookup(request: Request, username: str, keys: dict[str, str]) -> tuple[_Account | None,
                                                                            dict]:
    """The active account and the failure counts, in one read-only transaction."""
    window = admin_settings(request).login_window_seconds
    with request.app.state.sessionmaker() as db:
        read_only(db)
        user = db.scalar(select(AdminUser).where(AdminUser.username == username))
        counts = ratelimit.failures(db, list(keys.values()), window)
        account = (_Account(user.id, user.username, user.role, user.password_hash)
                   if user is not None and user.active else None)
        db.rollback()
    return account, {name: counts[k] for name, k in keys.items()}


def wait_seconds(counts: dict[str, tuple[int, datetime | None]], settings: auth.AdminSettings,
                 now: datetime) -> int:
    """Seconds this attempt must wait (0: go ahead), by the policy of the module docstring."""
    window = settings.login_window_seconds
    if counts["pair"][0] >= settings.login_max_failures:
        return window
    if counts["client"][0] >= settings.login_max_failures_client:
        return window
    failed, last = counts["user"]
    over = failed - settings.login_max_failures_user
    if over < 0 or last is None:
        return 0
    delay = min(2.0 ** over, settings.login_user_max_delay_seconds)
    remaining = delay - (now - as_utc(last)).total_seconds()
    return max(0, int(remaining + 0.999))


def _record(request: Request, keys: dict[str, str], username: str,
            account: _Account | None, new_hash: str | None) -> str | None:
    """The attempt rows, the audit entry and (success) the login: one short write."""
    settings = admin_settings(request)
    with request.app.state.sessionmaker() as db:
        ratelimit.record(db, list(keys.values()), account is not None,
                         settings.login_window_seconds)
        sid = None
        if account is None:
            audit.record(db, username[:64], "-", "login_failed")
        else:
            user = db.get(AdminUser, account.id)
            if user is None or not user.active:  # disabled between the read and now
                db.rollback()
                return None
            if new_hash is not None and user.password_hash == account.password_hash:
                user.password_hash = new_hash
            sid = auth.start_session(db, user, settings)
            audit.record(db, user.username, user.role, "login")
        db.commit()
        return sid


async def attempt(request: Request, username: str, password: str) -> Result:
    """Throttle, verify and record one login attempt (see the module docstring)."""
    settings = admin_settings(request)
    checks = password_checks(request)
    if checks.full():  # before any database work: a flood's cheapest answer
        return await _refused(settings, 1)
    keys = _keys(request, username)
    account, counts = await run_in_threadpool(_lookup, request, username, keys)
    wait = wait_seconds(counts, settings, utcnow())
    if wait:
        return await _refused(settings, wait)
    try:
        ok, new_hash = await checks.run(
            auth.check_password, account.password_hash if account else auth.DUMMY_HASH, password)
    except ChecksBusy:
        return await _refused(settings, 1)
    matched = account if ok and account is not None else None
    sid = await run_in_threadpool(_record, request, keys, username, matched, new_hash)
    if sid is None:
        return Result(401)
    return Result(303, sid, matched.username, matched.role)


async def _refused(settings: auth.AdminSettings, retry_after: int) -> Result:
    """A 429, answered after a pause that costs no CPU: a client looping on refusals is held
    to about one attempt per `login_refusal_delay_seconds` instead of hundreds a second."""
    await asyncio.sleep(settings.login_refusal_delay_seconds)
    return Result(429, retry_after=retry_after)
