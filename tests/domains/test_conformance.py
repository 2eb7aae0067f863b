"""Every registered domain x every initial state passes the same checks (a conformance suite)."""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterator

import numpy as np
import pytest

from app.domains import DOMAINS, get_domain

SEEDS = (0, 1, 2)
MAX_STEPS = 60  # a random rollout either completes or is cut here; every state must stay valid
GREEDY_BOUND = 200  # goal-greedy pairs must complete well within this many joint steps


def _cases() -> Iterator:
    """(domain, initial state id) params; a domain whose module is not written yet is skipped."""
    for name in DOMAINS:
        try:
            dom = get_domain(name)
        except ModuleNotFoundError as err:
            if err.name != f"app.domains.{name}":
                raise
            mark = pytest.mark.skip(reason=f"app/domains/{name}.py not written yet")
            yield pytest.param(name, None, marks=mark, id=f"{name}-missing")
            continue
        for sid in dom.initial_state_ids:
            yield pytest.param(name, sid, id=f"{name}-{sid}")


CASES = list(_cases())


def rollout(dom, sid: str, seed: int) -> list[tuple]:
    """[(state, robot key, human key)] of a seeded uniformly random rollout of feasible actions."""
    rng = np.random.default_rng(seed)
    state, steps = dom.initial_state(sid), []
    for _ in range(MAX_STEPS):
        if dom.is_complete(state):
            break
        robot = dom.feasible_actions(state, "robot")
        human = dom.feasible_actions(state, "human")
        r, h = robot[rng.integers(len(robot))].key, human[rng.integers(len(human))].key
        steps.append((state, r, h))
        state = dom.step(state, r, h)
    steps.append((state, None, None))
    return steps


def item_count(dom, state) -> Counter:
    """How many of each item the state holds, wherever they are."""
    data = dom.state_to_dict(state)
    return Counter(i for loc, items in data.items() if isinstance(items, list) for i in items)


def assert_valid(dom, state) -> None:
    """A state round-trips, offers unique actions, and scores every one finitely."""
    data = dom.state_to_dict(state)
    again = dom.state_from_dict(json.loads(json.dumps(data)))
    assert again.locations == state.locations
    assert dom.state_to_dict(again) == data
    assert isinstance(dom.describe(state), str) and dom.describe(state)
    if dom.is_complete(state):
        return
    for agent in ("robot", "human"):
        actions = dom.feasible_actions(state, agent)
        keys = [a.key for a in actions]
        assert keys and len(keys) == len(set(keys)), f"{agent}: {keys}"
        for action in actions:
            phi = dom.features(state, agent, action)
            assert phi.shape == (len(dom.feature_names),)
            assert np.all(np.isfinite(phi))
            assert np.array_equal(phi, dom.features(state, agent, action.key))
            reward = dom.goal_reward(state, agent, action)
            assert isinstance(reward, float) and math.isfinite(reward)
            assert reward == dom.goal_reward(state, agent, action.key)


def test_unknown_domain_lists_the_names() -> None:
    with pytest.raises(ValueError, match="nope") as err:
        get_domain("nope")
    assert all(name in str(err.value) for name in DOMAINS)


@pytest.mark.parametrize(("name", "sid"), CASES)
def test_vocabulary(name: str, sid: str) -> None:
    dom = get_domain(name)
    assert name == dom.NAME and isinstance(dom.VERSION, str) and dom.VERSION
    assert len(set(dom.feature_names)) == len(dom.feature_names) > 0
    assert sorted(dom.preference_options) == sorted(dom.preference_descriptions) == list("ABCDEF")
    for option, w in dom.preference_options.items():
        assert w.shape == (len(dom.feature_names),), option
        assert np.linalg.norm(w) == pytest.approx(1.0), option
        assert dom.preference_descriptions[option].strip(), option
    assert dom.initial_state(sid) == dom.initial_state(sid)


@pytest.mark.parametrize(("name", "sid"), CASES)
def test_random_rollouts_stay_valid(name: str, sid: str) -> None:
    dom = get_domain(name)
    items = item_count(dom, dom.initial_state(sid))
    for seed in SEEDS:
        for state, _, _ in rollout(dom, sid, seed):
            assert_valid(dom, state)
            assert item_count(dom, state) == items  # no item created or lost


@pytest.mark.parametrize(("name", "sid"), CASES)
def test_rollouts_replay_from_the_seed(name: str, sid: str) -> None:
    dom = get_domain(name)
    for seed in SEEDS:
        first, second = rollout(dom, sid, seed), rollout(dom, sid, seed)
        assert [(dom.state_to_dict(s), r, h) for s, r, h in first] == [
            (dom.state_to_dict(s), r, h) for s, r, h in second
        ]
    runs = {tuple(r for _, r, _ in rollout(dom, sid, seed)) for seed in SEEDS}
    assert len(runs) > 1  # the seed matters


@pytest.mark.parametrize(("name", "sid"), CASES)
def test_every_feasible_joint_action_steps(name: str, sid: str) -> None:
    dom = get_domain(name)
    for state, _, _ in rollout(dom, sid, seed=7)[::4]:
        if dom.is_complete(state):
            continue
        before = dom.state_to_dict(state)
        robot, human = dom.feasible_actions(state, "robot"), dom.feasible_actions(state, "human")
        for r in robot:
            for h in human:
                after = dom.step(state, r, h)
                assert item_count(dom, after) == item_count(dom, state)
        assert dom.state_to_dict(state) == before  # steps never mutate their input
        r, h = robot[0], human[-1]
        assert dom.step(state, r, h) == dom.step(state, r.key, h.key)


def signature(key: str) -> tuple[str, str]:
    """(verb, location) of a key: an instance spelling shares it with its collapsed form."""
    words = key.split()
    return words[0], words[-1]


def infeasible_keys(dom, steps, state, agent: str) -> list[str]:
    """Keys `agent` cannot take in `state` under any spelling: the other agent's own actions and
    rollout actions whose verb + location `agent` cannot do here, plus a malformed key."""
    other = "human" if agent == "robot" else "robot"
    legal = dom.feasible_actions(state, agent)
    can = {signature(a.key) for a in legal}
    mine = {a.key for a in legal}
    seen = {a.key for s, _, _ in steps if not dom.is_complete(s)
            for who in ("robot", "human") for a in dom.feasible_actions(s, who)}
    theirs = {a.key for a in dom.feasible_actions(state, other)} - mine
    bad = {k for k in seen | theirs if signature(k) not in can}
    return sorted(bad)[:10] + ["FLY nothing nowhere"]


@pytest.mark.parametrize(("name", "sid"), CASES)
def test_infeasible_actions_raise(name: str, sid: str) -> None:
    dom = get_domain(name)
    steps = rollout(dom, sid, seed=11)
    checked = 0
    for state, _, _ in steps[::3]:
        if dom.is_complete(state):
            continue
        robot, human = dom.feasible_actions(state, "robot"), dom.feasible_actions(state, "human")
        for agent, legal, other in (("robot", robot, human[0]), ("human", human, robot[0])):
            for bad in infeasible_keys(dom, steps, state, agent):
                checked += 1
                pair = (bad, other) if agent == "robot" else (other, bad)
                with pytest.raises(ValueError, match="legal") as err:
                    dom.step(state, *pair)
                assert legal[0].key in str(err.value)
    assert checked > 2 * len(steps[::3])  # more than the malformed keys were tried


@pytest.mark.parametrize(("name", "sid"), CASES)
def test_goal_greedy_pair_completes(name: str, sid: str) -> None:
    dom = get_domain(name)
    state = dom.initial_state(sid)

    def greedy(agent: str) -> str:
        actions = dom.feasible_actions(state, agent)
        return max(actions, key=lambda a: dom.goal_reward(state, agent, a)).key

    for _ in range(GREEDY_BOUND):
        if dom.is_complete(state):
            break
        state = dom.step(state, greedy("robot"), greedy("human"))
    assert dom.is_complete(state), dom.describe(state)
