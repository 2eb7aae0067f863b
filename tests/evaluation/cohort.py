"""A tiny simulated Study A cohort on block sorting, for fast evaluation tests."""

from __future__ import annotations

import numpy as np

from app.domains import get_domain
from app.evaluation.traces import Trace
from app.learning.evidence import options_for
from app.learning.policy import combined_reward

GAMMA = 5.0


def _labels(r: np.ndarray, keys: tuple[str, ...], chosen: int, margin: float) -> dict:
    """A consistent labeller: accept an action within `margin` of the best under w_true."""
    return {k: bool(r[i] >= r.max() - margin) for i, k in enumerate(keys) if i != chosen}


def simulate(pid: str, option: str, seed: int, episodes=("1", "2"), max_steps: int = 6,
             margin: float = 1.0, task: str = "block_sorting") -> Trace:
    """Random robot, near-greedy human; labels and feedback from w_true."""
    dom = get_domain(task)
    w = np.asarray(dom.preference_options[option], float)
    rng = np.random.default_rng(seed)
    history, steps, n = [], [], 0
    for ep in episodes:
        state = dom.initial_state(ep)
        for t in range(max_steps):
            if dom.is_complete(state):
                break
            robot = options_for(dom, state, "robot", t, dom.feasible_actions(state, "robot")[0].key,
                                True)
            human = options_for(dom, state, "human", t, dom.feasible_actions(state, "human")[0].key,
                                True)
            rr = combined_reward(robot.r_goal, robot.phi, w, GAMMA)
            rh = combined_reward(human.r_goal, human.phi, w, GAMMA)
            a_r = int(rng.integers(len(robot.keys)))
            a_h = int(np.argmax(rh)) if rng.random() > 0.2 else int(rng.integers(len(human.keys)))
            accept = bool(rr[a_r] >= rr.max() - margin)
            robot = options_for(dom, state, "robot", t, robot.keys[a_r], accept,
                                _labels(rr, robot.keys, a_r, margin))
            human = options_for(dom, state, "human", t, human.keys[a_h], True,
                                _labels(rh, human.keys, a_h, margin))
            history += [robot, human]
            steps += [n, n]
            n += 1
            state = dom.step(state, robot.keys[a_r], human.keys[a_h])
    return Trace(pid, task, w, tuple(history), tuple(steps), seed=seed, condition="sim")


def cohort(n: int = 5, **kwargs) -> list[Trace]:
    """n participants with different options and seeds."""
    options = "ABCDEF"
    return [simulate(f"p{i}", options[i % 6], 100 + i, **kwargs) for i in range(n)]
