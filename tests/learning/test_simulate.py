"""Simulated participants: the human model's rules, episodes that replay, seeded cohorts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.domains import get_domain
from app.learning import metrics
from app.learning.learner import LearnerConfig, initial_belief
from app.learning.policy import combined_reward
from app.learning.simulate import (
    Cohort,
    SimulatedHuman,
    participant_history,
    run_episode,
    simulate_cohort,
)

BLOCKS = get_domain("block_sorting")


def _human(option: str = "A", seed: int = 0, **kw: float) -> SimulatedHuman:
    return SimulatedHuman(BLOCKS, option, np.random.default_rng(seed), **kw)


def _rewards(state, agent: str, w: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Keys and R_c = R_goal + 5 w·φ computed here from the domain, independently of the model."""
    actions = BLOCKS.feasible_actions(state, agent)
    r = np.array([BLOCKS.goal_reward(state, agent, a) for a in actions])
    phi = np.array([BLOCKS.features(state, agent, a) for a in actions])
    return [a.key for a in actions], combined_reward(r, phi, w, 5.0)


def test_noise_free_judgement_is_the_documented_rule() -> None:
    state = BLOCKS.initial_state(4)
    for threshold, tolerance in ((0.0, 1.0), (None, 0.5), (None, 0.0), (-1e9, 0.5)):
        human = _human(noise=0.0, threshold=threshold, tolerance=tolerance)
        for agent in ("robot", "human"):
            keys, reward = _rewards(state, agent, human.w)
            bar = reward.max() - tolerance if threshold is None else min(threshold, reward.max())
            bar = min(bar, reward.max() - tolerance)
            assert human.judge(state, agent) == {
                k: bool(r >= bar) for k, r in zip(keys, reward, strict=True)
            }


def test_choice_is_boltzmann_on_r_h() -> None:
    state = BLOCKS.initial_state(4)
    human = _human(beta=0.5, seed=1)
    keys, reward = _rewards(state, "human", human.w)
    expected = np.exp(0.5 * reward) / np.exp(0.5 * reward).sum()
    draws = [human.choose(state) for _ in range(4000)]
    freq = np.array([draws.count(k) / len(draws) for k in keys])
    assert np.abs(freq - expected).max() < 0.03
    greedy = _human(beta=50.0)
    assert {greedy.choose(state) for _ in range(20)} == {keys[int(np.argmax(reward))]}


def test_respond_labels_every_unchosen_action() -> None:
    state = BLOCKS.initial_state(2)
    human = _human(seed=3)
    robot_keys = [a.key for a in BLOCKS.feasible_actions(state, "robot")]
    human_keys = [a.key for a in BLOCKS.feasible_actions(state, "human")]
    feedback, robot_labels, human_labels = human.respond(state, robot_keys[0], human_keys[-1])
    assert isinstance(feedback, bool)
    assert set(robot_labels) == set(robot_keys[1:])
    assert set(human_labels) == set(human_keys[:-1])


def test_bad_parameters_raise() -> None:
    with pytest.raises(ValueError, match="unknown preference option 'Z'"):
        _human("Z")
    with pytest.raises(ValueError, match=">= 0"):
        _human(noise=-1.0)
    with pytest.raises(ValueError, match="unknown human-model parameter"):
        simulate_cohort(BLOCKS, 1, 1, human_model={"temper": 1.0})
    with pytest.raises(ValueError, match="only 6 initial states"):
        simulate_cohort(BLOCKS, 1, 7)


def test_episode_completes_and_its_record_replays() -> None:
    config = LearnerConfig(implication="human")
    belief = initial_belief(len(BLOCKS.feature_names), np.random.default_rng(0))
    episode, after, hist = run_episode(BLOCKS, 5, _human(seed=2), config, belief, seed=11)
    assert episode.completed and len(hist) == 2 * len(episode.steps)
    assert not np.array_equal(after.samples, belief.samples)  # the robot learned online
    state = BLOCKS.initial_state(5)
    for step in episode.steps:
        assert BLOCKS.state_to_dict(state) == step.state
        state = BLOCKS.step(state, step.robot, step.human)
    assert BLOCKS.is_complete(state)


def test_cohort_is_seeded_and_json_round_trips() -> None:
    one = simulate_cohort(BLOCKS, 2, 1, seed=5)
    again = simulate_cohort(BLOCKS, 2, 1, seed=5)
    other = simulate_cohort(BLOCKS, 2, 1, seed=6)
    assert one.to_dict() == again.to_dict() != other.to_dict()
    text = json.dumps(one.to_dict())
    assert Cohort.from_dict(json.loads(text)) == one
    for p, option in zip(one.participants, "AB", strict=True):
        assert p.option == option
        assert np.allclose(p.w_true, BLOCKS.preference_options[option])
        starts = [e.initial_state for e in p.episodes]
        assert len(set(starts)) == len(starts)  # drawn without replacement
    assert one.config["implication"] == "human"


def test_labels_differ_from_the_fixed_rule_sometimes() -> None:
    cohort = simulate_cohort(BLOCKS, 2, 1, seed=2)
    for p in cohort.participants:
        hist = participant_history(BLOCKS, p)
        ts = metrics.timestep_inconsistency(hist)
        ls = metrics.label_inconsistency(hist)
        assert 0.0 < ls <= ts < 1.0


def test_respond_accepts_instance_keys_of_collapsed_actions() -> None:
    sandwich = get_domain("sandwich")
    state = sandwich.initial_state(1)
    human = SimulatedHuman(sandwich, "A", np.random.default_rng(0))
    keys = [a.key for a in sandwich.feasible_actions(state, "robot")]
    assert "PICK cucumber storage" in keys
    _, labels, _ = human.respond(state, "PICK cucumber2 storage", "WAIT")
    assert set(labels) == set(keys) - {"PICK cucumber storage"}
