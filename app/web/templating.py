"""The one Jinja2 environment of the web layer: `app/templates/`, autoescape on for every name.

Starlette's default `select_autoescape()` escapes only `.html/.htm/.xml` names, so a template with
another suffix would render participant text raw; here escaping never depends on the file name.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import jinja2
from fastapi import Request
from fastapi.templating import Jinja2Templates

TEMPLATE_DIR = Path(__file__).resolve().parent.parent / "templates"
_BLANK_LINE = re.compile(r"\r?\n[ \t]*\r?\n")


def paragraphs(text: str | None) -> list[str]:
    """Plain text split at blank lines into non-empty paragraphs (consent, instructions)."""
    return [part.strip() for part in _BLANK_LINE.split(text or "") if part.strip()]


def build_environment(directory: Path = TEMPLATE_DIR) -> jinja2.Environment:
    """An environment that escapes every template, whatever its suffix."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(directory), autoescape=True)
    env.filters["paragraphs"] = paragraphs
    return env


def root_path(request: Request) -> dict[str, Any]:
    """`root_path` for links and assets, so the app also works mounted under a prefix."""
    return {"root_path": request.scope.get("root_path", "").rstrip("/")}


templates = Jinja2Templates(env=build_environment(), context_processors=[root_path])
