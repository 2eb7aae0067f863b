"""The paper's two printed block-sorting traces (LLM-HB prompt) replay state by state."""

from __future__ import annotations

import pytest

from app.domains import get_domain
from tests.domains.paper_traces import INITIAL_OF_TASK, load_traces

DOM = get_domain("block_sorting")
TRACES = load_traces("block_sorting")
INITIAL = INITIAL_OF_TASK["block_sorting"]  # prompt task -> initial state (its Step 0 layout)


def _as_recorded(state) -> dict[str, list[str]]:
    """The state as the trace records it: every location, blocks alphabetically."""
    data = DOM.state_to_dict(state)
    return {loc: sorted(data[loc]) for loc in TRACES["tasks"][0]["steps"][0]["state"]}


def _replay(task: dict, state):
    """Replay `task`'s steps from `state`, checking each recorded state; the final state."""
    for step in task["steps"]:
        assert _as_recorded(state) == step["state"], f"task {task['task']} step {step['step']}"
        assert step["robot"] in {a.key for a in DOM.feasible_actions(state, "robot")}
        assert step["human"] in {a.key for a in DOM.feasible_actions(state, "human")}
        state, blocked = DOM.step_outcome(state, step["robot"], step["human"])
        assert not blocked, f"task {task['task']} step {step['step']}: robot blocked"
    return state


@pytest.mark.parametrize("task", TRACES["tasks"], ids=lambda t: f"task{t['task']}")
def test_trace_replays_state_by_state(task: dict) -> None:
    initial = DOM.initial_state(INITIAL[task["task"]])
    _replay(task, initial)


def test_task1_ends_with_every_block_sorted() -> None:
    task = TRACES["tasks"][0]
    final = _replay(task, DOM.initial_state(INITIAL[1]))
    assert DOM.is_complete(final)
    # The last joint action (robot places its block in red, human waits) completes the sort.
    last = task["steps"][-1]
    before = DOM.state_from_dict(last["state"])
    assert DOM.goal_reward(before, "robot", last["robot"]) == pytest.approx(-0.3 + 1.5 + 10)
    assert DOM.goal_reward(before, "human", last["human"]) == pytest.approx(-0.3)


def test_task2_reaches_the_current_step() -> None:
    current = TRACES["current"]
    state = _replay(TRACES["tasks"][1], DOM.initial_state(INITIAL[2]))
    assert _as_recorded(state) == current["state"]


def _unchosen(state, agent: str, chosen: str) -> list[str]:
    """The feasible action keys of `agent` other than the chosen one, in listing order."""
    return [a.key for a in DOM.feasible_actions(state, agent) if a.key != chosen]


def test_current_step_unchosen_robot_actions_match_prompt() -> None:
    current = TRACES["current"]
    state = DOM.state_from_dict(current["state"])
    assert _unchosen(state, "robot", current["robot"]) == current["unchosen_robot"]


def test_current_step_unchosen_human_actions_match_prompt() -> None:
    # The prompt's human list is in no order derivable from the state (not by region, block,
    # name or placement), so the keys are compared as a set, with no extra or missing key.
    current = TRACES["current"]
    state = DOM.state_from_dict(current["state"])
    listed = _unchosen(state, "human", current["human"])
    assert len(listed) == len(set(listed))
    assert sorted(listed) == sorted(current["unchosen_human"])
    assert listed[-1] == current["unchosen_human"][-1] == "WAIT"


def test_describe_matches_the_prompt_text() -> None:
    # Task 1, Step 0 exactly as printed in the paper's block-sorting LLM-HB prompt.
    printed = (
        "- human_hand: (empty)\n"
        "- robot_hand: (empty)\n"
        "- left: blue_square, pink_trapezoid\n"
        "- red: (empty)\n"
        "- mid: blue_polygon, pink_square, yellow_square\n"
        "- green: (empty)\n"
        "- right: blue_trapezoid, pink_polygon, yellow_polygon, yellow_trapezoid"
    )
    assert DOM.describe(DOM.initial_state(4)) == printed


@pytest.mark.parametrize("task", TRACES["tasks"], ids=lambda t: f"task{t['task']}")
def test_describe_lists_every_recorded_state(task: dict) -> None:
    for step in task["steps"]:
        text = DOM.describe(DOM.state_from_dict(step["state"]))
        for loc, items in step["state"].items():
            assert f"- {loc}: {', '.join(items) if items else '(empty)'}" in text.splitlines()
