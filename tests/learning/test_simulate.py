"""Simulated participants: both human models' rules, episodes that replay, seeded cohorts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.domains import get_domain
from app.learning import metrics
from app.learning.learner import LearnerConfig, initial_belief
from app.learning.policy import combined_reward
from app.learning.simulate import (
    BoltzmannHuman,
    Cohort,
    SimulatedHuman,
    condition_of,
    participant_history,
    run_episode,
    simulate_cohort,
)

BLOCKS = get_domain("block_sorting")


def _human(option: str = "A", seed: int = 0, **kw: float) -> BoltzmannHuman:
    return BoltzmannHuman(BLOCKS, option, np.random.default_rng(seed), **kw)


def _ru(option: str = "A", seed: int = 0, domain=BLOCKS, **kw: float) -> SimulatedHuman:
    return SimulatedHuman(domain, option, np.random.default_rng(seed), **kw)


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


@pytest.mark.parametrize("model", ["boltzmann", "random_utility"])
def test_respond_labels_every_unchosen_action(model: str) -> None:
    state = BLOCKS.initial_state(2)
    human = _human(seed=3) if model == "boltzmann" else _ru(seed=3)
    robot_keys = [a.key for a in BLOCKS.feasible_actions(state, "robot")]
    human_keys = [a.key for a in BLOCKS.feasible_actions(state, "human")]
    mine = human.choose(state)
    feedback, robot_labels, human_labels = human.respond(state, robot_keys[0], mine)
    assert isinstance(feedback, bool)
    assert set(robot_labels) == set(robot_keys[1:])
    assert set(human_labels) == set(human_keys) - {mine}


def test_bad_parameters_raise() -> None:
    with pytest.raises(ValueError, match="unknown preference option 'Z'"):
        _human("Z")
    with pytest.raises(ValueError, match=">= 0"):
        _human(noise=-1.0)
    with pytest.raises(ValueError, match="unknown random_utility human-model parameter"):
        simulate_cohort(BLOCKS, 1, 1, human_model={"temper": 1.0})
    with pytest.raises(ValueError, match="unknown boltzmann human-model parameter.*lapse"):
        simulate_cohort(BLOCKS, 1, 1, human_model={"model": "boltzmann", "lapse": 0.1})
    with pytest.raises(ValueError, match="lapse in"):
        _ru(lapse=2.0)
    with pytest.raises(ValueError, match="unknown condition 'both'"):
        simulate_cohort(BLOCKS, 1, 1, condition="both")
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
    one = simulate_cohort(BLOCKS, 2, 1, seed=5, max_steps=8)
    again = simulate_cohort(BLOCKS, 2, 1, seed=5, max_steps=8)
    other = simulate_cohort(BLOCKS, 2, 1, seed=6, max_steps=8)
    assert one.to_dict() == again.to_dict() != other.to_dict()
    text = json.dumps(one.to_dict())
    assert Cohort.from_dict(json.loads(text)) == one
    for p, option in zip(one.participants, "AB", strict=True):
        assert p.option == option
        assert np.allclose(p.w_true, BLOCKS.preference_options[option])
        starts = [e.initial_state for e in p.episodes]
        assert len(set(starts)) == len(starts)  # drawn without replacement
    assert one.condition == "mixed" and [p.condition for p in one.participants] == [
        "fixed", "human"]
    assert one.human_model["model"] == "random_utility"
    assert all(len(e.estimate) == len(BLOCKS.feature_names) for p in one.participants
               for e in p.episodes)


def test_mixed_condition_splits_the_cohort_as_study_a() -> None:
    assert [condition_of(i, 18, "mixed") for i in range(18)].count("fixed") == 9
    cohort = simulate_cohort(BLOCKS, 18, 1, seed=0, max_steps=1)
    assert cohort.conditions() == {"fixed": 9, "human": 9}
    assert simulate_cohort(BLOCKS, 3, 1, max_steps=1, condition="fixed").conditions() == {
        "fixed": 3, "human": 0}
    # the condition is the implication the robot learned with: a Fixed-Rule robot's first update
    # equals an online run with LearnerConfig(implication="fixed")
    fixed = simulate_cohort(BLOCKS, 1, 1, seed=3, max_steps=2, condition="fixed")
    human = simulate_cohort(BLOCKS, 1, 1, seed=3, max_steps=2, condition="human")
    assert fixed.participants[0].episodes[0].steps[0] == human.participants[0].episodes[0].steps[0]
    assert fixed.participants[0].condition == "fixed"


def test_random_utility_choice_is_boltzmann_on_r_h() -> None:
    state = BLOCKS.initial_state(4)
    human = _ru(beta=0.5, seed=1)
    keys, reward = _rewards(state, "human", human.w)
    expected = np.exp(0.5 * reward) / np.exp(0.5 * reward).sum()
    draws = [human.choose(state) for _ in range(4000)]
    freq = np.array([draws.count(k) / len(draws) for k in keys])
    assert np.abs(freq - expected).max() < 0.03


def test_a_slip_is_never_contradicted_by_the_humans_own_labels() -> None:
    """Accepted own alternatives clear the bar set by the *chosen* action's perceived utility.

    On a slip (chosen action not the best R_H) the chosen action is still the perceived best,
    so no accepted alternative is perceived better than it, and each accepted one is within
    δ_own (+ judgement noise) of it; with σ_j = δ_own = 0 a slip accepts no alternative at all,
    where the Boltzmann model's independent judge accepts the better action it did not take.
    """
    slips = contradicted = 0
    for seed in range(40):
        human = _ru(seed=seed, beta=0.3, judge_noise=0.3, own_margin=0.4)
        strict = _ru(seed=seed, beta=0.3, judge_noise=0.0, own_margin=0.0)
        old = _human(seed=seed, beta=0.3)
        state = BLOCKS.initial_state(1 + seed % 6)
        keys, reward = _rewards(state, "human", human.w)
        robot = BLOCKS.feasible_actions(state, "robot")[0].key
        for model in (human, strict):
            chosen = model.choose(state)
            _, _, own = model.respond(state, robot, chosen)
            u = model.last["utility"]
            i = keys.index(chosen)
            assert u[i] == u.max()
            for k, accepted in own.items():
                j = keys.index(k)
                assert u[j] <= u[i]
                bar = u[i] - model.own_margin - model.judge_noise * model.last["noise"]["judge"][
                    0, j]
                assert accepted == bool(u[j] >= bar)
            if reward[i] < reward.max():
                slips += model is human
                if model is strict:
                    assert not any(own.values())
        chosen = old.choose(state)
        i = keys.index(chosen)
        _, _, own = old.respond(state, robot, chosen)
        contradicted += any(a and reward[keys.index(k)] > reward[i] for k, a in own.items())
    assert slips > 5 and contradicted > 0  # the cases exist, and the old model has the flaw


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
    keys = [a.key for a in sandwich.feasible_actions(state, "robot")]
    assert "PICK cucumber storage" in keys
    for human in (BoltzmannHuman(sandwich, "A", np.random.default_rng(0)),
                  _ru(domain=sandwich)):
        _, labels, _ = human.respond(state, "PICK cucumber2 storage", human.choose(state))
        assert set(labels) == set(keys) - {"PICK cucumber storage"}
    blocks = BLOCKS.initial_state(2)
    human = _ru()
    mine = human.choose(blocks)
    other = next(a.key for a in BLOCKS.feasible_actions(blocks, "human") if a.key != mine)
    with pytest.raises(ValueError, match="not the action this participant chose"):
        human.respond(blocks, BLOCKS.feasible_actions(blocks, "robot")[0].key, other)
