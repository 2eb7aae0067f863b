"""Export tests run on SQLite (the PostgreSQL schema is covered by the migration tests)."""

from __future__ import annotations

import pytest


@pytest.fixture
def db_url(tmp_path):
    """A migrated SQLite database."""
    from tests.conftest import migrate

    url = f"sqlite:///{tmp_path / 'export.sqlite'}"
    migrate(url)
    return url
