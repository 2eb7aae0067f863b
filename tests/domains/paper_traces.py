"""The paper's transcribed prompt traces, shared by the domain trace tests (read once per run)."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import pytest

_CANDIDATES = (
    Path(__file__).resolve().parents[1] / "data" / "paper_traces.json",
    Path("/work/shared/data/paper_traces.json"),
)
# domain -> prompt task -> the appendix initial state it starts from (its recipe / Step 0 layout)
INITIAL_OF_TASK = {"sandwich": {1: 1, 2: 2}, "block_sorting": {1: 4, 2: 3}}


@cache
def _all_traces() -> dict:
    """The transcribed traces (tests/data copy first, the shared data set otherwise)."""
    for path in _CANDIDATES:
        if path.exists():
            return json.loads(path.read_text())
    pytest.fail(f"paper_traces.json not found in {[str(p) for p in _CANDIDATES]}")


def load_traces(domain: str) -> dict:
    """`domain`'s traces: ``{"tasks": [...], "current": {...}}`` as transcribed."""
    return _all_traces()[domain]
