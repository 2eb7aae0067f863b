"""How admin routes answer: a page of an admin template (with the account, what it may see and
its CSRF token), or a redirect, never cached."""

from __future__ import annotations

from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse, RedirectResponse

from app.admin import visibility
from app.web.templating import templates

NO_STORE = {"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"}


def page(request: Request, name: str, status: int = 200, **context: Any) -> HTMLResponse:
    """Render an admin template with the account and its CSRF token."""
    context.setdefault("admin", getattr(request.state, "admin", None))
    admin = context["admin"]
    context.setdefault("sees_identified", admin is not None and visibility.sees_identified(admin))
    context.setdefault("csrf_token", getattr(request.state, "csrf_token", ""))
    return templates.TemplateResponse(request, f"admin/{name}", context, status_code=status,
                                      headers=NO_STORE)


def see_other(url: str) -> RedirectResponse:
    """A 303 to `url` (Post/Redirect/Get)."""
    return RedirectResponse(url, status_code=303, headers=NO_STORE)
