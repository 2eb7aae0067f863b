"""What the recipe domains (sandwich, pizza) share: places, actions, collapsing, rewards, features.

The robot moves ingredients between ``storage`` and a 4-slot ``workspace``; the human moves them
from the workspace onto the product (``sandwich``/``pizza``). A `RecipeSpec` holds one domain's
tables (catalogue, goal classes, ordering pairs, reward numbers); `RecipeDomain` turns it into a
Domain (app.domains.base). Choices where the paper is silent are marked ``# choice:`` and listed in
docs/domains.md ("Sandwich", "Pizza").
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from app.domains.base import WAIT, Action, Agent, State, check_agent, unit

__all__ = [
    "CAPACITY",
    "COMPLETION_BONUS",
    "STEP_COST",
    "RecipeDomain",
    "RecipeSpec",
    "RecipeState",
    "kind_of",
]

CAPACITY = 4  # the workspace holds at most four ingredients (appendix)
STEP_COST = -0.3  # every action of each agent (appendix, spec-notes "Rewards")
COMPLETION_BONUS = 10.0  # to the action that completes the product
STORAGE, WORKSPACE = "storage", "workspace"
HANDS: dict[Agent, str] = {"robot": "robot_hand", "human": "human_hand"}


def kind_of(item: str) -> str:
    """``cheese3`` -> ``cheese``: instances of one kind are interchangeable (spec-notes)."""
    return re.sub(r"\d+$", "", item)


@dataclass(frozen=True)
class RecipeState(State):
    """A recipe State plus where the robot's held item came from (for the "cycling" penalty).

    ``robot_from`` is ``storage`` or ``workspace`` while the robot holds an item, else ``""``.
    """

    robot_from: str = ""

    def move(self, item: str, target: str) -> RecipeState:
        """A new state with `item` appended at `target`; tracks the robot hand's source."""
        source = self.where(item)
        moved = State.move(self, item, target)
        origin = source if target == HANDS["robot"] else self.robot_from
        if source == HANDS["robot"]:
            origin = ""
        return RecipeState(moved.locations, moved.recipe, moved.name, origin)


@dataclass(frozen=True)
class RecipeSpec:
    """One recipe domain's tables; everything else is shared code in `RecipeDomain`."""

    name: str
    version: str
    product: str  # location the human builds on: "sandwich" or "pizza"
    catalogue: tuple[str, ...]  # every item, in the order the prompts list actions
    goal_class: Mapping[str, str]  # item kind -> goal class counted by the recipe
    class_type: Mapping[str, str]  # goal class -> broad type used by the ordering features
    order_pairs: tuple[tuple[str, str], ...]  # (x, y) of each x_before_y feature, paper order
    thresholds: tuple[int, ...]  # k of each workspace_size_le{k} feature, paper order
    human_put: str  # verb of the human's move onto the product: PUT (sandwich) or PLACE (pizza)
    human_returns: bool  # whether the human may put a held item back in the workspace
    robot_rewards: Mapping[str, float]  # case -> appendix number (without step cost)
    human_rewards: Mapping[str, float]
    recipes: Mapping[str, tuple[tuple[str, int], ...]]  # initial-state id -> (class, count)
    option_signs: Mapping[str, Mapping[str, int]]  # option -> {feature name: ±1}
    descriptions: Mapping[str, str]  # option -> the paper's words
    class_words: Mapping[str, tuple[str, str]]  # goal class -> (singular, plural) for goal text

    @property
    def feature_names(self) -> tuple[str, ...]:
        """Ordering features then workspace-size features, in the paper's order."""
        ordering = tuple(f"{x}_before_{y}" for x, y in self.order_pairs)
        return ordering + tuple(f"workspace_size_le{k}" for k in self.thresholds)

    @property
    def locations(self) -> tuple[str, ...]:
        """The state's locations in storage-to-human order."""
        return (STORAGE, WORKSPACE, self.product, HANDS["robot"], HANDS["human"])


@dataclass(frozen=True)
class _Entry:
    """One listed feasible action with its precomputed goal case, reward and features."""

    action: Action
    instances: tuple[str, ...]  # the items the key may move, lowest-numbered first
    case: str
    reward: float
    features: np.ndarray


class _Row(NamedTuple):
    """A feasible action while its table is being built."""

    action: Action
    instances: tuple[str, ...]
    case: str
    reward: float
    delta: int  # change of the workspace size
    moved: str | None  # broad type of a still-needed item moved towards the product


@dataclass(frozen=True)
class _Table:
    """Every feasible action of one agent in one state, and every key that names one."""

    entries: tuple[_Entry, ...]
    by_key: Mapping[str, tuple[_Entry, str | None]]  # key -> (entry, instance or None=lowest)


@dataclass(frozen=True)
class _Counts:
    """Per-state tallies the reward cases and features read (computed once per state)."""

    outstanding: Mapping[str, int]  # goal class -> count still missing on the product
    staged: Mapping[str, int]  # goal class -> count in the workspace or the human's hand
    open_types: frozenset[str]  # broad types with some target still missing on the product
    remaining: int  # targets still missing on the product, in total
    workspace_size: int


class RecipeDomain:
    """A recipe domain (Domain protocol) built from a `RecipeSpec`; all methods are pure."""

    def __init__(self, spec: RecipeSpec) -> None:
        self.spec = spec
        self.NAME = spec.name
        self.VERSION = spec.version
        self.feature_names = spec.feature_names
        self.preference_descriptions: Mapping[str, str] = MappingProxyType(dict(spec.descriptions))
        self.initial_state_ids = tuple(spec.recipes)
        self.locations = tuple(spec.locations)
        self.hands: Mapping[Agent, str] = MappingProxyType(dict(HANDS))
        self.preference_options: Mapping[str, np.ndarray] = MappingProxyType(
            {k: self.weights(signs) for k, signs in spec.option_signs.items()}
        )
        self._index = {item: i for i, item in enumerate(spec.catalogue)}
        self._kinds: dict[str, tuple[str, ...]] = {}
        for item in spec.catalogue:
            self._kinds.setdefault(kind_of(item), ())
            self._kinds[kind_of(item)] += (item,)
        self._classes = tuple(dict.fromkeys(spec.goal_class.values()))
        self._table = lru_cache(maxsize=65536)(self._build_table)
        self._counts = lru_cache(maxsize=65536)(self._tally)

    # ----- vocabulary --------------------------------------------------------------------------

    def weights(self, signs: Mapping[str, float]) -> np.ndarray:
        """A read-only unit-norm weight vector from {feature name: value} (spec-notes "Options")."""
        unknown = set(signs) - set(self.feature_names)
        if unknown:
            raise ValueError(f"unknown features {sorted(unknown)}; valid: {self.feature_names}")
        w = unit([signs.get(f, 0.0) for f in self.feature_names])
        w.setflags(write=False)
        return w

    def goal_class(self, item: str) -> str:
        """The recipe's goal class of `item` (``bread_slice2`` -> ``bread``)."""
        return self.spec.goal_class[kind_of(item)]

    def recipe_text(self, state: State) -> str:
        """The goal as the prompts print it, e.g. ``1 cheese, 2 breads, 1 bacon``."""
        words = self.spec.class_words
        return ", ".join(f"{n} {words[c][0] if n == 1 else words[c][1]}" for c, n in state.recipe)

    # ----- states ------------------------------------------------------------------------------

    def initial_state(self, which: int | str) -> RecipeState:
        """Every ingredient in storage, the rest empty, with initial state `which`'s recipe."""
        recipe = self.spec.recipes.get(str(which))
        if recipe is None:
            valid = ", ".join(self.spec.recipes)
            raise ValueError(f"unknown initial state {which!r}; valid: {valid}")
        locations = tuple((loc, ()) for loc in self.spec.locations)
        locations = ((STORAGE, self.spec.catalogue), *locations[1:])
        return RecipeState(locations, recipe, str(which))

    def state_to_dict(self, state: State) -> dict[str, Any]:
        """JSON-able ``{location: [items], recipe: {class: n}, robot_hand_from, name}``."""
        data: dict[str, Any] = {loc: list(items) for loc, items in state.locations}
        data["recipe"] = dict(state.recipe)
        data["robot_hand_from"] = getattr(state, "robot_from", "") or None
        data["name"] = state.name
        return data

    def state_from_dict(self, data: Mapping[str, Any]) -> RecipeState:
        """The state `data` describes (see `state_to_dict`); a ValueError names the bad field."""
        allowed = {*self.spec.locations, "recipe", "robot_hand_from", "name"}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ValueError(f"unknown field {unknown[0]!r}; valid: {', '.join(sorted(allowed))}")
        locations = self._locations_from(data)
        recipe = self._recipe_from(data.get("recipe"))
        robot_from = self._origin_from(data.get("robot_hand_from"), dict(locations))
        name = data.get("name", "")
        if not isinstance(name, str):
            raise ValueError(f"field 'name' must be a string, got {name!r}")
        return RecipeState(locations, recipe, name, robot_from)

    def _locations_from(self, data: Mapping[str, Any]) -> tuple[tuple[str, tuple[str, ...]], ...]:
        """Validated locations; storage is normalised to catalogue order."""
        seen: set[str] = set()
        locations = []
        for loc in self.spec.locations:
            items = data.get(loc)
            if not isinstance(items, list | tuple) or not all(isinstance(i, str) for i in items):
                raise ValueError(f"field {loc!r} must be a list of ingredient names, got {items!r}")
            bad = [i for i in items if i not in self._index or i in seen]
            if bad:
                raise ValueError(f"field {loc!r}: unknown or repeated ingredient {bad[0]!r}")
            if loc in HANDS.values() and len(items) > 1:
                raise ValueError(f"field {loc!r}: a hand holds at most one item, got {items!r}")
            if loc == WORKSPACE and len(items) > CAPACITY:
                raise ValueError(f"field 'workspace' holds at most {CAPACITY} items, got {items!r}")
            seen.update(items)
            if loc == STORAGE:
                items = sorted(items, key=self._index.__getitem__)
            locations.append((loc, tuple(items)))
        missing = [i for i in self.spec.catalogue if i not in seen]
        if missing:
            raise ValueError(f"ingredient {missing[0]!r} is in no location field")
        return tuple(locations)

    def _recipe_from(self, recipe: Any) -> tuple[tuple[str, int], ...]:
        """Validated recipe pairs in the domain's class order."""
        if not isinstance(recipe, Mapping) or not recipe:
            raise ValueError(f"field 'recipe' must be a non-empty {{class: count}}, got {recipe!r}")
        unknown = sorted(set(recipe) - set(self._classes))
        if unknown:
            valid = ", ".join(self._classes)
            raise ValueError(f"field 'recipe': unknown class {unknown[0]!r}; valid: {valid}")
        available = Counter(self.spec.goal_class[kind_of(i)] for i in self.spec.catalogue)
        for cls, n in recipe.items():
            if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= available[cls]:
                raise ValueError(f"field 'recipe': {cls!r} needs 1..{available[cls]}, got {n!r}")
        order = list(self.spec.class_words)
        return tuple(sorted(recipe.items(), key=lambda pair: order.index(pair[0])))

    def _origin_from(self, origin: Any, locations: Mapping[str, tuple[str, ...]]) -> str:
        """Validated source of the robot's held item."""
        if not locations[HANDS["robot"]]:
            if origin not in (None, ""):
                raise ValueError(
                    f"field 'robot_hand_from' must be null with an empty hand: {origin!r}"
                )
            return ""
        if origin in (None, ""):
            return STORAGE  # choice: a held item of unknown source came from storage
        if origin not in (STORAGE, WORKSPACE):
            raise ValueError(
                f"field 'robot_hand_from' must be storage or workspace, got {origin!r}"
            )
        return origin

    # ----- feasible actions, rewards, features -------------------------------------------------

    def feasible_actions(self, state: State, agent: Agent) -> list[Action]:
        """`agent`'s actions in `state`, instances collapsed by kind per location, WAIT last."""
        return [e.action for e in self._table(state, check_agent(agent)).entries]

    def goal_reward(self, state: State, agent: Agent, action: Action | str) -> float:
        """R_goal: step cost −0.3 + the appendix case + 10 if it completes (spec-notes)."""
        empty = self._empty_put_case(state, agent, action)
        if empty is not None:
            return STEP_COST + self.spec.human_rewards[empty]
        return self._resolve(state, agent, action)[0].reward

    def goal_case(self, state: State, agent: Agent, action: Action | str) -> str:
        """The name of the appendix reward case `action` falls in (docs/domains.md lists them)."""
        empty = self._empty_put_case(state, agent, action)
        return empty if empty is not None else self._resolve(state, agent, action)[0].case

    def features(self, state: State, agent: Agent, action: Action | str) -> np.ndarray:
        """φ_agent(s, a) in `feature_names` order (a fresh array the caller may modify)."""
        return self._resolve(state, agent, action)[0].features.copy()

    def legal(self, state: State, agent: Agent, action: Action | str) -> Action:
        """The listed feasible action `action` names; a ValueError lists the legal keys."""
        return self._resolve(state, agent, action)[0].action

    def _resolve(
        self, state: State, agent: Agent, action: Action | str
    ) -> tuple[_Entry, str | None]:
        """(entry, instance) for a listed or instance key; illegal keys raise ValueError."""
        table = self._table(state, check_agent(agent))
        key = action if isinstance(action, str) else action.key
        found = table.by_key.get(key)
        if found is None:
            legal = [e.action.key for e in table.entries]
            raise ValueError(f"illegal {agent} action {key!r}; legal: {legal}")
        return found

    def _empty_put_case(self, state: State, agent: Agent, action: Action | str) -> str | None:
        """The "place without holding" case: never offered, scored when asked (appendix)."""
        if agent != "human" or isinstance(action, str) or action.item is not None:
            return None
        if action.verb not in ("PUT", "PLACE") or state.items(HANDS["human"]):
            return None
        case = {self.spec.product: "put_empty_product", WORKSPACE: "put_empty_workspace"}.get(
            action.location or ""
        )
        return case if case in self.spec.human_rewards else None

    def _tally(self, state: State) -> _Counts:
        """Counts per goal class that every action of this state reads."""
        cls = self.goal_class
        on_product = Counter(cls(i) for i in state.items(self.spec.product))
        in_workspace = Counter(cls(i) for i in state.items(WORKSPACE))
        staged = in_workspace + Counter(cls(i) for i in state.items(HANDS["human"]))
        outstanding = {c: max(n - on_product[c], 0) for c, n in state.recipe}
        open_types = frozenset(self.spec.class_type[c] for c, n in outstanding.items() if n > 0)
        return _Counts(
            outstanding=outstanding,
            staged=staged,
            open_types=open_types,
            remaining=sum(outstanding.values()),
            workspace_size=len(state.items(WORKSPACE)),
        )

    def _build_table(self, state: State, agent: Agent) -> _Table:
        """Every feasible action of `agent` with its case, reward and features."""
        counts = self._counts(state)
        moves = self._robot_moves(state) if agent == "robot" else self._human_moves(state)
        rows = []
        for action, instances in moves:
            case, bonus = self._case(state, counts, agent, action, instances[0])
            reward = STEP_COST + self._rewards(agent)[case] + bonus
            delta, moved = self._phi_inputs(counts, agent, action)
            rows.append(_Row(action, instances, case, reward, delta, moved))
        rows.append(_Row(WAIT, (), *self._wait_case(state, counts, agent), 0, None))
        phi = self._phi_matrix(counts, rows)
        entries = tuple(
            _Entry(r.action, r.instances, r.case, r.reward, phi[i]) for i, r in enumerate(rows)
        )
        by_key: dict[str, tuple[_Entry, str | None]] = {}
        for entry in entries:
            by_key[entry.action.key] = (entry, None)
            for item in entry.instances:
                key = f"{entry.action.verb} {item} {entry.action.location}"
                by_key.setdefault(key, (entry, item))
        return _Table(entries, MappingProxyType(by_key))

    def _rewards(self, agent: Agent) -> Mapping[str, float]:
        return self.spec.robot_rewards if agent == "robot" else self.spec.human_rewards

    def _picks(
        self, state: State, sources: tuple[str, ...]
    ) -> list[tuple[Action, tuple[str, ...]]]:
        """PICK actions from `sources`, one per kind and location (spec-notes "collapse")."""
        where = {item: loc for loc in sources for item in state.items(loc)}
        picks = []
        for kind, instances in self._kinds.items():
            for loc in sources:
                here = tuple(i for i in instances if where.get(i) == loc)
                if here:
                    name = here[0] if len(here) == 1 else kind
                    picks.append((Action(f"PICK {name} {loc}", "PICK", name, loc), here))
        return picks

    def _robot_moves(self, state: State) -> list[tuple[Action, tuple[str, ...]]]:
        """Robot: pick from storage/workspace when empty-handed, else put to storage/workspace."""
        held = state.items(HANDS["robot"])
        if not held:
            return self._picks(state, (STORAGE, WORKSPACE))
        item = held[0]
        moves = [(Action(f"PUT {item} {STORAGE}", "PUT", item, STORAGE), held)]
        if len(state.items(WORKSPACE)) < CAPACITY:
            moves.append((Action(f"PUT {item} {WORKSPACE}", "PUT", item, WORKSPACE), held))
        return moves

    def _human_moves(self, state: State) -> list[tuple[Action, tuple[str, ...]]]:
        """Human: pick from the workspace when empty-handed, else return it or add it."""
        held = state.items(HANDS["human"])
        if not held:
            return self._picks(state, (WORKSPACE,))
        item, verb, product = held[0], self.spec.human_put, self.spec.product
        moves = []
        if self.spec.human_returns and len(state.items(WORKSPACE)) < CAPACITY:
            moves.append((Action(f"PUT {item} {WORKSPACE}", "PUT", item, WORKSPACE), held))
        moves.append((Action(f"{verb} {item} {product}", verb, item, product), held))
        return moves

    def _case(
        self, state: State, counts: _Counts, agent: Agent, action: Action, item: str
    ) -> tuple[str, float]:
        """(appendix case name, completion bonus) of a PICK/PUT/PLACE of `item`."""
        cls = self.goal_class(item)
        if cls not in counts.outstanding:
            toward = _toward(agent, action)
            return ("nontarget_toward" if toward else "nontarget_away"), 0.0
        if agent == "robot":
            return self._robot_case(state, counts, action, cls), 0.0
        return self._human_case(counts, action, cls)

    def _needed(self, counts: _Counts, agent: Agent, action: Action, cls: str) -> bool:
        """Whether the item still counts towards the recipe, net of what is already staged."""
        if cls not in counts.outstanding:
            return False
        if agent == "human":
            return counts.outstanding[cls] > 0
        # the robot's workspace pick is itself one of the staged items
        own = 1 if action.verb == "PICK" and action.location == WORKSPACE else 0
        return counts.outstanding[cls] - counts.staged[cls] + own > 0

    def _robot_case(self, state: State, counts: _Counts, action: Action, cls: str) -> str:
        """The robot's case for a target-class item (appendix "Reward function")."""
        rules = self.spec.robot_rewards
        full = counts.workspace_size >= CAPACITY
        needed = self._needed(counts, "robot", action, cls)
        if action.verb == "PICK" and action.location == STORAGE:
            if full and "pick_storage_full" in rules:
                return "pick_storage_full"
            return "pick_needed_storage" if needed else "satisfied_toward"
        if action.verb == "PICK":
            if needed:
                return "pick_needed_workspace_full" if full else "pick_needed_workspace"
            clear = full and "clear_satisfied_full" in rules
            return "clear_satisfied_full" if clear else "satisfied_away"
        if action.location == STORAGE:
            return "put_needed_storage" if needed else "satisfied_away"
        if getattr(state, "robot_from", STORAGE) == WORKSPACE:
            return "cycle_workspace"  # choice: cycling applies to every target-class item
        return "put_needed_workspace" if needed else "satisfied_toward"

    def _human_case(self, counts: _Counts, action: Action, cls: str) -> tuple[str, float]:
        """The human's case for a target-class item, and the completion bonus."""
        needed = counts.outstanding[cls] > 0
        if action.verb == "PICK":
            return ("pick_needed" if needed else "satisfied_toward"), 0.0
        if action.location == WORKSPACE:
            return ("put_needed_workspace" if needed else "satisfied_away"), 0.0
        if not needed:
            return "satisfied_toward", 0.0
        completes = counts.remaining == 1
        return "put_needed_product", COMPLETION_BONUS if completes else 0.0

    def _wait_case(self, state: State, counts: _Counts, agent: Agent) -> tuple[str, float]:
        """(case, reward) of WAIT: the robot pays for idling while holding or while needed."""
        rules = self._rewards(agent)
        if agent == "human":
            return "wait", STEP_COST + rules["wait"]
        if state.items(HANDS["robot"]):
            return "wait_holding", STEP_COST + rules["wait_holding"]
        missing = any(n > counts.staged[c] for c, n in counts.outstanding.items())
        case = "wait_needed_unavailable" if missing else "wait"
        return case, STEP_COST + rules[case]

    def _phi_inputs(self, counts: _Counts, agent: Agent, action: Action) -> tuple[int, str | None]:
        """(workspace-size change, broad type of a still-needed item moved towards the product)."""
        delta = 0
        if action.location == WORKSPACE:
            delta = -1 if action.verb == "PICK" else 1
        cls = self.goal_class(action.item or "")
        if _toward(agent, action) and self._needed(counts, agent, action, cls):
            return delta, self.spec.class_type[cls]
        return delta, None

    def _phi_matrix(self, counts: _Counts, rows: list[_Row]) -> np.ndarray:
        """φ of every row: ordering (spec-notes "Ordering features") then workspace size."""
        phi = np.zeros((len(rows), len(self.feature_names)))
        pairs, open_types = self.spec.order_pairs, counts.open_types
        n = len(pairs)
        for i, row in enumerate(rows):
            if row.moved is not None:
                for j, (x, y) in enumerate(pairs):
                    if row.moved == x and y in open_types:
                        phi[i, j] = 1.0
                    elif row.moved == y and x in open_types:
                        phi[i, j] = -1.0
            size = counts.workspace_size + row.delta
            for j, k in enumerate(self.spec.thresholds):
                # appendix: ±1 by post-action size; 0 once at most k targets remain
                if counts.remaining > k:
                    phi[i, n + j] = 1.0 if size <= k else -1.0
        phi.setflags(write=False)
        return phi

    # ----- transitions -------------------------------------------------------------------------

    def step_outcome(
        self, state: State, robot_action: Action | str, human_action: Action | str
    ) -> tuple[RecipeState, bool]:
        """(next state, robot blocked): simultaneous actions; on a collision the human wins."""
        robot_entry, robot_item = self._resolve(state, "robot", robot_action)
        human_entry, human_item = self._resolve(state, "human", human_action)
        human = human_entry.action
        taken = human_item or (human_entry.instances[0] if human_entry.instances else None)
        after = self._apply(state, "human", human, taken)
        robot = robot_entry.action
        if robot.verb == "WAIT":
            return after, False
        if robot_item is None:  # a collapsed key takes the lowest instance the human left
            free = [i for i in robot_entry.instances if i != taken or human.verb != "PICK"]
            robot_item = free[0] if free else None
        blocked = robot_item is None or (human.verb == "PICK" and robot_item == taken)
        if robot.verb == "PUT" and robot.location == WORKSPACE:
            blocked = blocked or len(after.items(WORKSPACE)) >= CAPACITY
        if blocked:
            return after, True
        return self._apply(after, "robot", robot, robot_item), False

    def step(
        self, state: State, robot_action: Action | str, human_action: Action | str
    ) -> RecipeState:
        """The next state after the simultaneous joint action (spec-notes "Simultaneous")."""
        return self.step_outcome(state, robot_action, human_action)[0]

    def _apply(self, state: State, agent: Agent, action: Action, item: str | None) -> RecipeState:
        """`state` after `agent` moves `item` as `action` says; storage stays in catalogue order."""
        if not isinstance(state, RecipeState):
            state = RecipeState(state.locations, state.recipe, state.name)
        if action.verb == "WAIT" or item is None:
            return state
        target = HANDS[agent] if action.verb == "PICK" else action.location or ""
        moved = state.move(item, target)
        if target != STORAGE:
            return moved
        locations = tuple(
            (loc, tuple(sorted(items, key=self._index.__getitem__)) if loc == STORAGE else items)
            for loc, items in moved.locations
        )
        return RecipeState(locations, moved.recipe, moved.name, moved.robot_from)

    # ----- status and text ---------------------------------------------------------------------

    def is_complete(self, state: State) -> bool:
        """Every recipe count is met on the product (appendix: counts over goal classes)."""
        return self._counts(state).remaining == 0

    def describe(self, state: State) -> str:
        """The state as the paper's prompts print it: locations alphabetically, product in order."""
        lines = []
        for loc in sorted(self.spec.locations):
            items = state.items(loc)
            if loc != self.spec.product:
                items = tuple(sorted(items))
            lines.append(f"- {loc}: {', '.join(items) if items else '(empty)'}")
        return "\n".join(lines)

    def cache_clear(self) -> None:
        """Empty the per-state caches (benchmarks measure the uncached cost with it)."""
        self._table.cache_clear()
        self._counts.cache_clear()


def _toward(agent: Agent, action: Action) -> bool:
    """Whether `action` moves its item towards the product (robot: out of storage or into the
    workspace; human: out of the workspace or onto the product)."""
    if agent == "robot":
        return (action.verb == "PICK") == (action.location == STORAGE)
    return action.verb == "PICK" or action.location != WORKSPACE
