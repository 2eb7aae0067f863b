"""Checks of the rules layer: vocabulary and dynamics along fixed seeded rollouts (pure Python).

The rollouts (app.domains.rollouts) are also what the behavioural fingerprint hashes, so a
domain's recorded behaviour and its checks rest on the same states.
"""

from __future__ import annotations

import json
import math
import re
import traceback
from collections import Counter
from collections.abc import Callable, Iterator

import numpy as np

from app.conformance.report import FAIL, PASS, WARN, Finding
from app.domains.base import AGENTS, Domain, State, hands_of
from app.domains.rollouts import (
    GREEDY_BOUND,
    MAX_STEPS,
    SEEDS,
    Rollout,
    RolloutError,
    rollouts,
    show,
)

__all__ = ["GREEDY_BOUND", "MAX_STEPS", "SEEDS", "Rollout", "RolloutError", "check_dynamics",
           "check_vocabulary", "rollouts", "show"]

ID = re.compile(r"[a-z][a-z0-9_]*")


def _finding(group: str, check: str, probe: Callable[[], str | None], warn: bool = False
             ) -> Finding:
    """Run `probe` (None = pass, else the offending state and action); exceptions fail it."""
    try:
        detail = probe()
    except Exception as error:
        last = traceback.format_exception_only(type(error), error)[-1].strip()
        return Finding(group, check, FAIL, f"raised {last}")
    if detail is None:
        return Finding(group, check, PASS)
    return Finding(group, check, WARN if warn else FAIL, detail)


def check_vocabulary(rules: Domain) -> Iterator[Finding]:
    """Ids, versions, options (>= 2, any keys, unit-norm weights), unique feature names."""
    g = "vocabulary"

    def ident() -> str | None:
        name, version = getattr(rules, "NAME", None), getattr(rules, "VERSION", None)
        if not isinstance(name, str) or not ID.fullmatch(name):
            return f"NAME {name!r}: expected lower-case letters, digits and _"
        if not isinstance(version, str) or not version:
            return f"VERSION {version!r}: expected a non-empty string, stored with every episode"
        return None

    def features() -> str | None:
        names = list(rules.feature_names)
        if not names:
            return "feature_names is empty"
        twice = sorted(n for n, k in Counter(names).items() if k > 1)
        return f"feature names listed twice: {twice}" if twice else None

    def options() -> str | None:
        opts, words = dict(rules.preference_options), dict(rules.preference_descriptions)
        if len(opts) < 2:
            return f"{len(opts)} preference option(s): a participant needs at least 2 to choose"
        if set(opts) != set(words):
            return f"options {sorted(opts)} but descriptions for {sorted(words)}"
        for key, w in opts.items():
            w = np.asarray(w, dtype=float)
            if w.shape != (len(rules.feature_names),):
                return f"option {key!r}: weights of shape {w.shape}, features " \
                       f"{len(rules.feature_names)}"
            if not math.isclose(float(np.linalg.norm(w)), 1.0, rel_tol=1e-9):
                return f"option {key!r}: |w| = {np.linalg.norm(w):.6f}, expected 1 (unit norm)"
            if not str(words[key]).strip():
                return f"option {key!r} has an empty description"
        return None

    def distinct() -> str | None:
        opts = {k: tuple(np.round(np.asarray(w, float), 9)) for k, w in
                rules.preference_options.items()}
        same = [k for k in opts if list(opts.values()).count(opts[k]) > 1]
        return f"options with equal weights: {same}" if same else None

    def initials() -> str | None:
        ids = list(rules.initial_state_ids)
        if not ids:
            return "initial_state_ids is empty"
        for sid in ids:
            if rules.initial_state(sid) != rules.initial_state(sid):
                return f"initial_state({sid!r}) differs between two calls"
        return None

    yield _finding(g, "id and VERSION", ident)
    yield _finding(g, "feature names: present and unique", features)
    yield _finding(g, ">= 2 options with unit-norm weights and a description each", options)
    yield _finding(g, "options differ from each other", distinct, warn=True)
    yield _finding(g, "initial states: listed and deterministic", initials)


def _states(runs: list[Rollout]) -> Iterator[tuple[Rollout, State]]:
    for run in runs:
        for state, _, _ in run.steps:
            yield run, state


def _signature(key: str) -> tuple[str, str]:
    """(verb, location) of an action key."""
    words = key.split()
    return words[0], words[-1]


def _items(rules: Domain, state: State) -> Counter:
    return Counter(i for _, items in state.locations for i in items)


def check_dynamics(rules: Domain, runs: list[Rollout], runs_again: list[Rollout]
                   ) -> Iterator[Finding]:
    """Along the rollouts: JSON round trip, conservation, purity, WAIT, refusals, determinism."""
    g = "dynamics"
    declared = tuple(getattr(rules, "locations", ()) or ())
    hands = hands_of(rules)

    def round_trip() -> str | None:
        for run, state in _states(runs):
            data = rules.state_to_dict(state)
            again = rules.state_from_dict(json.loads(json.dumps(data)))
            if again.locations != state.locations or rules.state_to_dict(again) != data:
                return f"{run.label}: {show(rules, state)} does not survive state_to_dict -> " \
                       "JSON -> state_from_dict"
        return None

    def conserved() -> str | None:
        for run in runs:
            first = _items(rules, run.steps[0][0])
            for state, r, h in run.steps:
                if _items(rules, state) != first:
                    return f"{run.label}: items changed to {show(rules, state)} (after {r}, {h})"
        return None

    firsts = [run for run in runs if run.seed == runs[0].seed]  # one per initial state

    def pure() -> str | None:
        for run in firsts:
            for state, _, _ in run.steps[::4]:
                if rules.is_complete(state):
                    continue
                before = rules.state_to_dict(state)
                for r in rules.feasible_actions(state, "robot"):
                    for h in rules.feasible_actions(state, "human"):
                        after = rules.step(state, r, h)
                        if _items(rules, after) != _items(rules, state):
                            return f"step({r.key!r}, {h.key!r}) in {show(rules, state)} " \
                                   "creates or loses an item"
                        if rules.step(state, r.key, h.key) != after:
                            return f"step by key and by Action differ for ({r.key}, {h.key})"
                if rules.state_to_dict(state) != before:
                    return f"stepping {show(rules, state)} changed its input"
        return None

    def wait() -> str | None:
        for _, state in _states(runs):
            if rules.is_complete(state):
                continue
            for agent in ("robot", "human"):
                keys = [a.key for a in rules.feasible_actions(state, agent)]
                if "WAIT" not in keys:
                    return f"{agent} cannot WAIT in {show(rules, state)}; feasible: {keys}"
                if len(keys) != len(set(keys)):
                    return f"{agent} actions listed twice in {show(rules, state)}: {keys}"
        return None

    def values() -> str | None:
        d = len(rules.feature_names)
        for _, state in _states(runs):
            if rules.is_complete(state):
                continue
            for agent in ("robot", "human"):
                for a in rules.feasible_actions(state, agent):
                    phi = np.asarray(rules.features(state, agent, a))
                    if phi.shape != (d,) or not np.all(np.isfinite(phi)):
                        return f"features({agent}, {a.key!r}) in {show(rules, state)}: {phi}"
                    reward = rules.goal_reward(state, agent, a)
                    if not isinstance(reward, float) or not math.isfinite(reward):
                        return f"goal_reward({agent}, {a.key!r}) in {show(rules, state)}: " \
                               f"{reward!r}, expected a finite float"
        return None

    def refusals() -> str | None:
        seen = {a.key for run, s in _states(runs) if not rules.is_complete(s)
                for who in ("robot", "human") for a in rules.feasible_actions(s, who)}
        for run in firsts:
            for state, _, _ in run.steps[::3]:
                if rules.is_complete(state):
                    continue
                robot = rules.feasible_actions(state, "robot")
                human = rules.feasible_actions(state, "human")
                for agent, legal, other in (("robot", robot, human[0]), ("human", human, robot[0])):
                    # a key naming one instance of a kind may be legal (spec-notes "collapse"):
                    # try only keys whose verb and place the agent cannot do here at all
                    can = {_signature(a.key) for a in legal}
                    bad_keys = sorted(k for k in seen if _signature(k) not in can)
                    for bad in bad_keys[:10] + ["FLY nothing nowhere"]:
                        pair = (bad, other.key) if agent == "robot" else (other.key, bad)
                        try:
                            rules.step(state, *pair)
                        except ValueError as error:
                            if legal[0].key not in str(error):
                                return f"refusing {agent} {bad!r} in {show(rules, state)}: " \
                                       f"the message does not list the legal keys: {error}"
                            continue
                        return f"{agent} {bad!r} is not feasible in {show(rules, state)} but " \
                               "step() accepted it"
        return None

    def determinism() -> str | None:
        for a, b in zip(runs, runs_again, strict=True):
            if [(rules.state_to_dict(s), r, h) for s, r, h in a.steps] != \
                    [(rules.state_to_dict(s), r, h) for s, r, h in b.steps]:
                return f"{a.label}: two runs of the same seed differ"
        return None

    def places() -> str | None:
        for run, state in _states(runs):
            here = tuple(loc for loc, _ in state.locations)
            want = declared or tuple(loc for loc, _ in run.steps[0][0].locations)
            if set(here) != set(want):
                return f"{run.label}: locations {sorted(here)} in {show(rules, state)}, " \
                       f"declared {sorted(want)}"
        return None

    def hands_declared() -> str | None:
        if set(hands) != set(AGENTS):
            return f"hands {dict(hands)}: expected one location for 'robot' and one for 'human'"
        if hands["robot"] == hands["human"]:
            return f"both agents' hands are the location {hands['robot']!r}"
        known = declared or tuple(loc for loc, _ in runs[0].steps[0][0].locations)
        missing = sorted(set(hands.values()) - set(known))
        if missing:
            return f"hands {missing} are not among the locations {list(known)}"
        return None

    def into_hands() -> str | None:
        # an item enters an agent's hand only by that agent's own move, or by the other agent's
        # move naming that hand (a handover); a joint WAIT moves nothing
        for run in runs:
            for (state, r, h), (after, _, _) in zip(run.steps, run.steps[1:], strict=False):
                acts = {"robot": r or "WAIT", "human": h or "WAIT"}
                for agent, hand in hands.items():
                    new = Counter(after.items(hand)) - Counter(state.items(hand))
                    other = acts["human" if agent == "robot" else "robot"]
                    if new and acts[agent] == "WAIT" and hand not in other.split():
                        return f"{run.label}: {sorted(new)} entered the {agent}'s hand " \
                               f"{hand!r} on ({r}, {h}) in {show(rules, state)}"
        for run in firsts:
            for state, _, _ in run.steps[::4]:
                if not rules.is_complete(state) and \
                        rules.step(state, "WAIT", "WAIT").locations != state.locations:
                    return f"a joint WAIT moved items in {show(rules, state)}"
        return None

    def greedy() -> str | None:
        for run in runs:
            if run.seed is None and not rules.is_complete(run.steps[-1][0]):
                return f"{run.label}: not complete after {GREEDY_BOUND} steps; ends in " \
                       f"{show(rules, run.steps[-1][0])}"
        return None

    yield _finding(g, "states round-trip through JSON", round_trip)
    yield _finding(g, "items are conserved along rollouts", conserved)
    yield _finding(g, "every joint action steps, conserves items, never mutates its input", pure)
    yield _finding(g, "WAIT is always feasible; actions are unique", wait)
    yield _finding(g, "features and goal rewards are finite", values)
    yield _finding(g, "infeasible and malformed keys raise ValueError listing the legal ones",
                   refusals)
    yield _finding(g, "the same seed gives the same trace", determinism)
    yield _finding(g, "items move only between declared locations", places)
    yield _finding(g, "the hands (rules.hands) are two of the declared locations", hands_declared)
    yield _finding(g, "items enter a hand only through the agents' own moves", into_hands)
    yield _finding(g, "the goal-greedy pair completes every initial state", greedy, warn=True)
