"""A second, independent reading of the appendix reward and feature text, checked against the
domains on every feasible action of every state of seeded random rollouts.

The oracles below are written from the paper (line numbers of ``implied-paper.tex``) and
spec-notes, with the choices docs/domains.md records where the paper is silent ("needed" net of
what is already staged for the robot; away/toward; precedence; zero thresholds). They share no
code with the domains beyond reading a state dict.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from app.domains import get_domain

STEP = -0.3  # lines 645, 763, 1883
BONUS = 10.0


def _kind(item: str) -> str:
    return item.rstrip("0123456789")


def _recipe_view(dom, state):
    """(state dict, outstanding per class, staged per class, full workspace?)."""
    spec = dom.spec
    data = dom.state_to_dict(state)
    cls = {i: spec.goal_class[_kind(i)] for i in spec.catalogue}
    on = Counter(cls[i] for i in data[spec.product])
    staged = Counter(cls[i] for i in data["workspace"] + data["human_hand"])
    outstanding = {c: max(n - on[c], 0) for c, n in data["recipe"].items()}
    return data, cls, outstanding, staged, len(data["workspace"]) >= 4


def _moved_item(dom, data, action) -> str:
    """The instance an action moves (a collapsed pick moves the lowest-numbered one)."""
    if action.verb != "PICK":
        return action.item
    here = [i for i in data[action.location] if _kind(i) == _kind(action.item)]
    return min(here, key=dom.spec.catalogue.index)


def recipe_reward(dom, state, agent, action) -> float:
    """Sandwich lines 645-661, pizza lines 1883-1899."""
    pizza = dom.spec.product == "pizza"
    data, cls, out, staged, full = _recipe_view(dom, state)
    if action.verb == "WAIT":
        if agent == "human":
            return STEP
        waiting_bad = data["robot_hand"] or any(out[c] > staged[c] for c in out)
        return STEP + (-5.0 if waiting_bad else 0.0)
    c = cls[_moved_item(dom, data, action)]
    target = c in out
    if agent == "human":
        if action.verb == "PICK":
            return STEP + ((2.0 if out[c] else -5.0) if target else -10.0)
        if action.location == "workspace":  # sandwich only: returning to the workspace
            return STEP + ((-1.0 if out[c] else -3.0) if target else -2.0)
        if not target:
            return STEP - 10.0
        if not out[c]:
            return STEP - 5.0
        return STEP + 3.0 + (BONUS if sum(out.values()) == 1 else 0.0)
    # robot: "needed" = still missing beyond what is staged for the human
    if action.verb == "PICK" and action.location == "storage":
        if not target:
            return STEP - 10.0
        if pizza and full:
            return STEP - 5.0
        return STEP + (2.0 if out[c] > staged[c] else -5.0)
    if action.verb == "PICK":  # from the workspace: the item is itself one of the staged
        if not target:
            return STEP - 2.0
        if out[c] > staged[c] - 1:
            return STEP + ((0.5 if pizza else -0.1) if full else -2.0)
        return STEP + (1.0 if pizza and full else -3.0)
    if action.location == "storage":
        return STEP + ((-1.0 if out[c] > staged[c] else -3.0) if target else -2.0)
    if not target:
        return STEP - 10.0
    if data["robot_hand_from"] == "workspace":
        return STEP - 4.0
    return STEP + (3.0 if out[c] > staged[c] else -5.0)


def recipe_features(dom, state, agent, action) -> np.ndarray:
    """Sandwich lines 600-607 and 667-670, pizza 1849-1853 and 1907-1910, spec-notes."""
    spec = dom.spec
    data, cls, out, staged, _ = _recipe_view(dom, state)
    phi = np.zeros(len(dom.feature_names))
    if action.verb != "WAIT":
        c = cls[_moved_item(dom, data, action)]
        if agent == "robot":
            toward = (action.verb == "PICK") == (action.location == "storage")
            own = action.verb == "PICK" and action.location == "workspace"
            needed = c in out and out[c] > staged[c] - own
        else:
            toward = action.verb == "PICK" or action.location == spec.product
            needed = c in out and out[c] > 0
        if toward and needed:
            missing = {spec.class_type[k] for k, n in out.items() if n}
            moved = spec.class_type[c]
            for j, (x, y) in enumerate(spec.order_pairs):
                if moved == x and y in missing:
                    phi[j] = 1.0
                elif moved == y and x in missing:
                    phi[j] = -1.0
    size = len(data["workspace"])
    if action.location == "workspace":
        size += 1 if action.verb == "PUT" else -1
    remaining = sum(out.values())
    for j, k in enumerate(spec.thresholds):
        if remaining > k:
            phi[len(spec.order_pairs) + j] = 1.0 if size <= k else -1.0
    return phi


def block_reward_and_features(dom, state, agent, action) -> tuple[float, np.ndarray]:
    """Lines 763-772: cases, completion bonus, and the mid-region feature rule."""
    data = dom.state_to_dict(state)
    phi = np.zeros(9)
    if action.verb == "WAIT":
        return STEP + (-1.0 if data[f"{agent}_hand"] else 0.0), phi
    own_bin, side = ("red", "left") if agent == "robot" else ("green", "right")
    if action.verb == "PICK":
        reward = STEP + (-0.6 if action.location == own_bin else 0.8)
        signs = {("robot", "red"): -1, ("robot", "mid"): 1, ("human", "green"): 1}
        signs[("human", "mid")] = -1
    else:
        reward = STEP + {own_bin: 1.5, "mid": 0.3, side: -0.5}[action.location]
        staged = data["left"] + data["mid"] + data["right"]
        if action.location == own_bin and not staged:
            reward += BONUS
        signs = {("robot", "red"): 1, ("robot", "mid"): -1, ("human", "green"): -1}
        signs[("human", "mid")] = 1
    phi[dom.feature_names.index(action.item)] = signs.get((agent, action.location), 0)
    return reward, phi


def _choose(dom, state, agent, rng):
    """Goal-greedy or uniform at random, half and half; the human idles every other step so
    that workspaces fill up (full-capacity cases) and recipes still complete (bonus cases)."""
    actions = dom.feasible_actions(state, agent)
    if agent == "human" and rng.random() < 0.5:
        return actions[-1]  # WAIT
    if rng.random() < 0.5:
        return max(actions, key=lambda a: dom.goal_reward(state, agent, a))
    return actions[rng.integers(len(actions))]


def _states(dom, seed: int, episodes: int):
    """Every state of `episodes` seeded half-greedy, half-random rollouts (≤ 40 steps each)."""
    rng = np.random.default_rng(seed)
    for _ in range(episodes):
        state = dom.initial_state(dom.initial_state_ids[rng.integers(len(dom.initial_state_ids))])
        for _ in range(40):
            if dom.is_complete(state):
                break
            yield state
            robot = _choose(dom, state, "robot", rng)
            state = dom.step(state, robot, _choose(dom, state, "human", rng))


@pytest.mark.parametrize("name", ["sandwich", "pizza"])
def test_recipe_rewards_and_features_match_an_independent_reading(name):
    dom = get_domain(name)
    checked = 0
    for state in _states(dom, seed=7, episodes=12):
        for agent in ("robot", "human"):
            for action in dom.feasible_actions(state, agent):
                where = (dom.state_to_dict(state), agent, action.key)
                assert dom.goal_reward(state, agent, action) == pytest.approx(
                    recipe_reward(dom, state, agent, action)
                ), where
                np.testing.assert_array_equal(
                    dom.features(state, agent, action),
                    recipe_features(dom, state, agent, action),
                    err_msg=str(where),
                )
                checked += 1
    assert checked > 500


def test_block_rewards_and_features_match_an_independent_reading():
    dom = get_domain("block_sorting")
    checked = 0
    for state in _states(dom, seed=7, episodes=12):
        for agent in ("robot", "human"):
            for action in dom.feasible_actions(state, agent):
                reward, phi = block_reward_and_features(dom, state, agent, action)
                where = (dom.state_to_dict(state), agent, action.key)
                assert dom.goal_reward(state, agent, action) == pytest.approx(reward), where
                np.testing.assert_array_equal(
                    dom.features(state, agent, action), phi, err_msg=str(where)
                )
                checked += 1
    assert checked > 500
