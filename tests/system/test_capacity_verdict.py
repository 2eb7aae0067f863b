"""bench/capacity.py's verdict on a window: it refuses a run whose load generator was busy, and
holds a level only when every request kind is within the p95 bound and the clips arrive."""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"


@pytest.fixture(scope="module")
def capacity():
    sys.path.insert(0, str(BENCH))
    spec = importlib.util.spec_from_file_location("capacity_bench", BENCH / "capacity.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ARGS = argparse.Namespace(p95=300.0, clips_served=0.9)


def window(action_ms: float = 50.0, clip_status: int = 200, again: int | None = None
           ) -> list[tuple]:
    """20 steps; 10 clips first answered `clip_status`, then `again` on the page's retry."""
    rows = [("submit action", 10.0 + k, action_ms, 200, action_ms - 5) for k in range(20)]
    rows += [("submit feedback", 10.5 + k, 40.0, 200, 35.0) for k in range(20)]
    rows += [("GET clip", 11.0 + k, 900.0, clip_status, 890.0) for k in range(10)]
    if again is not None:
        rows += [("GET clip again", 14.0 + k, 30.0, again, 25.0) for k in range(10)]
    shown = clip_status if again is None else again
    rows += [("clip shown", 11.0 + k, 3500.0, shown, -1.0) for k in range(10)]
    return rows + [("lag", 12.0, 1.0, 0, -1.0)]


def cpu(t: float, server: float, clients: tuple[float, ...]) -> dict:
    return {"time": t, "server": server, "postgres": 0.0, "machine": server + sum(clients),
            **{f"client{k}": c for k, c in enumerate(clients)}}


def test_a_level_within_the_bound_holds(capacity):
    result = capacity.analyse(window(), 20, (10.0, 40.0), cpu(10, 0, (0, 0)),
                              cpu(40, 30, (1.0, 1.5)), ARGS)
    assert result["holds"] and not result["refused"] and result["steps"] == 20


def test_a_slow_kind_or_missing_clips_fail_the_level(capacity):
    slow = capacity.analyse(window(action_ms=400), 20, (10.0, 40.0), cpu(10, 0, (0, 0)),
                            cpu(40, 30, (1.0, 1.0)), ARGS)
    assert not slow["holds"] and set(slow["slow"]) == {"submit action"}
    refused_clips = capacity.analyse(window(clip_status=503), 20, (10.0, 40.0),
                                     cpu(10, 0, (0, 0)), cpu(40, 30, (1.0, 1.0)), ARGS)
    assert not refused_clips["holds"] and refused_clips["failed"] == 0


def test_a_clip_shown_after_the_pages_retry_counts_as_shown(capacity):
    late = capacity.analyse(window(clip_status=503, again=200), 20, (10.0, 40.0),
                            cpu(10, 0, (0, 0)), cpu(40, 30, (1.0, 1.0)), ARGS)
    assert late["holds"] and late["clip_share"] == 1.0 and late["first_share"] == 0.0
    never = capacity.analyse(window(clip_status=503, again=503), 20, (10.0, 40.0),
                             cpu(10, 0, (0, 0)), cpu(40, 30, (1.0, 1.0)), ARGS)
    assert not never["holds"] and never["clip_share"] == 0.0 and never["failed"] == 0


def test_a_busy_load_generator_refuses_the_run(capacity):
    saturated = capacity.analyse(window(), 20, (10.0, 40.0), cpu(10, 0, (0, 0)),
                                 cpu(40, 30, (27.0, 1.0)), ARGS)  # 90 % of one core
    assert saturated["refused"] and "of a core" in saturated["refused"][0]
    greedy = capacity.analyse(window(), 20, (10.0, 40.0), cpu(10, 0, (0, 0)),
                              cpu(40, 10, (4.0, 4.0)), ARGS)  # 8 s against the server's 10
    assert greedy["refused"] and "against the server" in greedy["refused"][0]


def test_a_child_that_exits_within_a_window_keeps_its_cpu_in_its_parents(capacity):
    import subprocess

    before = capacity.cpu_of(os.getpid())
    child = subprocess.run([sys.executable, "-c", "import time\nt = time.process_time()\n"
                            "while time.process_time() - t < 0.3: pass"], check=True)
    assert child.returncode == 0  # reaped: its CPU is in this process's cutime now
    assert capacity.cpu_of(os.getpid()) - before >= 0.3
