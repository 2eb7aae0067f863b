"""Replay evaluation: recorded evidence fixed, each implication model re-learned (sec. 5.1)."""

from __future__ import annotations

import numpy as np
import pytest

from app.domains import get_domain
from app.learning import metrics
from app.learning.implication import fixed_labels
from app.learning.replay import replay, replay_participant
from app.learning.simulate import simulate_cohort

BLOCKS = get_domain("block_sorting")


@pytest.fixture(scope="module")
def cohort():
    return simulate_cohort(BLOCKS, 2, 1, seed=4)


def test_summary_shape_and_eval_step(cohort) -> None:
    result = replay(cohort, ("human", "fixed"), seed=1)
    counts = [sum(len(e.steps) for e in p.episodes) for p in cohort.participants]
    assert result["eval_step"] == min(counts)
    assert result["participants"] == 2 and result["domain"] == "block_sorting"
    for stats in result["methods"].values():
        assert len(stats["f1_curve"]) == result["eval_step"]
        assert set(stats) >= {"f1", "l2", "conflict", "f1_curve"}
        assert set(stats["l2"]) == {"mean", "se"}
    # the oracle reproduces the participants' labels exactly, at every step
    assert result["methods"]["human"]["f1_curve"] == [1.0] * result["eval_step"]


def test_fixed_f1_matches_an_independent_computation(cohort) -> None:
    from app.learning.simulate import participant_history

    p = cohort.participants[0]
    hist = participant_history(BLOCKS, p)
    row = replay_participant("block_sorting", hist, np.asarray(p.w_true), "fixed",
                             _config(cohort), seed=9, eval_step=5)
    ends = [i + 1 for i, o in enumerate(hist) if o.collaborator == "human"][:5]
    expected = [metrics.f1_score(fixed_labels(hist[:e]), metrics.human_labels(hist[:e]))
                for e in ends]
    assert row["f1_curve"] == pytest.approx(expected, nan_ok=True)
    assert row["l2"] == pytest.approx(metrics.l2_error(np.asarray(row["estimate"]), p.w_true))


def _config(cohort):
    from app.learning.learner import LearnerConfig

    return LearnerConfig.from_dict(cohort.config)


def test_replay_is_a_pure_function_of_inputs_and_seed(cohort) -> None:
    a = replay(cohort, ("implied",), seed=2, eval_step=6)
    b = replay(cohort, ("implied",), seed=2, eval_step=6)
    parallel = replay(cohort, ("implied",), seed=2, eval_step=6, n_jobs=2)
    assert a == b == parallel


def test_bad_arguments_raise(cohort) -> None:
    with pytest.raises(ValueError, match="eval_step 999 outside"):
        replay(cohort, ("fixed",), eval_step=999)
    with pytest.raises(ValueError, match="LLM methods need"):
        replay(cohort, ("llm_hb",))
    with pytest.raises(ValueError, match="unknown implication"):
        replay(cohort, ("nope",), eval_step=2)


# Regression numbers, not a claim about the paper: block sorting, 6 participants x 2 episodes,
# seed 0, defaults (calibrated random-utility human, mixed condition, Bernoulli λ), measured
# 2026-12-21 with the presets refitted that day (docs/learning_sim.md). A change in these means
# the simulation changed: re-measure and update the docs with it. Nothing here was chosen to make
# an ordering hold.
REGRESSION = {
    "human": {"f1": 1.0, "f1_weighted": 1.0, "l2": 0.4272214711337896,
              "conflict": 0.10240134486906366},
    "implied": {"f1": 0.330026387971638, "f1_weighted": 0.8484791376963549,
                "l2": 0.4328355134858095, "conflict": 0.09965327594452415},
    "fixed": {"f1": 0.330026387971638, "f1_weighted": 0.8484791376963549,
              "l2": 0.43265589088794876, "conflict": 0.09965327594452415},
}


def test_seeded_cohort_reproduces_its_recorded_numbers() -> None:
    cohort = simulate_cohort(BLOCKS, 6, 2, seed=0)
    result = replay(cohort, ("human", "implied", "fixed"), seed=0)
    assert result["eval_step"] == 26
    for method, expected in REGRESSION.items():
        got = {k: result["methods"][method][k]["mean"] for k in expected}
        assert got == pytest.approx(expected, abs=1e-6), method


def test_recorded_sessions_replay_like_the_cohort(cohort) -> None:
    from app.learning.replay import Recorded, replay_recorded
    from app.learning.simulate import participant_history

    sessions = [Recorded(p.participant, participant_history(BLOCKS, p), np.asarray(p.w_true))
                for p in cohort.participants]
    config = _config(cohort)
    direct = replay_recorded("block_sorting", sessions, ("fixed",), config, seed=3, eval_step=4)
    assert direct == replay(cohort, ("fixed",), seed=3, eval_step=4)
    with pytest.raises(ValueError, match="at least one"):
        replay_recorded("block_sorting", [], ("fixed",))
