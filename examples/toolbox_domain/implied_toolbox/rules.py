"""The rules of toolbox packing: places, who reaches what, actions, goal rewards, features.

The robot reaches its ``bench`` and the shared ``tray``; the participant reaches the tray and the
``toolbox``. Each hand holds one tool: ``PICK <tool> <place>`` into the hand, ``PUT <tool>
<place>`` out of it, or ``WAIT``. Both act at once; when both pick the same tool from the tray the
participant gets it and the robot is blocked. The task is done when every tool is in the toolbox.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from app.domains.base import WAIT, Action, Agent, State, check_agent, unit

__all__ = ["DOMAIN", "HEAVY", "LOCATIONS", "TOOLS", "Toolbox"]

TOOLS = ("hammer", "wrench", "screwdriver", "tape", "pliers")
HEAVY = frozenset({"hammer", "wrench"})
HANDS: dict[Agent, str] = {"robot": "robot_hand", "human": "human_hand"}
LOCATIONS = ("bench", "tray", "toolbox", "robot_hand", "human_hand")
REACH: dict[Agent, tuple[str, ...]] = {"robot": ("bench", "tray"), "human": ("tray", "toolbox")}

STEP_COST = -0.3
COMPLETION_BONUS = 10.0
# Goal rewards (without the step cost): moving a tool towards the toolbox pays, back costs.
REWARDS = {"forward": 1.0, "back": -1.0, "wait": 0.0, "wait_holding": -0.5}

FEATURE_NAMES = ("heavy_before_light", "one_on_tray", "tape_last")
_DESCRIPTIONS = {
    "heavy_first": "Heavy tools (hammer, wrench) go into the toolbox first",
    "light_first": "Light tools go into the toolbox first, heavy ones last",
    "one_at_a_time": "The robot puts a tool on the tray only when the tray is empty",
    "tape_last": "Heavy tools first, and the tape goes in last",
}
_OPTIONS = {
    "heavy_first": (1.0, 0.0, 0.0),
    "light_first": (-1.0, 0.0, 0.0),
    "one_at_a_time": (0.0, 1.0, 0.0),
    "tape_last": (1.0, 0.0, 1.0),
}
_INITIAL = {
    "1": {"bench": TOOLS},
    "2": {"bench": ("wrench", "screwdriver", "pliers"), "tray": ("hammer", "tape")},
    "3": {"bench": ("tape", "pliers", "hammer"), "tray": ("screwdriver",),
          "toolbox": ("wrench",)},
}


def _held(state: State, agent: Agent) -> str | None:
    items = state.items(HANDS[agent])
    return items[0] if items else None


def _feasible(state: State, agent: Agent) -> list[Action]:
    """PICK any tool within reach into an empty hand, or PUT the held one within reach; WAIT."""
    held = _held(state, agent)
    if held is None:
        actions = [Action(f"PICK {tool} {loc}", "PICK", tool, loc)
                   for loc in REACH[agent] for tool in state.items(loc)]
    else:
        actions = [Action(f"PUT {held} {loc}", "PUT", held, loc) for loc in REACH[agent]]
    return [*actions, WAIT]


def _unpacked(state: State) -> set[str]:
    return set(TOOLS) - set(state.items("toolbox"))


# (agent, verb, place) of the moves that bring a tool closer to the toolbox; the rest go back.
FORWARD = frozenset({("robot", "PICK", "bench"), ("robot", "PUT", "tray"),
                     ("human", "PICK", "tray"), ("human", "PUT", "toolbox")})


class Toolbox:
    """The toolbox-packing domain (app.domains.base.Domain); stateless, every method is pure."""

    NAME = "toolbox"
    VERSION = "1"
    feature_names = FEATURE_NAMES
    locations = LOCATIONS  # every place an item can be, hands included
    hands: Mapping[Agent, str] = MappingProxyType(HANDS)  # which location is whose hand
    initial_state_ids = tuple(_INITIAL)
    preference_descriptions: Mapping[str, str] = MappingProxyType(_DESCRIPTIONS)

    def __init__(self) -> None:
        options = {k: unit(v) for k, v in _OPTIONS.items()}
        for w in options.values():
            w.setflags(write=False)
        self.preference_options: Mapping[str, np.ndarray] = MappingProxyType(options)

    def initial_state(self, which: int | str) -> State:
        """Initial layout `which` ("1".."3"): tools on the bench (and tray, toolbox)."""
        layout = _INITIAL.get(str(which))
        if layout is None:
            raise ValueError(f"unknown initial state {which!r}; valid: {', '.join(_INITIAL)}")
        return State(tuple((loc, tuple(layout.get(loc, ()))) for loc in LOCATIONS),
                     name=str(which))

    def state_to_dict(self, state: State) -> dict[str, Any]:
        """``{"bench": [...], ..., "name": "1"}``: JSON-able, the form stored with every step."""
        return {**{loc: list(items) for loc, items in state.locations}, "name": state.name}

    def state_from_dict(self, data: Mapping[str, Any]) -> State:
        """Inverse of `state_to_dict`; a ValueError says what is wrong."""
        unknown = set(data) - set(LOCATIONS) - {"name"}
        if unknown:
            raise ValueError(f"unknown locations {sorted(unknown)}; valid: {list(LOCATIONS)}")
        locations = tuple((loc, tuple(str(i) for i in data.get(loc, ()))) for loc in LOCATIONS)
        tools = [i for _, items in locations for i in items]
        if sorted(tools) != sorted(TOOLS):
            raise ValueError(f"a state holds each of {list(TOOLS)} once, got {tools}")
        return State(locations, name=str(data.get("name", "")))

    def feasible_actions(self, state: State, agent: Agent) -> list[Action]:
        return _feasible(state, check_agent(agent))

    def legal(self, state: State, agent: Agent, action: Action | str) -> Action:
        """The feasible action `action` names, else a ValueError listing the legal keys."""
        key = action if isinstance(action, str) else action.key
        actions = _feasible(state, check_agent(agent))
        for a in actions:
            if a.key == key:
                return a
        raise ValueError(f"illegal {agent} action {key!r}; legal: {[a.key for a in actions]}")

    def step_outcome(self, state: State, robot_action: Action | str,
                     human_action: Action | str) -> tuple[State, bool]:
        """(next state, robot blocked): both act at once; the participant wins a shared pick."""
        robot = self.legal(state, "robot", robot_action)
        human = self.legal(state, "human", human_action)
        blocked = robot.verb == human.verb == "PICK" and robot.item == human.item
        after = self._apply(state, "human", human)
        return (after if blocked else self._apply(after, "robot", robot)), blocked

    def step(self, state: State, robot_action: Action | str, human_action: Action | str) -> State:
        return self.step_outcome(state, robot_action, human_action)[0]

    @staticmethod
    def _apply(state: State, agent: Agent, action: Action) -> State:
        if action.verb == "PICK":
            return state.move(action.item, HANDS[agent])
        if action.verb == "PUT":
            return state.move(action.item, action.location)
        return state

    def goal_reward(self, state: State, agent: Agent, action: Action | str) -> float:
        """Step cost, +1 towards the toolbox / -1 away, +10 for the move that completes it."""
        a = self.legal(state, agent, action)
        if a.verb == "WAIT":
            return STEP_COST + REWARDS["wait_holding" if _held(state, agent) else "wait"]
        forward = (agent, a.verb, a.location) in FORWARD
        reward = STEP_COST + REWARDS["forward" if forward else "back"]
        if a.verb == "PUT" and a.location == "toolbox" and _unpacked(state) == {a.item}:
            reward += COMPLETION_BONUS
        return float(reward)

    def features(self, state: State, agent: Agent, action: Action | str) -> np.ndarray:
        """φ: heavy-before-light and tape-last of a packing move, one-on-tray of a robot put."""
        a = self.legal(state, agent, action)
        phi = np.zeros(len(FEATURE_NAMES))
        if a.verb == "PUT" and a.location == "toolbox":
            rest = _unpacked(state) - {a.item}
            if a.item in HEAVY and rest - HEAVY:
                phi[0] = 1.0  # a heavy tool while light ones are still out
            elif a.item not in HEAVY and rest & HEAVY:
                phi[0] = -1.0  # a light tool while a heavy one is still out
            if a.item == "tape":
                phi[2] = -1.0 if rest else 1.0
        if agent == "robot" and a.verb == "PUT" and a.location == "tray":
            phi[1] = 1.0 if not state.items("tray") else -1.0
        return phi

    def is_complete(self, state: State) -> bool:
        return len(state.items("toolbox")) == len(TOOLS)

    def describe(self, state: State) -> str:
        """One line per place, e.g. ``- tray: hammer, tape`` (logs and LLM-style prompts)."""
        return "\n".join(f"- {loc}: {', '.join(items) or '(empty)'}"
                         for loc, items in state.locations)


DOMAIN = Toolbox()
