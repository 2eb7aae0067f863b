"""Page tests against a fake flow (tests/web/fakeflow.py) on a minimal app with just the pages."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import pytest
from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import StarletteDeprecationWarning

with warnings.catch_warnings():  # starlette >= 1.x prefers httpx2 (not in pyproject yet)
    warnings.simplefilter("ignore", StarletteDeprecationWarning)
    from fastapi.testclient import TestClient

from app.web import deps, pages
from tests.web.fakeflow import FakeFlow, one_page_each

STATIC = Path(__file__).resolve().parents[2] / "static"


def pages_app(default_study: str | None = None) -> FastAPI:
    """Just the participant router and the static files; one open study, ``demo``."""
    app = FastAPI()
    app.include_router(pages.router)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    app.dependency_overrides[deps.get_db] = lambda: None
    app.state.settings = SimpleNamespace(default_study=default_study)
    app.state.studies = {"demo": SimpleNamespace(title="Demo study"),
                         "other": SimpleNamespace(title="Other <study>")}
    return app


@pytest.fixture
def fake_flow(monkeypatch: pytest.MonkeyPatch) -> FakeFlow:
    """A Study A style fake flow wired into the pages module."""
    fake = FakeFlow(one_page_each())
    monkeypatch.setattr(pages, "flow", fake)
    return fake


@pytest.fixture
def client(fake_flow: FakeFlow) -> Iterator[TestClient]:
    """A client that does not follow redirects, so tests see the 303s."""
    with TestClient(pages_app(), follow_redirects=False) as c:
        yield c
