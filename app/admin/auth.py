"""Accounts and login sessions: argon2id hashes, a signed HttpOnly cookie, server-side revocation.

The cookie holds only an itsdangerous-signed random session id; the row in ``admin_sessions``
says who it is and whether it has been revoked (logout) or has expired.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from datetime import timedelta

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from itsdangerous import BadSignature, URLSafeTimedSerializer
from pydantic_settings import BaseSettings, SettingsConfigDict
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from app.admin.passwords import password_problem, username_problem
from app.db.admin_models import ROLES, AdminSession, AdminUser
from app.db.base import as_utc, utcnow

COOKIE = "implied_admin"
_hasher = PasswordHasher()  # argon2id, library defaults (RFC 9106 low-memory profile)
DUMMY_HASH = _hasher.hash("not-a-password")  # verify against it when the user is unknown


class AdminSettings(BaseSettings):
    """Admin-area knobs from the environment (prefix ``IMPLIED_ADMIN_``)."""

    model_config = SettingsConfigDict(env_prefix="IMPLIED_ADMIN_", env_file=".env", extra="ignore")

    cookie_secure: bool = False  # set true behind HTTPS
    session_hours: float = 8.0
    login_max_failures: int = 5  # per username + client within the window
    login_max_failures_user: int = 20  # per username from any client within the window
    login_max_failures_client: int = 50  # per client address over all usernames, in the window
    login_user_max_delay_seconds: float = 60.0  # cap of the per-username delay (never a lock)
    login_window_seconds: int = 900
    login_checks: int = 1  # password verifications at once (argon2: ~0.65 s of CPU each)
    login_queue: int = 4  # verifications waiting beyond those; more answer 429 at once
    login_refusal_delay_seconds: float = 1.0  # a 429 is answered after this pause
    login_nice: int = 10  # nice increment of the verifying threads (participants come first)


@dataclass(frozen=True)
class Admin:
    """The logged-in account as routes see it."""

    id: int
    username: str
    role: str
    session_id: str


def hash_password(password: str) -> str:
    """argon2id PHC string of `password`."""
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    """Whether `password` matches; never raises on a wrong or malformed hash."""
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def needs_rehash(password_hash: str) -> bool:
    """Whether a stored hash uses parameters older than the hasher's."""
    try:
        return _hasher.check_needs_rehash(password_hash)
    except InvalidHashError:
        return False


def revoke_logins(db: Session, user_id: int) -> int:
    """End every open login of an account; returns how many (the caller commits)."""
    result = db.execute(update(AdminSession)
                        .where(AdminSession.user_id == user_id, AdminSession.revoked_at.is_(None))
                        .values(revoked_at=utcnow()).execution_options(synchronize_session=False))
    return int(result.rowcount or 0)


def create_user(db: Session, username: str, password: str, role: str = "admin") -> AdminUser:
    """Add (or reset the password and role of) an account; a reset ends its old logins."""
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r}; valid: {', '.join(ROLES)}")
    problem = username_problem(username) or password_problem(password, username)
    if problem:
        raise ValueError(problem)
    user = db.scalar(select(AdminUser).where(AdminUser.username == username))
    if user is None:
        user = AdminUser(username=username, password_hash="", role=role)
        db.add(user)
    else:
        revoke_logins(db, user.id)
    user.password_hash, user.role, user.active = hash_password(password), role, True
    db.flush()
    return user


def check_password(password_hash: str, password: str) -> tuple[bool, str | None]:
    """(matches, a new hash when the stored one uses outdated parameters): the login's check."""
    if not verify_password(password_hash, password):
        return False, None
    return True, hash_password(password) if needs_rehash(password_hash) else None


def authenticate(db: Session, username: str, password: str) -> AdminUser | None:
    """The active account `username` if `password` is right (same work when it does not exist),
    by the login page's check (app.admin.login), in one synchronous call (scripts, tests)."""
    user = db.scalar(select(AdminUser).where(AdminUser.username == username))
    known = user is not None and user.active
    ok, new_hash = check_password(user.password_hash if known else DUMMY_HASH, password)
    if not (ok and known):
        return None
    if new_hash is not None:
        user.password_hash = new_hash
    return user


def signer(secret: str) -> URLSafeTimedSerializer:
    """Serializer for the admin cookie (its own salt: not interchangeable with other tokens)."""
    return URLSafeTimedSerializer(secret, salt="implied-admin-session")


def start_session(db: Session, user: AdminUser, settings: AdminSettings) -> str:
    """A new server-side login for `user`; returns its random id (the caller commits)."""
    sid = secrets.token_urlsafe(32)
    now = utcnow()
    db.add(AdminSession(
        id=sid, user_id=user.id, created_at=now,
        expires_at=now + timedelta(hours=settings.session_hours),
    ))
    user.last_login_at = now
    return sid


def cookie_value(secret: str, sid: str) -> str:
    """The signed cookie payload for session `sid`."""
    return signer(secret).dumps(sid)


def load_admin(db: Session, secret: str, cookie: str | None, max_age: float) -> Admin | None:
    """The account behind a signed cookie, or None if absent, forged, expired or revoked."""
    if not cookie:
        return None
    try:
        sid = signer(secret).loads(cookie, max_age=max_age)
    except BadSignature:
        return None
    row = db.get(AdminSession, sid) if isinstance(sid, str) else None
    if row is None or row.revoked_at is not None or as_utc(row.expires_at) <= utcnow():
        return None
    user = db.get(AdminUser, row.user_id)
    if user is None or not user.active:
        return None
    return Admin(user.id, user.username, user.role, sid)


def end_session(db: Session, sid: str) -> None:
    """Revoke a login (logout); the caller commits."""
    row = db.get(AdminSession, sid)
    if row is not None and row.revoked_at is None:
        row.revoked_at = utcnow()
