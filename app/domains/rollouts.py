"""The fixed seeded rollouts of a domain: what the conformance checks walk and fingerprints hash.

From every initial state: seeded uniformly random play (seeds 0, 1, 2, cut at 60 joint steps) and
the goal-greedy pair (highest goal reward, first listed on a tie; cut at 200).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from app.domains.base import Domain, State

__all__ = ["GREEDY_BOUND", "MAX_STEPS", "SEEDS", "Rollout", "RolloutError", "rollouts", "show"]

SEEDS = (0, 1, 2)
MAX_STEPS = 60  # a random rollout either completes or is cut here
GREEDY_BOUND = 200  # a goal-greedy pair should complete well within this many joint steps


@dataclass(frozen=True)
class Rollout:
    """One played episode: (state, robot key, human key) per step, the last with None keys."""

    initial: str
    seed: int | None  # None: the goal-greedy pair
    steps: tuple[tuple[State, str | None, str | None], ...]

    @property
    def label(self) -> str:
        who = "goal-greedy" if self.seed is None else f"seed {self.seed}"
        return f"initial state {self.initial}, {who}"


class RolloutError(RuntimeError):
    """Playing a rollout raised: the message names the state and the joint action."""


def show(rules: Domain, state: State) -> str:
    """A state as compact JSON for a finding's detail (cut at 400 characters)."""
    try:
        text = json.dumps(rules.state_to_dict(state), separators=(",", ":"))
    except Exception:  # the state_to_dict under test may be what fails
        text = repr(state.locations)
    return text if len(text) <= 400 else text[:397] + "..."


def _play(rules: Domain, initial: str, seed: int | None, bound: int) -> Rollout:
    rng = np.random.default_rng(seed) if seed is not None else None
    state = rules.initial_state(initial)
    steps = []
    for _ in range(bound):
        if rules.is_complete(state):
            break
        robot = rules.feasible_actions(state, "robot")
        human = rules.feasible_actions(state, "human")
        if rng is not None:
            r, h = robot[rng.integers(len(robot))].key, human[rng.integers(len(human))].key
        else:
            r, h = _best(rules, state, "robot", robot), _best(rules, state, "human", human)
        steps.append((state, r, h))
        try:
            state = rules.step(state, r, h)
        except Exception as error:
            raise RolloutError(f"step({r!r}, {h!r}) in {show(rules, state)} raised "
                               f"{type(error).__name__}: {error}") from error
    steps.append((state, None, None))
    return Rollout(str(initial), seed, tuple(steps))


def _best(rules: Domain, state: State, agent: str, actions: list) -> str:
    """The goal-greedy choice: the highest goal reward, the first listed on a tie."""
    return max(actions, key=lambda a: rules.goal_reward(state, agent, a)).key


def rollouts(rules: Domain, seeds: tuple[int, ...] = SEEDS) -> list[Rollout]:
    """Seeded random rollouts and the goal-greedy one from every initial state, in id order."""
    out = []
    for initial in rules.initial_state_ids:
        out += [_play(rules, str(initial), seed, MAX_STEPS) for seed in seeds]
        out.append(_play(rules, str(initial), None, GREEDY_BOUND))
    return out
