"""CSRF tokens: an HMAC of the admin session id, sent as a hidden field or ``X-CSRF-Token``.

Every admin form POST must carry it (htmx sends it through ``hx-headers`` on <body>). The login
form, which has no session yet, uses a double-submit cookie instead.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets

FIELD = "csrf_token"
HEADER = "X-CSRF-Token"
LOGIN_COOKIE = "implied_admin_login_csrf"


def token_for(secret: str, session_id: str) -> str:
    """The CSRF token bound to one admin session."""
    return hmac.new(secret.encode(), f"csrf:{session_id}".encode(), hashlib.sha256).hexdigest()


def new_login_token() -> str:
    """A random token for the login form's double-submit cookie."""
    return secrets.token_urlsafe(24)


def matches(expected: str | None, given: str | None) -> bool:
    """Constant-time comparison; a missing value never matches."""
    return bool(expected) and bool(given) and hmac.compare_digest(str(expected), str(given))
