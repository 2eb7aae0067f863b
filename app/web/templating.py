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

from app.render import view_rows
from app.study.glossary import preference_notes as notes

TEMPLATE_DIR = Path(__file__).resolve().parent.parent / "templates"
_BLANK_LINE = re.compile(r"\r?\n[ \t]*\r?\n")


def paragraphs(text: str | None) -> list[str]:
    """Plain text split at blank lines into non-empty paragraphs (consent, instructions); the
    study file's line breaks inside a paragraph become spaces, so the text reflows to the page
    or dialog width (issue 23)."""
    return [" ".join(part.split()) for part in _BLANK_LINE.split(text or "") if part.strip()]


def build_environment(directory: Path = TEMPLATE_DIR) -> jinja2.Environment:
    """An environment that escapes every template, whatever its suffix."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(directory), autoescape=True)
    env.filters["paragraphs"] = paragraphs
    return env


def root_path(request: Request) -> dict[str, Any]:
    """`root_path` for links and assets, so the app also works mounted under a prefix."""
    return {"root_path": request.scope.get("root_path", "").rstrip("/")}


def preference_notes(domain: str, options: list[dict[str, Any]]) -> list[str]:
    """`preference_notes(domain, options)`: what the options' words mean (app.study.glossary)."""
    return notes(domain, [o["description"] for o in options])


def clip_format() -> str:
    """``mp4``, or ``webp`` where this server has no H.264 encoder (feedback page clips)."""
    # deferred: loads PIL
    from app.render.clip import clip_format as available

    return available()


def picture_size(request: Request) -> dict[str, Any]:
    """`picture_size(domain)`: (width, height) of the step pictures, so <img> reserves its box
    before the JPEG arrives (no layout shift)."""
    settings = getattr(request.app.state, "settings", None)
    width = getattr(settings, "render_width", None) or 1280
    height = getattr(settings, "render_height", None) or 960

    def size(domain: str) -> tuple[int, int]:
        # deferred: loads scipy, sqlalchemy
        from app.web.images import VIEW

        top, bottom = view_rows(domain, height, VIEW)
        return width, bottom - top

    return {"picture_size": size}


templates = Jinja2Templates(env=build_environment(), context_processors=[root_path, picture_size])
templates.env.globals["clip_format"] = clip_format
templates.env.globals["preference_notes"] = preference_notes
