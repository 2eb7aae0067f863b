"""Logging in to the admin area over HTTP like a browser: login CSRF cookie + form, then cookie."""

from __future__ import annotations

import re

import httpx

_CSRF = re.compile(r'name="csrf_token" value="([^"]+)"')


def csrf_field(html: str) -> str | None:
    """The first hidden csrf_token value in an HTML page."""
    found = _CSRF.search(html)
    return found.group(1) if found else None


def login(client: httpx.Client, username: str, password: str) -> httpx.Response:
    """GET the login form, POST it with its CSRF token; the response (303 on success)."""
    form = client.get("/admin/login")
    assert form.status_code == 200, form.text[:300]
    token = csrf_field(form.text)
    assert token, "login form has no csrf_token field"
    return client.post("/admin/login", data={"username": username, "password": password,
                                             "csrf_token": token, "next": "/admin/"},
                       follow_redirects=False)


def page_csrf(client: httpx.Client, path: str = "/admin/") -> str:
    """The CSRF token of the logged-in admin session, read from an admin page."""
    page = client.get(path)
    assert page.status_code == 200, page.text[:300]
    token = csrf_field(page.text)
    assert token, f"{path} has no csrf_token field"
    return token


def operator_client(base: str, username: str, password: str,
                    timeout: float = 60) -> httpx.Client:
    """A client logged in at `base` that posts like the lab console's script (CSRF header and
    ``X-Lab-Console: 1``, so the console answers JSON)."""
    client = httpx.Client(base_url=base, timeout=timeout)
    response = login(client, username, password)
    assert response.status_code == 303, response.text[:300]
    client.headers.update({"X-CSRF-Token": page_csrf(client), "X-Lab-Console": "1"})
    return client
