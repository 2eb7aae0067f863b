"""The whole-study bar's round length (issue 23 item 5): a task's typical steps a round, from
simulated participants of the study's own task, computed once per config and task."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.study import duration, progress
from app.study.assignment import build_plan, cells
from app.study.config import load_study_file

REPO = Path(__file__).resolve().parents[2]


def test_a_round_is_as_long_as_simulated_participants_play_it_and_is_simulated_once(
        monkeypatch):
    cfg = load_study_file(REPO / "tests" / "system" / "studies" / "sys_a.toml")[0]
    cfg = cfg.model_copy(update={"max_steps": 40})
    calls = []
    real = duration.simulate_counts

    def counted(*args, **kwargs):
        calls.append(args[1].domain)
        return real(*args, **kwargs)

    monkeypatch.setattr(duration, "simulate_counts", counted)
    plan = build_plan(cfg, cells(cfg)[0], np.random.default_rng(0))
    lengths = [progress.typical_steps(cfg, b) for b in plan]
    assert all(1 <= t <= 40 for t in lengths)
    # every task played to its end by the simulated participants, under the cap
    by_domain = {b["domain"]: t for b, t in zip(plan, lengths, strict=True)}
    assert by_domain["sandwich"] > 5 and by_domain["block_sorting"] > 3
    simulated = len(calls)
    assert simulated == progress.ROLLOUTS * len({b["domain"] for b in plan})
    assert [progress.typical_steps(cfg, b) for b in plan] == lengths and len(calls) == simulated



def test_the_round_lengths_are_simulated_at_startup_and_no_page_waits_for_them(
        tmp_path, monkeypatch):
    """Issue 26: a participant's first page with a bar simulated the round (up to a second);
    the app simulates every task's at startup, for the version new sessions get."""
    from app.main import create_app
    from tests.bots import Bot, run_session
    from tests.conftest import TestClient, make_settings, migrate

    source = (REPO / "tests" / "server" / "studies" / "test_a.toml").read_text()
    study = tmp_path / "warm.toml"  # content of its own: no earlier test computed its lengths
    study.write_text(source.replace('title = "Test study A (short)"', 'title = "Warm start"'))
    url = f"sqlite:///{tmp_path / 'warm.db'}"
    migrate(url)
    calls = []
    real = progress._simulated_round

    def counted(cfg, block):
        calls.append(block.get("task", block["domain"]))
        return real(cfg, block)

    monkeypatch.setattr(progress, "_simulated_round", counted)
    with TestClient(create_app(make_settings(url, tmp_path, studies=[study]))) as client:
        at_startup = sorted(calls)
        run_session(client, "test_a", Bot(np.random.default_rng(0)))
    assert at_startup == ["block_sorting", "sandwich"] and sorted(calls) == at_startup
