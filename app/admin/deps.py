"""FastAPI dependencies of the admin area: the logged-in account, its role, the CSRF check."""

from __future__ import annotations

from typing import Annotated
from urllib.parse import quote

from fastapi import Depends, HTTPException, Request
from sqlalchemy.orm import Session

from app.admin import auth, csrf
from app.web.deps import get_db, get_read_db

DB = Annotated[Session, Depends(get_db)]
ReadDB = Annotated[Session, Depends(get_read_db)]  # views and charts: never the write lock
LOGIN_PATH = "/admin/login"


def secret(request: Request) -> str:
    """The app's signing secret (resolved once, in `create_app`)."""
    return request.app.state.secret_key


def admin_settings(request: Request) -> auth.AdminSettings:
    """Admin settings, read from the environment once per app."""
    state = request.app.state
    if getattr(state, "admin_settings", None) is None:
        state.admin_settings = auth.AdminSettings()
    return state.admin_settings


def _refuse(request: Request) -> HTTPException:
    """401 for API/htmx/POST requests; a redirect to the login page for a browser GET."""
    root = request.scope.get("root_path", "").rstrip("/")
    login = f"{root}{LOGIN_PATH}?next={quote(request.url.path)}"
    if request.headers.get("HX-Request"):
        return HTTPException(401, "log in first", headers={"HX-Redirect": login})
    wants_html = "text/html" in request.headers.get("accept", "")
    if request.method == "GET" and wants_html:
        return HTTPException(303, "log in first", headers={"Location": login})
    return HTTPException(401, "log in first", headers={"WWW-Authenticate": "Cookie"})


def current_admin(request: Request, db: ReadDB) -> auth.Admin:
    """The account of the admin cookie; participants' tokens never authenticate here."""
    hours = admin_settings(request).session_hours
    admin = auth.load_admin(db, secret(request), request.cookies.get(auth.COOKIE), hours * 3600)
    if admin is None:
        raise _refuse(request)
    request.state.admin = admin
    request.state.csrf_token = csrf.token_for(secret(request), admin.session_id)
    return admin


AdminDep = Annotated[auth.Admin, Depends(current_admin)]


async def checked_admin(request: Request, admin: AdminDep) -> auth.Admin:
    """The account, after checking the CSRF token of this POST (field or X-CSRF-Token)."""
    given = request.headers.get(csrf.HEADER)
    if not given:
        form = await request.form()
        given = form.get(csrf.FIELD)
    if not csrf.matches(request.state.csrf_token, given):
        raise HTTPException(403, "CSRF token missing or invalid; reload the page")
    return admin


PostAdminDep = Annotated[auth.Admin, Depends(checked_admin)]


def require_admin_role(admin: auth.Admin) -> None:
    """Destructive actions (withdrawal) are for the admin role only."""
    if admin.role != "admin":
        raise HTTPException(403, "only an admin may do this")
