"""The feasible actions of one state, computed once per state and agent (the rules are pure).

A step reads them three times: the action page lists the human's, its submission checks the
choice against them, and the robot's draw and the learner's update score both agents'. States
are values (hashable, never mutated), so the rules' answer is memoised by (domain, state, agent).
"""

from __future__ import annotations

import functools

from app.domains.base import Action, Agent, Domain, State

MEMO_SIZE = 4096  # states; a step needs two entries (robot and human) while it is open


def feasible(domain: Domain, state: State, agent: Agent) -> tuple[Action, ...]:
    """`domain.feasible_actions(state, agent)`, asked of the rules once per state and agent."""
    try:
        return _memo(domain, state, agent)
    except TypeError:  # a plugin's state or domain that is not hashable: ask the rules each time
        return tuple(domain.feasible_actions(state, agent))


@functools.lru_cache(maxsize=MEMO_SIZE)
def _memo(domain: Domain, state: State, agent: Agent) -> tuple[Action, ...]:
    return tuple(domain.feasible_actions(state, agent))
