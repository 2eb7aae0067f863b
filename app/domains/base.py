"""Shared vocabulary of every collaboration domain: actions, frozen states, the Domain protocol."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, Protocol

import numpy as np

Agent = Literal["robot", "human"]
AGENTS: tuple[Agent, Agent] = ("robot", "human")
# Where each agent's hand is, unless the rules declare ``hands`` (the paper's domains, the example)
DEFAULT_HANDS: Mapping[Agent, str] = MappingProxyType(
    {"robot": "robot_hand", "human": "human_hand"})


@dataclass(frozen=True, order=True)
class Action:
    """One high-level action; `key` is the paper's printed form, e.g. ``PICK cheese3 workspace``."""

    key: str
    verb: str = field(compare=False)  # PICK, PUT, PLACE, WAIT
    item: str | None = field(default=None, compare=False)  # instance ("cheese3") or kind ("cheese")
    # source for PICK, target for PUT/PLACE
    location: str | None = field(default=None, compare=False)

    def __str__(self) -> str:
        return self.key


WAIT = Action("WAIT", "WAIT")


@dataclass(frozen=True)
class State:
    """Where every item is: ``locations`` in the domain's location order, items in placement order.

    ``recipe`` holds the goal (goal class, count) pairs for recipe domains and is empty otherwise.
    States are values: hashable, never mutated; transitions build new ones.
    """

    locations: tuple[tuple[str, tuple[str, ...]], ...]
    recipe: tuple[tuple[str, int], ...] = ()
    name: str = ""  # the initial-state id it descends from, e.g. "1" or "hawaiian"

    def items(self, location: str) -> tuple[str, ...]:
        """Items at `location`, in placement order."""
        for loc, items in self.locations:
            if loc == location:
                return items
        raise KeyError(location)

    def where(self, item: str) -> str:
        """The location holding `item`."""
        for loc, items in self.locations:
            if item in items:
                return loc
        raise KeyError(item)

    def move(self, item: str, target: str) -> State:
        """A new state with `item` appended at `target`; an unknown `target` is a KeyError."""
        if all(loc != target for loc, _ in self.locations):
            known = ", ".join(loc for loc, _ in self.locations)
            raise KeyError(f"move {item!r} into unknown location {target!r}; locations: {known}")
        source = self.where(item)
        moved = []
        for loc, items in self.locations:
            if loc == source:
                items = tuple(i for i in items if i != item)
            if loc == target:
                items = items + (item,)
            moved.append((loc, items))
        return State(tuple(moved), self.recipe, self.name)


class Domain(Protocol):
    """What the learner, the renderer and the study server use of a domain (see docs/domains.md)."""

    NAME: str
    VERSION: str
    feature_names: tuple[str, ...]
    preference_options: Mapping[str, np.ndarray]
    preference_descriptions: Mapping[str, str]
    initial_state_ids: tuple[str, ...]

    def initial_state(self, which: int | str) -> State: ...
    def state_to_dict(self, state: State) -> dict[str, Any]: ...
    def state_from_dict(self, data: Mapping[str, Any]) -> State: ...
    def feasible_actions(self, state: State, agent: Agent) -> list[Action]: ...
    def step(
        self, state: State, robot_action: Action | str, human_action: Action | str
    ) -> State: ...
    def goal_reward(self, state: State, agent: Agent, action: Action | str) -> float: ...
    def features(self, state: State, agent: Agent, action: Action | str) -> np.ndarray: ...
    def is_complete(self, state: State) -> bool: ...
    def describe(self, state: State) -> str: ...
    def step_outcome(
        self, state: State, robot_action: Action | str, human_action: Action | str
    ) -> tuple[State, bool]: ...
    # optional: ``locations`` (every place, hands included) and ``hands`` ({agent: location};
    # default DEFAULT_HANDS); read them with `hands_of`


def hands_of(rules: Any) -> dict[Agent, str]:
    """The location each agent's hand is in `rules`: its declared ``hands``, else DEFAULT_HANDS."""
    declared = getattr(rules, "hands", None)
    return dict(declared) if declared else dict(DEFAULT_HANDS)


def check_agent(agent: str) -> Agent:
    """`agent` if it is one of AGENTS, else a ValueError naming the valid ones."""
    if agent not in AGENTS:
        raise ValueError(f"unknown agent {agent!r}; valid: {', '.join(AGENTS)}")
    return agent  # type: ignore[return-value]


def unit(vector: Sequence[float]) -> np.ndarray:
    """`vector` scaled to unit Euclidean norm (preference options are unit-norm, spec-notes)."""
    v = np.asarray(vector, dtype=float)
    return v / np.linalg.norm(v)
