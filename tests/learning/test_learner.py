"""The facade: config and belief round-trips, determinism, modality switches, a real rollout."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from app.learning import (
    Belief,
    LearnerConfig,
    initial_belief,
    options_for,
    robot_policy,
    sample_action,
    seed_rng,
    update,
)
from app.learning.implication import get_implication
from app.learning.metrics import l2_error
from app.learning.policy import combined_reward
from tests.learning.helpers import random_history
from tests.learning.toy import DOMAIN as TOY


def test_config_round_trip_and_unknown_key() -> None:
    config = LearnerConfig(implication="implied", criterion="grad", mc_samples=100, knn_k=7)
    again = LearnerConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config
    with pytest.raises(ValueError, match="unknown learner setting.*'betaR'"):
        LearnerConfig.from_dict({**config.to_dict(), "betaR": 1.0})


@pytest.mark.parametrize(
    "bad", [{"criterion": "norm"}, {"tau": 1.5}, {"learning_rate": 0.0}, {"weight_samples": 0}]
)
def test_config_rejects_bad_values(bad: dict) -> None:
    with pytest.raises(ValueError):
        LearnerConfig(**bad)


def test_belief_round_trip_and_estimate() -> None:
    belief = initial_belief(4, seed_rng(5, 0), k=10)
    np.testing.assert_allclose(np.linalg.norm(belief.samples, axis=1), 1.0)
    again = Belief.from_dict(json.loads(json.dumps(belief.to_dict())))
    assert again == belief and again.iterations == (0,) * 10
    mean = belief.samples.mean(axis=0)
    np.testing.assert_allclose(belief.estimate, mean / np.linalg.norm(mean))
    assert not belief.samples.flags.writeable


@pytest.mark.parametrize("implication", ["fixed", "implied", "no_prior", "implied_knn"])
def test_update_is_deterministic_from_a_seed(implication: str) -> None:
    history = random_history(np.random.default_rng(1), steps=15)
    config = LearnerConfig(implication=implication, learning_rate=0.01, mc_samples=50)

    def run(seed: int):  # noqa: ANN202
        return update(config, history, initial_belief(4, seed_rng(seed, 0)), seed_rng(seed, 2, 14))

    first, again, other = run(8), run(8), run(9)
    assert first.belief == again.belief and first.labels == again.labels
    assert first.info == again.info
    assert not np.array_equal(first.belief.samples, other.belief.samples)
    assert list(first.belief.iterations) == first.info["iterations"]
    json.dumps(first.info)


def test_fresh_start_ignores_the_previous_belief() -> None:
    history = random_history(np.random.default_rng(2), steps=6)
    config = LearnerConfig(warm_start=False, learning_rate=0.01)
    a = update(config, history, initial_belief(4, seed_rng(1, 0)), seed_rng(7, 2))
    b = update(config, history, initial_belief(4, seed_rng(2, 0)), seed_rng(7, 2))
    assert a.belief == b.belief
    warm = dataclasses.replace(config, warm_start=True)
    c = update(warm, history, initial_belief(4, seed_rng(1, 0)), seed_rng(7, 2))
    assert c.belief != a.belief


@pytest.mark.parametrize(("explicit", "implicit"), [(True, False), (False, True)])
def test_modality_switches(explicit: bool, implicit: bool) -> None:
    history = random_history(np.random.default_rng(3), steps=8)
    config = LearnerConfig(use_explicit=explicit, use_implicit=implicit)
    result = update(config, history, initial_belief(4, seed_rng(1, 0)), seed_rng(1, 2))
    for o, labels in zip(history, result.labels, strict=True):
        used = explicit if o.modality == "explicit" else implicit
        assert (labels != {}) == used
    assert result.info["n_sets"] <= 8


def _rollout(domain, w_true: np.ndarray, config: LearnerConfig, seed: int, which) -> tuple:  # noqa: ANN001
    """One episode: a greedy human on w, the robot sampling π_R, feedback from w, labels from R."""
    state, history = domain.initial_state(which), []
    belief = initial_belief(len(domain.feature_names), seed_rng(seed, 0))
    errors = [l2_error(belief.estimate, w_true)]
    for t in range(40):
        if domain.is_complete(state):
            break
        sets = {}
        for agent in ("robot", "human"):
            keys = [a.key for a in domain.feasible_actions(state, agent)]
            dummy = options_for(domain, state, agent, t, keys[0], True)
            sets[agent] = (keys, combined_reward(dummy.r_goal, dummy.phi, w_true, config.gamma))
        keys, reward = sets["robot"]
        probe = options_for(domain, state, "robot", t, keys[0], True)
        robot = sample_action(robot_policy(config, probe.r_goal, probe.phi, belief.estimate),
                              seed_rng(seed, 1, t))
        human = int(np.argmax(sets["human"][1]))
        for agent, chosen in (("robot", robot), ("human", human)):
            keys, reward = sets[agent]
            good = reward >= np.sort(reward)[-min(2, len(reward))]  # the participant's two best
            labels = {k: bool(g) for k, g in zip(keys, good, strict=True)}
            direct = bool(good[chosen]) if agent == "robot" else None
            history.append(options_for(domain, state, agent, t, keys[chosen], direct, labels))
        result = update(config, history, belief, seed_rng(seed, 2, t))
        belief = result.belief
        errors.append(l2_error(belief.estimate, w_true))
        state = domain.step(state, sets["robot"][0][robot], sets["human"][0][human])
    return history, result, errors


@pytest.mark.parametrize("implication", ["human", "implied"])
def test_update_over_a_toy_rollout_learns(implication: str) -> None:
    config = LearnerConfig(implication=implication, learning_rate=0.02, criterion="loglik")
    w_true = TOY.preference_options["A"]
    history, result, errors = _rollout(TOY, w_true, config, seed=3, which="1")
    assert len(result.labels) == len(history)
    assert errors[-1] < errors[0]


@pytest.mark.parametrize("name", ["block_sorting", "sandwich"])
def test_update_over_a_real_domain_rollout(name: str) -> None:
    from app.domains import get_domain

    domain = get_domain(name)
    config = LearnerConfig(implication="implied")
    w_true = next(iter(domain.preference_options.values()))
    which = domain.initial_state_ids[0]
    history, result, errors = _rollout(domain, w_true, config, seed=1, which=which)
    assert len(history) >= 4 and len(result.labels) == len(history)
    np.testing.assert_allclose(np.linalg.norm(result.belief.samples, axis=1), 1.0)
    assert all(np.isfinite(result.info["loglik"]))
    assert result.info["n_direct"] == len(history)
    for o, labels in zip(history, result.labels, strict=True):
        assert set(labels) == set(o.unchosen)


@pytest.mark.parametrize("implication", ["fixed", "implied", "no_prior", "implied_knn", "human"])
def test_update_on_an_empty_history_keeps_the_belief(implication: str) -> None:
    belief = initial_belief(3, seed_rng(4, 0))
    result = update(LearnerConfig(implication=implication), [], belief, seed_rng(4, 2))
    np.testing.assert_allclose(result.belief.samples, belief.samples, rtol=0, atol=1e-15)
    assert result.labels == [] and result.info["iterations"] == [0] * 10


def test_a_disabled_modality_still_trains_the_classifier() -> None:
    """Implicit-only IMPLIED learns P_learned from the robot's direct evidence too (Eq. 3's D).

    The human's implicit evidence is all accepted, so a classifier on it alone would be
    undefined and IMPLIED would equal the fixed rule; with D holding both modalities it differs.
    """
    history = random_history(np.random.default_rng(3), steps=8)
    implicit_only = LearnerConfig(implication="implied", use_explicit=False)
    full = get_implication("implied")(history, implicit_only, seed_rng(1, 2))[0]
    result = update(implicit_only, history, initial_belief(4, seed_rng(1, 0)), seed_rng(1, 2))
    for o, labels, every in zip(history, result.labels, full, strict=True):
        assert labels == (every if o.modality == "implicit" else {})
    human_sets = [o for o in history if o.modality == "implicit"]
    assert human_sets and all(o.direct for o in human_sets)  # the premise above
    assert any(lab != {k: False for k in lab} for o, lab in zip(history, result.labels,
                                                                 strict=True)
               if o.modality == "implicit")


def test_fallbacks_are_reported_only_for_the_labels_kept() -> None:
    """An LLM model's fallbacks on a disabled modality's sets are not counted."""
    from app.learning.implication import fixed_labels, register

    def fake(history, config, rng, llm=None):  # noqa: ANN001, ARG001
        return fixed_labels(history), {"fallbacks": [{"agent": "Robot"}, {"agent": "Human"}]}

    register("fake_fallbacks", fake)
    history = random_history(np.random.default_rng(4), steps=3)
    explicit_only = LearnerConfig(implication="fake_fallbacks", use_implicit=False)
    result = update(explicit_only, history, initial_belief(4, seed_rng(1, 0)), seed_rng(1, 2))
    assert result.info["fallbacks"] == [{"agent": "Robot"}]
