"""Debian's chromium through Playwright for the browser tests (never a downloaded browser)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def launch_chromium(extra_args: tuple[str, ...] = ()) -> Iterator:
    """Debian's headless chromium with `extra_args`, closed afterwards (skip when absent)."""
    if not CHROMIUM.exists():
        pytest.skip("/usr/bin/chromium is not installed")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                              args=[*ARGS, *extra_args])
        yield b
        b.close()


@pytest.fixture(scope="module")
def browser() -> Iterator:
    """One headless chromium per test module."""
    yield from launch_chromium()
