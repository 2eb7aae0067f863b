"""Per domain: µs per state to list both agents' feasible actions with keys, goal rewards, features.

That is the inner loop of the learner and of rollouts (target ≤ 500 µs per state). States come from
seeded random rollouts of both agents. Three passes over the same distinct states:
  no-cache  the domain's caches are cleared before every state (``dom.cache_clear``),
  cold      caches cleared once, each state seen for the first time (a rollout),
  warm      the same states again (the learner re-scoring its history).
Run: ``.venv/bin/python bench/domains.py [--rollouts N] [--repeat R]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from app.domains import get_domain
from app.domains.paper import PAPER_DOMAINS as DOMAINS

TARGET_US = 500.0


def sample_states(dom, rollouts: int, max_steps: int = 60) -> list:
    """Distinct states visited by seeded uniformly random joint rollouts."""
    seen: dict = {}
    for seed in range(rollouts):
        rng = np.random.default_rng(seed)
        sid = dom.initial_state_ids[seed % len(dom.initial_state_ids)]
        state = dom.initial_state(sid)
        for _ in range(max_steps):
            seen.setdefault(state, None)
            if dom.is_complete(state):
                break
            robot = dom.feasible_actions(state, "robot")
            human = dom.feasible_actions(state, "human")
            r, h = robot[rng.integers(len(robot))], human[rng.integers(len(human))]
            state = dom.step(state, r, h)
    return list(seen)


def score_state(dom, state) -> int:
    """List, key, reward and featurise every feasible action of both agents; the action count."""
    n = 0
    for agent in ("robot", "human"):
        for action in dom.feasible_actions(state, agent):
            _ = action.key
            dom.goal_reward(state, agent, action)
            dom.features(state, agent, action)
            n += 1
    return n


def per_state_us(states: list, body: Callable[[object], object], repeat: int, before=None) -> float:
    """Best-of-`repeat` mean µs per state of `body`; `before()` runs first on every pass."""
    best = float("inf")
    for _ in range(repeat):
        if before is not None:
            before()
        start = time.perf_counter()
        for state in states:
            body(state)
        best = min(best, (time.perf_counter() - start) / len(states))
    return best * 1e6


def bench(name: str, rollouts: int, repeat: int) -> tuple:
    """(name, states, actions/state, no-cache µs, cold µs, warm µs)."""
    dom = get_domain(name)
    states = sample_states(dom, rollouts)
    actions = sum(score_state(dom, s) for s in states) / len(states)

    def uncached(state) -> None:
        dom.cache_clear()
        score_state(dom, state)

    no_cache = per_state_us(states, uncached, repeat)
    cold = per_state_us(states, lambda s: score_state(dom, s), repeat, before=dom.cache_clear)
    warm = per_state_us(states, lambda s: score_state(dom, s), repeat)
    return name, len(states), actions, no_cache, cold, warm


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rollouts", type=int, default=30)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    header = ("domain", "states", "actions/st", "no-cache µs", "cold µs", "warm µs", "nc/warm")
    print("{:<14}{:>8}{:>12}{:>13}{:>10}{:>10}{:>9}".format(*header))
    for name in DOMAINS:
        name_, n, acts, nc, cold, warm = bench(name, args.rollouts, args.repeat)
        ok = "ok" if max(cold, nc) <= TARGET_US else "OVER TARGET"
        print(f"{name_:<14}{n:>8}{acts:>12.1f}{nc:>13.1f}{cold:>10.1f}{warm:>10.1f}"
              f"{nc / warm:>8.1f}x  {ok}")
    print(f"target: ≤ {TARGET_US:.0f} µs per state (cold and no-cache)")


if __name__ == "__main__":
    main()
