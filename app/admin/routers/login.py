"""Logging in and out of the admin area: CSRF-checked, throttled, audited."""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated

from fastapi import Form, HTTPException, Request
from fastapi.responses import HTMLResponse, Response

from app.admin import audit, auth, csrf
from app.admin.deps import (
    DB,
    PostAdminDep,
    admin_settings,
    secret,
)
from app.admin.login import attempt
from app.admin.rendering import page, see_other
from app.admin.routers import admin_router
from app.web.client import is_https

router = admin_router()


def _safe_next(target: str | None) -> str:
    """Only local admin paths are followed after login."""
    return target if target and target.startswith("/admin") and "//" not in target else "/admin/"


@router.get("/login", response_class=HTMLResponse)
def login_form(request: Request, next: str | None = None) -> HTMLResponse:  # noqa: A002
    """The login form, with a fresh double-submit CSRF cookie."""
    token = csrf.new_login_token()
    response = page(request, "login.html", login_csrf=token, next=_safe_next(next))
    _set_login_cookie(request, response, token)
    return response


def _set_login_cookie(request: Request, response: Response, token: str) -> None:
    response.set_cookie(csrf.LOGIN_COOKIE, token, httponly=True, samesite="lax",
                        secure=_secure(request), path="/admin")


@router.post("/login")
async def login(
    request: Request,
    username: Annotated[str, Form(max_length=64)],
    password: Annotated[str, Form(max_length=512)],
    csrf_token: Annotated[str, Form(max_length=200)] = "",
    next: Annotated[str, Form(max_length=500)] = "/admin/",  # noqa: A002
) -> Response:
    """Check CSRF, then app.admin.login (throttle, bounded argon2, short write); set the cookie."""
    if not csrf.matches(request.cookies.get(csrf.LOGIN_COOKIE), csrf_token):
        raise HTTPException(403, "CSRF token missing or invalid; reload the login page")
    result = await attempt(request, username, password)
    if result.status == 429:
        response = _login_error(request, "Too many login attempts; try again in "
                                f"{result.retry_after} s.", 429)
        response.headers["Retry-After"] = str(result.retry_after)
        return response
    if result.session_id is None:
        return _login_error(request, "Unknown username or wrong password.", 401)
    settings = admin_settings(request)
    response = see_other(_safe_next(next))
    response.set_cookie(
        auth.COOKIE, auth.cookie_value(secret(request), result.session_id), httponly=True,
        samesite="lax", secure=_secure(request), path="/admin",
        max_age=int(timedelta(hours=settings.session_hours).total_seconds()),
    )
    response.delete_cookie(csrf.LOGIN_COOKIE, path="/admin")
    return response


def _secure(request: Request) -> bool:
    """Cookies are Secure when configured so or when the browser talks HTTPS (issue 20)."""
    return admin_settings(request).cookie_secure or is_https(request)


def _login_error(request: Request, message: str, status: int) -> HTMLResponse:
    token = csrf.new_login_token()
    response = page(request, "login.html", status=status, error=message, login_csrf=token,
                     next="/admin/")
    _set_login_cookie(request, response, token)
    return response


@router.post("/logout")
def logout(request: Request, db: DB, admin: PostAdminDep) -> Response:
    """Revoke the login server-side and drop the cookie."""
    auth.end_session(db, admin.session_id)
    audit.record(db, admin.username, admin.role, "logout")
    db.commit()
    response = see_other("/admin/login")
    response.delete_cookie(auth.COOKIE, path="/admin")
    return response
