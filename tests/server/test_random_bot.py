"""A random bot (no preference, `Bot.random_action`) gets the task done: drawn from the goal
reward with a uniform share, its episodes end complete, not cut off (issue 21: a uniform draw's
rarely did), and the same seed gives the same choices."""

from __future__ import annotations

import numpy as np
import pytest

from app.bots import Bot
from app.domains import get_domain

MAX_STEPS = 60  # studies/study_a.toml's cut-off
ROBOT_BETA = 0.3  # a robot that barely helps (a learner misled by random feedback); with it a
# uniform draw completed 0 of 10 block-sorting and 5 of 10 sandwich episodes (when this test
# was written)


def _episode(domain: str, seed: int) -> tuple[bool, list[str]]:
    """One episode of a random bot beside a robot that draws weakly by its own goal reward."""
    dom = get_domain(domain)
    state, bot = dom.initial_state(1), Bot(np.random.default_rng(seed))
    robot_rng, chosen = np.random.default_rng([seed, 1]), []
    for _ in range(MAX_STEPS):
        ctx = {"domain": domain, "state": dom.state_to_dict(state), "human_actions": [
            {"key": a.key} for a in dom.feasible_actions(state, "human")]}
        human = bot.random_action(ctx)
        robot_keys = [a.key for a in dom.feasible_actions(state, "robot")]
        r = np.array([dom.goal_reward(state, "robot", k) for k in robot_keys])
        p = np.exp(ROBOT_BETA * (r - r.max()))
        robot = robot_keys[int(robot_rng.choice(len(robot_keys), p=p / p.sum()))]
        chosen.append(human)
        state = dom.step(state, robot, human)
        if dom.is_complete(state):
            return True, chosen
    return False, chosen


@pytest.mark.parametrize("domain", ["sandwich", "block_sorting"])
def test_random_bot_completes_episodes_and_is_seeded(domain):
    runs = [_episode(domain, seed) for seed in range(10)]
    assert sum(done for done, _ in runs) >= 9, [len(c) for _, c in runs]
    assert _episode(domain, 3) == runs[3]
    assert len({tuple(c) for _, c in runs}) > 1  # random: the seeds differ
