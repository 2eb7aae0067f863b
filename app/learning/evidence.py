"""Feedback sets of one step: the observations o = (s, a, c, m, t, e) of Eq. 2, vectorised.

One agent at one step yields one `Options`: every feasible action of that collaborator with its goal
reward and preference features. The chosen action is direct evidence (e = direct); every other key
is derived evidence (e = derived) whose label an implication model decides.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.domains.feasible import feasible
from app.domains.recipe import kind_of

__all__ = ["Options", "action_arrays", "modality_of", "options_for", "step_evidence"]

_MODALITY = {"robot": "explicit", "human": "implicit"}


def modality_of(collaborator: str) -> str:
    """Feedback modality of a collaborator: the robot's action gets explicit feedback (button)."""
    if collaborator not in _MODALITY:
        raise ValueError(f"unknown collaborator {collaborator!r}; valid: robot, human")
    return _MODALITY[collaborator]


def _frozen(array: Any, ndim: int) -> np.ndarray:
    """A read-only float copy of `array` with the expected number of dimensions."""
    out = np.array(array, dtype=float)
    if out.ndim != ndim:
        raise ValueError(f"expected a {ndim}-d array, got shape {out.shape}")
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Options:
    """The feedback set of one agent at one step: o = (s, a, c, m, t, e) of Eq. 2, vectorised."""

    t: int  # step index (0-based within the episode)
    collaborator: str  # "robot" (explicit modality) or "human" (implicit modality)
    modality: str  # "explicit" | "implicit"
    keys: tuple[str, ...]  # feasible action keys, the domain's order
    r_goal: np.ndarray  # (n,) goal reward R_goal_c(s, a) per feasible action
    phi: np.ndarray  # (n, d) features φ_c(s, a)
    chosen: int  # index of the chosen action in keys
    direct: bool | None  # direct evidence label of the chosen action; None = no feedback -> skip
    human_labels: dict[str, bool] | None = None  # participant labels of unchosen keys
    state_text: str = field(default="")  # dom.describe(state) for LLM prompts

    def __post_init__(self) -> None:
        object.__setattr__(self, "keys", tuple(self.keys))
        object.__setattr__(self, "r_goal", _frozen(self.r_goal, 1))
        object.__setattr__(self, "phi", _frozen(self.phi, 2))
        n = len(self.keys)
        if self.r_goal.shape != (n,) or self.phi.shape[0] != n:
            raise ValueError(
                f"{n} keys but r_goal {self.r_goal.shape} and phi {self.phi.shape}"
            )
        if not 0 <= self.chosen < n:
            raise ValueError(f"chosen index {self.chosen} outside 0..{n - 1}")
        if self.modality not in ("explicit", "implicit"):
            raise ValueError(f"unknown modality {self.modality!r}; valid: explicit, implicit")

    @property
    def chosen_key(self) -> str:
        """The key of the action the collaborator took."""
        return self.keys[self.chosen]

    @functools.cached_property
    def z(self) -> np.ndarray:
        """z(o) = [R_goal_c(s, a), φ_c(s, a)] of every feasible action (sec. 4), (n, d + 1)."""
        z = np.column_stack([self.r_goal, self.phi])
        z.setflags(write=False)
        return z

    @functools.cached_property
    def unchosen(self) -> tuple[str, ...]:
        """Keys of the derived-evidence observations, in the domain's order."""
        return tuple(self.keys[i] for i in self.unchosen_index)

    @functools.cached_property
    def unchosen_index(self) -> list[int]:
        """Indices of the unchosen actions in `keys` (cached: replays query every prefix)."""
        return [i for i in range(len(self.keys)) if i != self.chosen]

    @functools.cached_property
    def unchosen_z(self) -> np.ndarray:
        """z of the unchosen actions, (n − 1, d + 1), in `unchosen` order."""
        z = self.z[self.unchosen_index]
        z.setflags(write=False)
        return z

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Options):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (lists for arrays), the inverse of `from_dict`."""
        return {
            "t": self.t,
            "collaborator": self.collaborator,
            "modality": self.modality,
            "keys": list(self.keys),
            "r_goal": self.r_goal.tolist(),
            "phi": self.phi.tolist(),
            "chosen": self.chosen,
            "direct": self.direct,
            "human_labels": None if self.human_labels is None else dict(self.human_labels),
            "state_text": self.state_text,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Options:
        """Rebuild from `to_dict` output."""
        d = dict(data)
        n = len(d["keys"])
        phi = np.asarray(d["phi"], dtype=float).reshape(n, -1)
        return cls(
            t=int(d["t"]),
            collaborator=d["collaborator"],
            modality=d["modality"],
            keys=tuple(d["keys"]),
            r_goal=np.asarray(d["r_goal"], dtype=float).reshape(n),
            phi=phi,
            chosen=int(d["chosen"]),
            direct=d["direct"],
            human_labels=d.get("human_labels"),
            state_text=d.get("state_text", ""),
        )


def match_key(keys: tuple[str, ...], chosen_key: str) -> int:
    """Index of `chosen_key` in `keys`, accepting an instance key for its collapsed kind key.

    Spec-notes: a step accepts ``PICK cucumber2 storage`` where the feasible list says
    ``PICK cucumber storage``.
    """
    if chosen_key in keys:
        return keys.index(chosen_key)
    parts = chosen_key.split()
    if len(parts) == 3:
        collapsed = " ".join([parts[0], kind_of(parts[1]), parts[2]])
        if collapsed in keys:
            return keys.index(collapsed)
    raise ValueError(f"illegal action {chosen_key!r}; legal: {list(keys)}")


def step_evidence(
    robot_action: str, feedback: bool | None, human_action: str
) -> tuple[tuple[str, str, bool | None], tuple[str, str, bool | None]]:
    """The two feedback sets of one joint step as (agent, chosen key, direct label), Eq. 2.

    The robot's action carries the button press (explicit; None = no press); the human's own
    action is accepted implicit evidence.
    """
    return ("robot", robot_action, feedback), ("human", human_action, True)


def action_arrays(domain: Any, state: Any, agent: str) -> tuple[list, np.ndarray, np.ndarray]:
    """Feasible actions of `agent` in `state`, their goal rewards (n,) and features (n, d)."""
    actions = feasible(domain, state, agent)
    r_goal = np.array([domain.goal_reward(state, agent, a) for a in actions], dtype=float)
    phi = np.array([np.asarray(domain.features(state, agent, a), float) for a in actions])
    return actions, r_goal, phi.reshape(len(actions), -1)


def options_for(
    domain: Any,
    state: Any,
    agent: str,
    t: int,
    chosen_key: str,
    direct: bool | None,
    human_labels: Mapping[str, bool] | None = None,
) -> Options:
    """The `Options` of `agent` in `state`: features and goal rewards of every feasible action."""
    modality = modality_of(agent)
    actions, r_goal, phi = action_arrays(domain, state, agent)
    keys = tuple(a.key for a in actions)
    if modality == "implicit" and direct is None:
        direct = True  # the human chose it: implicit direct evidence is always accepted
    return Options(
        t=t,
        collaborator=agent,
        modality=modality,
        keys=keys,
        r_goal=r_goal,
        phi=phi,
        chosen=match_key(keys, chosen_key),
        direct=direct,
        human_labels=None if human_labels is None else dict(human_labels),
        state_text=domain.describe(state),
    )
