"""The paper's printed explicit feedback is explained by the domains' rewards and feature signs.

The participant behind the sandwich prompt approves cheese first and disapproves early meat,
bread and veggie (option C, "Cheese before meat before bread and veggie"); the one behind the
block-sorting prompt bins squares and polygons green and trapezoids red (option D) and approves
the robot taking pink_square from mid back to its side (the mid-region rule). Under that option,
"positive" should mostly coincide with the robot's action being an argmax of
R_R = R_goal + γ w·φ_R (γ = 5, appendix table), and better than under any other option. A
flipped feature sign breaks this (flipping the mid rule drops D from 16/19 to 6/19).
"""

from __future__ import annotations

import pytest

from app.domains import get_domain
from tests.domains.paper_traces import INITIAL_OF_TASK, load_traces

GAMMA = 5.0  # appendix parameter table
# domain -> the option its printed feedback describes
OPTION = {"sandwich": "C", "block_sorting": "D"}


def agreement(name: str, option: str) -> float:
    """Fraction of recorded robot actions where 'positive' == 'an argmax of R_R under option'."""
    dom = get_domain(name)
    w = dom.preference_options[option]
    initial = INITIAL_OF_TASK[name]
    hits = total = 0
    for task in load_traces(name)["tasks"]:
        state = dom.initial_state(initial[task["task"]])
        for step in task["steps"]:
            scores = {
                a.key: dom.goal_reward(state, "robot", a)
                + GAMMA * float(w @ dom.features(state, "robot", a))
                for a in dom.feasible_actions(state, "robot")
            }
            chosen = scores[dom.legal(state, "robot", step["robot"]).key]
            best = chosen >= max(scores.values()) - 1e-9
            hits += best == (step["feedback"] == "positive")
            total += 1
            state = dom.step(state, step["robot"], step["human"])
    return hits / total


@pytest.mark.parametrize("name", sorted(OPTION))
def test_printed_feedback_is_explained_by_the_described_option(name):
    option = OPTION[name]
    described = agreement(name, option)
    assert described >= 0.8
    others = {o: agreement(name, o) for o in "ABCDEF" if o != option}
    assert all(described > a for a in others.values()), (described, others)
