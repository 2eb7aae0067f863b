"""Abuse and privacy tests (issue 20): the admin client of tests/admin on both databases."""

from __future__ import annotations

from tests.admin.conftest import client  # noqa: F401  (the fixture, on this folder's db_url)
