"""Render tests need a GL backend: MUJOCO_GL=egl unless set; skip only when none can render.

On CI (``CI`` or ``IMPLIED_REQUIRE_GL`` set) a missing backend fails instead of skipping.
"""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def gl() -> None:
    """Skip when this machine has no usable backend (CI installs one: scripts/setup.sh)."""
    from app.render.probe import render_status

    status = render_status()
    if status != "ok":
        if os.environ.get("CI") or os.environ.get("IMPLIED_REQUIRE_GL"):
            pytest.fail(f"no headless GL backend on CI: {status} (scripts/setup.sh installs one)")
        pytest.skip(f"no headless GL backend: {status}")


@pytest.fixture
def fresh_cache():
    """The process-wide frame cache, emptied before and after the test."""
    from app.render import CACHE

    CACHE.clear()
    yield CACHE
    CACHE.clear()
