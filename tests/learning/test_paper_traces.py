"""The learner on the paper's recorded sandwich and block-sorting traces (appendix prompts)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.domains import get_domain
from app.learning import LearnerConfig, initial_belief, options_for, seed_rng, update
from app.learning.implication import fixed_labels

TRACES = Path(__file__).resolve().parents[1] / "data" / "paper_traces.json"  # tests/data copy
if not TRACES.exists():
    TRACES = Path("/work/shared/data/paper_traces.json")


# data/README.md: the tasks start from these initial states
START = {"sandwich": {1: 1, 2: 2}, "block_sorting": {1: 4, 2: 3}}


def _history(name: str) -> list:
    """Replay every recorded task from its initial state, collecting both agents' Options."""
    domain = get_domain(name)
    history = []
    for task in json.loads(TRACES.read_text())[name]["tasks"]:
        state = domain.initial_state(START[name][task["task"]])
        for step in task["steps"]:
            direct = {"positive": True, "negative": False}.get(step["feedback"])
            history.append(options_for(domain, state, "robot", step["step"], step["robot"], direct))
            history.append(options_for(domain, state, "human", step["step"], step["human"], None))
            state = domain.step(state, step["robot"], step["human"])
    return history


@pytest.mark.skipif(not TRACES.exists(), reason="paper traces not available")
@pytest.mark.parametrize("name", ["sandwich", "block_sorting"])
@pytest.mark.parametrize("implication", ["fixed", "implied", "implied_knn"])
def test_update_on_recorded_traces(name: str, implication: str) -> None:
    history = _history(name)
    dim = history[0].phi.shape[1]
    config = LearnerConfig(implication=implication)
    result = update(config, history, initial_belief(dim, seed_rng(0, 0)), seed_rng(0, 2))
    np.testing.assert_allclose(np.linalg.norm(result.belief.samples, axis=1), 1.0)
    assert all(np.isfinite(result.info["loglik"]))
    for o, labels in zip(history, result.labels, strict=True):
        assert set(labels) == (set(o.unchosen) if o.direct is not None else set())
    if implication == "fixed":
        assert result.labels == fixed_labels(history)
    else:
        assert result.info["fitted"]  # the traces hold both accepted and rejected robot actions
