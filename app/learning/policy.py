"""The robot's action choice: Boltzmann policy on R_R (appendix, MuJoCo study) and seeded draws."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.special import softmax

__all__ = ["combined_reward", "robot_policy", "sample_action", "greedy_action", "seed_rng"]

# seed_rng purposes (learning_contract.md)
PURPOSE_INITIAL_BELIEF = 0
PURPOSE_ROBOT_ACTION = 1
PURPOSE_UPDATE = 2
PURPOSE_SIMULATED_HUMAN = 3


def combined_reward(r_goal: np.ndarray, phi: np.ndarray, w: np.ndarray, gamma: float) -> np.ndarray:
    """R_c(s, a) = R_goal_c(s, a) + γ w·φ_c(s, a) for every feasible action (sec. 2)."""
    return np.asarray(r_goal, float) + gamma * (np.asarray(phi, float) @ np.asarray(w, float))


def robot_policy(
    config: Any, r_goal: np.ndarray, phi: np.ndarray, estimate: np.ndarray
) -> np.ndarray:
    """π_R(a|s) ∝ exp(β_R R_R(s, a)) with R_R built from the current estimate ŵ (appendix)."""
    return softmax(config.beta_R * combined_reward(r_goal, phi, estimate, config.gamma))


def sample_action(probs: np.ndarray, rng: np.random.Generator) -> int:
    """Index drawn from `probs` by inverse CDF: one uniform per draw, stable across versions."""
    cdf = np.cumsum(np.asarray(probs, float))
    index = int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right"))
    return min(index, len(cdf) - 1)


def greedy_action(r_goal: np.ndarray, phi: np.ndarray, w: np.ndarray, gamma: float) -> int:
    """The first argmax of the combined reward (used for rollouts)."""
    return int(np.argmax(combined_reward(r_goal, phi, w, gamma)))


def seed_rng(seed: int, purpose: int, t: int = 0) -> np.random.Generator:
    """Generator for one purpose at one step, so any session replays exactly from its seed."""
    return np.random.default_rng([seed, purpose, t])
