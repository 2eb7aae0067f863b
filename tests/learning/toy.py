"""A tiny two-agent domain with the Domain protocol's shape, for learner tests.

Items a, b, c start in storage. The robot picks one from storage into the workspace (or WAITs); the
human puts one from the workspace onto the product (or WAITs). Features (d = 3): +1 for the item the
action moves, per item (an item-order preference is a weight per item). Goal reward: −0.3 per
action, +1 for moving an item, +10 to the human's action that completes the product.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.domains.base import WAIT, Action, State, unit

ITEMS = ("a", "b", "c")


class ToyDomain:
    """Three items, two hand-offs, three features."""

    NAME = "toy"
    VERSION = "1"
    feature_names = ("move_a", "move_b", "move_c")
    preference_options = {
        "A": unit([1.0, 0.0, -1.0]),
        "B": unit([-1.0, 0.0, 1.0]),
        "C": unit([0.0, 1.0, -1.0]),
    }
    preference_descriptions = {"A": "a first", "B": "c first", "C": "b first"}
    initial_state_ids = ("1", "2")

    def initial_state(self, which: int | str) -> State:
        """Everything in storage; state "2" lists the items in reverse order."""
        items = ITEMS if str(which) == "1" else ITEMS[::-1]
        return State((("storage", items), ("workspace", ()), ("product", ())), name=str(which))

    def state_to_dict(self, state: State) -> dict[str, Any]:
        return {loc: list(items) for loc, items in state.locations}

    def state_from_dict(self, data: dict[str, Any]) -> State:
        return State(tuple((loc, tuple(items)) for loc, items in data.items()))

    def feasible_actions(self, state: State, agent: str) -> list[Action]:
        if agent == "robot":
            items = state.items("storage")
            moves = [Action(f"PICK {i} storage", "PICK", i, "storage") for i in items]
        else:
            items = state.items("workspace")
            moves = [Action(f"PUT {i} product", "PUT", i, "product") for i in items]
        return sorted(moves) + [WAIT]

    def _action(self, action: Action | str) -> str:
        return action.key if isinstance(action, Action) else action

    def step(self, state: State, robot_action: Action | str, human_action: Action | str) -> State:
        human_key, robot_key = self._action(human_action), self._action(robot_action)
        if human_key != "WAIT":
            state = state.move(human_key.split()[1], "product")
        if robot_key != "WAIT":
            state = state.move(robot_key.split()[1], "workspace")
        return state

    def goal_reward(self, state: State, agent: str, action: Action | str) -> float:
        key = self._action(action)
        if key == "WAIT":
            return -0.3
        done = agent == "human" and len(state.items("product")) == len(ITEMS) - 1
        return -0.3 + 1.0 + (10.0 if done else 0.0)

    def features(self, state: State, agent: str, action: Action | str) -> np.ndarray:
        key = self._action(action)
        phi = np.zeros(len(ITEMS))
        if key != "WAIT":
            phi[ITEMS.index(key.split()[1])] = 1.0
        return phi

    def is_complete(self, state: State) -> bool:
        return len(state.items("product")) == len(ITEMS)

    def describe(self, state: State) -> str:
        return "; ".join(f"{loc}: {', '.join(items) or '-'}" for loc, items in state.locations)


DOMAIN = ToyDomain()
