"""Robot policy π_R ∝ exp(β_R R_R), seeded sampling and greedy choice."""

from __future__ import annotations

import numpy as np

from app.learning.learner import LearnerConfig
from app.learning.policy import greedy_action, robot_policy, sample_action, seed_rng


def test_policy_is_boltzmann_on_combined_reward() -> None:
    r_goal, w = np.array([0.0, 1.0, -0.3]), np.array([0.6, -0.8])
    phi = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    config = LearnerConfig(beta_R=2.0, gamma=5.0)
    probs = robot_policy(config, r_goal, phi, w)
    logits = 2.0 * (r_goal + 5.0 * phi @ w)
    np.testing.assert_allclose(probs, np.exp(logits) / np.exp(logits).sum())
    assert greedy_action(r_goal, phi, w, 5.0) == int(np.argmax(logits))


def test_sampling_is_seeded_and_follows_probs() -> None:
    probs = np.array([0.1, 0.6, 0.3])
    draws = [sample_action(probs, seed_rng(9, 1, t)) for t in range(4000)]
    again = [sample_action(probs, seed_rng(9, 1, t)) for t in range(4000)]
    assert draws == again
    np.testing.assert_allclose(np.bincount(draws, minlength=3) / 4000, probs, atol=0.03)
    assert sample_action(np.array([0.0, 1.0, 0.0]), np.random.default_rng(0)) == 1


def test_seed_rng_separates_purposes_and_steps() -> None:
    values = {(p, t): seed_rng(3, p, t).random() for p in range(4) for t in range(3)}
    assert len(set(values.values())) == len(values)
    assert seed_rng(3, 1, 2).random() == values[(1, 2)]
