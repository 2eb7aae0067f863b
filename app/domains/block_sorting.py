"""Block sorting (appendix "Block-Sorting Task"): nine blocks sorted into a red and a green bin.

The robot reaches ``left, red, mid``; the human reaches ``mid, green, right``; ``mid`` is the
handoff region. Each agent picks one block into its (single-slot) hand or places the held block in
a reachable region. Choices where the paper is silent are listed in docs/domains.md
("Block sorting") and marked ``# choice:`` below.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache
from types import MappingProxyType
from typing import Any

import numpy as np

from app.domains.base import WAIT, Action, Agent, State, check_agent, unit
from app.domains.names import DomainNames, Place
from app.domains.plugin import HumanPresets

__all__ = [
    "BINS",
    "BLOCKS",
    "DOMAIN",
    "HANDS",
    "HUMANS",
    "LOCATIONS",
    "NAMES",
    "REACH",
    "REGIONS",
    "BlockSorting",
]

COLORS = ("blue", "pink", "yellow")
# The appendix's block listing (square, polygon, trapezoid per colour).
BLOCKS = tuple(f"{c}_{s}" for c in COLORS for s in ("square", "polygon", "trapezoid"))
# The preference vector w, in the paper's order (square, trapezoid, polygon per colour).
FEATURE_NAMES = tuple(f"{c}_{s}" for c in COLORS for s in ("square", "trapezoid", "polygon"))
REGIONS = ("left", "red", "mid", "green", "right")  # table regions, left to right
BINS = ("red", "green")
STAGING = ("left", "mid", "right")
HANDS: dict[Agent, str] = {"robot": "robot_hand", "human": "human_hand"}
LOCATIONS = (*REGIONS, "robot_hand", "human_hand")
REACH: dict[Agent, tuple[str, ...]] = {
    "robot": ("left", "red", "mid"),
    "human": ("mid", "green", "right"),
}
DESCRIBE_ORDER = ("human_hand", "robot_hand", *REGIONS)  # the order the paper's prompts print

# Goal-reward cases (appendix, "Reward function"); every action also pays STEP_COST (spec-notes).
STEP_COST = -0.3
COMPLETION_BONUS = 10.0
PICK_STAGING = 0.8
PICK_BIN = -0.6
PLACE_BIN = 1.5
PLACE_MID = 0.3
PLACE_SIDE = -0.5
PLACE_EMPTY_HANDED = -1.0
WAIT_HOLDING = -1.0

_FEATURE_INDEX = {name: i for i, name in enumerate(FEATURE_NAMES)}
# Feature sign of an action by (agent, verb, region); mid follows "which side progresses next".
_SIGN: dict[tuple[Agent, str, str], int] = {
    ("robot", "PLACE", "red"): 1,  # placed in the red bin
    ("robot", "PICK", "red"): -1,  # removed from the red bin
    ("robot", "PICK", "mid"): 1,  # robot takes from mid
    ("robot", "PLACE", "mid"): -1,  # robot hands over to the human side
    ("human", "PLACE", "green"): -1,  # placed in the green bin
    ("human", "PICK", "green"): 1,  # removed from the green bin
    ("human", "PLACE", "mid"): 1,  # human hands over to the robot side
    ("human", "PICK", "mid"): -1,  # human takes from mid
}

# Preference options A-F, the paper's words; weights +1 = red bin, -1 = green bin, 0 = either.
_DESCRIPTIONS = {
    "A": "Blue and yellow blocks to red; pink blocks to green",
    "B": "Blue and yellow blocks to green; pink blocks to red",
    "C": "Squares and polygons to red; trapezoids to green",
    "D": "Squares and polygons to green; trapezoids to red",
    "E": "Blue square to red; pink polygon and yellow trapezoid to green; all other blocks either",
    "F": "Blue polygon to green; pink trapezoid and yellow square to red; all other blocks either",
}
_BY_COLOR = {"blue": 1, "pink": -1, "yellow": 1}
_BY_SHAPE = {"square": 1, "polygon": 1, "trapezoid": -1}
_OPTION_SIGNS: dict[str, dict[str, int]] = {
    "A": {b: _BY_COLOR[b.split("_")[0]] for b in BLOCKS},
    "B": {b: -_BY_COLOR[b.split("_")[0]] for b in BLOCKS},
    "C": {b: _BY_SHAPE[b.split("_")[1]] for b in BLOCKS},
    "D": {b: -_BY_SHAPE[b.split("_")[1]] for b in BLOCKS},
    "E": {"blue_square": 1, "pink_polygon": -1, "yellow_trapezoid": -1},
    "F": {"blue_polygon": -1, "pink_trapezoid": 1, "yellow_square": 1},
}

# Initial layouts 1..6 (appendix), staging regions in the paper's listing order.
_INITIAL: dict[str, dict[str, tuple[str, ...]]] = {
    "1": {
        "left": ("blue_square", "pink_trapezoid", "yellow_polygon"),
        "mid": ("pink_square", "blue_polygon", "yellow_trapezoid"),
        "right": ("yellow_square", "blue_trapezoid", "pink_polygon"),
    },
    "2": {
        "left": ("blue_square", "pink_square"),
        "mid": (
            "blue_polygon",
            "pink_polygon",
            "yellow_polygon",
            "yellow_square",
            "pink_trapezoid",
        ),
        "right": ("blue_trapezoid", "yellow_trapezoid"),
    },
    "3": {
        "left": ("blue_square", "pink_square", "yellow_square", "blue_polygon"),
        "mid": ("pink_polygon",),
        "right": ("yellow_polygon", "pink_trapezoid", "blue_trapezoid", "yellow_trapezoid"),
    },
    "4": {
        "left": ("blue_square", "pink_trapezoid"),
        "mid": ("yellow_square", "pink_square", "blue_polygon"),
        "right": ("yellow_polygon", "blue_trapezoid", "pink_polygon", "yellow_trapezoid"),
    },
    "5": {
        "left": ("blue_square", "pink_square", "yellow_square"),
        "mid": ("blue_polygon", "pink_polygon", "yellow_polygon"),
        "right": ("blue_trapezoid", "pink_trapezoid", "yellow_trapezoid"),
    },
    "6": {
        "left": ("blue_square", "blue_polygon", "blue_trapezoid"),
        "mid": ("pink_square", "pink_polygon", "pink_trapezoid"),
        "right": ("yellow_square", "yellow_polygon", "yellow_trapezoid"),
    },
}


def _held(state: State, agent: Agent) -> str | None:
    """The block in `agent`'s hand, or None when empty-handed."""
    items = state.items(HANDS[agent])
    return items[0] if items else None


def _feasible(state: State, agent: Agent) -> tuple[Action, ...]:
    """Feasible actions: picks (empty hand) or places (holding) in reachable regions, then WAIT."""
    held = _held(state, agent)
    if held is None:
        # choice: region by region (left to right), blocks alphabetically as the prompts print
        picks = (
            Action(f"PICK {b} {loc}", "PICK", b, loc)
            for loc in REACH[agent]
            for b in sorted(state.items(loc))
        )
        return (*picks, WAIT)
    places = (Action(f"PLACE {held} {loc}", "PLACE", held, loc) for loc in REACH[agent])
    return (*places, WAIT)


@lru_cache(maxsize=1024)
def parse_action(key: str) -> Action:
    """The Action a well-formed key names (``PICK b region``, ``PLACE b region``, ``WAIT``)."""
    if key == "WAIT":
        return WAIT
    parts = key.split(" ")
    if len(parts) != 3 or parts[0] not in ("PICK", "PLACE"):
        raise ValueError(f"malformed action {key!r}; expected 'PICK|PLACE <block> <region>', WAIT")
    verb, block, region = parts
    if block not in BLOCKS:
        raise ValueError(f"unknown block {block!r} in {key!r}; valid: {', '.join(BLOCKS)}")
    if region not in REGIONS:
        raise ValueError(f"unknown region {region!r} in {key!r}; valid: {', '.join(REGIONS)}")
    return Action(key, verb, block, region)


def _sorted_after(state: State, agent: Agent, action: Action) -> bool:
    """Whether, after `action`, every block not in the other agent's hand is in a bin."""
    if action.verb != "PLACE" or action.location not in BINS or _held(state, agent) != action.item:
        return False
    return sum(len(state.items(loc)) for loc in (*STAGING, HANDS[agent])) == 1


def _case_reward(state: State, agent: Agent, action: Action) -> float:
    """The appendix's case reward for `action`, without step cost and completion bonus."""
    held = _held(state, agent)
    if action.verb == "WAIT":
        return WAIT_HOLDING if held is not None else 0.0
    if action.verb == "PICK":
        # choice: a pick scores by its source alone (picking while holding is never feasible)
        return PICK_BIN if action.location in BINS else PICK_STAGING
    if held != action.item:
        return PLACE_EMPTY_HANDED  # choice: placing a block not in hand counts as empty-handed
    if action.location in BINS:
        return PLACE_BIN
    return PLACE_MID if action.location == "mid" else PLACE_SIDE


def _goal_reward(state: State, agent: Agent, action: Action) -> float:
    """Step cost + case reward + completion bonus (spec-notes "Rewards")."""
    # choice: the bonus goes to a placement that leaves every block outside the other agent's
    # hand in a bin, so both final placements of a jointly completing step earn it
    bonus = COMPLETION_BONUS if _sorted_after(state, agent, action) else 0.0
    return STEP_COST + _case_reward(state, agent, action) + bonus


def _feature_entry(state: State, agent: Agent, action: Action) -> tuple[int, int] | None:
    """(index, sign) of the one non-zero feature of `action`, or None when φ is zero."""
    if action.verb == "PLACE" and _held(state, agent) != action.item:
        return None  # choice: a place without the block in hand moves nothing
    sign = _SIGN.get((agent, action.verb, action.location or ""), 0)
    return (_FEATURE_INDEX[action.item], sign) if sign and action.item else None


# One row per feasible action: (action, goal reward, (feature index, sign) or None).
_Row = tuple[Action, float, tuple[int, int] | None]


@lru_cache(maxsize=8192)  # ≤ ~20 MB (measured); the learner re-scores recent states
def _table(state: State, agent: Agent) -> dict[str, _Row]:
    """Every feasible action of `agent` in `state` by key (in listing order), scored once."""
    return {
        a.key: (a, _goal_reward(state, agent, a), _feature_entry(state, agent, a))
        for a in _feasible(state, agent)
    }


def _row(state: State, agent: Agent, action: Action | str) -> _Row:
    """The scored row of `action`; an infeasible but well-formed action is scored uncached."""
    key = action if isinstance(action, str) else action.key
    row = _table(state, agent).get(key)
    if row is not None:
        return row
    parsed = parse_action(key)
    return parsed, _goal_reward(state, agent, parsed), _feature_entry(state, agent, parsed)


def _apply(state: State, agent: Agent, action: Action) -> State:
    """`state` after `agent` executes the feasible `action` alone."""
    if action.verb == "PICK":
        return state.move(action.item, HANDS[agent])
    if action.verb == "PLACE":
        return state.move(action.item, action.location)
    return state


class BlockSorting:
    """The block-sorting domain (Domain protocol); stateless, all methods are pure."""

    NAME = "block_sorting"
    VERSION = "1"
    feature_names = FEATURE_NAMES
    preference_descriptions: Mapping[str, str] = MappingProxyType(_DESCRIPTIONS)
    initial_state_ids = tuple(_INITIAL)
    locations = LOCATIONS
    hands: Mapping[Agent, str] = MappingProxyType(HANDS)

    def __init__(self) -> None:
        options = {k: unit([s.get(f, 0) for f in FEATURE_NAMES]) for k, s in _OPTION_SIGNS.items()}
        for weights in options.values():
            weights.setflags(write=False)  # shared by every caller: read-only
        self.preference_options: Mapping[str, np.ndarray] = MappingProxyType(options)

    def initial_state(self, which: int | str) -> State:
        """The appendix's initial layout `which` (1..6): blocks staged, bins and hands empty."""
        layout = _INITIAL.get(str(which))
        if layout is None:
            raise ValueError(f"unknown initial state {which!r}; valid: {', '.join(_INITIAL)}")
        return State(tuple((loc, layout.get(loc, ())) for loc in LOCATIONS), name=str(which))

    def state_to_dict(self, state: State) -> dict[str, Any]:
        """JSON-able ``{location: [blocks], ..., "name": id}``, blocks in placement order."""
        data: dict[str, Any] = {loc: list(items) for loc, items in state.locations}
        data["name"] = state.name
        return data

    def state_from_dict(self, data: Mapping[str, Any]) -> State:
        """The State `data` describes; a ValueError names the first bad field."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a state must be a mapping of location fields, got {data!r}")
        unknown = set(data) - {*LOCATIONS, "name"}
        if unknown:
            raise ValueError(f"unknown field {sorted(unknown)[0]!r}; valid: {', '.join(LOCATIONS)}")
        seen: list[str] = []
        locations = []
        for loc in LOCATIONS:
            items = data.get(loc)
            if not isinstance(items, list | tuple) or not all(isinstance(i, str) for i in items):
                raise ValueError(f"field {loc!r} must be a list of block names, got {items!r}")
            bad = [i for i in items if i not in BLOCKS or i in seen]
            if bad:
                raise ValueError(f"field {loc!r}: unknown or repeated block {bad[0]!r}")
            if loc in HANDS.values() and len(items) > 1:
                raise ValueError(f"field {loc!r}: a hand holds at most one block, got {items!r}")
            seen.extend(items)
            locations.append((loc, tuple(items)))
        missing = [b for b in BLOCKS if b not in seen]
        if missing:
            raise ValueError(f"block {missing[0]!r} is in no location field")
        name = data.get("name", "")
        if not isinstance(name, str):
            raise ValueError(f"field 'name' must be a string, got {name!r}")
        return State(tuple(locations), name=name)

    def feasible_actions(self, state: State, agent: Agent) -> list[Action]:
        """The actions `agent` can take in `state` (appendix "Action space"), WAIT last."""
        return [row[0] for row in _table(state, check_agent(agent)).values()]

    def legal(self, state: State, agent: Agent, action: Action | str) -> Action:
        """The feasible action `action` names; otherwise a ValueError listing the legal keys."""
        key = action if isinstance(action, str) else action.key
        row = _table(state, check_agent(agent)).get(key)
        if row is None:
            legal = list(_table(state, agent))
            raise ValueError(f"illegal {agent} action {key!r}; legal: {legal}")
        return row[0]

    def step_outcome(
        self, state: State, robot_action: Action | str, human_action: Action | str
    ) -> tuple[State, bool]:
        """(next state, robot blocked): both act at once; on a collision the human's action wins."""
        robot = self.legal(state, "robot", robot_action)
        human = self.legal(state, "human", human_action)
        # Regions are uncapacitated, so the only collision is both picking the same mid block.
        blocked = robot.verb == human.verb == "PICK" and robot.item == human.item
        after = _apply(state, "human", human)
        return (after if blocked else _apply(after, "robot", robot)), blocked

    def step(self, state: State, robot_action: Action | str, human_action: Action | str) -> State:
        """The next state after the simultaneous joint action (spec-notes, "Simultaneous")."""
        return self.step_outcome(state, robot_action, human_action)[0]

    def goal_reward(self, state: State, agent: Agent, action: Action | str) -> float:
        """R_goal of `agent`'s action in `state`: appendix cases, step cost −0.3, +10 completion."""
        return _row(state, check_agent(agent), action)[1]

    def features(self, state: State, agent: Agent, action: Action | str) -> np.ndarray:
        """φ_agent(s, a) ∈ {−1, 0, 1}^9 in feature_names order (appendix, mid-region rule)."""
        phi = np.zeros(len(FEATURE_NAMES))
        entry = _row(state, check_agent(agent), action)[2]
        if entry is not None:
            phi[entry[0]] = entry[1]
        return phi

    def is_complete(self, state: State) -> bool:
        """Every block in a bin and both hands empty (appendix "Domain basics")."""
        return sum(len(state.items(b)) for b in BINS) == len(BLOCKS)

    def describe(self, state: State) -> str:
        """The state as the paper's prompts print it (``- mid: blue_polygon, pink_square``)."""
        lines = []
        for loc in DESCRIBE_ORDER:
            items = sorted(state.items(loc))
            lines.append(f"- {loc}: {', '.join(items) if items else '(empty)'}")
        return "\n".join(lines)

    def cache_clear(self) -> None:
        """Empty the per-state caches (benchmarks measure the uncached cost with it)."""
        _table.cache_clear()
        parse_action.cache_clear()


DOMAIN = BlockSorting()


# What a participant reads (app.domains.names): block kinds (singular, plural) and places.
NAMES = DomainNames(
    kinds=MappingProxyType({
        f"{colour}_{shape}": (f"{colour} {shape}", f"{colour} {shape}s")
        for colour in COLORS
        for shape in ("square", "polygon", "trapezoid")
    }),
    places=MappingProxyType({
        "left": Place("the left area", "onto", "from", "Left area (robot side)"),
        "red": Place("the red bin", "into", "out of", "Red bin"),
        "mid": Place("the middle area", "onto", "from", "Middle area (shared)"),
        "green": Place("the green bin", "into", "out of", "Green bin"),
        "right": Place("the right area", "onto", "from", "Right area (your side)"),
        "robot_hand": Place("the robot's hand", "into", "from", "Robot's hand"),
        "human_hand": Place("your hand", "into", "from", "Your hand"),
    }),
    describe_order=("left", "red", "mid", "green", "right", "robot_hand", "human_hand"),
)

# Random-utility preset written by `bench/calibrate.py` (refit 2026-12-21; docs/learning_sim.md
# "Presets"). Targets: label inconsistency against the fixed rule, sec. 3 (0.41 ± 0.02 /
# 0.22 ± 0.01), robot rejection rate of the appendix's printed traces (0.30).
HUMANS = HumanPresets(
    random_utility=MappingProxyType({
        "beta": 2.189, "judge_noise": 0.416, "own_margin": 0.127, "perception_noise": 0.329,
        "button_margin": 0.158, "alt_margin": 0.016, "lapse": 0.004}),
    calibration_targets=MappingProxyType({
        "timestep_inconsistency": 0.41, "label_inconsistency": 0.22,
        "robot_rejection_rate": 0.30}),
    calibrated_on="037c5ed1507275fb",  # recorded 2026-12-23 (fitted before fingerprints)
    # the step-level mixture judge (issue 25), fitted jointly with ρ's Beta on the same seeds
    # and targets (`bench/calibrate.py --human-model mixture`, 2026-12-23)
    mixture=MappingProxyType({
        "beta": 2.871, "judge_noise": 1.094, "own_margin": 3.324, "perception_noise": 0.102,
        "button_margin": 0.149, "alt_margin": 0.006, "lapse": 0.0, "rho_a": 1.768,
        "rho_b": 1.511}),
    mixture_calibrated_on="037c5ed1507275fb",
    versions=MappingProxyType({"random_utility": "2026-12-21", "mixture": "2026-12-23"}),
)
