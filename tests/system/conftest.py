"""Fixtures of the system tests: one live SQLite server per module (tests share it read-mostly)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.system import live


@pytest.fixture(scope="module")
def server(tmp_path_factory) -> Iterator[live.LiveServer]:
    """A real uvicorn process on a migrated temp SQLite DB with the tiny study loaded."""
    with live.sqlite_server(tmp_path_factory.mktemp("live")) as srv:
        yield srv
